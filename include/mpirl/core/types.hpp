// mpirl/core/types.hpp
// Eigen aliases and small checks shared by every layer. Batches are
// column-major with one sample per column: n observations form an
// obs_dim x n matrix.
#pragma once

#include <Eigen/Core>

#include <cmath>
#include <cstdint>
#include <sstream>
#include <string>

#include "mpirl/core/error.hpp"

namespace mpirl {

using Index = Eigen::Index;

template <class Scalar>
using Matrix = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;
template <class Scalar>
using Vector = Eigen::Matrix<Scalar, Eigen::Dynamic, 1>;
template <class Scalar>
using RowVector = Eigen::Matrix<Scalar, 1, Eigen::Dynamic>;

using MatrixF = Matrix<float>;
using VectorF = Vector<float>;
using MatrixD = Matrix<double>;
using VectorD = Vector<double>;

namespace detail {

inline std::string shape_string(Index rows, Index cols) {
    std::ostringstream s;
    s << rows << "x" << cols;
    return s.str();
}

}  // namespace detail

/// Throws ShapeError naming `what` unless `m` is rows x cols (a negative
/// expected size means "any").
template <class Derived>
void check_shape(const Eigen::DenseBase<Derived>& m, Index rows, Index cols,
                 const std::string& what) {
    if ((rows >= 0 && m.rows() != rows) || (cols >= 0 && m.cols() != cols)) {
        throw ShapeError(what + ": expected shape " +
                         detail::shape_string(rows < 0 ? m.rows() : rows,
                                              cols < 0 ? m.cols() : cols) +
                         ", got " + detail::shape_string(m.rows(), m.cols()));
    }
}

/// True when every coefficient is finite.
template <class Derived>
bool all_finite(const Eigen::DenseBase<Derived>& m) {
    return m.derived().allFinite();
}

/// Throws NumericError naming `what` if any coefficient is NaN or infinite.
template <class Derived>
void check_finite(const Eigen::DenseBase<Derived>& m, const std::string& what) {
    if (!m.derived().allFinite()) {
        throw NumericError(what + ": contains a non-finite value (NaN or inf)");
    }
}

/// Throws NumericError naming `what` if x is NaN or infinite.
template <class Scalar>
void check_finite_scalar(Scalar x, const std::string& what) {
    if (!std::isfinite(x)) {
        throw NumericError(what + ": non-finite value " + std::to_string(x));
    }
}

}  // namespace mpirl
