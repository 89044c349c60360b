// mpirl/envs/maze2d_floor.hpp
// Maze2D's success floors: what no-skill policies (the best constant action,
// uniformly random actions) achieve per task, the bar a learned policy must
// clear. Included by maze2d.hpp, so including that one is enough.
#pragma once

#include <Eigen/Core>

#include <cmath>
#include <numbers>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/envs/maze2d.hpp"

namespace mpirl::envs {

/// Success floors of a Maze2D setup: what no-skill policies achieve, per task.
struct Maze2DFloor {
    std::vector<double> best_constant_success;         ///< best over the constant actions tried
    std::vector<Eigen::Vector2d> best_constant_action;  ///< the action that achieved it
    std::vector<double> random_success;                 ///< uniform random action each step
};

struct Maze2DFloorOptions {
    Index episodes = 100;  ///< episodes per task and per policy
    /// Constant actions tried: this many directions, evenly spaced in angle,
    /// each scaled out to the boundary of [-1, 1]^2 (full force).
    int directions = 16;
};

/// Measures the floors any learned policy must beat: for each task, the
/// success rate (latched over the episode) of the best constant action and
/// of a policy drawing each action uniformly from [-1, 1]^2. Every constant
/// action is scored on the same start states (drawn once per task).
inline Maze2DFloor maze2d_floor(const Maze2DOptions& options, Rng& rng, const Maze2DFloorOptions& fo = {}) {
    if (fo.episodes < 1) throw InvalidArgument("maze2d_floor: episodes must be >= 1");
    if (fo.directions < 1) throw InvalidArgument("maze2d_floor: directions must be >= 1");
    Maze2DOptions eval = options;
    eval.terminate_on_success = true;  // success latches, so the rest of the episode cannot change the score
    Maze2D env(eval);
    Maze2DFloor out;
    Eigen::Vector2d a;
    Vector<double> obs(env.obs_dim());
    for (Index task = 0; task < env.num_tasks(); ++task) {
        env.set_task(task);
        std::vector<Maze2DState> starts;
        for (Index e = 0; e < fo.episodes; ++e) {
            env.reset(rng);
            starts.push_back(env.state());
        }
        double best = -1.0;
        Eigen::Vector2d best_action = Eigen::Vector2d::Zero();
        for (int k = 0; k < fo.directions; ++k) {
            const double phi = 2.0 * std::numbers::pi * k / fo.directions;
            a = {std::cos(phi), std::sin(phi)};
            a /= a.cwiseAbs().maxCoeff();
            Index wins = 0;
            for (const Maze2DState& s0 : starts) {
                env.reset(rng);  // restarts the step count; the state is replaced next
                env.set_state(s0);
                bool win = false;  // as evaluation code, judge the steps' success flags only
                while (!win && !env.episode_over()) win = env.step_into(a, obs).success;
                wins += win ? 1 : 0;
            }
            const double rate = static_cast<double>(wins) / static_cast<double>(fo.episodes);
            if (rate > best) {
                best = rate;
                best_action = a;
            }
        }
        out.best_constant_success.push_back(best);
        out.best_constant_action.push_back(best_action);
        Index wins = 0;
        for (const Maze2DState& s0 : starts) {
            env.reset(rng);
            env.set_state(s0);
            bool win = false;
            while (!win && !env.episode_over()) {
                a = {rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)};
                win = env.step_into(a, obs).success;
            }
            wins += win ? 1 : 0;
        }
        out.random_success.push_back(static_cast<double>(wins) / static_cast<double>(fo.episodes));
    }
    return out;
}

}  // namespace mpirl::envs
