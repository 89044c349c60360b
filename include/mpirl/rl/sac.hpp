// mpirl/rl/sac.hpp
// Soft Actor-Critic (Haarnoja et al. 2018, with the automatic temperature of
// Haarnoja et al. 2018b): twin Q networks with Polyak-averaged targets, a tanh-
// squashed Gaussian actor, replay, and rewards labelled per sampled batch.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "mpirl/core/environment.hpp"
#include "mpirl/core/error.hpp"
#include "mpirl/core/network.hpp"
#include "mpirl/core/reward_model.hpp"
#include "mpirl/core/rl_algorithm.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/nn/activation.hpp"
#include "mpirl/nn/adam.hpp"
#include "mpirl/nn/gaussian.hpp"
#include "mpirl/nn/mlp.hpp"
#include "mpirl/rl/checkpoint.hpp"
#include "mpirl/rl/normalizer.hpp"
#include "mpirl/rl/parallel.hpp"
#include "mpirl/rl/common.hpp"
#include "mpirl/rl/replay_buffer.hpp"
#include "mpirl/rl/rollout.hpp"
#include "mpirl/rl/vec_env.hpp"

namespace mpirl::rl {

/// SAC hyperparameters. Defaults follow SB3 / CleanRL for continuous
/// control (lr 3e-4 as in the paper).
struct SacConfig {
    std::vector<Index> hidden = {256, 256};           ///< hidden widths of actor and critics
    nn::Activation activation = nn::Activation::Relu;  ///< hidden activation
    double actor_lr = 3e-4;   ///< Adam step size of the actor
    double critic_lr = 3e-4;  ///< Adam step size of the twin critics
    double alpha_lr = 3e-4;   ///< Adam step size of log(alpha)
    double gamma = 0.99;      ///< discount per step
    double tau = 0.005;       ///< Polyak factor: target <- tau * online + (1 - tau) * target
    Index batch_size = 256;   ///< transitions per gradient step
    Index buffer_capacity = 1'000'000;  ///< replay capacity (transitions)
    Index learning_starts = 1000;  ///< env steps with uniform random actions and no updates (warm-up)
    double utd_ratio = 1.0;        ///< gradient steps per environment step (fractions accumulate)
    Index target_update_interval = 1;  ///< gradient steps between target updates
    bool auto_alpha = true;    ///< learn the temperature towards target_entropy
    double init_alpha = 1.0;   ///< initial temperature (> 0)
    /// Entropy target (nats); NaN means the usual -act_dim.
    double target_entropy = std::numeric_limits<double>::quiet_NaN();
    double log_std_min = -20.0, log_std_max = 2.0;  ///< clamp of the actor's log-std output
    bool normalize_obs = false;  ///< normalise observations with running statistics (collect updates them)
    NormalizerOptions normalizer;  ///< used when normalize_obs is on
    int threads = 1;  ///< 1 or 2: with 2, the twin critics run on two threads (same result)
};

/// Diagnostics averaged over the gradient steps of one update() call.
struct SacStats {
    double critic_loss = 0;  ///< 0.5 * (MSE(Q1, y) + MSE(Q2, y))
    double actor_loss = 0;   ///< mean(alpha log pi - min Q)
    double alpha = 0;        ///< temperature after the update
    double alpha_loss = 0;   ///< -mean(log alpha * (log pi + target entropy))
    double entropy = 0;      ///< -mean log pi of fresh actions
    double q_mean = 0;       ///< mean Q1 on the batch
    Index gradient_steps = 0;
};

/// The soft TD target y = r + gamma * (1 - terminal) * (min(Q1', Q2') - alpha log pi(a'|s')).
template <class S>
Vector<S> sac_td_target(const Vector<S>& reward, const Vector<S>& terminal, const RowVector<S>& q1_next,
                        const RowVector<S>& q2_next, const RowVector<S>& next_log_prob, double gamma, double alpha) {
    const Index n = reward.size();
    check_shape(terminal, n, 1, "sac_td_target: terminal");
    if (q1_next.size() != n || q2_next.size() != n || next_log_prob.size() != n)
        throw ShapeError("sac_td_target: every input needs one entry per transition");
    Vector<S> y(n);
    for (Index j = 0; j < n; ++j) {
        const double soft = std::min(static_cast<double>(q1_next(j)), static_cast<double>(q2_next(j))) -
                            alpha * static_cast<double>(next_log_prob(j));
        y(j) = static_cast<S>(static_cast<double>(reward(j)) +
                              gamma * (1.0 - static_cast<double>(terminal(j))) * soft);
    }
    return y;
}

/// SAC agent: actor (obs -> [mean; log_std], tanh-squashed Gaussian), twin
/// critics ([obs; act] -> 1) with Polyak targets, the temperature, Adam
/// optimisers, its own replay buffer and an optional observation
/// normaliser; all owned by value.
///
/// Rewards are never stored as truth: each sampled batch is labelled at
/// update time, by a RewardModel or by a constant per buffer (MixSource),
/// so a learned reward that changes is always applied fresh and batches may
/// mix several buffers in fixed proportions (SQIL: 50% demos / 40% replay / 10% other).
///
/// @tparam ActorNet  obs_dim -> 2 act_dim network; models Network
/// @tparam CriticNet obs_dim + act_dim -> 1 network; models Network and returns dL/dx from backward
template <class S = float, class ActorNet = nn::Mlp<S>, class CriticNet = nn::Mlp<S>>
    requires Network<ActorNet> && Network<CriticNet> && std::same_as<typename ActorNet::Scalar, S> &&
             std::same_as<typename CriticNet::Scalar, S>
class Sac {
public:
    using Scalar = S;
    using config_type = SacConfig;

