// mpirl/rl/rollout.hpp
// Storage for one on-policy rollout (T steps of N environments) and the
// reward hook: any RewardModel labels the rollout's transitions before the update.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/reward_model.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/rl/gae.hpp"
#include "mpirl/rl/vec_env.hpp"

namespace mpirl::rl {

/// One rollout, stored step-major: column (or entry) t*N + e is step t of
/// environment e. Raw observations are what reward models see; policy_obs
/// are the normalised inputs the policy and value nets saw when acting.
template <class S>
struct Rollout {
    Index num_envs = 0;
    Index steps_per_env = 0;

    Matrix<S> obs;          ///< obs_dim x n: raw s_t
    Matrix<S> next_obs;     ///< obs_dim x n: raw s_{t+1}; the final observation where an episode ended
    Matrix<S> policy_obs;   ///< obs_dim x n: normalised s_t as the networks saw it
    Matrix<S> actions;      ///< act_dim x n: the policy's raw sample (before clipping / squashing)
    Matrix<S> env_actions;  ///< act_dim x n: what the environment executed
    Vector<S> log_probs;    ///< log pi(actions | s_t) at collection time (PPO)
    Vector<S> values;       ///< V(s_t) at collection time (PPO)
    Vector<S> rewards;      ///< labelled rewards (label() fills them)
    Vector<S> env_rewards;  ///< the environment's true rewards (logging only)
    std::vector<std::uint8_t> terminated, truncated, success;

    /// Time-limit bootstrapping: for each truncated, non-terminated entry
    /// (listed in truncated_index), its normalised final observation and V of it.
    std::vector<Index> truncated_index;
    Matrix<S> truncated_policy_obs;  ///< obs_dim x (number truncated)
    Vector<S> bootstrap_values;      ///< n entries; V(final obs) at truncated entries, 0 elsewhere
    Matrix<S> last_policy_obs;       ///< obs_dim x N: normalised s_T (after the last step)
    Vector<S> last_values;           ///< N entries: V(s_T), bootstraps the rollout's end

    bool labelled = false;
    double log_std_offset = 0.0;  ///< PPO: the log of sigma annealing's factor the actions were drawn with
    std::vector<Episode<S>> episodes;         ///< whole episodes that finished during this rollout
    std::vector<EpisodeStats> episode_stats;  ///< their summaries

    Index size() const { return obs.cols(); }
    Index obs_dim() const { return obs.rows(); }
    Index act_dim() const { return actions.rows(); }

    /// The transitions (s, a, s', true reward) as reward models take them;
    /// `a` is the executed action.
    TransitionBatch<S> transitions() const { return {obs, env_actions, next_obs, env_rewards}; }

    /// Allocates every per-step array for T = steps_per_env steps of N envs.
    void allocate(Index obs_dim, Index act_dim, Index n_envs, Index steps) {
        num_envs = n_envs;
        steps_per_env = steps;
        const Index n = n_envs * steps;
        obs.resize(obs_dim, n);
        next_obs.resize(obs_dim, n);
        policy_obs.resize(obs_dim, n);
        actions.resize(act_dim, n);
        env_actions.resize(act_dim, n);
        log_probs.resize(n);
        values.resize(n);
        rewards = Vector<S>::Zero(n);
        env_rewards.resize(n);
        terminated.assign(static_cast<std::size_t>(n), 0);
        truncated.assign(static_cast<std::size_t>(n), 0);
        success.assign(static_cast<std::size_t>(n), 0);
        truncated_index.clear();
        truncated_policy_obs.resize(obs_dim, 0);
        bootstrap_values = Vector<S>::Zero(n);
        last_policy_obs.resize(obs_dim, n_envs);
        last_values.resize(n_envs);
        labelled = false;
        episodes.clear();
        episode_stats.clear();
    }
};

/// Labels every transition of `rollout` with `model` (the reward hook).
/// ShapeError if the model returns the wrong number of rewards,
/// NumericError if any is non-finite.
template <class S, class Model>
    requires RewardModel<Model, S>
void label_rollout(Rollout<S>& rollout, Model& model, Rng& rng) {
    Vector<S> r = model.label(rollout.transitions(), rng);
    check_shape(r, rollout.size(), 1, "label: rewards returned by the reward model");
    check_finite(r, "label: rewards returned by the reward model");
    rollout.rewards = std::move(r);
    rollout.labelled = true;
}

/// GAE(lambda) of a labelled rollout, using its stored values.
template <class S>
GaeResult<S> compute_gae(const Rollout<S>& r, double gamma, double lambda) {
    if (!r.labelled) throw StateError("compute_gae: the rollout has not been labelled with a reward model");
    return compute_gae<S>(r.rewards, r.values, r.bootstrap_values, r.last_values, r.terminated, r.truncated,
                          r.num_envs, gamma, lambda);
}

/// Success rate and true return of the episodes a rollout finished
/// into `out` as "rollout/success" and "rollout/return" (logging only).
template <class S>
void add_rollout_stats(std::map<std::string, double>& out, const Rollout<S>& r) {
    if (r.episode_stats.empty()) return;
    double succ = 0, ret = 0;
    for (const auto& e : r.episode_stats) {
        succ += e.success ? 1.0 : 0.0;
        ret += e.env_return;
    }
    const double n = static_cast<double>(r.episode_stats.size());
    out["rollout/success"] = succ / n;
    out["rollout/return"] = ret / n;
}

}  // namespace mpirl::rl
