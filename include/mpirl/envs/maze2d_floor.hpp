// mpirl/envs/maze2d_floor.hpp
// Maze2D's success floors: what no-skill policies (the best constant action,
// uniformly random actions) achieve per task, the bar a learned policy must
// clear; and a policy's success from each start cell, the map that says
// where in the maze a success rate is lost. Included by maze2d.hpp, so
// including that one is enough.
#pragma once

#include <Eigen/Core>

#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <string>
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

/// A policy's success rate from each start cell of the maze (row, col as in
/// MazeLayout; NaN on walls).
struct StartCellSuccess {
    Matrix<double> success;  ///< rows x cols of the layout; NaN where there is no free cell
    Index episodes_per_cell = 0;
    double overall = 0.0;  ///< mean over the free cells (every cell weighs the same, as uniform starts do)

    /// The map as text, one line per row: the success per cell in percent
    /// ("100" or two digits), "##" on walls, "GG" on `goal` (if given).
    std::string text(MazeCell goal = {-1, -1}) const {
        std::string out;
        char buf[8];
        for (Index i = 0; i < success.rows(); ++i) {
            for (Index j = 0; j < success.cols(); ++j) {
                const double v = success(i, j);
                if (i == goal.row && j == goal.col)
                    out += "  GG";
                else if (std::isnan(v))
                    out += "  ##";
                else {
                    std::snprintf(buf, sizeof buf, " %3d", static_cast<int>(std::lround(100.0 * v)));
                    out += buf;
                }
            }
            out += '\n';
        }
        return out;
    }
};

/// Runs `episodes_per_cell` episodes of `policy` on env's current task from
/// every free cell (the start noise of env's options around the cell's
/// centre, as reset draws it) and returns the success rate per start cell.
/// `policy` maps a batch of observations (obs_dim x n) to actions (act_dim x
/// n); all episodes are stepped together, one call per step. An episode
/// counts as a success if any of its steps had the success flag (latched,
/// as in evaluation), and stops being stepped then.
template <class S, class Policy>
StartCellSuccess success_by_start_cell(const BasicMaze2D<S>& env, Policy&& policy, Index episodes_per_cell, Rng& rng) {
    if (episodes_per_cell < 1) throw InvalidArgument("success_by_start_cell: episodes_per_cell must be >= 1");
    const MazeLayout& layout = env.layout();
    const auto& cells = layout.free_cells();
    const Index n = static_cast<Index>(cells.size()) * episodes_per_cell;
    const double a = env.options().start_position_noise, sd = env.options().start_velocity_noise;
    std::vector<BasicMaze2D<S>> envs(static_cast<std::size_t>(n), env);
    std::vector<char> won(static_cast<std::size_t>(n), 0), live(static_cast<std::size_t>(n), 1);
    for (Index k = 0; k < n; ++k) {
        auto& e = envs[static_cast<std::size_t>(k)];
        e.reset(rng);  // restarts the clock; the start is replaced next
        Eigen::Vector2d p = MazeLayout::center(cells[static_cast<std::size_t>(k / episodes_per_cell)]);
        p.x() += rng.uniform(-a, a);
        p.y() += rng.uniform(-a, a);
        e.set_state(p, Eigen::Vector2d(rng.normal(0.0, sd), rng.normal(0.0, sd)));
    }
    Matrix<S> obs(env.obs_dim(), n);
    Vector<S> o(env.obs_dim());
    std::vector<Index> idx;
    for (;;) {
        idx.clear();
        for (Index k = 0; k < n; ++k)
            if (live[static_cast<std::size_t>(k)]) idx.push_back(k);
        if (idx.empty()) break;
        obs.resize(env.obs_dim(), static_cast<Index>(idx.size()));
        for (std::size_t c = 0; c < idx.size(); ++c) obs.col(static_cast<Index>(c)) = envs[static_cast<std::size_t>(idx[c])].observation();
        const Matrix<S> act = policy(obs);
        if (act.rows() != env.act_dim() || act.cols() != obs.cols())
            throw ShapeError("success_by_start_cell: the policy returned " +
                             mpirl::detail::shape_string(act.rows(), act.cols()) + " actions for " +
                             std::to_string(obs.cols()) + " observations (expected " +
                             mpirl::detail::shape_string(env.act_dim(), obs.cols()) + ")");
        if (!act.allFinite()) throw NumericError("success_by_start_cell: the policy returned a non-finite action");
        for (std::size_t c = 0; c < idx.size(); ++c) {
            const auto k = static_cast<std::size_t>(idx[c]);
            const StepResult<S> r = envs[k].step_into(act.col(static_cast<Index>(c)), o);
            if (r.success) won[k] = 1;
            if (r.success || r.terminated || r.truncated) live[k] = 0;
        }
    }
    StartCellSuccess out;
    out.episodes_per_cell = episodes_per_cell;
    out.success = Matrix<double>::Constant(layout.rows(), layout.cols(), std::numeric_limits<double>::quiet_NaN());
    double sum = 0.0;
    for (std::size_t c = 0; c < cells.size(); ++c) {
        Index w = 0;
        for (Index e = 0; e < episodes_per_cell; ++e) w += won[c * static_cast<std::size_t>(episodes_per_cell) + static_cast<std::size_t>(e)];
        const double rate = static_cast<double>(w) / static_cast<double>(episodes_per_cell);
        out.success(cells[c].row, cells[c].col) = rate;
        sum += rate;
    }
    out.overall = cells.empty() ? 0.0 : sum / static_cast<double>(cells.size());
    return out;
}

}  // namespace mpirl::envs