    static constexpr std::string_view kFileMagic = "MPIRLSAC";
    static constexpr std::uint32_t kFileVersion = 1;

    /// Builds default MLP networks (PyTorch's default init, as SB3's SAC).
    Sac(Index obs_dim, Index act_dim, SacConfig cfg, Rng& rng)
        requires std::same_as<ActorNet, nn::Mlp<S>> && std::same_as<CriticNet, nn::Mlp<S>>
        : Sac(obs_dim, act_dim,
              // a braced list fixes the order the networks draw from rng
              DefaultNets{nn::Mlp<S>(obs_dim, cfg.hidden, 2 * act_dim, cfg.activation, nn::Activation::Identity, rng),
                          nn::Mlp<S>(obs_dim + act_dim, cfg.hidden, 1, cfg.activation, nn::Activation::Identity, rng),
                          nn::Mlp<S>(obs_dim + act_dim, cfg.hidden, 1, cfg.activation, nn::Activation::Identity, rng)},
              cfg) {}

    /// Uses the given networks; the targets start as copies of the critics.
    Sac(Index obs_dim, Index act_dim, ActorNet actor, CriticNet q1, CriticNet q2, SacConfig cfg)
        : cfg_(std::move(cfg)),
          obs_dim_(obs_dim),
          act_dim_(act_dim),
          actor_(std::move(actor)),
          q1_(std::move(q1)),
          q2_(std::move(q2)),
          q1_target_(q1_),
          q2_target_(q2_),
          head_(act_dim, head_options(cfg_)),
          actor_opt_(adam(cfg_.actor_lr)),
          q1_opt_(adam(cfg_.critic_lr)),
          q2_opt_(adam(cfg_.critic_lr)),
          alpha_opt_(adam(cfg_.alpha_lr)),
          buffer_(obs_dim, act_dim, cfg_.buffer_capacity),
          normalizer_(obs_dim, normalizer_options(cfg_)),
          lanes_(cfg_.threads) {
        validate();
        if (actor_.in_dim() != obs_dim || actor_.out_dim() != 2 * act_dim)
            throw ShapeError("Sac: actor must map obs_dim -> 2 * act_dim (mean and log-std)");
        for (const CriticNet* q : {&q1_, &q2_})
            if (q->in_dim() != obs_dim + act_dim || q->out_dim() != 1)
                throw ShapeError("Sac: critics must map obs_dim + act_dim -> 1");
        log_alpha_ = Vector<S>::Constant(1, static_cast<S>(std::log(cfg_.init_alpha)));
        log_alpha_grad_ = Vector<S>::Zero(1);
        target_entropy_ = std::isnan(cfg_.target_entropy) ? -static_cast<double>(act_dim) : cfg_.target_entropy;
    }

