// mpirl/rl/algorithm.hpp
// The contracts between the IRL methods and the RL agents they train:
// OnlineAlgorithm, the training interface PPO and SAC share, and its two
// refinements the methods are constrained on, OnPolicyAgent (PPO-like:
// behaviour cloning, a critic warm-up, updates on a labelled rollout) and
// OffPolicyAgent (SAC-like: a replay buffer, updates on mixed batches).
// A user's own agent that models one of them plugs into every method.
#pragma once

#include <concepts>
#include <map>
#include <string>
#include <span>
#include <string_view>

#include "mpirl/core/reward_model.hpp"
#include "mpirl/core/rl_algorithm.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/rl/bc_options.hpp"
#include "mpirl/rl/normalizer.hpp"
#include "mpirl/rl/replay_buffer.hpp"
#include "mpirl/rl/rollout.hpp"
#include "mpirl/rl/vec_env.hpp"

namespace mpirl::rl {

/// An RLAlgorithm that learns online from a VecEnv<Env> with rewards from
/// a Model:
///   Rollout<S> collect(VecEnv<Env>&, Index n_steps, Rng&);  // act, store
///   train(Rollout<S>&, Model&, Rng&);                       // learn from it with the model's rewards
/// PPO's train labels the rollout and runs one update; SAC's runs
/// utd_ratio gradient steps per collected step on replay batches labelled
/// by the model. Both also offer learn(vec, steps, model, rng, callback).
template <class A, class Env, class Model>
concept OnlineAlgorithm =
    RLAlgorithm<A> && Environment<Env> && RewardModel<Model, typename A::Scalar> &&
    requires(A& a, VecEnv<Env>& vec, Rollout<typename A::Scalar>& r, Model& m, Rng& rng, Index n) {
        { a.collect(vec, n, rng) } -> std::same_as<Rollout<typename A::Scalar>>;
        a.train(r, m, rng);
    };

/// An agent that checkpoints into a method's archive:
///   void save(ArchiveWriter&, std::string_view prefix) const;
///   void load(ArchiveReader&, std::string_view prefix);
template <class A>
concept CheckpointableAgent = requires(A& a, const A& ca, ArchiveWriter& w, ArchiveReader& r, std::string_view p) {
    ca.save(w, p);
    a.load(r, p);
};

/// What the PPO-based IRL methods need of their agent (rl::Ppo models it).
/// Stage 1: an observation normaliser to fit on the demo states and freeze,
/// behaviour cloning of the deterministic action, and the demos for a BC
/// term of the loss; stage 2: collect, a critic-only warm-up on the first
/// rollout, and one update on a rollout whose rewards are labelled.
///   ObservationNormalizer<S>& normalizer();
///   double bc_pretrain(const Matrix<S>& obs, const Matrix<S>& act, const BcOptions&, Rng&);
///   void set_demonstrations(const Matrix<S>& obs, const Matrix<S>& act);
///   warmup_value(Rollout<S>&, Index epochs, Rng&);
///   Stats update(const Rollout<S>&, Rng&);
/// plus OnlineAlgorithm (collect, train) and CheckpointableAgent.
template <class A, class Env>
concept OnPolicyAgent =
    OnlineAlgorithm<A, Env, EnvironmentReward<typename A::Scalar>> && CheckpointableAgent<A> &&
    requires(A& a, Rollout<typename A::Scalar>& r, Rng& rng, const Matrix<typename A::Scalar>& m,
             const BcOptions& bc, Index n) {
        { a.normalizer() } -> std::convertible_to<ObservationNormalizer<typename A::Scalar>&>;
        { a.bc_pretrain(m, m, bc, rng) } -> std::convertible_to<double>;
        a.set_demonstrations(m, m);
        a.warmup_value(r, n, rng);
        a.update(r, rng);
    };

/// What the off-policy IRL methods need of their agent (rl::Sac models it).
/// collect() adds every transition to the agent's own replay buffer;
/// train(rollout, model, rng) takes the gradient steps the rollout earns on
/// batches of that buffer labelled by the model; update(mix, model, rng, k)
/// takes k steps on batches mixed from several buffers (SQIL).
///   const ReplayBuffer<S>& replay_buffer() const;
///   config().utd_ratio, config().learning_starts;
///   Index earn_updates(Index before, Index after);  // gradient steps the env steps (before, after] earn
///   Stats update(std::span<const MixSource<S>>, Model&, Rng&, Index steps);
/// plus OnlineAlgorithm and CheckpointableAgent.
template <class A, class Env>
concept OffPolicyAgent =
    OnlineAlgorithm<A, Env, EnvironmentReward<typename A::Scalar>> && CheckpointableAgent<A> &&
    requires(A& a, const A& ca, Rng& rng, Index n, EnvironmentReward<typename A::Scalar>& model,
             std::span<const MixSource<typename A::Scalar>> mix) {
        { ca.replay_buffer() } -> std::convertible_to<const ReplayBuffer<typename A::Scalar>&>;
        { ca.config().utd_ratio } -> std::convertible_to<double>;
        { ca.config().learning_starts } -> std::convertible_to<Index>;
        { a.earn_updates(n, n) } -> std::convertible_to<Index>;
        a.update(mix, model, rng, n);
    };

/// What behaviour cloning (irl::Bc) needs of its agent: an observation
/// normaliser to fit and freeze, cloning of the deterministic action, and
/// checkpoints. rl::Ppo models it.
///   double bc_pretrain(const Matrix<S>& obs, const Matrix<S>& act, const BcOptions&, Rng&);
///   Matrix<S> act_deterministic(const Matrix<S>& obs);
template <class A>
concept ClonableAgent = CheckpointableAgent<A> &&
    requires(A& a, const Matrix<typename A::Scalar>& m, const BcOptions& bc, Rng& rng) {
        { a.bc_pretrain(m, m, bc, rng) } -> std::convertible_to<double>;
        a.normalizer().update(m);
        a.normalizer().freeze();
        { a.act_deterministic(m) } -> std::convertible_to<Matrix<typename A::Scalar>>;
    };

/// An agent whose current log pi(a | s) of given actions can be read (AIRL's
/// discriminator needs it); rl::Ppo and rl::Sac model it.
///   RowVector<S> log_prob(const Matrix<S>& obs, const Matrix<S>& act);
template <class A>
concept LogProbAgent = requires(A& a, const Matrix<typename A::Scalar>& m) {
    { a.log_prob(m, m) } -> std::convertible_to<RowVector<typename A::Scalar>>;
};

/// Adds the diagnostics of a PPO or SAC update to `out` ("ppo/approx_kl",
/// "sac/alpha", ...; nothing for other agents' stats).
template <class Stats>
void add_update_stats(std::map<std::string, double>& out, const Stats& st) {
    if constexpr (requires { st.approx_kl; st.explained_variance; }) {
        out["ppo/policy_loss"] = st.policy_loss;
        out["ppo/value_loss"] = st.value_loss;
        out["ppo/approx_kl"] = st.approx_kl;
        out["ppo/clip_fraction"] = st.clip_fraction;
        out["ppo/explained_variance"] = st.explained_variance;
        out["ppo/entropy"] = st.entropy;
        out["ppo/log_std"] = st.log_std_mean;
        if constexpr (requires { st.actor_learning_rate; st.bc_loss; st.ref_kl; }) {
            out["ppo/actor_lr"] = st.actor_learning_rate;
            out["ppo/actor_lr_peak"] = st.actor_lr_peak;
            out["ppo/bc_loss"] = st.bc_loss;
            out["ppo/ref_kl"] = st.ref_kl;
        }
    } else if constexpr (requires { st.critic_loss; st.alpha; }) {
        out["sac/critic_loss"] = st.critic_loss;
        out["sac/actor_loss"] = st.actor_loss;
        out["sac/alpha"] = st.alpha;
        out["sac/q_mean"] = st.q_mean;
    }
}

}  // namespace mpirl::rl
