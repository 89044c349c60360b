// mpirl/nn/activation.hpp
// The element-wise activations of mpirl's dense layers (identity, tanh,
// ReLU): forward in place, and their derivatives from the cached outputs.
#pragma once

#include <Eigen/Core>

#include <string>
#include <string_view>
#include <type_traits>

#include "mpirl/core/error.hpp"
#include "mpirl/nn/detail/elementwise.hpp"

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

namespace detail {

inline EwAct ew_code(Activation a) {
    switch (a) {
        case Activation::Tanh: return EwAct::Tanh;
        case Activation::Relu: return EwAct::Relu;
        case Activation::Identity: break;
    }
    return EwAct::Identity;
}

/// Column-major float storage the vector kernels can walk with raw pointers.
template <class D>
constexpr bool kFloatColumnMajorDirect = std::is_same_v<typename D::Scalar, float> &&
                                         (int(D::Flags) & Eigen::DirectAccessBit) != 0 && !bool(D::IsRowMajor) &&
                                         int(D::InnerStrideAtCompileTime) == 1;

}  // namespace detail

/// y <- act(y + b) for every column of y. Float blocks go to the
/// run-time-dispatched kernels of detail/elementwise.hpp; other types loop
/// over columns: Eigen 3.4 evaluates `(Y.colwise() + b).array().tanh()`
/// more than 10x slower than such a loop (the broadcast defeats its packet
/// path for tanh).
template <class DY, class DB>
void bias_activation_inplace(Eigen::MatrixBase<DY>& y, const Eigen::MatrixBase<DB>& b, Activation act) {
    if constexpr (detail::kFloatColumnMajorDirect<DY> && detail::kFloatColumnMajorDirect<DB>) {
        detail::ew_bias_act(y.derived().data(), y.rows(), y.cols(), y.derived().outerStride(), b.derived().data(),
                            detail::ew_code(act));
        return;
    }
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
    if constexpr (detail::kFloatColumnMajorDirect<DD> && detail::kFloatColumnMajorDirect<DY>) {
        detail::ew_act_backward(d.derived().data(), d.derived().outerStride(), y.derived().data(),
                                y.derived().outerStride(), d.rows(), d.cols(), detail::ew_code(act));
        return;
    }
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