    // ---- access ----
    Index obs_dim() const { return obs_dim_; }
    Index act_dim() const { return act_dim_; }
    const SacConfig& config() const { return cfg_; }
    Index total_steps() const { return total_steps_; }
    Index gradient_steps() const { return gradient_steps_; }
    double alpha() const { return std::exp(static_cast<double>(log_alpha_(0))); }
    double target_entropy() const { return target_entropy_; }
    ReplayBuffer<S>& replay_buffer() { return buffer_; }
    const ReplayBuffer<S>& replay_buffer() const { return buffer_; }
    ActorNet& actor() { return actor_; }
    CriticNet& q1() { return q1_; }
    CriticNet& q2() { return q2_; }
    CriticNet& q1_target() { return q1_target_; }
    CriticNet& q2_target() { return q2_target_; }
    ObservationNormalizer<S>& normalizer() { return normalizer_; }
    void set_threads(int threads) {
        lanes_.set_threads(threads);
        cfg_.threads = threads;
    }

    // ---- acting ----
    Matrix<S> act(const Matrix<S>& obs, Rng& rng) {
        const Matrix<S> x = normalized(checked(obs, "Sac::act"));
        return head_.sample(actor_.forward(x), rng);
    }
    Matrix<S> act_deterministic(const Matrix<S>& obs) {
        const Matrix<S> x = normalized(checked(obs, "Sac::act_deterministic"));
        Matrix<S> a;
        head_.mean_action(actor_.forward(x), a);
        return a;
    }

    /// log pi(a | s) of actions in [-1, 1] (act_dim x n, one per column of
    /// obs) under the current actor, tanh Jacobian included, as a row (1 x n);
    /// actions are clamped to |a| <= 1 - 1e-6 first.
    RowVector<S> log_prob(const Matrix<S>& obs, const Matrix<S>& act) {
        const Matrix<S> x = normalized(checked(obs, "Sac::log_prob"));
        check_shape(act, act_dim_, obs.cols(), "Sac::log_prob actions (one per observation)");
        return head_.log_prob(actor_.forward(x), act);
    }

    // ---- training ----

    /// Steps the environments ceil(n_steps / N) times (uniform random
    /// actions during the first learning_starts env steps, the stochastic
    /// actor afterwards) and adds every transition to the replay buffer;
    /// no gradient steps. Truncated transitions keep bootstrapping
    /// (terminal = 0). Returns what was collected (log_probs and values unset).
    template <class Env>
        requires std::same_as<typename Env::Scalar, S>  // the environment's Scalar must be the agent's
    Rollout<S> collect(VecEnv<Env>& vec, Index n_steps, Rng& rng) {
        if (vec.obs_dim() != obs_dim_ || vec.act_dim() != act_dim_)
            throw ShapeError("Sac::collect: environment dimensions differ from the agent's");
        if (n_steps < 1) throw InvalidArgument("Sac::collect: n_steps must be >= 1");
        if (!vec.started()) vec.reset(rng);
        const Index n = vec.num_envs();
        const Index steps = (n_steps + n - 1) / n;
        Rollout<S> out;
        out.allocate(obs_dim_, act_dim_, n, steps);
        Matrix<S> a(act_dim_, n);
        for (Index t = 0; t < steps; ++t) {
            const Index c0 = t * n;
            const Matrix<S>& raw = vec.observations();
            if (cfg_.normalize_obs) normalizer_.update(raw);
            out.obs.middleCols(c0, n) = raw;
            if (total_steps_ < cfg_.learning_starts) {
                rng.fill_uniform(a, -1.0, 1.0);
            } else {
                const Matrix<S> x = normalized(raw);
                a = head_.sample(actor_.forward(x), rng);
            }
            out.actions.middleCols(c0, n) = a;
            out.env_actions.middleCols(c0, n) = a;
            const VecStep<S>& s = vec.step(a);
            out.next_obs.middleCols(c0, n) = s.final_obs;
            out.env_rewards.segment(c0, n) = s.reward;
            for (Index e = 0; e < n; ++e) {
                const auto k = static_cast<std::size_t>(c0 + e), ke = static_cast<std::size_t>(e);
                out.terminated[k] = s.terminated[ke];
                out.truncated[k] = s.truncated[ke];
                out.success[k] = s.success[ke];
            }
            // raw now refers to the observations after the step: store the saved copy
            buffer_.add(out.obs.middleCols(c0, n), a, s.final_obs, s.reward, std::span<const std::uint8_t>(s.terminated));
            total_steps_ += n;
        }
        out.episodes = vec.take_episodes();
        out.episode_stats = vec.take_episode_stats();
        return out;
    }

