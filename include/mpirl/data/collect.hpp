// mpirl/data/collect.hpp
// Recording demonstrations: runs an expert (any callable) in any
// multi-task environment and returns the episodes as Trajectories.
#pragma once

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "mpirl/core/environment.hpp"
#include "mpirl/core/error.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/data/trajectory.hpp"

namespace mpirl::data {

/// An expert for Env: `expert(env, obs, rng)` returns the action for the
/// current observation (the env is passed so scripted experts may read
/// privileged state). If the expert also has `reset(env, rng)`, collect
/// calls it right after each env.reset, with the episode's Rng.
template <class X, class Env>
concept ExpertFor = Environment<Env> &&
                    requires(X& x, const Env& env, const Vector<typename Env::Scalar>& obs, Rng& rng) {
                        { x(env, obs, rng) } -> std::convertible_to<Vector<typename Env::Scalar>>;
                    };

/// Options of collect.
struct CollectOptions {
    /// Std of Gaussian noise added to every component of the expert's action,
    /// which is then clipped to [-1, 1]; the trajectory records the action
    /// actually executed. 0: the expert's own actions.
    double action_noise = 0.0;
    /// Keep only successful episodes (failed ones are run, counted and
    /// dropped) until n are kept or max_attempts episodes were run.
    bool successful_only = false;
    /// Bound on episodes run when successful_only; 0 means 10 * n.
    Index max_attempts = 0;
    /// Safety bound on steps per episode: an environment that neither
    /// terminates nor truncates by then is a StateError (not a silent cut).
    Index max_steps = 1000000;
};

/// What collect returns: the episodes kept and the experts' record over
/// every episode run.
template <class S>
struct CollectResult {
    std::vector<Trajectory<S>> demos;
    Index episodes_run = 0;
    Index successes = 0;
    /// Successful fraction of the episodes run (kept or not).
    double success_rate() const {
        return episodes_run == 0 ? 0.0 : static_cast<double>(successes) / static_cast<double>(episodes_run);
    }
};

namespace detail {

template <class X, class Env>
void reset_expert(X& expert, const Env& env, Rng& rng) {
    if constexpr (requires { expert.reset(env, rng); }) expert.reset(env, rng);
}

}  // namespace detail

/// Runs one episode of `expert` in `env` (its current task). The episode's
/// randomness (env reset, expert, action noise) comes from Rng(seed), so
/// the recorded `seed` replays it.
template <Environment Env, class Expert>
    requires ExpertFor<Expert, Env>
Trajectory<typename Env::Scalar> record_episode(Env& env, Expert& expert, std::uint64_t seed,
                                                const CollectOptions& options = {}) {
    using S = typename Env::Scalar;
    if (!(options.action_noise >= 0.0) || !std::isfinite(options.action_noise))
        throw InvalidArgument("CollectOptions: action_noise must be finite and >= 0, got " +
                              std::to_string(options.action_noise));
    if (options.max_steps < 1) throw InvalidArgument("CollectOptions: max_steps must be >= 1");
    Rng rng(seed);
    Trajectory<S> tr;
    tr.set_seed(seed);
    Index task = 0;
    if constexpr (MultiTaskEnvironment<Env>) task = env.task();
    tr.set_task_id(task);
    Vector<S> obs = env.reset(rng);
    detail::reset_expert(expert, env, rng);
    tr.begin(obs, env.act_dim());
    while (!tr.ended()) {
        if (tr.length() >= options.max_steps)
            throw StateError("collect: the episode ran " + std::to_string(options.max_steps) +
                             " steps without terminating or truncating (raise CollectOptions::max_steps or give the "
                             "environment a horizon)");
        Vector<S> action = expert(std::as_const(env), std::as_const(obs), rng);
        if (action.size() != env.act_dim())
            throw ShapeError("collect: the expert returned " + std::to_string(action.size()) +
                             " action entries, the environment expects " + std::to_string(env.act_dim()));
        if (options.action_noise > 0.0)
            for (Index i = 0; i < action.size(); ++i)
                action(i) = std::clamp(action(i) + static_cast<S>(rng.normal(0.0, options.action_noise)), S(-1), S(1));
        StepResult<S> r = env.step(action);
        tr.push(action, r);
        obs = std::move(r.obs);
    }
    tr.shrink_to_fit();
    return tr;
}

/// Records n demos of `expert` in `env`'s current task. Each episode draws
/// its seed from `rng` (one draw per episode run), so one seed fixes the
/// whole collection. With successful_only, fewer than n demos come back if
/// the attempts run out; check `demos.size()`.
template <Environment Env, class Expert>
    requires ExpertFor<Expert, Env>
CollectResult<typename Env::Scalar> collect(Env& env, Expert& expert, Index n, Rng& rng,
                                            const CollectOptions& options = {}) {
    if (n < 0) throw InvalidArgument("collect: n must be >= 0, got " + std::to_string(n));
    const Index attempts = options.successful_only ? (options.max_attempts > 0 ? options.max_attempts : 10 * n) : n;
    CollectResult<typename Env::Scalar> out;
    out.demos.reserve(static_cast<std::size_t>(n));
    while (static_cast<Index>(out.demos.size()) < n && out.episodes_run < attempts) {
        auto tr = record_episode(env, expert, rng(), options);
        ++out.episodes_run;
        if (tr.success()) ++out.successes;
        if (tr.success() || !options.successful_only) out.demos.push_back(std::move(tr));
    }
    return out;
}

}  // namespace mpirl::data
