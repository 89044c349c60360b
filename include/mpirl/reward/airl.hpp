// mpirl/reward/airl.hpp
// AIRL's discriminator (Fu et al. 2018, "Learning Robust Rewards with
// Adversarial Inverse Reinforcement Learning"): a reward term g(s, a) and a
// shaping potential h(s), both MLPs, combined as
//   f(s, a, s') = g(s, a) + gamma (1 - done) h(s') - h(s),
// and the discriminator D = exp f / (exp f + pi(a | s)) of the current
// policy pi, whose logit is z = f - log pi(a | s). It is trained with binary
// cross-entropy on z (label 1 = expert), so g and h receive dL/dz exactly:
// dz/dg = 1, dz/dh(s) = -1, dz/dh(s') = gamma (1 - done); log pi is a given
// input (the policy's, held fixed in D's step).
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/reward_model.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/nn/adam.hpp"
#include "mpirl/nn/clip.hpp"
#include "mpirl/nn/loss.hpp"
#include "mpirl/nn/mlp.hpp"
#include "mpirl/nn/normalizer.hpp"
#include "mpirl/reward/discriminator.hpp"

namespace mpirl::reward {

struct AirlDiscriminatorOptions {
    std::vector<Index> g_hidden = {256, 256};          ///< g(s, a): as GAIL's D (2 x 256)
    std::vector<Index> h_hidden = {256, 256};          ///< h(s)
    nn::Activation activation = nn::Activation::Tanh;  ///< as the other reward models
    double lr = 1e-3;                                  ///< one Adam per network
    double gamma = 0.99;                               ///< the discount in f (PPO's gamma)
    /// g(s) instead of g(s, a): Fu et al.'s state-only reward, the one that
    /// is disentangled from the dynamics. Off by default (ours: the few-shot
    /// comparison gives every discriminator the action).
    bool state_only = false;
    double max_grad_norm = 0.0;  ///< global clip per network; 0 = none

    void validate() const {
        if (!(gamma >= 0.0 && gamma <= 1.0)) throw InvalidArgument("AirlDiscriminatorOptions: gamma must lie in [0, 1]");
        if (!(lr > 0.0)) throw InvalidArgument("AirlDiscriminatorOptions: lr must be > 0");
        if (max_grad_norm < 0.0) throw InvalidArgument("AirlDiscriminatorOptions: max_grad_norm must be >= 0");
    }
};

/// One side of a discriminator batch: transitions, their done flags (1
/// where s' is a true terminal state; empty = none) and log pi(a | s).
template <class S>
struct AirlBatch {
    Matrix<S> obs, act, next_obs;
    Vector<S> done;    ///< n entries or empty (no terminal states)
    RowVector<S> log_pi;  ///< 1 x n
    Index size() const { return obs.cols(); }

    /// Appends the transitions of `other` (whose `done` must be set alike).
    void append(const AirlBatch& other) {
        const Index m = size(), n = m + other.size();
        auto cat = [m, n](auto& a, const auto& b) {
            a.conservativeResize(Eigen::NoChange, n);
            a.rightCols(n - m) = b;
        };
        cat(obs, other.obs);
        cat(act, other.act);
        cat(next_obs, other.next_obs);
        cat(log_pi, other.log_pi);
        done.conservativeResize(done.size() + other.done.size());
        done.tail(other.done.size()) = other.done;
    }
};

template <class Scalar = float>
class AirlDiscriminator {
public:
    using S = Scalar;

    AirlDiscriminator(Index obs_dim, Index act_dim, AirlDiscriminatorOptions options, Rng& rng)
        : opt_((options.validate(), std::move(options))),
          obs_dim_(obs_dim),
          act_dim_(act_dim),
          g_(g_in(), opt_.g_hidden, 1, opt_.activation, nn::Activation::Identity, rng),
          h_(obs_dim, opt_.h_hidden, 1, opt_.activation, nn::Activation::Identity, rng),
          g_adam_(nn::AdamOptions{opt_.lr}),
          h_adam_(nn::AdamOptions{opt_.lr}),
          g_scaler_(g_in()),
          h_scaler_(obs_dim) {
        if (obs_dim <= 0 || act_dim <= 0) throw InvalidArgument("AirlDiscriminator: dims must be positive");
        g_scaler_.freeze();
        h_scaler_.freeze();
    }

    Index obs_dim() const { return obs_dim_; }
    Index act_dim() const { return act_dim_; }
    const AirlDiscriminatorOptions& options() const { return opt_; }
    nn::Mlp<S>& g_network() { return g_; }
    nn::Mlp<S>& h_network() { return h_; }