    /// After collect(): utd_ratio gradient steps for each of the rollout's
    /// env steps beyond learning_starts, on batches from the own buffer
    /// labelled by `model` (see OnlineAlgorithm in rl/algorithm.hpp). The
    /// rollout must be the one collected last.
    template <class Model>
        requires RewardModel<Model, S>
    SacStats train(const Rollout<S>& rollout, Model& model, Rng& rng) {
        const Index k = earn_updates(total_steps_ - rollout.size(), total_steps_);
        return k > 0 ? update(model, rng, k) : SacStats{};
    }

    /// `steps` gradient steps on batches from the agent's own replay buffer,
    /// labelled by `model`.
    template <class Model>
        requires RewardModel<Model, S>
    SacStats update(Model& model, Rng& rng, Index steps) {
        const MixSource<S> own{&buffer_, 1.0, std::nullopt};
        return update(std::span<const MixSource<S>>(&own, 1), model, rng, steps);
    }

    /// `steps` gradient steps on batches mixed from `mix` (each source's
    /// share, constant reward or the model's label).
    template <class Model>
        requires RewardModel<Model, S>
    SacStats update(std::span<const MixSource<S>> mix, Model& model, Rng& rng, Index steps) {
        SacStats st;
        for (Index k = 0; k < steps; ++k) {
            ReplaySample<S> batch = sample_mixed<S>(mix, cfg_.batch_size, model, rng);
            gradient_step(batch, rng, st);
        }
        const double m = st.gradient_steps > 0 ? static_cast<double>(st.gradient_steps) : 1.0;
        st.critic_loss /= m;
        st.actor_loss /= m;
        st.alpha_loss /= m;
        st.entropy /= m;
        st.q_mean /= m;
        st.alpha = alpha();
        return st;
    }

    /// Interleaves collection and learning for `steps` more env steps: one
    /// vectorised step (N env steps), then utd_ratio gradient steps for each
    /// of those env steps beyond the first learning_starts. callback(sac, rollout,
    /// stats) runs after each vectorised step; returning true stops.
    template <class Env, class Model, class Callback = detail::NoCallback>
        requires RewardModel<Model, S>
    void learn(VecEnv<Env>& vec, Index steps, Model& model, Rng& rng, Callback&& callback = {}) {
        const MixSource<S> own{&buffer_, 1.0, std::nullopt};
        learn(vec, steps, std::span<const MixSource<S>>(&own, 1), model, rng, std::forward<Callback>(callback));
    }

    /// The same with batches mixed from several buffers (pass
    /// &replay_buffer() as one of them to learn from the agent's own data).
    template <class Env, class Model, class Callback = detail::NoCallback>
        requires RewardModel<Model, S>
    void learn(VecEnv<Env>& vec, Index steps, std::span<const MixSource<S>> mix, Model& model, Rng& rng,
               Callback&& callback = {}) {
        Index done = 0;
        const Index n = vec.num_envs();
        while (done < steps) {
            const Index before = total_steps_;
            const Rollout<S> r = collect(vec, n, rng);
            done += r.size();
            SacStats st;
            const Index k = earn_updates(before, total_steps_);
            if (k > 0) st = update(mix, model, rng, k);
            if (detail::invoke_callback(callback, *this, r, st)) break;
        }
    }

