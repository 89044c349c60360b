// mpirl/nn/linear.hpp
// A fully connected layer y = act(W x + b) on column batches: the building
// block of Mlp, also usable alone (it models mpirl::Network).
#pragma once

#include <Eigen/Core>

#include <span>
#include <string>
#include <type_traits>

#include "mpirl/core/error.hpp"
#include "mpirl/core/network.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/nn/detail/checks.hpp"
#include "mpirl/nn/detail/elementwise.hpp"
#include "mpirl/nn/activation.hpp"
#include "mpirl/nn/detail/gemm.hpp"
#include "mpirl/nn/init.hpp"

namespace mpirl::nn {

namespace detail {

/// y = act(w x + b). y is resized only when its shape changes, so repeated
/// calls with one batch size reuse its storage.
template <class S, class DW, class DB>
void dense_forward(const Eigen::MatrixBase<DW>& w, const Eigen::MatrixBase<DB>& b, const ConstRef<S>& x,
                   Matrix<S>& y, Activation act) {
    if (y.rows() != w.rows() || y.cols() != x.cols()) y.resize(w.rows(), x.cols());
    matmul_nn<S>(w, x, y, false);
    bias_activation_inplace(y, b, act);
}

/// Backward through y = act(w x + b). On entry dz holds dL/dy; on exit
/// dL/dz. Adds dL/dw to gw and dL/db to gb; writes dL/dx to *dx unless dx
/// is null (the first layer of a network rarely needs it).
template <class S, class DW, class DGW, class DGB>
void dense_backward(const Eigen::MatrixBase<DW>& w, const ConstRef<S>& x, const ConstRef<S>& y, Activation act,
                    Matrix<S>& dz, Eigen::MatrixBase<DGW>& gw, Eigen::MatrixBase<DGB>& gb, Matrix<S>* dx) {
    activation_backward_inplace(dz, y, act);
    matmul_nt<S>(dz, x, gw.derived(), true);
    // Column by column: Eigen's rowwise().sum() here walks the rows of a
    // column-major matrix (strided), several times slower.
    if constexpr (std::is_same_v<S, float> && detail::kFloatColumnMajorDirect<DGB>)
        ew_col_sum_add(dz.data(), dz.rows(), dz.cols(), dz.rows(), gb.derived().data());
    else
        for (Index j = 0; j < dz.cols(); ++j) gb += dz.col(j);
    if (dx) {
        if (dx->rows() != w.cols() || dx->cols() != dz.cols()) dx->resize(w.cols(), dz.cols());
        matmul_tn<S>(w, dz, *dx, false);
    }
}

inline std::string layer_name(const char* what, Index l) { return std::string(what) + " " + std::to_string(l); }

}  // namespace detail

/// One dense layer with its own parameter buffer [W (out x in, column-major), b].
/// Initialised like torch.nn.Linear (U(+-1/sqrt(in)) for W and b).
/// forward caches its input and output for backward; backward returns dL/dx
/// and adds to the parameter gradients. Copies own their buffers.
template <class S = float>
class Linear {
    static_assert(std::is_floating_point_v<S>, "Linear<S>: S must be float or double");

public:
    using Scalar = S;

    Linear() = default;
    Linear(Index in, Index out, Rng& rng, Activation act = Activation::Identity) : in_(in), out_(out), act_(act) {
        if (in <= 0 || out <= 0)
            throw InvalidArgument("Linear: sizes must be positive, got in=" + std::to_string(in) +
                                  " out=" + std::to_string(out));
        params_ = Vector<S>::Zero(out * in + out);
        grads_ = Vector<S>::Zero(params_.size());
        init_linear_default(weight(), bias(), rng);
    }

    Index in_dim() const { return in_; }
    Index out_dim() const { return out_; }
    Activation activation() const { return act_; }

    Eigen::Map<Matrix<S>> weight() { return {params_.data(), out_, in_}; }
    Eigen::Map<const Matrix<S>> weight() const { return {params_.data(), out_, in_}; }
    Eigen::Map<Vector<S>> bias() { return {params_.data() + out_ * in_, out_}; }
    Eigen::Map<const Vector<S>> bias() const { return {params_.data() + out_ * in_, out_}; }
    Eigen::Map<Matrix<S>> weight_grad() { return {grads_.data(), out_, in_}; }
    Eigen::Map<Vector<S>> bias_grad() { return {grads_.data() + out_ * in_, out_}; }

    const Matrix<S>& forward(const detail::ConstRef<S>& x) {
        detail::expect_shape(x, in_, -1, "Linear::forward input");
        detail::expect_finite(x, "Linear::forward input");
        x_ = x;
        detail::dense_forward<S>(weight(), bias(), x_, y_, act_);
        have_cache_ = true;
        return y_;
    }

    const Matrix<S>& backward(const detail::ConstRef<S>& dy) {
        if (!have_cache_) throw StateError("Linear::backward called before forward");
        detail::expect_shape(dy, out_, y_.cols(), "Linear::backward dy");
        dz_ = dy;
        auto gw = weight_grad();
        auto gb = bias_grad();
        detail::dense_backward<S>(weight(), x_, y_, act_, dz_, gw, gb, &dx_);
        return dx_;
    }

    std::span<S> parameters() { return {params_.data(), static_cast<std::size_t>(params_.size())}; }
    std::span<const S> parameters() const { return {params_.data(), static_cast<std::size_t>(params_.size())}; }
    std::span<S> gradients() { return {grads_.data(), static_cast<std::size_t>(grads_.size())}; }
    void zero_grad() { grads_.setZero(); }

private:
    Index in_ = 0, out_ = 0;
    Activation act_ = Activation::Identity;
    Vector<S> params_, grads_;
    Matrix<S> x_, y_, dz_, dx_;
    bool have_cache_ = false;
};

static_assert(Network<Linear<float>>);
static_assert(Network<Linear<double>>);

}  // namespace mpirl::nn
