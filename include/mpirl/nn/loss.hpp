// mpirl/nn/loss.hpp
// Training losses with their gradients: binary cross-entropy on logits in
// the overflow-free form (the discriminators) and mean squared error
// (behaviour cloning, the proximity model, value functions).
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <string>

#include "mpirl/core/error.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/nn/detail/checks.hpp"

namespace mpirl::nn {

/// How per-element losses become one number: their mean (PyTorch's default)
/// or their sum.
enum class Reduction { Mean, Sum };

/// A loss value and its gradient with respect to the prediction (same shape
/// as the prediction).
template <class S>
struct LossResult {
    S loss = 0;
    Matrix<S> grad;
};

namespace detail {

template <class DA, class DB>
void check_same_shape(const Eigen::MatrixBase<DA>& a, const Eigen::MatrixBase<DB>& b, const char* what) {
    detail::expect_shape(b, a.rows(), a.cols(), what);
}

template <class S>
S reduction_scale(Reduction r, Index n) {
    return r == Reduction::Mean && n > 0 ? S(1) / static_cast<S>(n) : S(1);
}

}  // namespace detail

/// Binary cross-entropy between sigmoid(logits) and targets in [0, 1],
/// element-wise weighted by `weights` (same shape), reduced over all
/// elements (Mean divides by the element count, like PyTorch's `weight`).
/// Per element: max(z,0) - z*y + log(1 + exp(-|z|)), which never overflows;
/// d/dz = w * (sigmoid(z) - y). Writes the gradient into `grad` (resized
/// only when its shape changes) and returns the loss. ShapeError for
/// mismatched shapes; InvalidArgument for a target outside [0, 1];
/// NumericError for non-finite logits or weights.
template <class DZ, class DY, class DW>
typename DZ::Scalar bce_with_logits(const Eigen::MatrixBase<DZ>& logits, const Eigen::MatrixBase<DY>& targets,
                                    const Eigen::MatrixBase<DW>& weights, Matrix<typename DZ::Scalar>& grad,
                                    Reduction reduction = Reduction::Mean) {
    using S = typename DZ::Scalar;
    detail::check_same_shape(logits, targets, "bce_with_logits targets");
    detail::check_same_shape(logits, weights, "bce_with_logits weights");
    detail::expect_finite(logits, "bce_with_logits logits");
    detail::expect_finite(weights, "bce_with_logits weights");
    if (!((targets.array() >= S(0)) && (targets.array() <= S(1))).all())
        throw InvalidArgument("bce_with_logits: targets must lie in [0, 1]");
    if (grad.rows() != logits.rows() || grad.cols() != logits.cols()) grad.resize(logits.rows(), logits.cols());
    const S scale = detail::reduction_scale<S>(reduction, logits.size());
    double total = 0.0;  // accumulated in double: batches of 1e5+ terms
    for (Index j = 0; j < logits.cols(); ++j)
        for (Index i = 0; i < logits.rows(); ++i) {
            const S z = logits(i, j), y = targets(i, j), w = weights(i, j);
            const S e = std::exp(-std::abs(z));  // in (0, 1]: no overflow
            total += static_cast<double>(w * (std::max(z, S(0)) - z * y + std::log1p(e)));
            const S sig = z >= S(0) ? S(1) / (S(1) + e) : e / (S(1) + e);
            grad(i, j) = scale * w * (sig - y);
        }
    return static_cast<S>(total) * scale;
}

/// Unweighted binary cross-entropy on logits (all weights 1).
template <class DZ, class DY>
typename DZ::Scalar bce_with_logits(const Eigen::MatrixBase<DZ>& logits, const Eigen::MatrixBase<DY>& targets,
                                    Matrix<typename DZ::Scalar>& grad, Reduction reduction = Reduction::Mean) {
    using S = typename DZ::Scalar;
    return bce_with_logits(logits, targets, Matrix<S>::Ones(logits.rows(), logits.cols()), grad, reduction);
}

/// Convenience forms returning loss and gradient together.
template <class DZ, class DY>
LossResult<typename DZ::Scalar> bce_with_logits(const Eigen::MatrixBase<DZ>& logits,
                                                const Eigen::MatrixBase<DY>& targets,
                                                Reduction reduction = Reduction::Mean) {
    LossResult<typename DZ::Scalar> r;
    r.loss = bce_with_logits(logits, targets, r.grad, reduction);
    return r;
}
template <class DZ, class DY, class DW>
LossResult<typename DZ::Scalar> bce_with_logits_weighted(const Eigen::MatrixBase<DZ>& logits,
                                                         const Eigen::MatrixBase<DY>& targets,
                                                         const Eigen::MatrixBase<DW>& weights,
                                                         Reduction reduction = Reduction::Mean) {
    LossResult<typename DZ::Scalar> r;
    r.loss = bce_with_logits(logits, targets, weights, r.grad, reduction);
    return r;
}

/// Mean (or summed) squared error over all elements; gradient 2(p - t)/n
/// (2(p - t) for Sum) written into `grad`. ShapeError for mismatched
/// shapes; NumericError if the loss is not finite.
template <class DP, class DT>
typename DP::Scalar mse(const Eigen::MatrixBase<DP>& pred, const Eigen::MatrixBase<DT>& target,
                        Matrix<typename DP::Scalar>& grad, Reduction reduction = Reduction::Mean) {
    using S = typename DP::Scalar;
    detail::check_same_shape(pred, target, "mse target");
    const S scale = detail::reduction_scale<S>(reduction, pred.size());
    grad = pred - target;
    const double total = static_cast<double>(grad.squaredNorm());
    if (!std::isfinite(total)) throw NumericError("mse: the loss is not finite (NaN or inf in prediction or target)");
    grad *= S(2) * scale;
    return static_cast<S>(total) * scale;
}

template <class DP, class DT>
LossResult<typename DP::Scalar> mse(const Eigen::MatrixBase<DP>& pred, const Eigen::MatrixBase<DT>& target,
                                    Reduction reduction = Reduction::Mean) {
    LossResult<typename DP::Scalar> r;
    r.loss = mse(pred, target, r.grad, reduction);
    return r;
}

}  // namespace mpirl::nn