    /// One step of the temperature: log alpha follows the gradient
    /// -mean(log pi + target_entropy) with its Adam. Returns the loss
    /// -mean(log alpha * (log pi + target_entropy)) at the old alpha.
    template <class D>
    double update_temperature(const Eigen::MatrixBase<D>& log_prob) {
        const double mean = static_cast<double>(log_prob.template cast<double>().mean()) + target_entropy_;
        const double loss = -static_cast<double>(log_alpha_(0)) * mean;
        log_alpha_grad_(0) = static_cast<S>(-mean);
        alpha_opt_.step(std::span<S>(log_alpha_.data(), 1), std::span<const S>(log_alpha_grad_.data(), 1));
        return loss;
    }

    // ---- checkpoints ----
    void save(ArchiveWriter& w, std::string_view prefix) const {
        const std::string b(prefix);
        w.write_string(b + ".kind", "sac");
        w.write_i64(b + ".obs_dim", obs_dim_);
        w.write_i64(b + ".act_dim", act_dim_);
        w.write_i64(b + ".total_steps", total_steps_);
        w.write_i64(b + ".gradient_steps", gradient_steps_);
        w.write_f64(b + ".update_credit", update_credit_);
        detail::save_any_network(w, actor_, b + ".actor");
        detail::save_any_network(w, q1_, b + ".q1");
        detail::save_any_network(w, q2_, b + ".q2");
        detail::save_any_network(w, q1_target_, b + ".q1_target");
        detail::save_any_network(w, q2_target_, b + ".q2_target");
        actor_opt_.save(w, b + ".actor_opt");
        q1_opt_.save(w, b + ".q1_opt");
        q2_opt_.save(w, b + ".q2_opt");
        w.write_array(b + ".log_alpha", log_alpha_);
        alpha_opt_.save(w, b + ".alpha_opt");
        normalizer_.save(w, b + ".normalizer");
        buffer_.save(w, b + ".buffer");
    }

    void load(ArchiveReader& r, std::string_view prefix) {
        const std::string b(prefix);
        if (r.read_string(b + ".kind") != "sac") r.fail(b + ".kind", "is not a SAC agent");
        if (r.read_i64(b + ".obs_dim") != obs_dim_) r.fail(b + ".obs_dim", "differs from this agent's");
        if (r.read_i64(b + ".act_dim") != act_dim_) r.fail(b + ".act_dim", "differs from this agent's");
        const auto total = r.read_i64(b + ".total_steps");
        const auto grads = r.read_i64(b + ".gradient_steps");
        const double credit = r.read_f64(b + ".update_credit");
        if (total < 0 || grads < 0 || credit < 0) r.fail(b + ".total_steps", "holds a negative counter");
        detail::load_any_network(r, actor_, b + ".actor");
        detail::load_any_network(r, q1_, b + ".q1");
        detail::load_any_network(r, q2_, b + ".q2");
        detail::load_any_network(r, q1_target_, b + ".q1_target");
        detail::load_any_network(r, q2_target_, b + ".q2_target");
        actor_opt_.load(r, b + ".actor_opt");
        q1_opt_.load(r, b + ".q1_opt");
        q2_opt_.load(r, b + ".q2_opt");
        log_alpha_ = r.read_array<S>(b + ".log_alpha", 1, 1);
        alpha_opt_.load(r, b + ".alpha_opt");
        normalizer_.load(r, b + ".normalizer");
        buffer_.load(r, b + ".buffer");
        total_steps_ = static_cast<Index>(total);
        gradient_steps_ = static_cast<Index>(grads);
        update_credit_ = credit;
    }

    void save(const std::filesystem::path& path) const {
        ArchiveWriter w;
        save(w, "sac");
        w.save(path, kFileMagic, kFileVersion);
    }
    void load(const std::filesystem::path& path) try {
        ArchiveReader r(path, kFileMagic, 1, kFileVersion);
        load(r, "sac");
        r.expect_end();
    } catch (...) {
        mpirl::detail::rethrow_as_file_error(path.string());
    }

