// mpirl/nn/gaussian.hpp
// Gaussian policy heads: a diagonal Gaussian with a state-independent,
// learned log-std (PPO, Schulman et al. 2017) and a tanh-squashed Gaussian
// with a state-dependent log-std and reparameterised sampling (SAC,
// Haarnoja et al. 2018, appendix C for the log-prob correction).
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <span>
#include <string>
#include <string_view>

#include "mpirl/core/error.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/nn/detail/checks.hpp"
#include "mpirl/nn/math.hpp"

namespace mpirl::nn {

namespace detail {

template <class S>
void resize_if_needed(Matrix<S>& m, Index rows, Index cols) {
    if (m.rows() != rows || m.cols() != cols) m.resize(rows, cols);
}
template <class S>
void resize_if_needed(RowVector<S>& m, Index cols) {
    if (m.cols() != cols) m.resize(cols);
}

}  // namespace detail

/// N(mean, diag(exp(log_std))^2) with mean from a network (act_dim x n, one
/// column per sample) and log_std a parameter vector of its own, shared by
/// all states. parameters()/gradients() expose log_std and its gradient as
/// flat spans, so an optimiser treats the head like a network (PPO usually
/// concatenates nothing: one Adam for the mean net, one for the head, same
/// learning rate).
///
///   log p(a) = sum_i [ -(a_i - mu_i)^2 / (2 sigma_i^2) - log sigma_i - log sqrt(2 pi) ]
///   H        = sum_i [ 1/2 + log sqrt(2 pi) + log sigma_i ]
///
/// log_prob_backward gives the gradients of  sum_j c_j log p(a_j | mu_j)
/// for per-sample coefficients c (PPO's surrogate weights): it returns
/// d/dmu and adds d/dlog_std to gradients().
template <class S = float>
class DiagGaussian {
    static_assert(std::is_floating_point_v<S>, "DiagGaussian<S>: S must be float or double");

public:
    using Scalar = S;

    DiagGaussian() = default;
    /// act_dim > 0; every log_std entry starts at init_log_std (0: sigma = 1).
    explicit DiagGaussian(Index act_dim, double init_log_std = 0.0) {
        if (act_dim <= 0) throw InvalidArgument("DiagGaussian: act_dim must be positive, got " + std::to_string(act_dim));
        if (!std::isfinite(init_log_std)) throw InvalidArgument("DiagGaussian: init_log_std must be finite");
        log_std_ = Vector<S>::Constant(act_dim, static_cast<S>(init_log_std));
        grad_ = Vector<S>::Zero(act_dim);
    }

    Index act_dim() const { return log_std_.size(); }
    Eigen::Map<Vector<S>> log_std() { return {log_std_.data(), log_std_.size()}; }
    Eigen::Map<const Vector<S>> log_std() const { return {log_std_.data(), log_std_.size()}; }
    Vector<S> stddev() const { return log_std_.array().exp().matrix(); }

    std::span<S> parameters() { return {log_std_.data(), static_cast<std::size_t>(log_std_.size())}; }
    std::span<const S> parameters() const { return {log_std_.data(), static_cast<std::size_t>(log_std_.size())}; }
    std::span<S> gradients() { return {grad_.data(), static_cast<std::size_t>(grad_.size())}; }
    void zero_grad() { grad_.setZero(); }

    /// a = mean + sigma * eps, eps ~ N(0, I), drawn column by column into
    /// `out` (resized only on a shape change, so acting allocates nothing).
    template <class DM>
    void sample(const Eigen::MatrixBase<DM>& mean, Rng& rng, Matrix<S>& out) const {
        check_mean(mean, "DiagGaussian::sample mean");
        detail::resize_if_needed(out, mean.rows(), mean.cols());
        for (Index j = 0; j < mean.cols(); ++j)
            for (Index i = 0; i < mean.rows(); ++i)
                out(i, j) = mean(i, j) + std::exp(log_std_(i)) * static_cast<S>(rng.normal());
    }
    template <class DM>
    Matrix<S> sample(const Eigen::MatrixBase<DM>& mean, Rng& rng) const {
        Matrix<S> out;
        sample(mean, rng, out);
        return out;
    }

