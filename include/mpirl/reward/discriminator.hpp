// mpirl/reward/discriminator.hpp
// The single-task discriminator D(s, a) of GAIL (Ho & Ermon 2016): an MLP
// over [s, a] trained with binary cross-entropy, label 1 = expert. Its
// reward forms (log D, -log(1 - D), the logit) come from stable log-sigmoids.
#pragma once

#include <algorithm>
#include <cmath>
#include <string>
#include <string_view>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/reward_model.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/nn/adam.hpp"
#include "mpirl/nn/clip.hpp"
#include "mpirl/nn/gradient_penalty.hpp"
#include "mpirl/nn/loss.hpp"
#include "mpirl/nn/math.hpp"
#include "mpirl/nn/mlp.hpp"
#include "mpirl/nn/normalizer.hpp"

namespace mpirl::reward {

/// How a discriminator's output becomes a reward (z the logit, D = sigmoid z).
enum class GailRewardForm {
    NegLogOneMinusD,  ///< -log(1 - D) = softplus(z) >= 0: the common GAIL choice (default)
    LogD,             ///< log D = -softplus(-z) <= 0
    Logit,            ///< log D - log(1 - D) = z (AIRL's form)
};

namespace detail {

/// Instance noise: adds N(0, sigma^2) from `rng` to every entry of `x`,
/// column by column (the order both discriminators draw in).
template <class S>
void add_instance_noise(Eigen::Ref<Matrix<S>> x, double sigma, Rng& rng) {
    for (Index j = 0; j < x.cols(); ++j)
        for (Index i = 0; i < x.rows(); ++i) x(i, j) += static_cast<S>(sigma * rng.normal());
}

/// [obs; act] stacked row-wise, with shape checks naming `what`.
template <class S>
Matrix<S> stack_pairs(const Eigen::Ref<const Matrix<S>>& obs, const Eigen::Ref<const Matrix<S>>& act, Index obs_dim,
                      Index act_dim, const char* what) {
    check_shape(obs, obs_dim, -1, std::string(what) + " observations");
    check_shape(act, act_dim, obs.cols(), std::string(what) + " actions");
    Matrix<S> x(obs_dim + act_dim, obs.cols());
    x.topRows(obs_dim) = obs;
    x.bottomRows(act_dim) = act;
    return x;
}

/// The regularisers' options shared by the discriminators (grad_penalty,
/// grad_penalty_target, label_smoothing, instance_noise): InvalidArgument
/// naming `who` and the field when one is out of range.
template <class O>
void check_regularisers(const O& o, const char* who) {
    auto non_negative = [who](double v, const char* field) {
        if (!(v >= 0.0) || !std::isfinite(v))
            throw InvalidArgument(std::string(who) + ": " + field + " must be finite and >= 0, got " + std::to_string(v));
    };
    non_negative(o.grad_penalty, "grad_penalty");
    non_negative(o.grad_penalty_target, "grad_penalty_target");
    non_negative(o.instance_noise, "instance_noise");
    if (!(o.label_smoothing >= 0.0 && o.label_smoothing < 0.5))
        throw InvalidArgument(std::string(who) + ": label_smoothing must lie in [0, 0.5), got " +
                              std::to_string(o.label_smoothing));
}

}  // namespace detail

/// The reward of each logit under `form`.
template <class S>
Vector<S> gail_reward(const Vector<S>& logits, GailRewardForm form) {
    Vector<S> r(logits.size());
    for (Index i = 0; i < logits.size(); ++i) {
        const S z = logits(i);
        switch (form) {
            case GailRewardForm::NegLogOneMinusD: r(i) = nn::softplus(z); break;
            case GailRewardForm::LogD: r(i) = -nn::softplus(-z); break;
            case GailRewardForm::Logit: r(i) = z; break;
        }
    }
    return r;
}

struct DiscriminatorOptions {
    std::vector<Index> hidden = {256, 256};            ///< paper C.4: 2 x 256
    nn::Activation activation = nn::Activation::Tanh;  ///< paper C.4: tanh
    double lr = 1e-3;                                  ///< paper C.4: reward-model lr
    double max_grad_norm = 0.0;                        ///< global clip; 0 = none
    /// Ours by default off (0): the weight of a gradient penalty on D's
    /// logit at random interpolates of expert and non-expert inputs (in the
    /// standardised input space), added to each update's loss;
    /// robot-learning's GAIL uses 10 (nn/gradient_penalty.hpp).
    double grad_penalty = 0.0;
    double grad_penalty_target = 1.0;  ///< the norm it pulls to: 1 two-sided (WGAN-GP), 0 zero-centred
    /// Ours, off by default: BCE targets 1 - eps for the expert and eps for
    /// the others (one-sided confidence bound), eps in [0, 0.5).
    double label_smoothing = 0.0;
    /// Ours, off by default: the standard deviation of Gaussian noise added
    /// to the standardised training inputs of each update (instance noise;
    /// scoring and the penalty's interpolates see clean inputs).
    double instance_noise = 0.0;
    /// Ours as an option: false holds the action inputs at 0 after scaling,
    /// so D scores the state alone (D(s), GAIL from observations) and cannot
    /// tell the policy's sampled actions from the expert's by the action;
    /// the gradient penalty's norm then covers the state inputs only.
    bool sees_action = true;
};

/// What one discriminator update saw.
struct DiscriminatorStats {
    double loss = 0.0;
    double expert_accuracy = 0.0;  ///< fraction of positives with D > 0.5
    double other_accuracy = 0.0;   ///< fraction of negatives with D < 0.5
    bool penalised = false;        ///< a gradient penalty was part of the step
    double gradient_penalty = 0.0; ///< its value (weighted), when penalised
};

template <class Scalar = float>
class Discriminator {
public:
    Discriminator(Index obs_dim, Index act_dim, DiscriminatorOptions options, Rng& rng)
        : opt_(std::move(options)),
          obs_dim_(obs_dim),
          act_dim_(act_dim),
          net_(obs_dim + act_dim, opt_.hidden, 1, opt_.activation, nn::Activation::Identity, rng),
          adam_(nn::AdamOptions{opt_.lr}),
          scaler_(obs_dim + act_dim) {
        if (obs_dim <= 0 || act_dim <= 0) throw InvalidArgument("Discriminator: dims must be positive");
        if (opt_.max_grad_norm < 0.0) throw InvalidArgument("DiscriminatorOptions: max_grad_norm must be >= 0");
        detail::check_regularisers(opt_, "DiscriminatorOptions");
        scaler_.freeze();
    }