    /// The gradient steps earned by the env steps (before, after]: utd_ratio
    /// per step beyond learning_starts, the fractions carried over in the
    /// agent's checkpointed credit (train() and learn() draw on it; so may a
    /// method that runs update() itself, as SQIL does).
    Index earn_updates(Index before, Index after) {
        const Index counted = after - std::max(before, cfg_.learning_starts);
        if (counted <= 0) return 0;
        update_credit_ += static_cast<double>(counted) * cfg_.utd_ratio;
        const auto k = static_cast<Index>(std::floor(update_credit_));
        update_credit_ -= static_cast<double>(k);
        return k;
    }

private:
    struct DefaultNets {
        ActorNet actor;
        CriticNet q1, q2;
    };
    Sac(Index obs_dim, Index act_dim, DefaultNets&& nets, const SacConfig& cfg)
        : Sac(obs_dim, act_dim, std::move(nets.actor), std::move(nets.q1), std::move(nets.q2), cfg) {}

    static nn::TanhGaussianOptions head_options(const SacConfig& c) {
        nn::TanhGaussianOptions o;
        o.log_std_min = c.log_std_min;
        o.log_std_max = c.log_std_max;
        return o;
    }
    static NormalizerOptions normalizer_options(const SacConfig& c) {
        NormalizerOptions o = c.normalizer;
        o.enabled = c.normalize_obs;
        return o;
    }
    static nn::Adam<S> adam(double lr) {
        nn::AdamOptions o;
        o.lr = lr;
        return nn::Adam<S>(o);
    }

    void validate() const {
        auto bad = [](const std::string& what) { throw InvalidArgument("SacConfig: " + what); };
        if (obs_dim_ < 1 || act_dim_ < 1) bad("obs_dim and act_dim must be >= 1");
        if (!(cfg_.gamma >= 0 && cfg_.gamma <= 1)) bad("gamma must lie in [0, 1]");
        if (!(cfg_.tau >= 0 && cfg_.tau <= 1)) bad("tau must lie in [0, 1]");
        if (cfg_.batch_size < 1) bad("batch_size must be >= 1");
        if (cfg_.learning_starts < 0) bad("learning_starts must be >= 0");
        if (!(cfg_.utd_ratio >= 0 && std::isfinite(cfg_.utd_ratio))) bad("utd_ratio must be finite and >= 0");
        if (cfg_.target_update_interval < 1) bad("target_update_interval must be >= 1");
        if (!(cfg_.init_alpha > 0 && std::isfinite(cfg_.init_alpha))) bad("init_alpha must be finite and > 0");
    }

    template <class D>
    const D& checked(const D& obs, const char* who) const {
        check_shape(obs, obs_dim_, -1, std::string(who) + ": observations");
        check_finite(obs, std::string(who) + ": observations");
        return obs;
    }
    Matrix<S> normalized(const Matrix<S>& raw) const {
        return cfg_.normalize_obs ? normalizer_.normalize(raw) : raw;
    }

