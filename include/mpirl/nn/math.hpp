// mpirl/nn/math.hpp
// The library's one copy of the numerically stable scalar functions the
// networks, policies and reward models share.
#pragma once

#include <algorithm>
#include <cmath>
#include <numbers>

namespace mpirl::nn {

/// log(sqrt(2 pi)), the per-dimension constant of a normal log density.
inline constexpr double kHalfLog2Pi = 0.91893853320467274178;

/// log(1 + e^x), finite for every finite x (no overflow for large x).
template <class S>
S softplus(S x) {
    return std::max(x, S(0)) + std::log1p(std::exp(-std::abs(x)));
}

/// 1 / (1 + e^-z), without overflow for either sign of z.
template <class S>
S sigmoid(S z) {
    const S e = std::exp(-std::abs(z));
    return z >= S(0) ? S(1) / (S(1) + e) : e / (S(1) + e);
}

/// log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)), exact for every u
/// (the naive form is -inf once tanh(u) rounds to +-1).
template <class S>
S log_one_minus_tanh_sq(S u) {
    return S(2) * (static_cast<S>(std::numbers::ln2) - u - softplus(S(-2) * u));
}

}  // namespace mpirl::nn
