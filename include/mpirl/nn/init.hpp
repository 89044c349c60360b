// mpirl/nn/init.hpp
// Weight initialisers: orthogonal (Saxe et al. 2014, as torch.nn.init.orthogonal_),
// uniform, and PyTorch's default for nn.Linear. All draw from an explicit Rng.
#pragma once

#include <Eigen/Core>
#include <Eigen/QR>

#include <algorithm>
#include <cmath>
#include <string>

#include "mpirl/core/error.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/types.hpp"

namespace mpirl::nn {

/// Fills the rows x cols matrix `w` with a (semi-)orthogonal matrix times
/// `gain`: orthonormal columns when rows >= cols, orthonormal rows otherwise.
/// The recipe is PyTorch's: QR of a matrix of N(0,1) deviates (transposed
/// when rows < cols), columns of Q multiplied by the sign of R's diagonal so
/// the result is uniformly (Haar) distributed. Differences from PyTorch: a
/// zero on R's diagonal counts as +1 (PyTorch's sign(0) = 0 would zero a
/// column), and the deviates come from mpirl::Rng, so values differ from
/// torch's for the same seed. The QR runs in double, whatever w's scalar.
/// Throws InvalidArgument for a non-finite gain.
template <class Derived>
void init_orthogonal(Eigen::MatrixBase<Derived>& w, double gain, Rng& rng) {
    if (!std::isfinite(gain)) throw InvalidArgument("init_orthogonal: gain must be finite, got " + std::to_string(gain));
    const Index rows = w.rows(), cols = w.cols();
    if (rows == 0 || cols == 0) return;
    const bool transpose = rows < cols;
    const Index tall = transpose ? cols : rows, narrow = transpose ? rows : cols;
    MatrixD a(tall, narrow);
    rng.fill_normal(a);
    Eigen::HouseholderQR<MatrixD> qr(a);
    MatrixD q = qr.householderQ() * MatrixD::Identity(tall, narrow);
    const MatrixD& r = qr.matrixQR();
    for (Index j = 0; j < narrow; ++j)
        if (r(j, j) < 0.0) q.col(j) = -q.col(j);
    q *= gain;
    using S = typename Derived::Scalar;
    if (transpose)
        w = q.transpose().template cast<S>();
    else
        w = q.template cast<S>();
}

/// Rvalue overload so temporaries such as Eigen::Map views can be filled.
template <class Derived>
void init_orthogonal(Eigen::MatrixBase<Derived>&& w, double gain, Rng& rng) {
    init_orthogonal(w, gain, rng);
}

/// Fills `w` with independent U(-bound, bound) values, drawn column by
/// column. Throws InvalidArgument for a negative or non-finite bound.
template <class Derived>
void init_uniform(Eigen::MatrixBase<Derived>& w, double bound, Rng& rng) {
    if (!std::isfinite(bound) || bound < 0.0)
        throw InvalidArgument("init_uniform: bound must be finite and >= 0, got " + std::to_string(bound));
    rng.fill_uniform(w.derived(), -bound, bound);
}

template <class Derived>
void init_uniform(Eigen::MatrixBase<Derived>&& w, double bound, Rng& rng) {
    init_uniform(w, bound, rng);
}

/// Sets every coefficient of `w` to `value` (biases are usually zeroed after
/// an orthogonal init, as in the PPO reference implementations).
template <class Derived>
void init_constant(Eigen::MatrixBase<Derived>& w, double value) {
    w.setConstant(static_cast<typename Derived::Scalar>(value));
}

template <class Derived>
void init_constant(Eigen::MatrixBase<Derived>&& w, double value) {
    init_constant(w, value);
}

/// PyTorch's default for nn.Linear(fan_in, fan_out): weight and bias both
/// U(-1/sqrt(fan_in), 1/sqrt(fan_in)) (kaiming_uniform_ with a = sqrt(5)
/// reduces to this bound). The weight is filled first, then the bias.
/// `weight` is fan_out x fan_in; `bias` has fan_out entries. Both are taken
/// by const reference and written through (Eigen's idiom for output
/// parameters), so plain matrices and Map temporaries work alike.
template <class DW, class DB>
void init_linear_default(const Eigen::MatrixBase<DW>& weight, const Eigen::MatrixBase<DB>& bias, Rng& rng) {
    auto& w = const_cast<Eigen::MatrixBase<DW>&>(weight);
    auto& b = const_cast<Eigen::MatrixBase<DB>&>(bias);
    if (b.size() != w.rows())
        throw ShapeError("init_linear_default: bias has " + std::to_string(b.size()) + " entries, weight has " +
                         std::to_string(w.rows()) + " rows");
    const double bound = w.cols() > 0 ? 1.0 / std::sqrt(static_cast<double>(w.cols())) : 0.0;
    init_uniform(w, bound, rng);
    init_uniform(b, bound, rng);
}

}  // namespace mpirl::nn