    // One SAC gradient step (SB3's order): temperature, critics, actor, targets.
    void gradient_step(ReplaySample<S>& batch, Rng& rng, SacStats& st) {
        const Index b = batch.size();
        const double inv_b = 1.0 / static_cast<double>(b);
        const Matrix<S> obs = normalized(batch.batch.obs);
        const Matrix<S> next_obs = normalized(batch.batch.next_obs);
        const double alpha_now = alpha();

        // soft target from the next state, a' ~ pi(.|s')
        const Matrix<S> next_a = head_.sample(actor_.forward(next_obs), rng);
        const RowVector<S> next_logp = head_.log_prob();
        x_next_.resize(obs_dim_ + act_dim_, b);
        x_next_.topRows(obs_dim_) = next_obs;
        x_next_.bottomRows(act_dim_) = next_a;
        RowVector<S> q1n, q2n;
        lanes_.run_pair([&] { q1n = q1_target_.forward(x_next_); }, [&] { q2n = q2_target_.forward(x_next_); });
        const Vector<S> y = sac_td_target<S>(batch.reward, batch.terminal, q1n, q2n, next_logp, cfg_.gamma, alpha_now);

        // fresh actions at s for the actor and temperature losses (cached in head_)
        const Matrix<S> a_pi = head_.sample(actor_.forward(obs), rng);
        const RowVector<S> logp_pi = head_.log_prob();
        if (cfg_.auto_alpha) st.alpha_loss += update_temperature(logp_pi);

        // twin critics towards y: loss 0.5 * (MSE1 + MSE2), dQk = (Qk - y) / B
        x_.resize(obs_dim_ + act_dim_, b);
        x_.topRows(obs_dim_) = obs;
        x_.bottomRows(act_dim_) = batch.batch.act;
        double l1 = 0, l2 = 0, qm = 0;
        auto critic_step = [&](CriticNet& q, nn::Adam<S>& opt, double& loss, double* q_mean) {
            q.zero_grad();
            const Matrix<S>& qv = q.forward(x_);
            const Matrix<S> diff = qv - y.transpose();
            loss = 0.5 * static_cast<double>(diff.squaredNorm()) * inv_b;
            if (q_mean) *q_mean = static_cast<double>(qv.mean());
            (void)q.backward(diff * static_cast<S>(inv_b));
            opt.step(q.parameters(), q.gradients());
        };
        lanes_.run_pair([&] { critic_step(q1_, q1_opt_, l1, &qm); }, [&] { critic_step(q2_, q2_opt_, l2, nullptr); });
        if (!std::isfinite(l1) || !std::isfinite(l2)) throw NumericError("Sac::update: non-finite critic loss");

        // actor: minimise mean(alpha log pi(a|s) - min_k Qk(s, a)), a reparameterised
        x_.bottomRows(act_dim_) = a_pi;
        Matrix<S> qa1, qa2;
        lanes_.run_pair([&] { qa1 = q1_.forward(x_); }, [&] { qa2 = q2_.forward(x_); });
        Matrix<S> dq1 = Matrix<S>::Zero(1, b), dq2 = Matrix<S>::Zero(1, b);
        double actor_loss = 0;
        for (Index j = 0; j < b; ++j) {
            const bool first = qa1(0, j) <= qa2(0, j);
            const double qmin = static_cast<double>(first ? qa1(0, j) : qa2(0, j));
            actor_loss += alpha_now * static_cast<double>(logp_pi(j)) - qmin;
            (first ? dq1 : dq2)(0, j) = static_cast<S>(-inv_b);
        }
        Matrix<S> dx1, dx2;
        lanes_.run_pair([&] { dx1 = q1_.backward(dq1); }, [&] { dx2 = q2_.backward(dq2); });
        q1_.zero_grad();  // the actor's pass must not leak into the critics
        q2_.zero_grad();
        const Matrix<S> da = dx1.bottomRows(act_dim_) + dx2.bottomRows(act_dim_);
        const RowVector<S> dlogp = RowVector<S>::Constant(b, static_cast<S>(alpha_now * inv_b));
        actor_.zero_grad();
        detail::network_backward(actor_, head_.backward(dlogp, da));
        actor_opt_.step(actor_.parameters(), actor_.gradients());

        ++gradient_steps_;
        if (gradient_steps_ % cfg_.target_update_interval == 0) {
            nn::soft_update(q1_target_.parameters(), std::span<const S>(q1_.parameters()), cfg_.tau);
            nn::soft_update(q2_target_.parameters(), std::span<const S>(q2_.parameters()), cfg_.tau);
        }
        st.critic_loss += l1 + l2;
        st.actor_loss += actor_loss * inv_b;
        st.entropy += -static_cast<double>(logp_pi.mean());
        st.q_mean += qm;
        ++st.gradient_steps;
    }

    SacConfig cfg_;
    Index obs_dim_, act_dim_;
    ActorNet actor_;
    CriticNet q1_, q2_, q1_target_, q2_target_;
    nn::TanhGaussian<S> head_;
    nn::Adam<S> actor_opt_, q1_opt_, q2_opt_, alpha_opt_;
    Vector<S> log_alpha_, log_alpha_grad_;
    double target_entropy_ = 0;
    ReplayBuffer<S> buffer_;
    ObservationNormalizer<S> normalizer_;
    Lanes lanes_;
    Index total_steps_ = 0;
    Index gradient_steps_ = 0;
    double update_credit_ = 0;
    Matrix<S> x_, x_next_;
};

static_assert(RLAlgorithm<Sac<float>>, "Sac must model mpirl::RLAlgorithm");

}  // namespace mpirl::rl
