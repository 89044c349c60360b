// tests/data/point_env.hpp
// A tiny multi-task environment for the data-layer tests: a point in the
// plane that moves toward one of four targets (the task), and its expert.
#pragma once

#include <mpirl/core/environment.hpp>
#include <mpirl/core/rng.hpp>
#include <mpirl/core/types.hpp>
#include <mpirl/data/trajectory.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>

namespace mpirl_test {

/// Observation [x, y, target_x, target_y]; action [dx, dy] in [-1, 1]^2
/// moves the point by 0.1 * action. Success: within 0.1 of the target.
/// Never terminates; truncated at `horizon` steps.
template <class S = float>
class PointEnv {
public:
    using Scalar = S;

    explicit PointEnv(mpirl::Index horizon = 40) : horizon_(horizon) {}

    mpirl::Index obs_dim() const { return 4; }
    mpirl::Index act_dim() const { return 2; }
    mpirl::Index num_tasks() const { return 4; }
    mpirl::Index task() const { return task_; }
    void set_task(mpirl::Index t) { task_ = t; }

    mpirl::Vector<S> reset(mpirl::Rng& rng) {
        x_ = static_cast<S>(rng.uniform(-1.0, 1.0));
        y_ = static_cast<S>(rng.uniform(-1.0, 1.0));
        t_ = 0;
        return obs();
    }

    mpirl::StepResult<S> step(const mpirl::Vector<S>& a) {
        mpirl::check_action(a, 2, "PointEnv");
        x_ += S(0.1) * std::clamp(a(0), S(-1), S(1));
        y_ += S(0.1) * std::clamp(a(1), S(-1), S(1));
        ++t_;
        mpirl::StepResult<S> r;
        r.obs = obs();
        const S d = std::hypot(x_ - target()[0], y_ - target()[1]);
        r.reward = -d;
        r.success = d < S(0.1);
        r.truncated = t_ >= horizon_;
        return r;
    }

    std::array<S, 2> target() const {
        static constexpr std::array<std::array<double, 2>, 4> targets{{{1, 1}, {-1, 1}, {-1, -1}, {1, -1}}};
        const auto& t = targets[static_cast<std::size_t>(task_)];
        return {static_cast<S>(t[0]), static_cast<S>(t[1])};
    }

private:
    mpirl::Vector<S> obs() const {
        mpirl::Vector<S> o(4);
        o << x_, y_, target()[0], target()[1];
        return o;
    }

    mpirl::Index horizon_;
    mpirl::Index task_ = 0;
    mpirl::Index t_ = 0;
    S x_ = 0, y_ = 0;
};

/// Heads straight for the target at full speed, then holds.
template <class S>
mpirl::Vector<S> point_expert(const PointEnv<S>& env, const mpirl::Vector<S>& obs, mpirl::Rng&) {
    mpirl::Vector<S> a(2);
    const auto t = env.target();
    a << (t[0] - obs(0)) * S(10), (t[1] - obs(1)) * S(10);
    return a.cwiseMax(S(-1)).cwiseMin(S(1));
}

/// A recorded episode with distinctive values, for round-trip tests.
template <class S>
mpirl::data::Trajectory<S> make_trajectory(mpirl::Index steps, mpirl::Index task, std::uint64_t seed,
                                     mpirl::Index obs_dim = 4, mpirl::Index act_dim = 2) {
    mpirl::Rng rng(seed);
    mpirl::Vector<S> o(obs_dim);
    rng.fill_normal(o);
    mpirl::data::Trajectory<S> tr;
    tr.set_task_id(task);
    tr.set_seed(seed);
    tr.begin(o);
    for (mpirl::Index t = 0; t < steps; ++t) {
        mpirl::Vector<S> a(act_dim);
        rng.fill_normal(a);
        mpirl::StepResult<S> r;
        r.obs.resize(obs_dim);
        rng.fill_normal(r.obs);
        r.reward = static_cast<S>(rng.normal());
        r.success = t == steps / 2;
        r.truncated = t + 1 == steps;
        tr.push(a, r);
    }
    return tr;
}

}  // namespace mpirl_test
