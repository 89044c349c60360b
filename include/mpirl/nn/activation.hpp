// mpirl/nn/activation.hpp
// The element-wise activations of mpirl's dense layers (identity, tanh,
// ReLU): forward in place, and their derivatives from the cached outputs.
#pragma once

#include <Eigen/Core>

#include <string>
#include <string_view>

#include "mpirl/core/error.hpp"

namespace mpirl::nn {

enum class Activation { Identity, Tanh, Relu };

/// "identity", "tanh" or "relu" (the names stored in network files).
inline const char* activation_name(Activation a) {
    switch (a) {
        case Activation::Identity: return "identity";
        case Activation::Tanh: return "tanh";
        case Activation::Relu: return "relu";
    }
    return "unknown";
}

/// Inverse of activation_name; InvalidArgument for any other string.
inline Activation activation_from_name(std::string_view name) {
    if (name == "identity") return Activation::Identity;
    if (name == "tanh") return Activation::Tanh;
    if (name == "relu") return Activation::Relu;
    throw InvalidArgument("unknown activation '" + std::string(name) + "' (expected identity, tanh or relu)");
}

/// y <- act(y + b) for every column of y, one column at a time: Eigen 3.4
/// evaluates `(Y.colwise() + b).array().tanh()` more than 10x slower than
/// this loop, because the broadcast defeats its packet path for tanh.
template <class DY, class DB>
void bias_activation_inplace(Eigen::MatrixBase<DY>& y, const Eigen::MatrixBase<DB>& b, Activation act) {
    const Eigen::Index n = y.cols();
    switch (act) {
        case Activation::Identity:
            for (Eigen::Index j = 0; j < n; ++j) y.col(j) += b;
            break;
        case Activation::Tanh:
            for (Eigen::Index j = 0; j < n; ++j) y.col(j).array() = (y.col(j).array() + b.array()).tanh();
            break;
        case Activation::Relu:
            for (Eigen::Index j = 0; j < n; ++j)
                y.col(j).array() = (y.col(j).array() + b.array()).max(typename DY::Scalar(0));
            break;
    }
}

/// y <- act(y) in place.
template <class DY>
void activation_inplace(Eigen::MatrixBase<DY>& y, Activation act) {
    switch (act) {
        case Activation::Identity: break;
        case Activation::Tanh: y.array() = y.array().tanh(); break;
        case Activation::Relu: y.array() = y.array().max(typename DY::Scalar(0)); break;
    }
}

/// d <- d * act'(z), with act' expressed through the activation's output
/// y = act(z) (what a forward pass caches): tanh' = 1 - y^2; relu' = [y > 0]
/// (the subgradient 0 at z = 0, as PyTorch); identity' = 1. Written as
/// plain column loops: Eigen's select() for the ReLU mask compiles to a
/// branch per element here, which random signs make 10x slower.
template <class DD, class DY>
void activation_backward_inplace(Eigen::MatrixBase<DD>& d, const Eigen::MatrixBase<DY>& y, Activation act) {
    using S = typename DD::Scalar;
    static_assert(int(DD::InnerStrideAtCompileTime) == 1 && int(DY::InnerStrideAtCompileTime) == 1,
                  "activation_backward_inplace needs column-contiguous storage (Matrix, Map, Ref)");
    const Eigen::Index rows = d.rows();
    switch (act) {
        case Activation::Identity: break;
        case Activation::Tanh:
            for (Eigen::Index j = 0; j < d.cols(); ++j) {
                S* dc = d.derived().data() + j * d.derived().outerStride();
                const S* yc = y.derived().data() + j * y.derived().outerStride();
                for (Eigen::Index i = 0; i < rows; ++i) dc[i] *= S(1) - yc[i] * yc[i];
            }
            break;
        case Activation::Relu:
            for (Eigen::Index j = 0; j < d.cols(); ++j) {
                S* dc = d.derived().data() + j * d.derived().outerStride();
                const S* yc = y.derived().data() + j * y.derived().outerStride();
                for (Eigen::Index i = 0; i < rows; ++i) dc[i] = yc[i] > S(0) ? dc[i] : S(0);
            }
            break;
    }
}

}  // namespace mpirl::nn
