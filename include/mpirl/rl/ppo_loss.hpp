// mpirl/rl/ppo_loss.hpp
// The pieces of the PPO objective (Schulman et al. 2017) with their exact
// gradients: clipped surrogate, (clipped) value loss, per-minibatch
// advantage normalisation, and the diagnostics SB3 and CleanRL log.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <string>

#include "mpirl/core/error.hpp"
#include "mpirl/core/types.hpp"

namespace mpirl::rl {

/// The clipped surrogate of one minibatch and its gradient with respect to
/// the new log-probabilities.
template <class S>
struct SurrogateLoss {
    double loss = 0;           ///< mean_j max(-A_j r_j, -A_j clip(r_j, 1-eps, 1+eps)), to minimise
    double approx_kl = 0;      ///< mean((r - 1) - log r), the low-variance KL(old || new) estimator
    double clip_fraction = 0;  ///< share of samples with |r - 1| > eps
    RowVector<S> coeff;        ///< d loss / d log pi_new(a_j | s_j), 1 x B
};

/// r_j = exp(new_log_prob_j - old_log_prob_j). The gradient per sample is
/// -A_j r_j / B, except where the clipped branch is the larger one
/// (A_j > 0 and r_j > 1 + eps, or A_j < 0 and r_j < 1 - eps): there the
/// objective is flat in the policy and the gradient is 0.
template <class S, class DN>
SurrogateLoss<S> ppo_surrogate(const Eigen::MatrixBase<DN>& new_log_prob, const Vector<S>& old_log_prob,
                               const Vector<S>& advantages, double clip_range) {
    const Index n = old_log_prob.size();
    if (n == 0) throw InvalidArgument("ppo_surrogate: empty minibatch");
    if (new_log_prob.size() != n) throw ShapeError("ppo_surrogate: new and old log-probs differ in length");
    check_shape(advantages, n, 1, "ppo_surrogate: advantages");
    if (!(clip_range > 0)) throw InvalidArgument("ppo_surrogate: clip_range must be > 0");
    SurrogateLoss<S> out;
    out.coeff.resize(n);
    const double lo = 1.0 - clip_range, hi = 1.0 + clip_range;
    const double inv_n = 1.0 / static_cast<double>(n);
    double loss = 0, kl = 0, clipped = 0;
    for (Index j = 0; j < n; ++j) {
        const double log_ratio = static_cast<double>(new_log_prob(j)) - static_cast<double>(old_log_prob(j));
        const double r = std::exp(log_ratio);
        const double a = static_cast<double>(advantages(j));
        loss += std::max(-a * r, -a * std::clamp(r, lo, hi));
        kl += (r - 1.0) - log_ratio;
        if (std::abs(r - 1.0) > clip_range) clipped += 1;
        const bool flat = (a > 0 && r > hi) || (a < 0 && r < lo);
        out.coeff(j) = static_cast<S>(flat ? 0.0 : -a * r * inv_n);
    }
    out.loss = loss * inv_n;
    out.approx_kl = kl * inv_n;
    out.clip_fraction = clipped * inv_n;
    if (!std::isfinite(out.loss) || !out.coeff.allFinite())
        throw NumericError("ppo_surrogate: non-finite loss (probability ratio overflowed?)");
    return out;
}

/// The value loss of one minibatch and its gradient.
template <class S>
struct ValueLoss {
    double loss = 0;
    Matrix<S> d_value;  ///< vf_coef * d loss / dV, 1 x B
};

/// mean (V - R)^2, or with clip_range_value > 0 the clipped form
/// mean max((V - R)^2, (Vc - R)^2), Vc = V_old + clip(V - V_old, -c, c)
/// (CleanRL's; the gradient follows the larger branch and is 0 through an
/// active clip).
template <class S, class DV>
ValueLoss<S> ppo_value_loss(const Eigen::MatrixBase<DV>& values, const Vector<S>& old_values, const Vector<S>& returns,
                            double clip_range_value, double vf_coef) {
    const Index n = returns.size();
    if (n == 0) throw InvalidArgument("ppo_value_loss: empty minibatch");
    check_shape(values, 1, n, "ppo_value_loss: values");
    check_shape(old_values, n, 1, "ppo_value_loss: old_values");
    ValueLoss<S> out;
    out.d_value.resize(1, n);
    const double inv_n = 1.0 / static_cast<double>(n);
    double loss = 0;
    for (Index j = 0; j < n; ++j) {
        const double v = static_cast<double>(values(0, j)), ret = static_cast<double>(returns(j));
        const double e = v - ret;
        double l = e * e;
        double g = 2.0 * e;
        if (clip_range_value > 0) {
            const double vo = static_cast<double>(old_values(j));
            const double vc = vo + std::clamp(v - vo, -clip_range_value, clip_range_value);
            const double ec = vc - ret;
            if (ec * ec > l) {
                l = ec * ec;
                g = std::abs(v - vo) < clip_range_value ? 2.0 * ec : 0.0;
            }
        }
        loss += l;
        out.d_value(0, j) = static_cast<S>(vf_coef * g * inv_n);
    }
    out.loss = loss * inv_n;
    if (!std::isfinite(out.loss)) throw NumericError("ppo_value_loss: non-finite value loss");
    return out;
}

/// (A - mean(A)) / (std(A) + 1e-8) with the unbiased std, as SB3 and
/// CleanRL do per minibatch; a minibatch of one is left as is.
template <class S>
void normalize_advantages(Vector<S>& adv) {
    const Index n = adv.size();
    if (n < 2) return;
    const Eigen::VectorXd a = adv.template cast<double>();
    const double mean = a.mean();
    const double var = (a.array() - mean).square().sum() / static_cast<double>(n - 1);
    const double scale = 1.0 / (std::sqrt(var) + 1e-8);
    for (Index j = 0; j < n; ++j) adv(j) = static_cast<S>((a(j) - mean) * scale);
}

/// 1 - Var(returns - values) / Var(returns): 1 is a perfect value function,
/// 0 no better than a constant, negative worse; NaN when returns are constant (as SB3).
template <class S>
double explained_variance(const Vector<S>& values, const Vector<S>& returns) {
    const Eigen::ArrayXd v = values.template cast<double>().array(), r = returns.template cast<double>().array();
    const auto var = [](const Eigen::ArrayXd& x) { return (x - x.mean()).square().mean(); };
    const double vr = var(r);
    return vr == 0.0 ? std::nan("") : 1.0 - var(r - v) / vr;
}

}  // namespace mpirl::rl
