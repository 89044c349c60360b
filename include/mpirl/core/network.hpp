// mpirl/core/network.hpp
// The Network concept: a differentiable function on column batches with
// flat parameter and gradient storage. mpirl's MLP and LSTM model it; so can
// a user's own network or a wrapper around another framework.
#pragma once

#include <concepts>
#include <span>

#include "mpirl/core/types.hpp"

namespace mpirl {

namespace concepts {

template <class N>
concept HasNetworkDims = requires(const N& n) {
    { n.in_dim() } -> std::convertible_to<Index>;
    { n.out_dim() } -> std::convertible_to<Index>;
};

template <class N>
concept Differentiable = requires(N& n, const Matrix<typename N::Scalar>& x) {
    { n.forward(x) } -> std::convertible_to<const Matrix<typename N::Scalar>&>;
    { n.backward(x) } -> std::convertible_to<Matrix<typename N::Scalar>>;
};

template <class N>
concept HasFlatParameters = requires(N& n) {
    { n.parameters() } -> std::same_as<std::span<typename N::Scalar>>;
    { n.gradients() } -> std::same_as<std::span<typename N::Scalar>>;
    n.zero_grad();
};

}  // namespace concepts

/// A trainable function from in_dim x batch to out_dim x batch.
///   using Scalar = float|double;
///   Index in_dim() const;  Index out_dim() const;
///   const Matrix<Scalar>& forward(const Matrix<Scalar>& x); // caches what backward needs
///   Matrix<Scalar> backward(const Matrix<Scalar>& dy);      // dL/dx; adds dL/dtheta to gradients()
///   std::span<Scalar> parameters();  std::span<Scalar> gradients();  void zero_grad();
/// parameters() and gradients() are views of one contiguous buffer each, of
/// equal length, so optimisers and serialisation treat every network alike.
template <class N>
concept Network = std::floating_point<typename N::Scalar> && concepts::HasNetworkDims<N> &&
                  concepts::Differentiable<N> && concepts::HasFlatParameters<N>;

}  // namespace mpirl