    /// Fixes the input standardisation of g and h from representative data.
    void fit_input_scaler(const Eigen::Ref<const Matrix<S>>& obs, const Eigen::Ref<const Matrix<S>>& act) {
        g_scaler_ = nn::ObservationNormalizer<S>(g_in());
        g_scaler_.force_update(g_input(obs, act, "AirlDiscriminator::fit_input_scaler"));
        g_scaler_.freeze();
        h_scaler_ = nn::ObservationNormalizer<S>(obs_dim_);
        h_scaler_.force_update(obs);
        h_scaler_.freeze();
    }

    /// f(s, a, s') per transition (done: n entries or empty).
    Vector<S> f(const Matrix<S>& obs, const Matrix<S>& act, const Matrix<S>& next_obs, const Vector<S>& done = {}) {
        check_batch(obs, act, next_obs, done, "AirlDiscriminator::f");
        const Index n = obs.cols();
        const Vector<S> g = g_.forward(g_scaler_.normalize(g_input(obs, act, "AirlDiscriminator::f"))).row(0).transpose();
        Matrix<S> both(obs_dim_, 2 * n);
        both.leftCols(n) = obs;
        both.rightCols(n) = next_obs;
        const RowVector<S> h = h_.forward(h_scaler_.normalize(both)).row(0);
        Vector<S> out(n);
        for (Index j = 0; j < n; ++j) out(j) = g(j) + next_weight(done, j) * h(n + j) - h(j);
        return out;
    }

    /// The logits z = f - log pi of a batch.
    Vector<S> logits(const AirlBatch<S>& b) {
        check_log_pi(b, "AirlDiscriminator::logits");
        return f(b.obs, b.act, b.next_obs, b.done) - b.log_pi.transpose();
    }

    /// BCE of expert against policy batch (each side half the loss), and its
    /// gradients accumulated into g's and h's (after zeroing them); no step.
    DiscriminatorStats loss_and_gradients(const AirlBatch<S>& expert, const AirlBatch<S>& policy) {
        const Index np = expert.size(), nn_ = policy.size();
        if (np == 0 || nn_ == 0) throw InvalidArgument("AirlDiscriminator::update: need expert and policy transitions");
        check_log_pi(expert, "AirlDiscriminator::update expert");
        check_log_pi(policy, "AirlDiscriminator::update policy");
        check_batch(expert.obs, expert.act, expert.next_obs, expert.done, "AirlDiscriminator::update expert");
        check_batch(policy.obs, policy.act, policy.next_obs, policy.done, "AirlDiscriminator::update policy");
        const Index n = np + nn_;
        AirlBatch<S> all;
        all.obs.resize(obs_dim_, n);
        all.act.resize(act_dim_, n);
        all.next_obs.resize(obs_dim_, n);
        all.obs << expert.obs, policy.obs;
        all.act << expert.act, policy.act;
        all.next_obs << expert.next_obs, policy.next_obs;
        Vector<S> done = Vector<S>::Zero(n);
        if (expert.done.size()) done.head(np) = expert.done;
        if (policy.done.size()) done.tail(nn_) = policy.done;

        // forward
        const Matrix<S> g = g_.forward(g_scaler_.normalize(g_input(all.obs, all.act, "AirlDiscriminator::update")));
        Matrix<S> both(obs_dim_, 2 * n);
        both.leftCols(n) = all.obs;
        both.rightCols(n) = all.next_obs;
        const Matrix<S> h = h_.forward(h_scaler_.normalize(both));
        Matrix<S> z(1, n);
        for (Index j = 0; j < n; ++j) {
            const S lp = j < np ? expert.log_pi(j) : policy.log_pi(j - np);
            z(0, j) = g(0, j) + next_weight(done, j) * h(0, n + j) - h(0, j) - lp;
        }
        Matrix<S> y(1, n), w(1, n);
        y.leftCols(np).setOnes();
        y.rightCols(nn_).setZero();
        w.leftCols(np).setConstant(static_cast<S>(0.5 * double(n) / double(np)));
        w.rightCols(nn_).setConstant(static_cast<S>(0.5 * double(n) / double(nn_)));
        DiscriminatorStats st;
        st.loss = static_cast<double>(nn::bce_with_logits(z, y, w, dz_));
        st.expert_accuracy = static_cast<double>((z.leftCols(np).array() > S(0)).template cast<double>().mean());
        st.other_accuracy = static_cast<double>((z.rightCols(nn_).array() < S(0)).template cast<double>().mean());

        // backward: dz/dg = 1, dz/dh(s) = -1, dz/dh(s') = gamma (1 - done)
        Matrix<S> dh(1, 2 * n);
        for (Index j = 0; j < n; ++j) {
            dh(0, j) = -dz_(0, j);
            dh(0, n + j) = next_weight(done, j) * dz_(0, j);
        }
        g_.zero_grad();
        h_.zero_grad();
        g_.accumulate_gradients(dz_);  // each network still caches its forward pass above
        h_.accumulate_gradients(dh);
        return st;
    }