    /// log p(actions_j | mean_j) for every column j, into `out` (1 x n).
    template <class DM, class DA>
    void log_prob(const Eigen::MatrixBase<DM>& mean, const Eigen::MatrixBase<DA>& actions, RowVector<S>& out) const {
        check_pair(mean, actions, "DiagGaussian::log_prob mean", "DiagGaussian::log_prob actions");
        detail::resize_if_needed(out, mean.cols());
        const Vector<S> inv_std = (-log_std_.array()).exp().matrix();
        const S constant = -log_std_.sum() - static_cast<S>(kHalfLog2Pi) * static_cast<S>(act_dim());
        for (Index j = 0; j < mean.cols(); ++j)
            out(j) = constant - S(0.5) * ((actions.col(j) - mean.col(j)).cwiseProduct(inv_std)).squaredNorm();
    }
    template <class DM, class DA>
    RowVector<S> log_prob(const Eigen::MatrixBase<DM>& mean, const Eigen::MatrixBase<DA>& actions) const {
        RowVector<S> out;
        log_prob(mean, actions, out);
        return out;
    }

    /// Backward of  sum_j coeff_j * log p(actions_j | mean_j):
    /// writes d/dmean = coeff_j (a - mu) / sigma^2 into dmean (act_dim x n)
    /// and adds sum_j coeff_j ((a - mu)^2 / sigma^2 - 1) to the log_std gradient.
    template <class DM, class DA, class DC>
    void log_prob_backward(const Eigen::MatrixBase<DM>& mean, const Eigen::MatrixBase<DA>& actions,
                           const Eigen::MatrixBase<DC>& coeff, Matrix<S>& dmean) {
        check_pair(mean, actions, "DiagGaussian::log_prob_backward mean", "DiagGaussian::log_prob_backward actions");
        detail::expect_shape(coeff, 1, mean.cols(), "DiagGaussian::log_prob_backward coeff");
        detail::expect_finite(coeff, "DiagGaussian::log_prob_backward coeff");
        detail::resize_if_needed(dmean, mean.rows(), mean.cols());
        const Vector<S> inv_var = (S(-2) * log_std_.array()).exp().matrix();
        for (Index j = 0; j < mean.cols(); ++j) {
            const S c = coeff(0, j);
            for (Index i = 0; i < mean.rows(); ++i) {
                const S z2 = (actions(i, j) - mean(i, j)) * (actions(i, j) - mean(i, j)) * inv_var(i);
                dmean(i, j) = c * (actions(i, j) - mean(i, j)) * inv_var(i);
                grad_(i) += c * (z2 - S(1));
            }
        }
    }

    /// Differential entropy of one sample's distribution (the same for every state).
    S entropy() const {
        return static_cast<S>(act_dim()) * static_cast<S>(0.5 + kHalfLog2Pi) + log_std_.sum();
    }

    /// Adds coeff * dH/dlog_std (= coeff for every entry) to the gradient:
    /// the backward of an entropy bonus  coeff * H.
    void entropy_backward(S coeff) { grad_.array() += coeff; }

    void save(ArchiveWriter& w, std::string_view prefix) const {
        w.write_span(std::string(prefix) + ".diag_gaussian.log_std", log_std_.data(),
                     static_cast<std::size_t>(log_std_.size()));
    }
    /// FormatError (head unchanged) if the stored vector has another length
    /// or a non-finite value.
    void load(ArchiveReader& r, std::string_view prefix) {
        Vector<S> v(log_std_.size());
        r.read_span(std::string(prefix) + ".diag_gaussian.log_std", v.data(), static_cast<std::size_t>(v.size()));
        log_std_ = v;
    }

private:
    template <class DM>
    void check_mean(const Eigen::MatrixBase<DM>& mean, const char* what) const {
        detail::expect_shape(mean, act_dim(), -1, what);
        detail::expect_finite(mean, what);
    }
    // `who` names the mean and actions arguments, e.g. "DiagGaussian::log_prob mean/actions".
    template <class DM, class DA>
    void check_pair(const Eigen::MatrixBase<DM>& mean, const Eigen::MatrixBase<DA>& actions,
                    const char* mean_what, const char* actions_what) const {
        check_mean(mean, mean_what);
        detail::expect_shape(actions, act_dim(), mean.cols(), actions_what);
        detail::expect_finite(actions, actions_what);
    }

