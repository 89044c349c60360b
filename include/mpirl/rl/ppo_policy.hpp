// mpirl/rl/ppo_policy.hpp
// The pieces of PPO's policy distribution and of its demonstration
// regularisers, as pure functions with exact gradients (tested against
// finite differences in double):
//   - a diagonal Gaussian over the pre-action u, with a per-sample log-std
//     (state-independent: one column broadcast; state-dependent: a network
//     output in the bounded form of robot-learning's actor);
//   - the tanh-squash log-determinant and the reparameterised entropy
//     estimate of the squashed distribution;
//   - the KL divergence to a frozen reference policy;
//   - the behaviour-cloning MSE of the deterministic action.
// Matrices are act_dim x n, one column per sample.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "mpirl/core/error.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/nn/math.hpp"

namespace mpirl::rl {

/// The bounded state-dependent log-std of robot-learning's actor:
///   log sigma = lo + (hi - lo) (tanh h + 1) / 2
/// (lo = -10, hi = 2 gives -10 + 6 (tanh h + 1), sigma about 0.018 at h = 0).
template <class S>
struct BoundedLogStd {
    double lo = -10.0;
    double hi = 2.0;

    /// log sigma from the raw network outputs h.
    template <class D>
    Matrix<S> operator()(const Eigen::MatrixBase<D>& h) const {
        const double half = 0.5 * (hi - lo);
        return (static_cast<S>(lo) + static_cast<S>(half) * (h.array().tanh() + S(1))).matrix();
    }
    /// d log sigma / d h, elementwise.
    template <class D>
    Matrix<S> derivative(const Eigen::MatrixBase<D>& h) const {
        const double half = 0.5 * (hi - lo);
        return (static_cast<S>(half) * (S(1) - h.array().tanh().square())).matrix();
    }
    /// The h at which log sigma equals `log_std` (inside (lo, hi)).
    double inverse(double log_std) const {
        const double y = 2.0 * (log_std - lo) / (hi - lo) - 1.0;
        return std::atanh(y);
    }
};

/// log N(u_j; mean_j, diag(exp(log_std_j))^2) per column (1 x n).
template <class S>
RowVector<S> gaussian_log_prob(const Matrix<S>& mean, const Matrix<S>& log_std, const Matrix<S>& u) {
    check_shape(log_std, mean.rows(), mean.cols(), "gaussian_log_prob: log_std");
    check_shape(u, mean.rows(), mean.cols(), "gaussian_log_prob: u");
    RowVector<S> out(mean.cols());
    for (Index j = 0; j < mean.cols(); ++j) {
        double s = 0;
        for (Index i = 0; i < mean.rows(); ++i) {
            const double ls = static_cast<double>(log_std(i, j));
            const double z = (static_cast<double>(u(i, j)) - static_cast<double>(mean(i, j))) * std::exp(-ls);
            s += -0.5 * z * z - ls - nn::kHalfLog2Pi;
        }
        out(j) = static_cast<S>(s);
    }
    return out;
}

/// Backward of  sum_j coeff_j log N(u_j; mean_j, sigma_j):
///   d/dmean = coeff (u - mean) / sigma^2,  d/dlog_std = coeff (z^2 - 1),
/// written (not added) into dmean and dlog_std.
template <class S>
void gaussian_log_prob_backward(const Matrix<S>& mean, const Matrix<S>& log_std, const Matrix<S>& u,
                                const RowVector<S>& coeff, Matrix<S>& dmean, Matrix<S>& dlog_std) {
    check_shape(coeff, 1, mean.cols(), "gaussian_log_prob_backward: coeff");
    dmean.resize(mean.rows(), mean.cols());
    dlog_std.resize(mean.rows(), mean.cols());
    for (Index j = 0; j < mean.cols(); ++j)
        for (Index i = 0; i < mean.rows(); ++i) {
            const S inv_var = std::exp(S(-2) * log_std(i, j));
            const S d = u(i, j) - mean(i, j);
            dmean(i, j) = coeff(j) * d * inv_var;
            dlog_std(i, j) = coeff(j) * (d * d * inv_var - S(1));
        }
}

/// sum_i log(1 - tanh(u_i)^2) per column: the log-determinant of a = tanh(u),
/// so that log pi(a) = log N(u) - tanh_log_det(u).
template <class S>
RowVector<S> tanh_log_det(const Matrix<S>& u) {
    RowVector<S> out(u.cols());
    for (Index j = 0; j < u.cols(); ++j) {
        double s = 0;
        for (Index i = 0; i < u.rows(); ++i) s += nn::log_one_minus_tanh_sq(static_cast<double>(u(i, j)));
        out(j) = static_cast<S>(s);
    }
    return out;
}

/// A term of the policy loss over a minibatch: its mean over the columns,
/// and its gradients in the mean and the log-std (per column, already
/// divided by n).
template <class S>
struct DistributionTerm {
    double value = 0;
    Matrix<S> dmean, dlog_std;
};

/// The entropy term (gaussian_entropy, squashed_entropy).
template <class S>
using EntropyTerm = DistributionTerm<S>;

/// The Gaussian's entropy, mean over columns of sum_i (1/2 + log sqrt(2 pi) + log_std_i).
template <class S>
EntropyTerm<S> gaussian_entropy(const Matrix<S>& log_std) {
    EntropyTerm<S> e;
    const Index n = log_std.cols();
    if (n == 0) throw InvalidArgument("gaussian_entropy: empty minibatch");
    e.value = static_cast<double>(log_std.sum()) / static_cast<double>(n) +
              static_cast<double>(log_std.rows()) * (0.5 + nn::kHalfLog2Pi);
    e.dmean = Matrix<S>::Zero(log_std.rows(), n);
    e.dlog_std = Matrix<S>::Constant(log_std.rows(), n, static_cast<S>(1.0 / static_cast<double>(n)));
    return e;
}

/// Entropy of the squashed distribution a = tanh(u), u ~ N(mean, sigma):
///   H(a) = H(u) + E[log(1 - tanh(u)^2)],
/// estimated with one reparameterised sample per column, u = mean + sigma eps
/// with eps = (u_sample - mean) / sigma held fixed (so the estimate equals
/// the Gaussian entropy plus tanh_log_det(u_sample), and its gradient
/// pushes the mean away from saturation: d/du log(1 - tanh^2 u) = -2 tanh u).
template <class S>
EntropyTerm<S> squashed_entropy(const Matrix<S>& mean, const Matrix<S>& log_std, const Matrix<S>& u_sample) {
    check_shape(log_std, mean.rows(), mean.cols(), "squashed_entropy: log_std");
    check_shape(u_sample, mean.rows(), mean.cols(), "squashed_entropy: u");
    EntropyTerm<S> e = gaussian_entropy(log_std);
    const Index n = mean.cols();
    const double inv_n = 1.0 / static_cast<double>(n);
    e.value += static_cast<double>(tanh_log_det(u_sample).sum()) * inv_n;
    for (Index j = 0; j < n; ++j)
        for (Index i = 0; i < mean.rows(); ++i) {
            const double g = -2.0 * std::tanh(static_cast<double>(u_sample(i, j))) * inv_n;  // d/du
            const double sigma_eps = static_cast<double>(u_sample(i, j)) - static_cast<double>(mean(i, j));
            e.dmean(i, j) = static_cast<S>(g);                                        // du/dmean = 1
            e.dlog_std(i, j) = static_cast<S>(static_cast<double>(e.dlog_std(i, j)) + g * sigma_eps);  // du/dlog_std = sigma eps
        }
    return e;
}

/// KL(pi || pi_ref) between diagonal Gaussians over u, mean over columns:
///   sum_i [ log_std_ref - log_std + (sigma^2 + (mean - mean_ref)^2) / (2 sigma_ref^2) - 1/2 ]
/// with its gradients in mean and log_std (divided by n).
template <class S>
using KlTerm = DistributionTerm<S>;

template <class S>
KlTerm<S> gaussian_kl(const Matrix<S>& mean, const Matrix<S>& log_std, const Matrix<S>& ref_mean,
                      const Matrix<S>& ref_log_std) {
    check_shape(log_std, mean.rows(), mean.cols(), "gaussian_kl: log_std");
    check_shape(ref_mean, mean.rows(), mean.cols(), "gaussian_kl: reference mean");
    check_shape(ref_log_std, mean.rows(), mean.cols(), "gaussian_kl: reference log_std");
    const Index n = mean.cols();
    if (n == 0) throw InvalidArgument("gaussian_kl: empty minibatch");
    const double inv_n = 1.0 / static_cast<double>(n);
    KlTerm<S> k;
    k.dmean.resize(mean.rows(), n);
    k.dlog_std.resize(mean.rows(), n);
    double total = 0;
    for (Index j = 0; j < n; ++j)
        for (Index i = 0; i < mean.rows(); ++i) {
            const double ls = static_cast<double>(log_std(i, j)), lr = static_cast<double>(ref_log_std(i, j));
            const double inv_ref_var = std::exp(-2.0 * lr), var = std::exp(2.0 * ls);
            const double d = static_cast<double>(mean(i, j)) - static_cast<double>(ref_mean(i, j));
            total += lr - ls + 0.5 * (var + d * d) * inv_ref_var - 0.5;
            k.dmean(i, j) = static_cast<S>(d * inv_ref_var * inv_n);
            k.dlog_std(i, j) = static_cast<S>((var * inv_ref_var - 1.0) * inv_n);
        }
    k.value = total * inv_n;
    if (!std::isfinite(k.value)) throw NumericError("gaussian_kl: non-finite KL to the reference policy");
    return k;
}

/// Behaviour-cloning term: mean over all entries of (action - target)^2,
/// and d/d action.
template <class S>
struct BcTerm {
    double value = 0;
    Matrix<S> daction;
};

template <class S>
BcTerm<S> bc_mse(const Matrix<S>& action, const Matrix<S>& target) {
    check_shape(target, action.rows(), action.cols(), "bc_mse: target actions");
    if (action.size() == 0) throw InvalidArgument("bc_mse: empty batch");
    BcTerm<S> b;
    const Matrix<S> diff = action - target;
    b.value = static_cast<double>(diff.squaredNorm()) / static_cast<double>(diff.size());
    b.daction = diff * static_cast<S>(2.0 / static_cast<double>(diff.size()));
    return b;
}

}  // namespace mpirl::rl