    /// One Adam step on each network of loss_and_gradients' loss.
    DiscriminatorStats update(const AirlBatch<S>& expert, const AirlBatch<S>& policy) {
        const DiscriminatorStats st = loss_and_gradients(expert, policy);
        if (opt_.max_grad_norm > 0.0) {
            nn::clip_grad_norm(g_.gradients(), static_cast<S>(opt_.max_grad_norm));
            nn::clip_grad_norm(h_.gradients(), static_cast<S>(opt_.max_grad_norm));
        }
        g_adam_.step(g_.parameters(), g_.gradients());
        h_adam_.step(h_.parameters(), h_.gradients());
        return st;
    }

    void save(ArchiveWriter& w, std::string_view prefix) const {
        const std::string p(prefix);
        g_.save(w, p + ".g");
        h_.save(w, p + ".h");
        g_adam_.save(w, p + ".g_adam");
        h_adam_.save(w, p + ".h_adam");
        g_scaler_.save(w, p + ".g_scaler");
        h_scaler_.save(w, p + ".h_scaler");
    }
    void load(ArchiveReader& r, std::string_view prefix) {
        const std::string p(prefix);
        g_.load(r, p + ".g");
        h_.load(r, p + ".h");
        g_adam_.load(r, p + ".g_adam");
        h_adam_.load(r, p + ".h_adam");
        g_scaler_.load(r, p + ".g_scaler");
        h_scaler_.load(r, p + ".h_scaler");
    }

private:
    Index g_in() const { return opt_.state_only ? obs_dim_ : obs_dim_ + act_dim_; }

    Matrix<S> g_input(const Eigen::Ref<const Matrix<S>>& obs, const Eigen::Ref<const Matrix<S>>& act,
                      const char* what) const {
        if (opt_.state_only) {
            check_shape(obs, obs_dim_, -1, std::string(what) + " observations");
            check_shape(act, act_dim_, obs.cols(), std::string(what) + " actions");
            return obs;
        }
        return detail::stack_pairs<S>(obs, act, obs_dim_, act_dim_, what);
    }

    S next_weight(const Vector<S>& done, Index j) const {
        const S gamma = static_cast<S>(opt_.gamma);
        return done.size() ? gamma * (S(1) - done(j)) : gamma;
    }

    void check_batch(const Matrix<S>& obs, const Matrix<S>& act, const Matrix<S>& next_obs, const Vector<S>& done,
                     const char* who) const {
        const std::string w(who);
        check_shape(obs, obs_dim_, -1, w + " observations");
        check_shape(act, act_dim_, obs.cols(), w + " actions");
        check_shape(next_obs, obs_dim_, obs.cols(), w + " next observations");
        check_finite(obs, w + " observations");
        check_finite(act, w + " actions");
        check_finite(next_obs, w + " next observations");
        if (done.size() != 0 && done.size() != obs.cols())
            throw ShapeError(w + ": done has " + std::to_string(done.size()) + " entries for " +
                             std::to_string(obs.cols()) + " transitions");
    }

    void check_log_pi(const AirlBatch<S>& b, const char* who) const {
        if (b.log_pi.size() != b.size())
            throw ShapeError(std::string(who) + ": log_pi has " + std::to_string(b.log_pi.size()) + " entries for " +
                             std::to_string(b.size()) + " transitions");
        check_finite(b.log_pi, std::string(who) + " log_pi");
    }

    AirlDiscriminatorOptions opt_;
    Index obs_dim_, act_dim_;
    nn::Mlp<S> g_, h_;
    nn::Adam<S> g_adam_, h_adam_;
    nn::ObservationNormalizer<S> g_scaler_, h_scaler_;
    Matrix<S> dz_;
};

/// The reward AIRL gives the policy.
enum class AirlRewardForm {
    LogitMinusLogPi,  ///< log D - log(1 - D) = f - log pi (Fu et al.; default)
    F,                ///< f(s, a, s') alone (the learned reward without the policy's entropy term)
};

/// AIRL's reward as a RewardModel, with log pi the agent's current policy
/// (Agent models rl::LogProbAgent). Holds pointers: both must outlive it.
template <class S, class Agent>
struct AirlReward {
    AirlDiscriminator<S>* disc = nullptr;
    Agent* agent = nullptr;
    AirlRewardForm form = AirlRewardForm::LogitMinusLogPi;

    Vector<S> label(const TransitionBatch<S>& b, Rng&) const {
        Vector<S> f = disc->f(b.obs, b.act, b.next_obs);
        if (form == AirlRewardForm::LogitMinusLogPi) f -= agent->log_prob(b.obs, b.act).transpose();
        return f;
    }
};

}  // namespace mpirl::reward
