// mpirl/nn/clip.hpp
// Global gradient-norm clipping with torch.nn.utils.clip_grad_norm_'s
// semantics: one L2 norm over every gradient, all scaled by one factor.
#pragma once

#include <Eigen/Core>

#include <cmath>
#include <concepts>
#include <initializer_list>
#include <span>
#include <string>
#include <type_traits>

#include "mpirl/core/error.hpp"
#include "mpirl/core/types.hpp"

namespace mpirl::nn {

namespace detail {

template <class Scalar>
double squared_norm(std::span<const Scalar> g) {
    const Eigen::Map<const Vector<Scalar>> v(g.data(), static_cast<Index>(g.size()));
    const double s = static_cast<double>(v.squaredNorm());
    // A float sum of squares overflows long before the norm does; redo those
    // rare cases with Eigen's scaled (overflow-free) algorithm.
    if (std::isinf(s) && v.allFinite()) {
        const double n = static_cast<double>(v.stableNorm());
        return n * n;
    }
    return s;
}

template <class Scalar>
void check_max_norm(Scalar max_norm) {
    if (!(std::isfinite(max_norm) && max_norm > Scalar(0)))
        throw InvalidArgument("clip_grad_norm: max_norm must be finite and > 0, got " + std::to_string(max_norm));
}

template <class Scalar>
Scalar clip_factor(double norm, Scalar max_norm) {
    if (!std::isfinite(norm))
        throw NumericError("clip_grad_norm: the gradient norm is non-finite (NaN or inf in the gradients)");
    // PyTorch's 1e-6 keeps the clipped norm just below max_norm and avoids a
    // division by zero.
    const double coef = static_cast<double>(max_norm) / (norm + 1e-6);
    return coef < 1.0 ? static_cast<Scalar>(coef) : Scalar(1);
}

}  // namespace detail

/// L2 norm of the gradient vector `g`; NaN/inf propagate.
template <class Scalar>
    requires std::floating_point<Scalar>
Scalar global_grad_norm(std::span<const Scalar> g) {
    return static_cast<Scalar>(std::sqrt(detail::squared_norm(g)));
}

template <class Scalar>
    requires(std::floating_point<Scalar> && !std::is_const_v<Scalar>)
Scalar global_grad_norm(std::span<Scalar> g) {
    return global_grad_norm(std::span<const Scalar>(g));
}

/// L2 norm over several gradient buffers taken together (e.g. a demo
/// encoder and its head, trained as one model).
template <class Scalar>
    requires std::floating_point<Scalar>
Scalar global_grad_norm(std::initializer_list<std::span<Scalar>> gs) {
    double s = 0.0;
    for (const auto& g : gs) s += detail::squared_norm(std::span<const Scalar>(g));
    return static_cast<Scalar>(std::sqrt(s));
}

/// Scales `g` so that its L2 norm is at most max_norm (by the factor
/// max_norm / (norm + 1e-6) when norm exceeds max_norm) and returns the norm
/// before clipping, as PyTorch does. InvalidArgument unless max_norm is
/// finite and > 0; NumericError (gradients untouched) if the norm is not
/// finite, since no scaling can repair a NaN.
template <class Scalar>
    requires(std::floating_point<Scalar> && !std::is_const_v<Scalar>)
Scalar clip_grad_norm(std::span<Scalar> g, std::type_identity_t<Scalar> max_norm) {
    detail::check_max_norm(max_norm);
    const double norm = std::sqrt(detail::squared_norm(std::span<const Scalar>(g)));
    const Scalar f = detail::clip_factor(norm, max_norm);
    if (f < Scalar(1)) {
        Eigen::Map<Vector<Scalar>> v(g.data(), static_cast<Index>(g.size()));
        v *= f;
    }
    return static_cast<Scalar>(norm);
}

/// The same over several buffers with one common norm and factor.
template <class Scalar>
    requires(std::floating_point<Scalar> && !std::is_const_v<Scalar>)
Scalar clip_grad_norm(std::initializer_list<std::span<Scalar>> gs, std::type_identity_t<Scalar> max_norm) {
    detail::check_max_norm(max_norm);
    double s = 0.0;
    for (const auto& g : gs) s += detail::squared_norm(std::span<const Scalar>(g));
    const double norm = std::sqrt(s);
    const Scalar f = detail::clip_factor(norm, max_norm);
    if (f < Scalar(1))
        for (const auto& g : gs) {
            Eigen::Map<Vector<Scalar>> v(g.data(), static_cast<Index>(g.size()));
            v *= f;
        }
    return static_cast<Scalar>(norm);
}

}  // namespace mpirl::nn
