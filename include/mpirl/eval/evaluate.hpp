// mpirl/eval/evaluate.hpp
// Evaluation of a policy on fresh task variations: success rate (an episode
// succeeds if the success condition held at any step) and return.
#pragma once

#include <cmath>
#include <concepts>
#include <cstdint>
#include <numeric>
#include <string>
#include <vector>

#include "mpirl/core/environment.hpp"
#include "mpirl/core/error.hpp"
#include "mpirl/core/rl_algorithm.hpp"
#include "mpirl/core/rng.hpp"

namespace mpirl::eval {

/// The library's one cap on an evaluation episode's length (a safety net:
/// every environment here truncates far earlier).
inline constexpr Index kMaxEpisodeSteps = 10'000'000;

struct EvalOptions {
    /// Episodes per evaluation (the paper: 10), each on a fresh reset.
    Index episodes = 10;
    /// Safety cap on one episode's length; an environment that neither
    /// terminates nor truncates by then is reported as a StateError.
    Index max_episode_steps = kMaxEpisodeSteps;
};

struct EvalResult {
    double success_rate = 0.0;  // fraction of episodes whose success flag was ever set
    double mean_return = 0.0;   // of the environment's true reward (evaluation only)
    double std_return = 0.0;
    double mean_length = 0.0;
    std::vector<bool> successes;
    std::vector<double> returns;
};

/// Runs `options.episodes` episodes of `env`, acting with `act(obs)` (a
/// callable from an observation vector to an action vector), each episode
/// reset from `rng`. The success flag latches over each episode.
template <Environment Env, class Act>
    requires std::invocable<Act&, const Vector<typename Env::Scalar>&>
EvalResult evaluate(Env& env, Act&& act, Rng& rng, const EvalOptions& options = {}) {
    using S = typename Env::Scalar;
    if (options.episodes <= 0) throw InvalidArgument("evaluate: episodes must be positive");
    if (options.max_episode_steps <= 0) throw InvalidArgument("evaluate: max_episode_steps must be positive");
    EvalResult r;
    double length_sum = 0.0;
    for (Index e = 0; e < options.episodes; ++e) {
        Vector<S> obs = env.reset(rng);
        bool success = false;
        double ret = 0.0;
        Index t = 0;
        for (;; ++t) {
            if (t >= options.max_episode_steps)
                throw StateError("evaluate: episode exceeded max_episode_steps = " +
                                 std::to_string(options.max_episode_steps) + " without terminating or truncating");
            const Vector<S> a = act(obs);
            StepResult<S> step = env.step(a);
            if (!step.obs.allFinite()) throw NumericError("evaluate: the environment returned a non-finite observation");
            ret += static_cast<double>(step.reward);
            success = success || step.success;
            obs = std::move(step.obs);
            if (step.terminated || step.truncated) break;
        }
        r.successes.push_back(success);
        r.returns.push_back(ret);
        length_sum += static_cast<double>(t + 1);
    }
    const double n = static_cast<double>(options.episodes);
    r.success_rate = static_cast<double>(std::count(r.successes.begin(), r.successes.end(), true)) / n;
    r.mean_return = std::accumulate(r.returns.begin(), r.returns.end(), 0.0) / n;
    double var = 0.0;
    for (double x : r.returns) var += (x - r.mean_return) * (x - r.mean_return);
    r.std_return = std::sqrt(var / n);
    r.mean_length = length_sum / n;
    return r;
}

/// Evaluates a Policy's deterministic action (its mean), converting between
/// the environment's and the policy's scalar types.
template <Environment Env, Policy P>
EvalResult evaluate_policy(Env& env, P& policy, Rng& rng, const EvalOptions& options = {}) {
    using ES = typename Env::Scalar;
    using PS = typename P::Scalar;
    Matrix<PS> obs_batch(env.obs_dim(), 1);
    return evaluate(
        env,
        [&](const Vector<ES>& obs) -> Vector<ES> {
            obs_batch.col(0) = obs.template cast<PS>();
            const Matrix<PS> a = policy.act_deterministic(obs_batch);
            return a.col(0).template cast<ES>();
        },
        rng, options);
}

/// A run's final evaluation: the deterministic policy (the mean) and the
/// stochastic one (sampled actions) over the same fresh episodes.
struct FinalEvaluation {
    Index episodes = 0;
    EvalResult deterministic;
    EvalResult stochastic;
};

/// Evaluates `policy` over `episodes` fresh variations twice, reset from
/// Rng(seed) both times (so the deterministic and the stochastic policy, and
/// every method evaluated with the same seed, see the same starts); the
/// stochastic policy's action noise comes from a second Rng derived from seed.
template <Environment Env, Policy P>
FinalEvaluation evaluate_final(Env& env, P& policy, Index episodes, std::uint64_t seed) {
    using ES = typename Env::Scalar;
    using PS = typename P::Scalar;
    if (episodes <= 0) throw InvalidArgument("evaluate_final: episodes must be positive");
    const EvalOptions options{.episodes = episodes};
    FinalEvaluation f;
    f.episodes = episodes;
    Rng starts(seed);
    f.deterministic = evaluate_policy(env, policy, starts, options);
    Rng starts2(seed), noise(seed ^ 0x5a0c'4a57'1c00'0001ULL);
    Matrix<PS> obs_batch(env.obs_dim(), 1);
    f.stochastic = evaluate(
        env,
        [&](const Vector<ES>& obs) -> Vector<ES> {
            obs_batch.col(0) = obs.template cast<PS>();
            const Matrix<PS> a = policy.act(obs_batch, noise);
            return a.col(0).template cast<ES>();
        },
        starts2, options);
    return f;
}

}  // namespace mpirl::eval