    Vector<S> log_std_, grad_;
};

/// Options of TanhGaussian.
struct TanhGaussianOptions {
    /// The network's log-std output is clamped to [log_std_min, log_std_max]
    /// (natural-log units) before use, as in the SAC reference code; the
    /// gradient is zero where the clamp is active, as torch.clamp's.
    double log_std_min = -20.0;
    double log_std_max = 2.0;
};

/// The SAC actor's distribution: u ~ N(mu, sigma^2) per dimension, action
/// a = tanh(u) in (-1, 1) (rescale to the env's bounds outside). A network
/// supplies both parameters: its output is 2*act_dim x n, rows [0, d) the
/// mean and rows [d, 2d) the (unclamped) log-std.
///
///   log pi(a) = sum_i [ -eps_i^2/2 - log sigma_i - log sqrt(2 pi) - log(1 - tanh(u_i)^2) ]
/// with log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)), stable for any u.
///
/// Use (one actor update):
///   const auto& out = actor.forward(obs);
///   const auto& a = head.sample(out, rng);          // u = mu + sigma eps, a = tanh(u)
///   ... Q = critic(obs, a), dQ/da by the critic's backward ...
///   const auto& dout = head.backward(dlogp, da);    // dlogp = alpha/n, da = -dQda/n
///   actor.accumulate_gradients(dout);
/// sample() caches eps, u, sigma and a; backward differentiates the cached
/// sample along the reparameterisation path (eps fixed), so both the
/// log-prob term and an objective of the action reach mu and log-std.
/// Not thread-safe (caches), like the networks.
template <class S = float>
class TanhGaussian {
    static_assert(std::is_floating_point_v<S>, "TanhGaussian<S>: S must be float or double");

public:
    using Scalar = S;

    TanhGaussian() = default;
    explicit TanhGaussian(Index act_dim, TanhGaussianOptions opt = {}) : d_(act_dim), opt_(opt) {
        if (act_dim <= 0) throw InvalidArgument("TanhGaussian: act_dim must be positive, got " + std::to_string(act_dim));
        if (!(std::isfinite(opt.log_std_min) && std::isfinite(opt.log_std_max) && opt.log_std_min < opt.log_std_max))
            throw InvalidArgument("TanhGaussianOptions: need finite log_std_min < log_std_max");
    }

    Index act_dim() const { return d_; }
    /// Rows the network must output: mean and log-std.
    Index input_rows() const { return 2 * d_; }
    const TanhGaussianOptions& options() const { return opt_; }

    /// Draws eps ~ N(0, I) and returns a = tanh(mu + sigma eps); caches the
    /// sample for log_prob() and backward().
    template <class DO>
    const Matrix<S>& sample(const Eigen::MatrixBase<DO>& out, Rng& rng) {
        check_out(out, "TanhGaussian::sample network output");
        detail::resize_if_needed(eps_, d_, out.cols());
        for (Index j = 0; j < out.cols(); ++j)
            for (Index i = 0; i < d_; ++i) eps_(i, j) = static_cast<S>(rng.normal());
        return compute(out);
    }

    /// The same with caller-chosen noise eps (d x n), e.g. for tests or
    /// common random numbers.
    template <class DO, class DE>
    const Matrix<S>& sample_with_noise(const Eigen::MatrixBase<DO>& out, const Eigen::MatrixBase<DE>& eps) {
        check_out(out, "TanhGaussian::sample_with_noise network output");
        detail::expect_shape(eps, d_, out.cols(), "TanhGaussian::sample_with_noise eps");
        detail::expect_finite(eps, "TanhGaussian::sample_with_noise eps");
        eps_ = eps;
        return compute(out);
    }

    /// Actions of the last sample (d x n) and their log-probabilities (1 x n).
    const Matrix<S>& action() const { return a_; }
    const RowVector<S>& log_prob() const { return logp_; }

    /// The deterministic action tanh(mu) (evaluation), into `a`.
    template <class DO>
    void mean_action(const Eigen::MatrixBase<DO>& out, Matrix<S>& a) const {
        check_out(out, "TanhGaussian::mean_action network output");
        a = out.topRows(d_).array().tanh().matrix();
    }

    /// log pi(a) of given actions in (-1, 1) (d x n), e.g. replayed ones.
    /// Actions are clipped to +-(1 - 1e-6) (float: 1 - 1e-6 rounds to
    /// 0.999999) before atanh, so a saved +-1 does not give +inf.
    template <class DO, class DA>
    RowVector<S> log_prob(const Eigen::MatrixBase<DO>& out, const Eigen::MatrixBase<DA>& actions) const {
        check_out(out, "TanhGaussian::log_prob network output");
        detail::expect_shape(actions, d_, out.cols(), "TanhGaussian::log_prob actions");
        detail::expect_finite(actions, "TanhGaussian::log_prob actions");
        RowVector<S> lp(out.cols());
        const S lim = S(1) - static_cast<S>(1e-6);
        for (Index j = 0; j < out.cols(); ++j) {
            S s = 0;
            for (Index i = 0; i < d_; ++i) {
                const S ls = clamp_log_std(out(d_ + i, j));
                const S u = std::atanh(std::clamp(static_cast<S>(actions(i, j)), -lim, lim));
                const S z = (u - out(i, j)) * std::exp(-ls);
                s += -S(0.5) * z * z - ls - static_cast<S>(kHalfLog2Pi) - log_one_minus_tanh_sq(u);
            }
            lp(j) = s;
        }
        return lp;
    }

