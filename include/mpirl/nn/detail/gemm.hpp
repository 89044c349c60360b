// mpirl/nn/detail/gemm.hpp
// The three matrix products of dense layers (C = A B, C += A B^T, C = A^T B)
// behind one interface, so the layers never depend on how they are computed.
#pragma once

#include <Eigen/Core>

#include <algorithm>

#include "mpirl/core/types.hpp"

namespace mpirl::nn::detail {

// Eigen 3.4 runs a single product over ~2048 columns at half the speed of
// the same product split into 256-column slices (its blocking then keeps
// the right-hand panel in L2), so wide products are sliced.
inline constexpr Index kProductColumnChunk = 256;

template <class S>
using ConstRef = Eigen::Ref<const Matrix<S>>;
template <class S>
using MutRef = Eigen::Ref<Matrix<S>>;

/// C = A * B (accumulate: C += A * B).
template <class S>
void matmul_nn(const ConstRef<S>& a, const ConstRef<S>& b, MutRef<S> c, bool accumulate) {
    const Index n = b.cols();
    for (Index j = 0; j < n; j += kProductColumnChunk) {
        const Index w = std::min(kProductColumnChunk, n - j);
        if (accumulate)
            c.middleCols(j, w).noalias() += a * b.middleCols(j, w);
        else
            c.middleCols(j, w).noalias() = a * b.middleCols(j, w);
    }
}

/// C = A * B^T (accumulate: C += A * B^T); the shared dimension is the batch.
template <class S>
void matmul_nt(const ConstRef<S>& a, const ConstRef<S>& b, MutRef<S> c, bool accumulate) {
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

/// C = A^T * B (accumulate: C += A^T * B).
template <class S>
void matmul_tn(const ConstRef<S>& a, const ConstRef<S>& b, MutRef<S> c, bool accumulate) {
    const Index n = b.cols();
    for (Index j = 0; j < n; j += kProductColumnChunk) {
        const Index w = std::min(kProductColumnChunk, n - j);
        if (accumulate)
            c.middleCols(j, w).noalias() += a.transpose() * b.middleCols(j, w);
        else
            c.middleCols(j, w).noalias() = a.transpose() * b.middleCols(j, w);
    }
}

}  // namespace mpirl::nn::detail
