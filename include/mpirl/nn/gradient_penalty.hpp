// mpirl/nn/gradient_penalty.hpp
// The input-gradient penalty of a scalar-output Mlp, with its exact
// parameter gradient by double back-propagation: what regularises a GAN
// discriminator (Gulrajani et al. 2017's two-sided form, target 1;
// Mescheder et al. 2018's zero-centred form, target 0). Our code; the
// formulas are the papers'.
//
//   P = coef / n * sum_i (|| d f(x_i) / d x_i [rows] || - target)^2
//
// over the columns x_i of X, the norm taken over a block of input rows
// (all of them by default; a conditioned discriminator penalises only the
// rows it is asked to be smooth in, e.g. [s, a] and not the task
// embedding). The penalty depends on the parameters through the input
// gradient itself, so its gradient needs the second derivative of each
// activation (tanh'' = -2 y (1 - y^2), ReLU'' = identity'' = 0) as well as
// the first; input_gradient_penalty adds it to net.gradients() and can
// return dP/dX, through which a caller carries it into whatever produced X
// (an embedding network).
#pragma once

#include <cmath>
#include <string>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/nn/activation.hpp"
#include "mpirl/nn/detail/gemm.hpp"
#include "mpirl/nn/mlp.hpp"

namespace mpirl::nn {

/// Which input rows the penalty's norm covers, and its target norm.
struct GradientPenaltyOptions {
    double coef = 10.0;   ///< weight of the penalty (WGAN-GP's 10)
    double target = 1.0;  ///< 1: two-sided (WGAN-GP), 0: zero-centred (R1)
    Index row_begin = 0;  ///< first input row of the norm
    Index row_count = -1; ///< rows of the norm; -1: to the last row
};

/// The buffers of input_gradient_penalty, kept between calls so that a
/// training loop at one batch size allocates nothing after its first call.
template <class S>
struct GradientPenaltyWorkspace {
    std::vector<Matrix<S>> h, d1, d2, d, u, zbar;
    Matrix<S> gbar, ubar, dbar, hbar;
};

namespace detail {

/// act'(z) and act''(z) from the activation's output y = act(z).
template <class S>
void activation_derivatives(const Matrix<S>& y, Activation act, Matrix<S>& d1, Matrix<S>& d2) {
    d1.resize(y.rows(), y.cols());
    d2.resize(y.rows(), y.cols());
    switch (act) {
        case Activation::Identity:
            d1.setOnes();
            d2.setZero();
            break;
        case Activation::Tanh:
            d1.array() = S(1) - y.array().square();
            d2.array() = S(-2) * y.array() * d1.array();
            break;
        case Activation::Relu:
            d1.array() = (y.array() > S(0)).template cast<S>();
            d2.setZero();
            break;
    }
}

}  // namespace detail

/// The penalty P of `net` (out_dim 1) at the columns of `x`; adds dP/dtheta
/// to net.gradients() (call zero_grad() first for P's gradient alone) and,
/// when `dx` is given, writes dP/dX to it. InvalidArgument for a net with
/// more than one output, bad options or an empty batch; ShapeError for the
/// wrong input rows; NumericError for a non-finite input. It runs its own
/// forward pass and leaves the net's cached one (for backward) untouched.
template <class S>
S input_gradient_penalty(Mlp<S>& net, const Matrix<S>& x, const GradientPenaltyOptions& opt,
                         Matrix<S>* dx = nullptr, GradientPenaltyWorkspace<S>* workspace = nullptr) {
    if (net.out_dim() != 1)
        throw InvalidArgument("input_gradient_penalty: the network must have one output, it has " +
                              std::to_string(net.out_dim()));
    if (!(opt.coef >= 0.0) || !std::isfinite(opt.coef))
        throw InvalidArgument("input_gradient_penalty: coef must be finite and >= 0, got " + std::to_string(opt.coef));
    if (!(opt.target >= 0.0) || !std::isfinite(opt.target))
        throw InvalidArgument("input_gradient_penalty: target must be finite and >= 0, got " +
                              std::to_string(opt.target));
    const Index in = net.in_dim();
    const Index rows = opt.row_count < 0 ? in - opt.row_begin : opt.row_count;
    if (opt.row_begin < 0 || rows <= 0 || opt.row_begin + rows > in)
        throw InvalidArgument("input_gradient_penalty: rows [" + std::to_string(opt.row_begin) + ", " +
                              std::to_string(opt.row_begin + rows) + ") do not lie in the input's " +
                              std::to_string(in) + " rows");
    check_shape(x, in, -1, "input_gradient_penalty input");
    if (x.cols() == 0) throw InvalidArgument("input_gradient_penalty: empty batch");
    if (!x.allFinite()) throw NumericError("input_gradient_penalty: non-finite input");
    const Index L = net.num_layers(), n = x.cols();
    const auto U = [](Index l) { return static_cast<std::size_t>(l); };

    GradientPenaltyWorkspace<S> local;
    GradientPenaltyWorkspace<S>& ws = workspace ? *workspace : local;
    ws.h.resize(U(L) + 1);
    for (auto* v : {&ws.d1, &ws.d2, &ws.d, &ws.u, &ws.zbar}) v->resize(U(L));
    auto& h = ws.h;
    auto& d1 = ws.d1;
    auto& d2 = ws.d2;
    auto& d = ws.d;
    auto& u = ws.u;
    auto& zbar = ws.zbar;
    // Forward: h[l] the input of layer l (h[0] = x), y[l] its output.
    h[0] = x;
    // The products go through the dense layers' kernels (detail/gemm.hpp).
    using detail::matmul_nn;
    using detail::matmul_nt;
    using detail::matmul_tn;
    for (Index l = 0; l < L; ++l) {
        h[U(l) + 1].resize(net.weight(l).rows(), n);
        matmul_nn<S>(net.weight(l), h[U(l)], h[U(l) + 1], false);
        bias_activation_inplace(h[U(l) + 1], net.bias(l), net.activation(l));
        detail::activation_derivatives(h[U(l) + 1], net.activation(l), d1[U(l)], d2[U(l)]);
    }
    // The input gradient g = d f / d x, per column: d[l] = d f / d z_l, u[l] = d f / d h_l.
    d[U(L) - 1] = d1[U(L) - 1];
    for (Index l = L - 1; l >= 0; --l) {
        u[U(l)].resize(net.weight(l).cols(), n);
        matmul_tn<S>(net.weight(l), d[U(l)], u[U(l)], false);
        if (l > 0) d[U(l) - 1] = u[U(l)].cwiseProduct(d1[U(l) - 1]);
    }
    const Matrix<S>& g = u[0];
    // P and its adjoint with respect to g.
    Matrix<S>& gbar = ws.gbar;
    gbar.setZero(in, n);
    double pen = 0.0;
    const double scale = opt.coef / double(n);
    for (Index i = 0; i < n; ++i) {
        const double r = static_cast<double>(g.col(i).segment(opt.row_begin, rows).norm());
        pen += (r - opt.target) * (r - opt.target);
        if (r > 0.0)
            gbar.col(i).segment(opt.row_begin, rows) =
                static_cast<S>(2.0 * scale * (r - opt.target) / r) * g.col(i).segment(opt.row_begin, rows);
    }
    pen *= scale;
    // Reverse of the input-gradient pass (layers in forward order), then of
    // the forward pass through the pre-activations it touched.
    Matrix<S>& ubar = ws.ubar;
    Matrix<S>& dbar = ws.dbar;
    ubar = gbar;
    for (Index l = 0; l < L; ++l) {
        matmul_nt<S>(d[U(l)], ubar, net.weight_grad(l), true);  // u_l = W_l^T d_l
        dbar.resize(net.weight(l).rows(), n);
        matmul_nn<S>(net.weight(l), ubar, dbar, false);
        if (l < L - 1) {  // d_l = u_{l+1} * act_l'(z_l)
            zbar[U(l)] = dbar.cwiseProduct(u[U(l) + 1]).cwiseProduct(d2[U(l)]);
            ubar = dbar.cwiseProduct(d1[U(l)]);
        } else {  // d_{L-1} = act'(z_{L-1})
            zbar[U(l)] = dbar.cwiseProduct(d2[U(l)]);
        }
    }
    Matrix<S>& hbar = ws.hbar;
    for (Index l = L - 1; l >= 0; --l) {
        matmul_nt<S>(zbar[U(l)], h[U(l)], net.weight_grad(l), true);
        net.bias_grad(l) += zbar[U(l)].rowwise().sum();
        if (l > 0 || dx) {
            hbar.resize(net.weight(l).cols(), n);
            matmul_tn<S>(net.weight(l), zbar[U(l)], hbar, false);
        }
        if (l > 0) zbar[U(l) - 1] += hbar.cwiseProduct(d1[U(l) - 1]);
    }
    if (dx) *dx = hbar;
    return static_cast<S>(pen);
}

/// Per-column interpolates eps_i x_a,i + (1 - eps_i) x_b,i with eps_i ~ U(0, 1)
/// (WGAN-GP's sampling between expert and policy inputs). ShapeError unless
/// the two have the same shape.
template <class S>
Matrix<S> random_interpolates(const Matrix<S>& xa, const Matrix<S>& xb, Rng& rng) {
    check_shape(xb, xa.rows(), xa.cols(), "random_interpolates second input");
    Matrix<S> out(xa.rows(), xa.cols());
    for (Index i = 0; i < xa.cols(); ++i) {
        const S e = static_cast<S>(rng.uniform());
        out.col(i) = e * xa.col(i) + (S(1) - e) * xb.col(i);
    }
    return out;
}

}  // namespace mpirl::nn
