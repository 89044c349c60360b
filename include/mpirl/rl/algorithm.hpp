// mpirl/rl/algorithm.hpp
// OnlineAlgorithm: the training interface PPO and SAC share, so an IRL
// method can collect, fit its reward model, and train either one alike.
#pragma once

#include <concepts>

#include "mpirl/core/reward_model.hpp"
#include "mpirl/core/rl_algorithm.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/types.hpp"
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

}  // namespace mpirl::rl
