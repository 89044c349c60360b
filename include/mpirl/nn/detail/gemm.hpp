// mpirl/nn/detail/gemm.hpp
// The three matrix products of dense layers (C = A B, C += A B^T, C = A^T B)
// behind one interface: float goes to the run-time-dispatched SIMD kernels
// of sgemm.hpp, double (gradient tests) to Eigen.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <type_traits>

#include "mpirl/core/types.hpp"
#include "mpirl/nn/detail/sgemm.hpp"

namespace mpirl::nn::detail {

// Eigen 3.4 runs a single product over ~2048 columns at half the speed of
// the same product split into 256-column slices (its blocking then keeps
// the right-hand panel in L2), so wide Eigen products are sliced.
inline constexpr Index kProductColumnChunk = 256;

template <class S>
using ConstRef = Eigen::Ref<const Matrix<S>>;
template <class S>
using MutRef = Eigen::Ref<Matrix<S>>;

template <class S>
constexpr bool kUseSgemm = std::is_same_v<S, float>;

/// C = A * B (accumulate: C += A * B).
template <class S>
void matmul_nn(const ConstRef<S>& a, const ConstRef<S>& b, MutRef<S> c, bool accumulate) {
    eigen_assert(a.cols() == b.rows() && c.rows() == a.rows() && c.cols() == b.cols());
    if constexpr (kUseSgemm<S>) {
        sgemm({.ta = false, .tb = false, .m = c.rows(), .n = c.cols(), .k = a.cols(), .a = a.data(),
               .lda = a.outerStride(), .b = b.data(), .ldb = b.outerStride(), .c = c.data(), .ldc = c.outerStride(),
               .accumulate = accumulate});
    } else {
        const Index n = b.cols();
        for (Index j = 0; j < n; j += kProductColumnChunk) {
            const Index w = std::min(kProductColumnChunk, n - j);
            if (accumulate)
                c.middleCols(j, w).noalias() += a * b.middleCols(j, w);
            else
                c.middleCols(j, w).noalias() = a * b.middleCols(j, w);
        }
    }
}

/// C = A * B^T (accumulate: C += A * B^T); the shared dimension is the batch.
template <class S>
void matmul_nt(const ConstRef<S>& a, const ConstRef<S>& b, MutRef<S> c, bool accumulate) {
    eigen_assert(a.cols() == b.cols() && c.rows() == a.rows() && c.cols() == b.rows());
    if constexpr (kUseSgemm<S>) {
        sgemm({.ta = false, .tb = true, .m = c.rows(), .n = c.cols(), .k = a.cols(), .a = a.data(),
               .lda = a.outerStride(), .b = b.data(), .ldb = b.outerStride(), .c = c.data(), .ldc = c.outerStride(),
               .accumulate = accumulate});
    } else {
        const Index k = a.cols();
        if (k == 0) {
            if (!accumulate) c.setZero();
            return;
        }
        for (Index j = 0; j < k; j += kProductColumnChunk) {
            const Index w = std::min(kProductColumnChunk, k - j);
            if (accumulate || j > 0)
                c.noalias() += a.middleCols(j, w) * b.middleCols(j, w).transpose();
            else
                c.noalias() = a.middleCols(j, w) * b.middleCols(j, w).transpose();
        }
    }
}

/// C = A^T * B (accumulate: C += A^T * B).
template <class S>
void matmul_tn(const ConstRef<S>& a, const ConstRef<S>& b, MutRef<S> c, bool accumulate) {
    eigen_assert(a.rows() == b.rows() && c.rows() == a.cols() && c.cols() == b.cols());
    if constexpr (kUseSgemm<S>) {
        sgemm({.ta = true, .tb = false, .m = c.rows(), .n = c.cols(), .k = a.rows(), .a = a.data(),
               .lda = a.outerStride(), .b = b.data(), .ldb = b.outerStride(), .c = c.data(), .ldc = c.outerStride(),
               .accumulate = accumulate});
    } else {
        const Index n = b.cols();
        for (Index j = 0; j < n; j += kProductColumnChunk) {
            const Index w = std::min(kProductColumnChunk, n - j);
            if (accumulate)
                c.middleCols(j, w).noalias() += a.transpose() * b.middleCols(j, w);
            else
                c.middleCols(j, w).noalias() = a.transpose() * b.middleCols(j, w);
        }
    }
}

}  // namespace mpirl::nn::detail