    /// Backward of  sum_j dlogp_j log pi(a_j) + sum_ij da_ij a_ij  through the
    /// cached sample: returns d/d(network output) (2d x n). dlogp is 1 x n
    /// and da is d x n; pass an empty matrix for a term that is absent.
    template <class DL, class DA>
    const Matrix<S>& backward(const Eigen::MatrixBase<DL>& dlogp, const Eigen::MatrixBase<DA>& da) {
        if (!sampled_) throw StateError("TanhGaussian::backward called before sample");
        const Index n = a_.cols();
        const bool has_lp = dlogp.size() != 0, has_a = da.size() != 0;
        if (has_lp) {
            detail::expect_shape(dlogp, 1, n, "TanhGaussian::backward dlogp");
            detail::expect_finite(dlogp, "TanhGaussian::backward dlogp");
        }
        if (has_a) {
            detail::expect_shape(da, d_, n, "TanhGaussian::backward da");
            detail::expect_finite(da, "TanhGaussian::backward da");
        }
        detail::resize_if_needed(dout_, 2 * d_, n);
        for (Index j = 0; j < n; ++j) {
            const S c = has_lp ? static_cast<S>(dlogp(0, j)) : S(0);
            for (Index i = 0; i < d_; ++i) {
                // d log pi / du = 2 tanh(u) = 2a; da/du = 1 - a^2 (from the stable log form).
                S gu = c * S(2) * a_(i, j);
                if (has_a) gu += static_cast<S>(da(i, j)) * std::exp(log_one_minus_tanh_sq(u_(i, j)));
                dout_(i, j) = gu;
                dout_(d_ + i, j) = clamped_(i, j) ? S(0) : gu * sigma_(i, j) * eps_(i, j) - c;
            }
        }
        return dout_;
    }

private:
    S clamp_log_std(S raw) const {
        return std::clamp(raw, static_cast<S>(opt_.log_std_min), static_cast<S>(opt_.log_std_max));
    }

    template <class DO>
    void check_out(const Eigen::MatrixBase<DO>& out, const char* what) const {
        if (d_ == 0) throw StateError(std::string(what) + ": the head has no action dimension (default-constructed)");
        detail::expect_shape(out, 2 * d_, -1, what);
        detail::expect_finite(out, what);
    }

    template <class DO>
    const Matrix<S>& compute(const Eigen::MatrixBase<DO>& out) {
        const Index n = out.cols();
        detail::resize_if_needed(u_, d_, n);
        detail::resize_if_needed(a_, d_, n);
        detail::resize_if_needed(sigma_, d_, n);
        if (clamped_.rows() != d_ || clamped_.cols() != n) clamped_.resize(d_, n);
        detail::resize_if_needed(logp_, n);
        const S c0 = static_cast<S>(kHalfLog2Pi);
        for (Index j = 0; j < n; ++j) {
            S lp = 0;
            for (Index i = 0; i < d_; ++i) {
                const S raw = out(d_ + i, j);
                const S ls = clamp_log_std(raw);
                clamped_(i, j) = raw != ls;
                sigma_(i, j) = std::exp(ls);
                const S e = eps_(i, j);
                const S u = out(i, j) + sigma_(i, j) * e;
                u_(i, j) = u;
                a_(i, j) = std::tanh(u);
                lp += -S(0.5) * e * e - ls - c0 - log_one_minus_tanh_sq(u);
            }
            logp_(j) = lp;
        }
        sampled_ = true;
        return a_;
    }

    Index d_ = 0;
    TanhGaussianOptions opt_;
    Matrix<S> eps_, u_, a_, sigma_, dout_;
    Eigen::Matrix<bool, Eigen::Dynamic, Eigen::Dynamic> clamped_;
    RowVector<S> logp_;
    bool sampled_ = false;
};

}  // namespace mpirl::nn
