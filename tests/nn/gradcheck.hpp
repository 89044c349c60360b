// Finite-difference helpers shared by the nn tests: central differences in
// double against analytic gradients.
#pragma once

#include <catch2/catch.hpp>

#include <mpirl/core/types.hpp>

#include <algorithm>
#include <cmath>
#include <functional>
#include <span>
#include <string>

namespace nn_test {

/// Central difference of f with respect to every entry of `x` (perturbed in place).
inline mpirl::VectorD numeric_gradient(const std::function<double()>& f, std::span<double> x, double h = 1e-6) {
    mpirl::VectorD g(static_cast<mpirl::Index>(x.size()));
    for (std::size_t i = 0; i < x.size(); ++i) {
        const double keep = x[i];
        x[i] = keep + h;
        const double fp = f();
        x[i] = keep - h;
        const double fm = f();
        x[i] = keep;
        g(static_cast<mpirl::Index>(i)) = (fp - fm) / (2 * h);
    }
    return g;
}

/// Largest |a - n| / max(1, |a|, |n|) over the entries.
template <class DA, class DN>
double max_rel_error(const Eigen::MatrixBase<DA>& analytic, const Eigen::MatrixBase<DN>& numeric) {
    REQUIRE(analytic.size() == numeric.size());
    double worst = 0.0;
    for (mpirl::Index i = 0; i < analytic.size(); ++i) {
        const double a = analytic.derived().data()[i], n = numeric.derived().data()[i];
        worst = std::max(worst, std::abs(a - n) / std::max({1.0, std::abs(a), std::abs(n)}));
    }
    return worst;
}

inline std::span<double> as_span(mpirl::MatrixD& m) { return {m.data(), static_cast<std::size_t>(m.size())}; }

}  // namespace nn_test