    Index obs_dim() const { return obs_dim_; }
    Index act_dim() const { return act_dim_; }
    nn::Mlp<Scalar>& network() { return net_; }

    /// Fixes the input standardisation of [s, a] from representative data.
    void fit_input_scaler(const Eigen::Ref<const Matrix<Scalar>>& obs, const Eigen::Ref<const Matrix<Scalar>>& act) {
        scaler_ = nn::ObservationNormalizer<Scalar>(obs_dim_ + act_dim_);
        scaler_.force_update(stack(obs, act, "Discriminator::fit_input_scaler"));
        scaler_.freeze();
    }

    /// Logits z (D = sigmoid z) of a batch.
    Vector<Scalar> logits(const Eigen::Ref<const Matrix<Scalar>>& obs, const Eigen::Ref<const Matrix<Scalar>>& act) {
        return net_.forward(standardised(stack(obs, act, "Discriminator::logits"))).row(0).transpose();
    }

    /// D(s, a) in (0, 1).
    Vector<Scalar> probability(const Eigen::Ref<const Matrix<Scalar>>& obs, const Eigen::Ref<const Matrix<Scalar>>& act) {
        Vector<Scalar> z = logits(obs, act);
        for (Index i = 0; i < z.size(); ++i) z(i) = nn::sigmoid(z(i));
        return z;
    }

    Vector<Scalar> reward(const Eigen::Ref<const Matrix<Scalar>>& obs, const Eigen::Ref<const Matrix<Scalar>>& act,
                          GailRewardForm form) {
        return gail_reward<Scalar>(logits(obs, act), form);
    }

