// mpirl/core/rl_algorithm.hpp
// The Policy and RLAlgorithm concepts: what IRL methods require of the RL
// algorithm they are templated on (refined by rl/ as PPO and SAC land).
#pragma once

#include <concepts>

#include "mpirl/core/rng.hpp"
#include "mpirl/core/types.hpp"

namespace mpirl {

/// Maps a batch of observations (obs_dim x n) to actions (act_dim x n).
///   Matrix<Scalar> act(const Matrix<Scalar>& obs, Rng& rng);       // stochastic
///   Matrix<Scalar> act_deterministic(const Matrix<Scalar>& obs);   // the mean
template <class P>
concept Policy = std::floating_point<typename P::Scalar> &&
                 requires(P& p, const Matrix<typename P::Scalar>& obs, Rng& rng) {
                     { p.act(obs, rng) } -> std::convertible_to<Matrix<typename P::Scalar>>;
                     { p.act_deterministic(obs) } -> std::convertible_to<Matrix<typename P::Scalar>>;
                 };

/// An RL algorithm: a Policy that also counts the environment steps it has
/// taken. The full training interface (collect, label with a RewardModel,
/// update) is specified by rl/ (see docs/concepts.md).
template <class A>
concept RLAlgorithm = Policy<A> && requires(const A& a) {
    { a.total_steps() } -> std::convertible_to<Index>;
};

}  // namespace mpirl
