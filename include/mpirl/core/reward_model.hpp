// mpirl/core/reward_model.hpp
// The RewardModel concept: anything that labels a batch of transitions with
// rewards. Learned rewards (discriminators, proximity) and the environment's
// own reward (for sanity checks) all model it, so an RL algorithm never knows
// which one it is given.
#pragma once

#include <concepts>

#include "mpirl/core/rng.hpp"
#include "mpirl/core/types.hpp"

namespace mpirl {

/// A batch of transitions, one per column. `env_reward` is the
/// environment's reward as logged; learned reward models must ignore it.
template <class Scalar>
struct TransitionBatch {
    Matrix<Scalar> obs;       // obs_dim x n
    Matrix<Scalar> act;       // act_dim x n
    Matrix<Scalar> next_obs;  // obs_dim x n
    Vector<Scalar> env_reward;  // n
    Index size() const { return obs.cols(); }
};

/// Labels transitions with rewards.
///   Vector<Scalar> label(const TransitionBatch<Scalar>& batch, Rng& rng);
/// The Rng serves models that sample (e.g. which target demo conditions a
/// multi-task discriminator).
template <class R, class Scalar>
concept RewardModel = std::floating_point<Scalar> && requires(R& r, const TransitionBatch<Scalar>& b, Rng& rng) {
    { r.label(b, rng) } -> std::convertible_to<Vector<Scalar>>;
};

/// The environment's own reward, as a RewardModel: for sanity checks of RL
/// algorithms and for the upper-bound baselines; never used by IRL methods.
template <class Scalar>
struct EnvironmentReward {
    Vector<Scalar> label(const TransitionBatch<Scalar>& batch, Rng&) const { return batch.env_reward; }
};

}  // namespace mpirl