    /// One Adam step of BCE with expert pairs labelled 1 and the others 0;
    /// each side weighs half of the loss whatever the batch sizes. With
    /// DiscriminatorOptions::grad_penalty > 0 the step also descends the
    /// penalty at min(expert, other) interpolates of the first pairs of
    /// each side, drawn from `rng`; instance noise draws from it too
    /// (StateError without one when either is on).
    DiscriminatorStats update(const Eigen::Ref<const Matrix<Scalar>>& expert_obs,
                              const Eigen::Ref<const Matrix<Scalar>>& expert_act,
                              const Eigen::Ref<const Matrix<Scalar>>& other_obs,
                              const Eigen::Ref<const Matrix<Scalar>>& other_act, Rng* rng = nullptr) {
        const Index np = expert_obs.cols(), nn_ = other_obs.cols();
        if (np == 0 || nn_ == 0) throw InvalidArgument("Discriminator::update: need expert and non-expert samples");
        if ((opt_.grad_penalty > 0.0 || opt_.instance_noise > 0.0) && !rng)
            throw StateError("Discriminator::update: a gradient penalty or instance noise needs an Rng");
        Matrix<Scalar> x(obs_dim_ + act_dim_, np + nn_);
        x.leftCols(np) = stack(expert_obs, expert_act, "Discriminator::update expert");
        x.rightCols(nn_) = stack(other_obs, other_act, "Discriminator::update non-expert");
        Matrix<Scalar> y(1, np + nn_), w(1, np + nn_);
        y.leftCols(np).setConstant(static_cast<Scalar>(1.0 - opt_.label_smoothing));
        y.rightCols(nn_).setConstant(static_cast<Scalar>(opt_.label_smoothing));
        // Mean reduction divides by np + nn: weights restore a 50/50 split.
        w.leftCols(np).setConstant(static_cast<Scalar>(0.5 * double(np + nn_) / double(np)));
        w.rightCols(nn_).setConstant(static_cast<Scalar>(0.5 * double(np + nn_) / double(nn_)));
        const Matrix<Scalar> xn = standardised(x);
        if (opt_.instance_noise > 0.0) {
            Matrix<Scalar> noisy = xn;
            detail::add_instance_noise<Scalar>(noisy.topRows(opt_.sees_action ? noisy.rows() : obs_dim_),
                                               opt_.instance_noise, *rng);
            net_.forward(noisy);
        } else {
            net_.forward(xn);
        }
        const Matrix<Scalar>& z = net_.output();
        DiscriminatorStats st;
        st.loss = static_cast<double>(nn::bce_with_logits(z, y, w, grad_));
        st.expert_accuracy = static_cast<double>((z.leftCols(np).array() > Scalar(0)).template cast<double>().mean());
        st.other_accuracy = static_cast<double>((z.rightCols(nn_).array() < Scalar(0)).template cast<double>().mean());
        net_.zero_grad();
        net_.accumulate_gradients(grad_);
        if (opt_.grad_penalty > 0.0) {
            const Index m = std::min(np, nn_);
            const Matrix<Scalar> mix =
                nn::random_interpolates<Scalar>(xn.leftCols(m), xn.middleCols(np, m), *rng);
            st.gradient_penalty = static_cast<double>(nn::input_gradient_penalty<Scalar>(
                net_, mix,
                {.coef = opt_.grad_penalty,
                 .target = opt_.grad_penalty_target,
                 .row_begin = 0,
                 .row_count = opt_.sees_action ? obs_dim_ + act_dim_ : obs_dim_},
                nullptr, &gp_ws_));
            st.penalised = true;
        }
        if (opt_.max_grad_norm > 0.0) nn::clip_grad_norm(net_.gradients(), static_cast<Scalar>(opt_.max_grad_norm));
        adam_.step(net_.parameters(), net_.gradients());
        return st;
    }

    void save(ArchiveWriter& w, std::string_view prefix) const {
        const std::string p(prefix);
        net_.save(w, p + ".net");
        adam_.save(w, p + ".adam");
        scaler_.save(w, p + ".scaler");
    }
    void load(ArchiveReader& r, std::string_view prefix) {
        const std::string p(prefix);
        net_.load(r, p + ".net");
        adam_.load(r, p + ".adam");
        scaler_.load(r, p + ".scaler");
    }

private:
    /// Standardised inputs, the action rows at 0 unless D sees the action.
    Matrix<Scalar> standardised(const Matrix<Scalar>& x) const {
        Matrix<Scalar> xn = scaler_.normalize(x);
        if (!opt_.sees_action) xn.bottomRows(act_dim_).setZero();
        return xn;
    }

    Matrix<Scalar> stack(const Eigen::Ref<const Matrix<Scalar>>& obs, const Eigen::Ref<const Matrix<Scalar>>& act,
                         const char* what) const {
        return detail::stack_pairs<Scalar>(obs, act, obs_dim_, act_dim_, what);
    }

    DiscriminatorOptions opt_;
    Index obs_dim_, act_dim_;
    nn::Mlp<Scalar> net_;
    nn::Adam<Scalar> adam_;
    nn::ObservationNormalizer<Scalar> scaler_;
    Matrix<Scalar> grad_;
    nn::GradientPenaltyWorkspace<Scalar> gp_ws_;
};

/// D's reward (GAIL's) as a RewardModel: the form of D's logit at each
/// (s, a). Holds a pointer: the discriminator must outlive it.
template <class S>
struct GailReward {
    Discriminator<S>* disc = nullptr;
    GailRewardForm form = GailRewardForm::NegLogOneMinusD;

    Vector<S> label(const TransitionBatch<S>& batch, Rng&) const { return disc->reward(batch.obs, batch.act, form); }
};

}  // namespace mpirl::reward
