// mpirl/nn/detail/checks.hpp
// Shape and finiteness checks for hot paths: like check_shape/check_finite
// of core/types.hpp, but the message string is only built on failure, so a
// passing check never allocates (the batch-1 acting path relies on it).
#pragma once

#include <Eigen/Core>

#include "mpirl/core/types.hpp"

namespace mpirl::nn::detail {

template <class D>
void expect_shape(const Eigen::DenseBase<D>& m, Index rows, Index cols, const char* what) {
    if ((rows >= 0 && m.rows() != rows) || (cols >= 0 && m.cols() != cols)) check_shape(m, rows, cols, what);
}

template <class D>
void expect_finite(const Eigen::DenseBase<D>& m, const char* what) {
    if (!m.derived().allFinite()) check_finite(m, what);
}

}  // namespace mpirl::nn::detail
