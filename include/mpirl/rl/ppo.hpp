// mpirl/rl/ppo.hpp
// Proximal Policy Optimization with a clipped surrogate (Schulman et al. 2017),
// following "The 37 Implementation Details of PPO" (Huang et al. 2022) and SB3.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstdint>
#include <filesystem>
#include <numeric>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <type_traits>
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
#include "mpirl/nn/clip.hpp"
#include "mpirl/nn/gaussian.hpp"
#include "mpirl/nn/mlp.hpp"
#include "mpirl/rl/bc_options.hpp"
#include "mpirl/rl/checkpoint.hpp"
#include "mpirl/rl/common.hpp"
#include "mpirl/rl/gae.hpp"
#include "mpirl/rl/normalizer.hpp"
#include "mpirl/rl/parallel.hpp"
#include "mpirl/rl/ppo_loss.hpp"
#include "mpirl/rl/ppo_policy.hpp"
#include "mpirl/rl/rollout.hpp"
#include "mpirl/rl/vec_env.hpp"

namespace mpirl::rl {

/// How a Gaussian sample u becomes an action in [-1, 1].
enum class ActionMode {
    Clip,          ///< a = clip(u, -1, 1) (SB3's default for PPO); the log-prob is of u
    Squash,        ///< a = tanh(u); the log-prob is of u (the tanh Jacobian cancels in PPO's ratio)
    TanhGaussian,  ///< a = tanh(u); the log-prob is of a (tanh Jacobian included), the entropy that of a
                   ///< (reparameterised one-sample estimate), as robot-learning's and SAC's actors
};

/// Where the policy's log-std comes from.
enum class LogStdMode {
    StateIndependent,  ///< one learned vector shared by every state (the PPO paper's, SB3's)
    StateDependent,    ///< act_dim extra outputs h of the policy network,
                       ///< log sigma = log_std_min + (log_std_max - log_std_min) (tanh h + 1) / 2 (robot-learning's)
};

/// How advantages are standardised before the surrogate.
enum class AdvantageNorm {
    None,
    Minibatch,  ///< per minibatch (SB3, CleanRL)
    Rollout,    ///< once over the whole rollout (robot-learning, goal_prox_il)
};

/// Shape of the learning-rate schedule over PpoConfig::lr_anneal_steps.
enum class LrSchedule {
    Linear,       ///< decays linearly to 0
    StepHalving,  ///< halved every lr_step_fraction of the horizon (robot-learning: every fifth)
};

/// PPO hyperparameters. Defaults follow SB3 / CleanRL for continuous control,
/// except the minibatch (128, the paper's) and the bounded mean (see docs/rl.md).
struct PpoConfig {
    // networks (used when the agent builds its own Mlp networks)
    std::vector<Index> hidden = {256, 256};           ///< hidden widths of the policy and value MLPs
    nn::Activation activation = nn::Activation::Relu;  ///< hidden activation of both MLPs
    double policy_head_gain = 0.01;  ///< orthogonal-init gain of the policy's output layer (hidden layers: sqrt 2)
    double value_head_gain = 1.0;    ///< orthogonal-init gain of the value's output layer

    // optimisation
    double learning_rate = 3e-4;  ///< Adam step size for policy, log-std and value
    double adam_eps = 1e-5;       ///< Adam epsilon (PyTorch's 1e-8 is too small for PPO)
    Index lr_anneal_steps = 0;    ///< > 0: lr follows lr_schedule over this many env steps; 0: constant
    LrSchedule lr_schedule = LrSchedule::Linear;  ///< shape of the schedule (with lr_anneal_steps > 0)
    double lr_step_fraction = 0.2;  ///< StepHalving: the lr halves every this fraction of lr_anneal_steps
    /// > 0: the actor's step size adapts per minibatch to keep approx_kl near
    /// this (divided by 1.5 above 2x, multiplied by 1.5 below 1/2x, as rsl_rl
    /// and rl_games do), within [adaptive_lr_min, adaptive_lr_max]; the critic keeps the schedule. 0: off
    double adaptive_kl = 0.0;
    double adaptive_lr_min = 1e-7;
    double adaptive_lr_max = 1e-2;
    /// > 0: the actor's step size the adaptive-KL rule starts from (ours; 0:
    /// learning_rate). A small start lets the rule climb to the step the
    /// task allows instead of overshooting on the first update.
    double adaptive_lr_start = 0.0;
    Index epochs = 10;            ///< passes over each rollout
    Index minibatch_size = 128;   ///< samples per gradient step; the last minibatch of an epoch may be smaller
    double max_grad_norm = 0.5;   ///< global L2 clip over policy, log-std and value gradients; <= 0: off
    double target_kl = 0.0;       ///< > 0: stop the epochs once a minibatch's approx_kl exceeds 1.5 * target_kl

    // objective
    double gamma = 0.99;             ///< discount per step
    double gae_lambda = 0.95;        ///< GAE lambda
    double clip_range = 0.2;         ///< surrogate clip epsilon
    double clip_range_value = 0.0;   ///< > 0: clip value predictions to V_old +- this (value units); 0: off
    double ent_coef = 0.0;           ///< entropy bonus coefficient
    double vf_coef = 0.5;            ///< value-loss coefficient
    AdvantageNorm advantage_norm = AdvantageNorm::Minibatch;  ///< standardise advantages per minibatch, per rollout, or not
    bool bootstrap_truncation = true;  ///< bootstrap the value at time-limit truncations; false: treat them as terminal
    bool normalize_reward = false;   ///< divide rewards by the running std of the discounted return (SB3's VecNormalize)
    double reward_clip = 10.0;       ///< scaled rewards are clipped to +- this when normalize_reward is on

    // policy
    ActionMode action_mode = ActionMode::Clip;
    bool bounded_mean = true;   ///< Clip mode: mean = tanh(net output), so the mean stays inside [-1, 1]
    double init_log_std = 0.0;  ///< initial log standard deviation (natural log; 0: sigma = 1); StateDependent
                                ///< with the default networks: the bias of the log-std outputs is set to give it
    LogStdMode log_std_mode = LogStdMode::StateIndependent;
    double log_std_min = -10.0;  ///< StateDependent: the bounds of log sigma (robot-learning's -10 and 2)
    double log_std_max = 2.0;
    /// > 0: sigma annealing (ours). The sigma the policy samples with (and
    /// that its log-probabilities, entropy and KL use) is the network's sigma
    /// times a factor that falls log-linearly from 1 to sigma_final_scale
    /// over this many environment steps, then stays there. The factor of a
    /// rollout is fixed by the steps before it, so the surrogate's ratio
    /// compares like with like. It makes the policy PPO trains converge to
    /// the deterministic one that is evaluated. 0: off
    Index sigma_anneal_steps = 0;
    double sigma_final_scale = 0.1;  ///< the factor at the end of sigma_anneal_steps (> 0)

    // demonstration-regularised fine-tuning (ours; off by default). The
    // demonstrations come from set_demonstrations (the IRL methods pass the
    // target demos after BC); the reference policy is the actor at the first
    // update (or as set by set_reference_policy).
    double bc_coef = 0.0;        ///< weight of the BC loss (MSE of the deterministic action on demos), DAPG-style
    double bc_coef_decay = 1.0;  ///< the BC weight is multiplied by this after every update
    Index bc_batch_size = 128;   ///< demo pairs per minibatch for the BC term (drawn with replacement)
    double ref_kl_coef = 0.0;    ///< weight of KL(pi || pi_ref) on the minibatch's states
    double ref_kl_decay = 1.0;   ///< the KL weight is multiplied by this after every update
    Index critic_warmup_updates = 0;  ///< the first this many update() calls train the critic only
    /// > 0: an averaged actor for the deterministic action (ours; off by
    /// default). After every update that trains the actor, a Polyak average
    /// of its weights moves as avg <- d * avg + (1 - d) * theta, starting from
    /// the weights before the first such update (the BC start for the IRL
    /// methods); act_deterministic, and so every evaluation of the mean
    /// action, reads the average. Sampling, log-probabilities and training
    /// read the current weights. d in [0, 1); 0: off (the current weights)
    double deterministic_average = 0.0;

    NormalizerOptions normalizer;  ///< observation normaliser (clip 10, on by default)
    int threads = 1;  ///< 1 or 2: with 2, policy and value nets are updated on two threads (same result)
};

/// The configuration the PPO-based IRL methods (and the Oracle) fine-tune
/// their behaviour-cloned actor with (ours; docs/algorithms.md and
/// docs/results.md give the study behind it). PpoConfig{} keeps SB3's
/// defaults for RL from scratch; this preset departs from them where
/// fine-tuning a BC start needs it: a state-dependent sigma in
/// robot-learning's bounded form starting at 0.2, a tanh-squashed Gaussian, the actor's
/// step size adapted to keep the approximate KL near 0.01 per update,
/// advantages standardised over the rollout, 5 epochs, no gradient clip,
/// entropy 1e-4, time limits treated as terminal.
inline PpoConfig fine_tuning_ppo_config() {
    PpoConfig c;
    c.log_std_mode = LogStdMode::StateDependent;
    c.action_mode = ActionMode::TanhGaussian;
    c.init_log_std = -1.6;
    c.adaptive_kl = 0.01;
    c.advantage_norm = AdvantageNorm::Rollout;
    c.epochs = 5;
    c.max_grad_norm = 0.0;
    c.ent_coef = 1e-4;
    c.bootstrap_truncation = false;
    return c;
}

/// The fine-tuning preset with wide exploration, anchored by the demos
/// (ours; docs/results.md, seventh and eighth blocks of the fine-tuning
/// study): sigma 1 at the start instead of 0.2, a fixed actor step instead
/// of the adaptive-KL rule, an update's epochs stopped once a minibatch's
/// approximate KL passes 1.5 x 0.1 (a brake on the rare update that moves
/// the policy far, not a trust region), the BC term on the target demos
/// at weight 0.7, and an entropy coefficient of 3e-3 instead of 1e-4
/// (thirteenth block: it keeps the mean actions small enough to turn, so
/// the deterministic policy follows the stochastic one on the main job).
/// The runner's and maze2d_mpirl's default on Maze2D, where
/// a ball that stalls against a wall needs the wide noise to learn from;
/// on Block Stacking sigma 1 is far too wide for the grasp, and on the
/// tabletop suite it helps the Oracle but not the learned rewards.
inline PpoConfig exploring_fine_tuning_ppo_config() {
    PpoConfig c = fine_tuning_ppo_config();
    c.init_log_std = 0.0;
    c.adaptive_kl = 0.0;
    c.target_kl = 0.1;
    c.bc_coef = 0.7;
    c.ent_coef = 3e-3;
    return c;
}

/// The configuration an IRL method gives a PPO agent when the user gives
/// none (irl::default_agent_config finds it by argument-dependent lookup):
/// the fine-tuning preset.
inline PpoConfig fine_tuning_default(std::type_identity<PpoConfig>) { return fine_tuning_ppo_config(); }

/// Diagnostics of one update(), averaged over the minibatches processed.
struct PpoStats {
    double policy_loss = 0;         ///< clipped surrogate
    double value_loss = 0;          ///< mean squared value error (clipped form if enabled)
    double entropy = 0;             ///< entropy of the Gaussian over u
    double approx_kl = 0;           ///< mean((r - 1) - log r)
    double clip_fraction = 0;       ///< share of samples with |r - 1| > clip_range
    double explained_variance = 0;  ///< of the rollout's values against its returns, before the update
    double grad_norm = 0;           ///< global gradient norm before clipping
    double learning_rate = 0;       ///< the step size used
    double log_std_mean = 0;        ///< mean log-std after the update (StateDependent: over the rollout's states)
    double bc_loss = 0;             ///< the BC term's MSE on demo pairs (bc_coef > 0)
    double ref_kl = 0;              ///< KL(pi || pi_ref) on the minibatch states (ref_kl_coef > 0)
    double bc_weight = 0;           ///< the BC weight used
    double ref_kl_weight = 0;       ///< the KL weight used
    double actor_learning_rate = 0; ///< the actor's step size at the end of the update (0 while the critic warms up)
    double actor_lr_peak = 0;       ///< the largest step size the actor took in the update (adaptive_kl moves it)
    bool actor_updated = false;     ///< false during critic_warmup_updates
    Index epochs = 0;               ///< epochs run (fewer than configured after a KL early stop)
    Index minibatches = 0;          ///< gradient steps taken
    bool early_stopped = false;
};

/// PPO agent: a Gaussian policy (mean from PolicyNet, state-independent
/// log-std), a value network, their Adam optimisers and the observation
/// normaliser. Owns all of them by value; environments and reward models
/// are passed in per call.
///
/// The training loop may be driven piecewise (what IRL methods do):
///   auto rollout = ppo.collect(vec_env, 2048, rng);   // acts, stores raw and normalised obs
///   label_rollout(rollout, reward_model, rng);        // any RewardModel
///   PpoStats st = ppo.update(rollout, rng);
/// or in one call: ppo.learn(vec_env, {steps, 2048}, reward_model, rng, callback).
///
/// @tparam S         float or double
/// @tparam PolicyNet obs_dim -> act_dim network (the pre-bounding mean); models Network
/// @tparam ValueNet  obs_dim -> 1 network; models Network
template <class S = float, class PolicyNet = nn::Mlp<S>, class ValueNet = nn::Mlp<S>>
    requires Network<PolicyNet> && Network<ValueNet> && std::same_as<typename PolicyNet::Scalar, S> &&
             std::same_as<typename ValueNet::Scalar, S>
class Ppo {
public:
    using Scalar = S;
    using config_type = PpoConfig;
    using policy_net_type = PolicyNet;
    using value_net_type = ValueNet;

    static constexpr std::string_view kFileMagic = "MPIRLPPO";
    static constexpr std::uint32_t kFileVersion = 1;

    /// Builds the default networks: MLPs with cfg.hidden widths, orthogonal
    /// init (gain sqrt 2 hidden, cfg.policy_head_gain / cfg.value_head_gain
    /// at the outputs), zero biases.
    Ppo(Index obs_dim, Index act_dim, PpoConfig cfg, Rng& rng)
        requires std::same_as<PolicyNet, nn::Mlp<S>> && std::same_as<ValueNet, nn::Mlp<S>>
        : Ppo(obs_dim, act_dim,
              // a braced list fixes the order the two networks draw from rng
              DefaultNets{make_policy_mlp(obs_dim, act_dim, cfg, rng),
                          make_mlp(obs_dim, 1, cfg, cfg.value_head_gain, rng)},
              cfg) {}

    /// Uses the given networks as they are (initialise them yourself).
    Ppo(Index obs_dim, Index act_dim, PolicyNet policy, ValueNet value, PpoConfig cfg)
        : cfg_(std::move(cfg)),
          obs_dim_(obs_dim),
          act_dim_(act_dim),
          policy_(std::move(policy)),
          value_(std::move(value)),
          head_(act_dim, cfg_.init_log_std),
          policy_opt_(adam_options()),
          head_opt_(adam_options()),
          value_opt_(adam_options()),
          normalizer_(obs_dim, cfg_.normalizer),
          lanes_(cfg_.threads),
          demo_obs_(obs_dim, 0),
          demo_act_(act_dim, 0) {
        validate();
        if (cfg_.adaptive_kl > 0 && cfg_.adaptive_lr_start > 0) actor_lr_scale_ = cfg_.adaptive_lr_start / cfg_.learning_rate;
        if (policy_.in_dim() != obs_dim || policy_.out_dim() != policy_out_dim(act_dim, cfg_))
            throw ShapeError("Ppo: policy network must map obs_dim -> " +
                             std::string(state_dependent() ? "2 * act_dim" : "act_dim") + " (" +
                             std::to_string(obs_dim) + " -> " + std::to_string(policy_out_dim(act_dim, cfg_)) +
                             "), got " + std::to_string(policy_.in_dim()) + " -> " + std::to_string(policy_.out_dim()));
        if (value_.in_dim() != obs_dim || value_.out_dim() != 1)
            throw ShapeError("Ppo: value network must map obs_dim -> 1, got " + std::to_string(value_.in_dim()) +
                             " -> " + std::to_string(value_.out_dim()));
    }

    // ---- access ----
    Index obs_dim() const { return obs_dim_; }
    Index act_dim() const { return act_dim_; }
    const PpoConfig& config() const { return cfg_; }
    /// Environment steps collected so far.
    Index total_steps() const { return total_steps_; }
    /// update() calls so far.
    Index updates() const { return updates_; }
    PolicyNet& policy_net() { return policy_; }
    const PolicyNet& policy_net() const { return policy_; }
    ValueNet& value_net() { return value_; }
    const ValueNet& value_net() const { return value_; }
    /// The state-independent log-std (unused with LogStdMode::StateDependent).
    nn::DiagGaussian<S>& head() { return head_; }
    const nn::DiagGaussian<S>& head() const { return head_; }
    /// Rows the policy network outputs: act_dim, or 2 * act_dim (mean, then
    /// log-std pre-activations) with LogStdMode::StateDependent.
    static Index policy_out_dim(Index act_dim, const PpoConfig& c) {
        return c.log_std_mode == LogStdMode::StateDependent ? 2 * act_dim : act_dim;
    }
    /// Mean and log-std of the Gaussian over u for raw observations (obs_dim x n each column),
    /// the log-std including sigma annealing's current factor.
    std::pair<Matrix<S>, Matrix<S>> distribution(const Matrix<S>& obs) {
        log_std_offset_ = anneal_log_offset(total_steps_);
        Matrix<S> mean, log_std;
        distribution_of(normalizer_.normalize(checked_obs(obs, "Ppo::distribution")), mean, log_std);
        return {std::move(mean), std::move(log_std)};
    }

    /// Demonstrations for the BC term of the loss (bc_coef > 0): raw
    /// observations and actions (clipped to [-1, 1]), one pair per column.
    void set_demonstrations(const Matrix<S>& obs, const Matrix<S>& act) {
        check_shape(obs, obs_dim_, -1, "Ppo::set_demonstrations: observations");
        check_shape(act, act_dim_, obs.cols(), "Ppo::set_demonstrations: actions (one per observation)");
        check_finite(obs, "Ppo::set_demonstrations: observations");
        check_finite(act, "Ppo::set_demonstrations: actions");
        demo_obs_ = obs;
        demo_act_ = act.cwiseMax(S(-1)).cwiseMin(S(1));
    }
    Index num_demonstrations() const { return demo_obs_.cols(); }
    /// Freezes a copy of the current actor as the reference of the KL term
    /// (ref_kl_coef > 0); update() does it itself at its first call if no
    /// reference was set.
    void set_reference_policy() {
        if constexpr (std::copy_constructible<PolicyNet>) {
            ref_policy_.emplace(policy_);
            ref_log_std_ = Vector<S>(head_.log_std());
            has_ref_ = true;
        } else {
            throw StateError("Ppo::set_reference_policy: the KL term needs a copyable policy network type");
        }
    }
    bool has_reference_policy() const { return has_ref_; }
    /// The weights of the BC and KL terms at the next update.
    double bc_weight() const { return cfg_.bc_coef * std::pow(cfg_.bc_coef_decay, static_cast<double>(reg_updates_)); }
    double ref_kl_weight() const {
        return cfg_.ref_kl_coef * std::pow(cfg_.ref_kl_decay, static_cast<double>(reg_updates_));
    }
    /// The actor's current step-size multiplier of the adaptive-KL rule (1 when off).
    double adaptive_lr_scale() const { return actor_lr_scale_; }
    /// The observation normaliser: freeze() it for evaluation, force_update()
    /// it from demonstrations.
    ObservationNormalizer<S>& normalizer() { return normalizer_; }
    const ObservationNormalizer<S>& normalizer() const { return normalizer_; }
    void set_threads(int threads) {
        lanes_.set_threads(threads);
        cfg_.threads = threads;
    }

    // ---- acting (the normaliser is read, never updated) ----

    /// Stochastic actions in [-1, 1] for raw observations (obs_dim x n).
    Matrix<S> act(const Matrix<S>& obs, Rng& rng) {
        log_std_offset_ = anneal_log_offset(total_steps_);
        Matrix<S> mean, log_std, u;
        distribution_of(normalizer_.normalize(checked_obs(obs, "Ppo::act")), mean, log_std);
        sample_u(mean, log_std, rng, u);
        return to_env(u);
    }

    /// The deterministic action: the mean, bounded as the acting path bounds
    /// it; with deterministic_average > 0, the mean of the averaged actor once
    /// an update has trained the actor.
    Matrix<S> act_deterministic(const Matrix<S>& obs) {
        Matrix<S> mean, log_std;
        const Matrix<S> x = normalizer_.normalize(checked_obs(obs, "Ppo::act_deterministic"));
        if (avg_policy_)
            split_output(avg_policy_->forward(x), mean, log_std);
        else
            distribution_of(x, mean, log_std);
        return to_env(mean);
    }
    /// True once the averaged actor (deterministic_average > 0) exists.
    bool has_averaged_actor() const { return avg_policy_.has_value(); }

    /// log pi(a | s) of executed actions (env action space, act_dim x n, one
    /// per column of obs) under the current policy, as a row (1 x n).
    /// ActionMode::Clip: the Gaussian density of u = a (an action the clip
    /// bounded counts as drawn at the bound). Squash and TanhGaussian: the
    /// density of a = tanh(u), u = atanh(a), the tanh Jacobian included
    /// (actions clamped to |a| <= 1 - 1e-6 first, so +-1 stays finite).
    RowVector<S> log_prob(const Matrix<S>& obs, const Matrix<S>& act) {
        checked_obs(obs, "Ppo::log_prob");
        check_shape(act, act_dim_, obs.cols(), "Ppo::log_prob actions (one per observation)");
        check_finite(act, "Ppo::log_prob actions");
        log_std_offset_ = anneal_log_offset(total_steps_);
        Matrix<S> mean, log_std;
        distribution_of(normalizer_.normalize(obs), mean, log_std);
        RowVector<S> out;
        if (cfg_.action_mode == ActionMode::Clip) {
            log_prob_of(mean, log_std, act, out);
            return out;
        }
        const S lim = S(1) - static_cast<S>(1e-6);
        const Matrix<S> u = act.unaryExpr([lim](S a) { return std::atanh(std::clamp(a, -lim, lim)); });
        log_prob_of(mean, log_std, u, out);
        out -= tanh_log_det<S>(u);
        return out;
    }

    /// V(s) for raw observations (obs_dim x n), as a row (1 x n).
    Matrix<S> value(const Matrix<S>& obs) {
        return value_.forward(normalizer_.normalize(checked_obs(obs, "Ppo::value")));
    }

    // ---- training ----

    /// Runs the policy for ceil(n_steps / N) steps in each of the N
    /// environments (resetting them first if they were never reset),
    /// updating the normaliser with every observation acted on (unless
    /// frozen), and stores everything update() needs. Rewards are left for
    /// label(). Whole episodes that finished are moved into the rollout.
    template <class Env>
        requires std::same_as<typename Env::Scalar, S>  // the environment's Scalar must be the agent's
    void collect(VecEnv<Env>& vec, Index n_steps, Rng& rng, Rollout<S>& out) {
        if (vec.obs_dim() != obs_dim_ || vec.act_dim() != act_dim_)
            throw ShapeError("Ppo::collect: environment has obs_dim " + std::to_string(vec.obs_dim()) + ", act_dim " +
                             std::to_string(vec.act_dim()) + "; the agent expects " + std::to_string(obs_dim_) +
                             ", " + std::to_string(act_dim_));
        if (n_steps < 1) throw InvalidArgument("Ppo::collect: n_steps must be >= 1");
        if (!vec.started()) vec.reset(rng);
        const Index n = vec.num_envs();
        const Index steps = (n_steps + n - 1) / n;
        out.allocate(obs_dim_, act_dim_, n, steps);
        log_std_offset_ = anneal_log_offset(total_steps_);
        out.log_std_offset = log_std_offset_;
        std::vector<Matrix<S>> trunc_obs;
        Matrix<S> u, env_act, mean, log_std;
        RowVector<S> logp;
        for (Index t = 0; t < steps; ++t) {
            const Index c0 = t * n;
            const Matrix<S>& raw = vec.observations();
            normalizer_.update(raw);
            out.obs.middleCols(c0, n) = raw;
            out.policy_obs.middleCols(c0, n) = normalizer_.normalize(raw);
            distribution_of(out.policy_obs.middleCols(c0, n), mean, log_std);
            out.values.segment(c0, n) = value_.forward(out.policy_obs.middleCols(c0, n)).row(0).transpose();
            sample_u(mean, log_std, rng, u);
            log_prob_of(mean, log_std, u, logp);
            if (cfg_.action_mode == ActionMode::TanhGaussian) logp -= tanh_log_det<S>(u);
            env_act = to_env(u);
            out.actions.middleCols(c0, n) = u;
            out.env_actions.middleCols(c0, n) = env_act;
            out.log_probs.segment(c0, n) = logp.transpose();
            const VecStep<S>& s = vec.step(env_act);
            out.next_obs.middleCols(c0, n) = s.final_obs;
            out.env_rewards.segment(c0, n) = s.reward;
            for (Index e = 0; e < n; ++e) {
                const auto k = static_cast<std::size_t>(c0 + e), ke = static_cast<std::size_t>(e);
                out.terminated[k] = s.terminated[ke];
                out.truncated[k] = s.truncated[ke];
                out.success[k] = s.success[ke];
                if (s.truncated[ke] && !s.terminated[ke]) {
                    out.truncated_index.push_back(c0 + e);
                    trunc_obs.push_back(normalizer_.normalize(s.final_obs.col(e)));
                }
            }
        }
        out.truncated_policy_obs.resize(obs_dim_, static_cast<Index>(trunc_obs.size()));
        for (std::size_t k = 0; k < trunc_obs.size(); ++k) out.truncated_policy_obs.col(static_cast<Index>(k)) = trunc_obs[k];
        out.last_policy_obs = normalizer_.normalize(vec.observations());
        refresh_bootstrap(out);
        out.episodes = vec.take_episodes();
        out.episode_stats = vec.take_episode_stats();
        total_steps_ += n * steps;
    }

    template <class Env>
        requires std::same_as<typename Env::Scalar, S>
    Rollout<S> collect(VecEnv<Env>& vec, Index n_steps, Rng& rng) {
        Rollout<S> r;
        collect(vec, n_steps, rng, r);
        return r;
    }

    /// Labels the rollout with a reward model (see label_rollout).
    template <class Model>
        requires RewardModel<Model, S>
    void label(Rollout<S>& rollout, Model& model, Rng& rng) const {
        label_rollout(rollout, model, rng);
    }

    /// label then update: what every online algorithm does with the rollout
    /// it just collected (see OnlineAlgorithm in rl/algorithm.hpp).
    template <class Model>
        requires RewardModel<Model, S>
    PpoStats train(Rollout<S>& rollout, Model& model, Rng& rng) {
        label_rollout(rollout, model, rng);
        return update(rollout, rng);
    }

    /// One PPO update on a labelled rollout: GAE, then cfg.epochs passes of
    /// shuffled minibatches (the Rng shuffles, and draws the BC term's demo
    /// pairs when bc_coef > 0). During the first critic_warmup_updates calls
    /// only the critic learns.
    PpoStats update(const Rollout<S>& rollout, Rng& rng) {
        check_rollout(rollout, "Ppo::update");
        log_std_offset_ = rollout.log_std_offset;  // the sigma the rollout was drawn with
        GaeResult<S> gae = advantages(rollout, true);
        if (cfg_.advantage_norm == AdvantageNorm::Rollout) normalize_advantages(gae.advantages);
        PpoStats st;
        st.explained_variance = explained_variance(rollout.values, gae.returns);
        st.learning_rate = current_lr(rollout.size());
        const bool train_actor = updates_ >= cfg_.critic_warmup_updates;
        const double bc_w = train_actor && num_demonstrations() > 0 ? bc_weight() : 0.0;
        if (cfg_.bc_coef > 0 && num_demonstrations() == 0)
            throw StateError("Ppo::update: bc_coef > 0 but no demonstrations were given (set_demonstrations)");
        const double kl_w = train_actor ? ref_kl_weight() : 0.0;
        if (kl_w > 0) {
            if (!has_ref_) set_reference_policy();
            reference_distribution(rollout.policy_obs);
        }
        value_opt_.set_lr(st.learning_rate);
        set_actor_lr(st.learning_rate);
        if (train_actor && cfg_.deterministic_average > 0 && !avg_policy_) start_average();

        const Index n = rollout.size();
        std::vector<Index> idx(static_cast<std::size_t>(n));
        std::iota(idx.begin(), idx.end(), Index{0});
        double pl = 0, vl = 0, kl = 0, cf = 0, gn = 0, ent = 0, bcl = 0, rkl = 0;
        for (Index epoch = 0; epoch < cfg_.epochs && !st.early_stopped; ++epoch) {
            rng.shuffle(std::span<Index>(idx));
            for (Index start = 0; start < n; start += cfg_.minibatch_size) {
                const Index b = std::min(cfg_.minibatch_size, n - start);
                const auto cols = std::span<const Index>(idx).subspan(static_cast<std::size_t>(start),
                                                                      static_cast<std::size_t>(b));
                gather(rollout, gae, cols);
                if (kl_w > 0) gather_reference(cols);
                if (cfg_.advantage_norm == AdvantageNorm::Minibatch) normalize_advantages(mb_adv_);
                policy_.zero_grad();
                head_.zero_grad();
                value_.zero_grad();
                if (train_actor) {
                    if (bc_w > 0) draw_demo_batch(rng);
                    lanes_.run_pair([&] { policy_step(bc_w, kl_w); }, [&] { value_step(); });
                    if (cfg_.target_kl > 0 && surrogate_.approx_kl > 1.5 * cfg_.target_kl) {
                        st.early_stopped = true;  // SB3: this minibatch's step is not taken
                        // the adaptive rule must see the KL that stopped the update; otherwise
                        // it only ever reads the KL before the step that caused it, climbs,
                        // and the first step of every update is taken at its largest size
                        if (cfg_.adaptive_kl > 0) adapt_actor_lr(st.learning_rate);
                        break;
                    }
                } else {
                    value_step();
                }
                const double norm = clip_gradients();
                if (train_actor) {
                    st.actor_lr_peak = std::max(st.actor_lr_peak, st.learning_rate * actor_lr_scale_);
                    lanes_.run_pair(
                        [&] {
                            policy_opt_.step(policy_.parameters(), policy_.gradients());
                            if (!state_dependent()) head_opt_.step(head_.parameters(), head_.gradients());
                        },
                        [&] { value_opt_.step(value_.parameters(), value_.gradients()); });
                } else {
                    value_opt_.step(value_.parameters(), value_.gradients());
                }
                if (train_actor && cfg_.adaptive_kl > 0) adapt_actor_lr(st.learning_rate);
                if (train_actor) {
                    pl += surrogate_.loss;
                    kl += surrogate_.approx_kl;
                    cf += surrogate_.clip_fraction;
                    ent += mb_entropy_;
                    bcl += mb_bc_loss_;
                    rkl += mb_ref_kl_;
                }
                vl += value_loss_.loss;
                gn += norm;
                ++st.minibatches;
            }
            ++st.epochs;
        }
        const double m = st.minibatches > 0 ? static_cast<double>(st.minibatches) : 1.0;
        st.policy_loss = pl / m;
        st.value_loss = vl / m;
        st.approx_kl = kl / m;
        st.clip_fraction = cf / m;
        st.grad_norm = gn / m;
        st.bc_loss = bcl / m;
        st.ref_kl = rkl / m;
        st.bc_weight = bc_w;
        st.ref_kl_weight = kl_w;
        st.actor_learning_rate = train_actor ? st.learning_rate * actor_lr_scale_ : 0.0;
        st.actor_updated = train_actor;
        if (generic_policy_path()) {
            st.entropy = ent / m;
            Matrix<S> mean, log_std;
            distribution_of(rollout.policy_obs, mean, log_std);
            st.log_std_mean = static_cast<double>(log_std.mean());
        } else {
            st.entropy = static_cast<double>(head_.entropy());
            st.log_std_mean = static_cast<double>(head_.log_std().mean());
        }
        if (train_actor && avg_policy_)
            nn::soft_update(avg_policy_->parameters(), std::span<const S>(policy_.parameters()),
                            1.0 - cfg_.deterministic_average);
        if (train_actor) ++reg_updates_;
        ++updates_;
        return st;
    }

    /// The total loss of one minibatch at the current parameters:
    ///   surrogate - ent_coef * H + vf_coef * value loss
    ///   + ref_kl_weight() * KL(pi || pi_ref)   (if a reference policy is set)
    ///   + bc_weight() * BC MSE over all demonstrations   (if any are set)
    /// with its gradients left in the networks' and head's gradient buffers
    /// (zeroed first, not applied, not clipped). Advantages are used as
    /// given. For tests and diagnostics; update() runs the same code.
    double minibatch_loss(const Matrix<S>& policy_obs, const Matrix<S>& u, const Vector<S>& old_log_prob,
                          const Vector<S>& advantages, const Vector<S>& returns, const Vector<S>& old_values) {
        const Index b = policy_obs.cols();
        check_shape(policy_obs, obs_dim_, b, "Ppo::minibatch_loss: observations");
        check_shape(u, act_dim_, b, "Ppo::minibatch_loss: actions");
        mb_obs_ = policy_obs;
        mb_u_ = u;
        mb_logp_ = old_log_prob;
        mb_adv_ = advantages;
        mb_ret_ = returns;
        mb_v_ = old_values;
        const double kl_w = has_ref_ ? ref_kl_weight() : 0.0;
        const double bc_w = num_demonstrations() > 0 ? bc_weight() : 0.0;
        if (kl_w > 0) {
            reference_distribution(policy_obs);
            mb_ref_mean_ = ref_mean_all_;
            mb_ref_ls_ = ref_ls_all_;
        }
        if (bc_w > 0) {
            mb_demo_obs_ = normalizer_.normalize(demo_obs_);
            mb_demo_act_ = demo_act_;
        }
        policy_.zero_grad();
        head_.zero_grad();
        value_.zero_grad();
        lanes_.run_pair([&] { policy_step(bc_w, kl_w); }, [&] { value_step(); });
        const double entropy = state_dependent() || cfg_.action_mode == ActionMode::TanhGaussian
                                   ? mb_entropy_
                                   : static_cast<double>(head_.entropy());
        return surrogate_.loss - cfg_.ent_coef * entropy + cfg_.vf_coef * value_loss_.loss + kl_w * mb_ref_kl_ +
               bc_w * mb_bc_loss_;
    }

    /// collect -> label -> update until `steps.total` more environment steps
    /// have been taken, `steps.rollout` per update. After each update,
    /// callback(ppo, rollout, stats) runs; a callback returning true stops
    /// training. learn(vec, n, ...) is learn(vec, LearnSteps{n}, ...).
    template <class Env, class Model, class Callback = detail::NoCallback>
        requires RewardModel<Model, S>
    void learn(VecEnv<Env>& vec, LearnSteps steps, Model& model, Rng& rng, Callback&& callback = {}) {
        steps.validate();
        Index done = 0;
        Rollout<S> rollout;
        while (done < steps.total) {
            collect(vec, steps.rollout, rng, rollout);
            label_rollout(rollout, model, rng);
            const PpoStats st = update(rollout, rng);
            done += rollout.size();
            if (detail::invoke_callback(callback, *this, rollout, st)) break;
        }
    }

    /// Behaviour cloning of the deterministic action (the bounded mean) on
    /// demonstrations: MSE between act_deterministic(s) and the demo action
    /// (clipped to [-1, 1]), with a fresh Adam. The log-std and the value
    /// net are left alone, so exploration does not collapse before PPO
    /// fine-tuning; with a state-dependent log-std its outputs are held at
    /// the value init_log_std gives (an MSE of the same weight on the demo
    /// states), since the features BC reshapes would otherwise move sigma
    /// anywhere in its bounds. Returns the last epoch's mean loss of the actions.
    double bc_pretrain(const Matrix<S>& obs, const Matrix<S>& act, const BcOptions& opt, Rng& rng) {
        check_shape(obs, obs_dim_, -1, "Ppo::bc_pretrain: observations");
        check_shape(act, act_dim_, obs.cols(), "Ppo::bc_pretrain: actions (one per observation)");
        check_finite(obs, "Ppo::bc_pretrain: observations");
        check_finite(act, "Ppo::bc_pretrain: actions");
        if (obs.cols() == 0) throw InvalidArgument("Ppo::bc_pretrain: no demonstrations");
        if (opt.epochs < 1 || opt.minibatch_size < 1) throw InvalidArgument("BcOptions: epochs and minibatch_size must be >= 1");
        if (opt.update_normalizer) normalizer_.update(obs);
        const Matrix<S> x = normalizer_.normalize(obs);
        const Matrix<S> target = act.cwiseMax(S(-1)).cwiseMin(S(1));
        nn::AdamOptions ao;
        ao.lr = opt.learning_rate;
        nn::Adam<S> adam(ao);
        const Index n = obs.cols();
        std::vector<Index> idx(static_cast<std::size_t>(n));
        std::iota(idx.begin(), idx.end(), Index{0});
        Matrix<S> xb, tb, d;
        const double h0 = cfg_.init_log_std > cfg_.log_std_min && cfg_.init_log_std < cfg_.log_std_max
                              ? log_std_form().inverse(cfg_.init_log_std)
                              : 0.0;
        double epoch_loss = 0;
        for (Index epoch = 0; epoch < opt.epochs; ++epoch) {
            rng.shuffle(std::span<Index>(idx));
            epoch_loss = 0;
            Index batches = 0;
            for (Index start = 0; start < n; start += opt.minibatch_size) {
                const Index b = std::min(opt.minibatch_size, n - start);
                xb.resize(obs_dim_, b);
                tb.resize(act_dim_, b);
                for (Index j = 0; j < b; ++j) {
                    const Index c = idx[static_cast<std::size_t>(start + j)];
                    xb.col(j) = x.col(c);
                    tb.col(j) = target.col(c);
                }
                policy_.zero_grad();
                const Matrix<S>& z = policy_.forward(xb);
                const bool squashed = cfg_.action_mode != ActionMode::Clip || cfg_.bounded_mean;
                const Matrix<S> pred = squashed ? Matrix<S>(z.topRows(act_dim_).array().tanh().matrix())
                                                : Matrix<S>(z.topRows(act_dim_));
                const Matrix<S> diff = pred - tb;
                epoch_loss += static_cast<double>(diff.squaredNorm()) / static_cast<double>(diff.size());
                d.setZero(z.rows(), b);
                d.topRows(act_dim_) = diff * (S(2) / static_cast<S>(diff.size()));
                if (squashed) d.topRows(act_dim_).array() *= S(1) - pred.array().square();
                if (state_dependent()) {
                    // hold the log-std outputs where they started, or the
                    // features BC reshapes would move sigma arbitrarily
                    d.bottomRows(act_dim_) = (z.bottomRows(act_dim_).array() - static_cast<S>(h0)).matrix() *
                                             (S(2) / static_cast<S>(diff.size()));
                }
                detail::network_backward(policy_, d);
                adam.step(policy_.parameters(), policy_.gradients());
                ++batches;
            }
            epoch_loss /= static_cast<double>(batches);
        }
        return epoch_loss;
    }

    /// Fits the value network alone to the rollout's lambda-returns (from
    /// its stored values) for `epochs` passes, then recomputes the rollout's
    /// stored values with the fitted network, so the first policy update
    /// does not start from an untrained critic. Returns the last epoch's loss.
    double warmup_value(Rollout<S>& rollout, Index epochs, Rng& rng) {
        check_rollout(rollout, "Ppo::warmup_value");
        if (epochs < 1) throw InvalidArgument("Ppo::warmup_value: epochs must be >= 1");
        const GaeResult<S> gae = advantages(rollout, false);
        const Index n = rollout.size();
        std::vector<Index> idx(static_cast<std::size_t>(n));
        std::iota(idx.begin(), idx.end(), Index{0});
        double epoch_loss = 0;
        for (Index epoch = 0; epoch < epochs; ++epoch) {
            rng.shuffle(std::span<Index>(idx));
            epoch_loss = 0;
            Index batches = 0;
            for (Index start = 0; start < n; start += cfg_.minibatch_size) {
                const Index b = std::min(cfg_.minibatch_size, n - start);
                gather(rollout, gae, std::span<const Index>(idx).subspan(static_cast<std::size_t>(start),
                                                                        static_cast<std::size_t>(b)));
                value_.zero_grad();
                value_step();
                auto g = value_.gradients();
                if (cfg_.max_grad_norm > 0) nn::clip_grad_norm(g, static_cast<S>(cfg_.max_grad_norm));
                value_opt_.step(value_.parameters(), value_.gradients());
                epoch_loss += value_loss_.loss;
                ++batches;
            }
            epoch_loss /= static_cast<double>(batches);
        }
        refresh_values(rollout);
        return epoch_loss;
    }

    /// Recomputes a rollout's values, bootstrap values and last values with
    /// the current value network (from its stored normalised observations).
    void refresh_values(Rollout<S>& rollout) {
        check_rollout_shape(rollout, "Ppo::refresh_values");
        rollout.values = value_.forward(rollout.policy_obs).row(0).transpose();
        refresh_bootstrap(rollout);
    }

    // ---- checkpoints ----

    /// Networks, log-std, optimisers, normaliser and counters under `prefix`.
    /// The configuration is not stored: load into an agent built with the same one.
    void save(ArchiveWriter& w, std::string_view prefix) const {
        const std::string b(prefix);
        w.write_string(b + ".kind", "ppo");
        w.write_i64(b + ".obs_dim", obs_dim_);
        w.write_i64(b + ".act_dim", act_dim_);
        w.write_i64(b + ".total_steps", total_steps_);
        w.write_i64(b + ".updates", updates_);
        detail::save_any_network(w, policy_, b + ".policy");
        detail::save_any_network(w, value_, b + ".value");
        head_.save(w, b + ".head");
        policy_opt_.save(w, b + ".policy_opt");
        head_opt_.save(w, b + ".head_opt");
        value_opt_.save(w, b + ".value_opt");
        normalizer_.save(w, b + ".normalizer");
        reward_stats_.save(w, b + ".reward_stats");
        w.write_array(b + ".return_state", return_state_);
        w.write_i64(b + ".reg_updates", reg_updates_);
        w.write_f64(b + ".actor_lr_scale", actor_lr_scale_);
        w.write_array(b + ".demo_obs", demo_obs_);
        w.write_array(b + ".demo_act", demo_act_);
        w.write_bool(b + ".has_ref", has_ref_);
        if (has_ref_) {
            detail::save_any_network(w, *ref_policy_, b + ".ref_policy");
            w.write_array(b + ".ref_log_std", ref_log_std_);
        }
        if (cfg_.deterministic_average > 0) {  // only then: checkpoints without the option are unchanged
            w.write_bool(b + ".has_average", avg_policy_.has_value());
            if (avg_policy_) detail::save_any_network(w, *avg_policy_, b + ".average_policy");
        }
    }

    void load(ArchiveReader& r, std::string_view prefix) {
        const std::string b(prefix);
        if (r.read_string(b + ".kind") != "ppo") r.fail(b + ".kind", "is not a PPO agent");
        if (r.read_i64(b + ".obs_dim") != obs_dim_) r.fail(b + ".obs_dim", "differs from this agent's");
        if (r.read_i64(b + ".act_dim") != act_dim_) r.fail(b + ".act_dim", "differs from this agent's");
        const auto total = r.read_i64(b + ".total_steps");
        const auto updates = r.read_i64(b + ".updates");
        if (total < 0 || updates < 0) r.fail(b + ".total_steps", "is negative");
        detail::load_any_network(r, policy_, b + ".policy");
        detail::load_any_network(r, value_, b + ".value");
        head_.load(r, b + ".head");
        policy_opt_.load(r, b + ".policy_opt");
        head_opt_.load(r, b + ".head_opt");
        value_opt_.load(r, b + ".value_opt");
        normalizer_.load(r, b + ".normalizer");
        RunningMeanStd reward_stats(1);
        reward_stats.load(r, b + ".reward_stats");
        Eigen::VectorXd return_state = r.read_array<double>(b + ".return_state", -1, 1);
        const auto reg_updates = r.read_i64(b + ".reg_updates");
        if (reg_updates < 0 || reg_updates > updates) r.fail(b + ".reg_updates", "lies outside [0, updates]");
        const double lr_scale = r.read_f64(b + ".actor_lr_scale");
        if (!(std::isfinite(lr_scale) && lr_scale > 0)) r.fail(b + ".actor_lr_scale", "is not a positive number");
        Matrix<S> demo_obs = r.read_array<S>(b + ".demo_obs", obs_dim_, -1);
        Matrix<S> demo_act = r.read_array<S>(b + ".demo_act", act_dim_, demo_obs.cols());
        const bool has_ref = r.read_bool(b + ".has_ref");
        std::optional<PolicyNet> ref;
        Vector<S> ref_log_std;
        if (has_ref) {
            if constexpr (std::copy_constructible<PolicyNet>) {
                ref.emplace(policy_);
                detail::load_any_network(r, *ref, b + ".ref_policy");
            } else {
                r.fail(b + ".has_ref", "needs a copyable policy network type");
            }
            ref_log_std = r.read_array<S>(b + ".ref_log_std", act_dim_, 1);
        }
        std::optional<PolicyNet> avg;
        if (cfg_.deterministic_average > 0 && r.read_bool(b + ".has_average")) {
            if constexpr (std::copy_constructible<PolicyNet>) {
                avg.emplace(policy_);
                detail::load_any_network(r, *avg, b + ".average_policy");
            } else {
                r.fail(b + ".has_average", "needs a copyable policy network type");
            }
        }
        reward_stats_ = reward_stats;
        return_state_ = std::move(return_state);
        total_steps_ = static_cast<Index>(total);
        updates_ = static_cast<Index>(updates);
        reg_updates_ = static_cast<Index>(reg_updates);
        actor_lr_scale_ = lr_scale;
        demo_obs_ = std::move(demo_obs);
        demo_act_ = std::move(demo_act);
        has_ref_ = has_ref;
        ref_policy_ = std::move(ref);
        ref_log_std_ = std::move(ref_log_std);
        avg_policy_ = std::move(avg);
    }

    /// The agent alone in its own file (magic "MPIRLPPO").
    void save(const std::filesystem::path& path) const {
        ArchiveWriter w;
        save(w, "ppo");
        w.save(path, kFileMagic, kFileVersion);
    }
    void load(const std::filesystem::path& path) try {
        ArchiveReader r(path, kFileMagic, 1, kFileVersion);
        load(r, "ppo");
        r.expect_end();
    } catch (...) {
        mpirl::detail::rethrow_as_file_error(path.string());
    }

private:
    struct DefaultNets {
        PolicyNet policy;
        ValueNet value;
    };
    Ppo(Index obs_dim, Index act_dim, DefaultNets&& nets, const PpoConfig& cfg)
        : Ppo(obs_dim, act_dim, std::move(nets.policy), std::move(nets.value), cfg) {}

    static nn::Mlp<S> make_policy_mlp(Index obs_dim, Index act_dim, const PpoConfig& cfg, Rng& rng) {
        nn::Mlp<S> net = make_mlp(obs_dim, policy_out_dim(act_dim, cfg), cfg, cfg.policy_head_gain, rng);
        if (cfg.log_std_mode == LogStdMode::StateDependent && cfg.init_log_std > cfg.log_std_min &&
            cfg.init_log_std < cfg.log_std_max) {
            const BoundedLogStd<S> form{cfg.log_std_min, cfg.log_std_max};
            net.bias(net.num_layers() - 1).tail(act_dim).setConstant(static_cast<S>(form.inverse(cfg.init_log_std)));
        }
        return net;
    }

    static nn::Mlp<S> make_mlp(Index in, Index out, const PpoConfig& cfg, double head_gain, Rng& rng) {
        nn::Mlp<S> net(in, cfg.hidden, out, cfg.activation, nn::Activation::Identity, rng);
        net.init_orthogonal(std::sqrt(2.0), head_gain, rng);
        return net;
    }

    nn::AdamOptions adam_options() const {
        nn::AdamOptions o;
        o.lr = cfg_.learning_rate;
        o.eps = cfg_.adam_eps;
        return o;
    }

    void validate() const {
        auto bad = [](const std::string& what) { throw InvalidArgument("PpoConfig: " + what); };
        if (obs_dim_ < 1 || act_dim_ < 1) bad("obs_dim and act_dim must be >= 1");
        if (cfg_.epochs < 1) bad("epochs must be >= 1");
        if (cfg_.minibatch_size < 1) bad("minibatch_size must be >= 1");
        if (!(cfg_.clip_range > 0)) bad("clip_range must be > 0");
        if (!(cfg_.clip_range_value >= 0)) bad("clip_range_value must be >= 0");
        if (!(cfg_.gamma >= 0 && cfg_.gamma <= 1)) bad("gamma must lie in [0, 1]");
        if (!(cfg_.gae_lambda >= 0 && cfg_.gae_lambda <= 1)) bad("gae_lambda must lie in [0, 1]");
        if (!(cfg_.ent_coef >= 0) || !(cfg_.vf_coef >= 0)) bad("ent_coef and vf_coef must be >= 0");
        if (cfg_.lr_anneal_steps < 0) bad("lr_anneal_steps must be >= 0");
        if (!std::isfinite(cfg_.init_log_std)) bad("init_log_std must be finite");
        if (!(cfg_.reward_clip > 0)) bad("reward_clip must be > 0");
        if (!(cfg_.lr_step_fraction > 0 && cfg_.lr_step_fraction <= 1)) bad("lr_step_fraction must lie in (0, 1]");
        if (!(cfg_.adaptive_kl >= 0)) bad("adaptive_kl must be >= 0");
        if (!(cfg_.adaptive_lr_min > 0 && cfg_.adaptive_lr_min <= cfg_.adaptive_lr_max))
            bad("need 0 < adaptive_lr_min <= adaptive_lr_max");
        if (!(cfg_.adaptive_lr_start == 0 ||
              (cfg_.adaptive_lr_start >= cfg_.adaptive_lr_min && cfg_.adaptive_lr_start <= cfg_.adaptive_lr_max)))
            bad("adaptive_lr_start must be 0 or lie in [adaptive_lr_min, adaptive_lr_max]");
        if (!(std::isfinite(cfg_.log_std_min) && std::isfinite(cfg_.log_std_max) && cfg_.log_std_min < cfg_.log_std_max))
            bad("need finite log_std_min < log_std_max");
        if (!(cfg_.bc_coef >= 0) || !(cfg_.ref_kl_coef >= 0)) bad("bc_coef and ref_kl_coef must be >= 0");
        if (!(cfg_.bc_coef_decay > 0 && cfg_.bc_coef_decay <= 1) || !(cfg_.ref_kl_decay > 0 && cfg_.ref_kl_decay <= 1))
            bad("bc_coef_decay and ref_kl_decay must lie in (0, 1]");
        if (cfg_.bc_batch_size < 1) bad("bc_batch_size must be >= 1");
        if (cfg_.critic_warmup_updates < 0) bad("critic_warmup_updates must be >= 0");
        if (!(cfg_.deterministic_average >= 0 && cfg_.deterministic_average < 1))
            bad("deterministic_average must lie in [0, 1)");
        if (!(cfg_.target_kl >= 0)) bad("target_kl must be >= 0");
        if (cfg_.sigma_anneal_steps < 0) bad("sigma_anneal_steps must be >= 0");
        if (!(std::isfinite(cfg_.sigma_final_scale) && cfg_.sigma_final_scale > 0))
            bad("sigma_final_scale must be finite and > 0");
    }

    template <class D>
    const D& checked_obs(const D& obs, const char* who) const {
        check_shape(obs, obs_dim_, -1, std::string(who) + ": observations");
        check_finite(obs, std::string(who) + ": observations");
        return obs;
    }

    void check_rollout_shape(const Rollout<S>& r, const char* who) const {
        if (r.size() == 0) throw InvalidArgument(std::string(who) + ": empty rollout");
        check_shape(r.policy_obs, obs_dim_, r.size(), std::string(who) + ": rollout observations");
        check_shape(r.actions, act_dim_, r.size(), std::string(who) + ": rollout actions");
    }
    void check_rollout(const Rollout<S>& r, const char* who) const {
        check_rollout_shape(r, who);
        if (!r.labelled) throw StateError(std::string(who) + ": label the rollout with a reward model first");
    }

    bool bounded() const { return cfg_.action_mode == ActionMode::Clip && cfg_.bounded_mean; }
    bool state_dependent() const { return cfg_.log_std_mode == LogStdMode::StateDependent; }
    BoundedLogStd<S> log_std_form() const { return {cfg_.log_std_min, cfg_.log_std_max}; }

    // Mean and log-std of the Gaussian over u from a policy-network output z
    // (StateIndependent: log_std is `shared`, the head's vector or the
    // reference's, in every column).
    template <class DZ, class DL>
    void split_output(const DZ& z, const DL& shared, Matrix<S>& mean, Matrix<S>& log_std) const {
        if (bounded())
            mean = z.topRows(act_dim_).array().tanh().matrix();
        else
            mean = z.topRows(act_dim_);
        if (state_dependent())
            log_std = log_std_form()(z.bottomRows(act_dim_));
        else
            log_std = shared.replicate(1, z.cols());
        if (log_std_offset_ != 0) log_std.array() += static_cast<S>(log_std_offset_);
    }
    bool annealing() const { return cfg_.sigma_anneal_steps > 0; }
    // The averaged actor starts as a copy of the actor before its first trained update.
    void start_average() {
        if constexpr (std::copy_constructible<PolicyNet>)
            avg_policy_.emplace(policy_);
        else
            throw StateError("Ppo: deterministic_average needs a copyable policy network type");
    }
    // The policies whose log-std is handled column by column (the head's own
    // sampler and log-probability serve only a plain state-independent Gaussian).
    bool generic_policy_path() const {
        return state_dependent() || cfg_.action_mode == ActionMode::TanhGaussian || annealing();
    }
    // log of sigma annealing's factor after `steps` environment steps.
    double anneal_log_offset(Index steps) const {
        if (!annealing()) return 0.0;
        const double frac = std::min(1.0, static_cast<double>(steps) / static_cast<double>(cfg_.sigma_anneal_steps));
        return frac * std::log(cfg_.sigma_final_scale);
    }
    template <class DZ>
    void split_output(const DZ& z, Matrix<S>& mean, Matrix<S>& log_std) const {
        split_output(z, head_.log_std(), mean, log_std);
    }
    // The same from normalised observations.
    template <class D>
    void distribution_of(const D& x, Matrix<S>& mean, Matrix<S>& log_std) {
        split_output(policy_.forward(x), mean, log_std);
    }
    // u = mean + sigma * eps, drawn column by column (the head's own sampler
    // for a state-independent log-std, so its draws are unchanged).
    void sample_u(const Matrix<S>& mean, const Matrix<S>& log_std, Rng& rng, Matrix<S>& u) const {
        if (!state_dependent() && !annealing()) {
            head_.sample(mean, rng, u);
            return;
        }
        u.resize(mean.rows(), mean.cols());
        for (Index j = 0; j < mean.cols(); ++j)
            for (Index i = 0; i < mean.rows(); ++i)
                u(i, j) = mean(i, j) + std::exp(log_std(i, j)) * static_cast<S>(rng.normal());
    }
    // log N(u; mean, sigma) per column.
    void log_prob_of(const Matrix<S>& mean, const Matrix<S>& log_std, const Matrix<S>& u, RowVector<S>& out) const {
        if (!state_dependent() && !annealing())
            head_.log_prob(mean, u, out);
        else
            out = gaussian_log_prob<S>(mean, log_std, u);
    }

    Matrix<S> to_env(const Matrix<S>& u) const {
        if (cfg_.action_mode != ActionMode::Clip) return u.array().tanh().matrix();
        return u.cwiseMax(S(-1)).cwiseMin(S(1));
    }
    // The deterministic action as BC sees it: tanh of the mean when the
    // action is squashed or the mean bounded, else the mean itself.
    bool bc_squashed() const { return cfg_.action_mode != ActionMode::Clip || cfg_.bounded_mean; }

    double current_lr(Index rollout_size) const {
        if (cfg_.lr_anneal_steps <= 0) return cfg_.learning_rate;
        // progress counts the steps before this rollout, so the first update
        // uses the full rate and the schedule never reaches exactly 0
        const double done = static_cast<double>(std::max<Index>(0, total_steps_ - rollout_size));
        const double horizon = static_cast<double>(cfg_.lr_anneal_steps);
        if (cfg_.lr_schedule == LrSchedule::StepHalving) {
            const double k = std::floor(std::min(done, horizon) / (horizon * cfg_.lr_step_fraction));
            return std::max(cfg_.learning_rate * std::pow(0.5, k), 1e-12);
        }
        const double frac = std::max(0.0, 1.0 - done / horizon);
        return std::max(cfg_.learning_rate * frac, 1e-12);
    }

    // GAE on the rollout's rewards, scaled by the running return std when
    // normalize_reward is on (the statistics advance only when `advance`).
    GaeResult<S> advantages(const Rollout<S>& r, bool advance) {
        if (!cfg_.normalize_reward) return compute_gae(r, cfg_.gamma, cfg_.gae_lambda);
        const Index n = r.num_envs;
        if (advance) {
            if (return_state_.size() != n) return_state_ = Eigen::VectorXd::Zero(n);
            for (Index t = 0; t < r.steps_per_env; ++t) {
                for (Index e = 0; e < n; ++e)
                    return_state_(e) = return_state_(e) * cfg_.gamma + static_cast<double>(r.rewards(t * n + e));
                reward_stats_.update(return_state_.transpose());
                for (Index e = 0; e < n; ++e) {
                    const auto k = static_cast<std::size_t>(t * n + e);
                    if (r.terminated[k] || r.truncated[k]) return_state_(e) = 0.0;
                }
            }
        }
        const double scale = 1.0 / std::sqrt(reward_stats_.var()(0) + 1e-8);
        const Vector<S> scaled = (r.rewards.template cast<double>() * scale)
                                     .cwiseMax(-cfg_.reward_clip)
                                     .cwiseMin(cfg_.reward_clip)
                                     .template cast<S>();
        return compute_gae<S>(scaled, r.values, r.bootstrap_values, r.last_values, r.terminated, r.truncated,
                              r.num_envs, cfg_.gamma, cfg_.gae_lambda);
    }

    void refresh_bootstrap(Rollout<S>& r) {
        r.bootstrap_values.setZero(r.size());
        if (cfg_.bootstrap_truncation && !r.truncated_index.empty()) {
            const Matrix<S>& v = value_.forward(r.truncated_policy_obs);
            for (std::size_t k = 0; k < r.truncated_index.size(); ++k)
                r.bootstrap_values(r.truncated_index[k]) = v(0, static_cast<Index>(k));
        }
        r.last_values = value_.forward(r.last_policy_obs).row(0).transpose();
    }

    void gather(const Rollout<S>& r, const GaeResult<S>& gae, std::span<const Index> cols) {
        const Index b = static_cast<Index>(cols.size());
        mb_obs_.resize(obs_dim_, b);
        mb_u_.resize(act_dim_, b);
        mb_logp_.resize(b);
        mb_adv_.resize(b);
        mb_ret_.resize(b);
        mb_v_.resize(b);
        for (Index j = 0; j < b; ++j) {
            const Index c = cols[static_cast<std::size_t>(j)];
            mb_obs_.col(j) = r.policy_obs.col(c);
            mb_u_.col(j) = r.actions.col(c);
            mb_logp_(j) = r.log_probs(c);
            mb_adv_(j) = gae.advantages(c);
            mb_ret_(j) = gae.returns(c);
            mb_v_(j) = r.values(c);
        }
    }

    // Policy half of a minibatch step: the gradients of the surrogate, the
    // entropy bonus, the KL to the reference (kl_w > 0, mb_ref_* gathered)
    // and the BC term (bc_w > 0, mb_demo_* drawn) into the policy net and
    // the log-std head.
    void policy_step(double bc_w, double kl_w) {
        const bool tanh_gauss = cfg_.action_mode == ActionMode::TanhGaussian;
        const bool generic = generic_policy_path() || kl_w > 0;
        const Matrix<S>& z = policy_.forward(mb_obs_);
        if (!generic) {  // today's path: a state-independent head, no extra terms
            if (bounded())
                mb_mean_ = z.array().tanh().matrix();
            else
                mb_mean_ = z;
            head_.log_prob(mb_mean_, mb_u_, mb_new_logp_);
            surrogate_ = ppo_surrogate<S>(mb_new_logp_, mb_logp_, mb_adv_, cfg_.clip_range);
            head_.log_prob_backward(mb_mean_, mb_u_, surrogate_.coeff, mb_dmean_);
            if (cfg_.ent_coef != 0) head_.entropy_backward(static_cast<S>(-cfg_.ent_coef));
            if (bounded()) mb_dmean_.array() *= S(1) - mb_mean_.array().square();
            mb_entropy_ = static_cast<double>(head_.entropy());
            mb_ref_kl_ = 0;
            detail::network_backward(policy_, mb_dmean_);
        } else {
            split_output(z, mb_mean_, mb_ls_);
            log_prob_of(mb_mean_, mb_ls_, mb_u_, mb_new_logp_);
            if (tanh_gauss) mb_new_logp_ -= tanh_log_det<S>(mb_u_);
            surrogate_ = ppo_surrogate<S>(mb_new_logp_, mb_logp_, mb_adv_, cfg_.clip_range);
            gaussian_log_prob_backward<S>(mb_mean_, mb_ls_, mb_u_, surrogate_.coeff, mb_dmean_, mb_dls_);
            const EntropyTerm<S> e = tanh_gauss ? squashed_entropy<S>(mb_mean_, mb_ls_, mb_u_) : gaussian_entropy<S>(mb_ls_);
            mb_entropy_ = e.value;
            if (cfg_.ent_coef != 0) {
                mb_dmean_ -= static_cast<S>(cfg_.ent_coef) * e.dmean;
                mb_dls_ -= static_cast<S>(cfg_.ent_coef) * e.dlog_std;
            }
            mb_ref_kl_ = 0;
            if (kl_w > 0) {
                const KlTerm<S> k = gaussian_kl<S>(mb_mean_, mb_ls_, mb_ref_mean_, mb_ref_ls_);
                mb_ref_kl_ = k.value;
                mb_dmean_ += static_cast<S>(kl_w) * k.dmean;
                mb_dls_ += static_cast<S>(kl_w) * k.dlog_std;
            }
            mb_dz_.resize(z.rows(), z.cols());
            mb_dz_.topRows(act_dim_) = mb_dmean_;
            if (bounded()) mb_dz_.topRows(act_dim_).array() *= S(1) - mb_mean_.array().square();
            if (state_dependent()) {
                mb_dz_.bottomRows(act_dim_) =
                    mb_dls_.cwiseProduct(log_std_form().derivative(z.bottomRows(act_dim_)));
            } else {
                Eigen::Map<Vector<S>> g(head_.gradients().data(), act_dim_);
                g += mb_dls_.rowwise().sum();
            }
            detail::network_backward(policy_, mb_dz_);
        }
        mb_bc_loss_ = 0;
        if (bc_w > 0) {
            const Matrix<S>& zd = policy_.forward(mb_demo_obs_);
            const Matrix<S> pred = bc_squashed() ? Matrix<S>(zd.topRows(act_dim_).array().tanh().matrix())
                                                 : Matrix<S>(zd.topRows(act_dim_));
            const BcTerm<S> t = bc_mse<S>(pred, mb_demo_act_);
            mb_bc_loss_ = t.value;
            mb_dz_.setZero(zd.rows(), zd.cols());
            mb_dz_.topRows(act_dim_) = static_cast<S>(bc_w) * t.daction;
            if (bc_squashed()) mb_dz_.topRows(act_dim_).array() *= S(1) - pred.array().square();
            detail::network_backward(policy_, mb_dz_);
        }
    }

    // The reference policy's mean and log-std on every column of `x` (normalised observations).
    void reference_distribution(const Matrix<S>& x) {
        split_output(ref_policy_->forward(x), ref_log_std_, ref_mean_all_, ref_ls_all_);
    }
    void gather_reference(std::span<const Index> cols) {
        const Index b = static_cast<Index>(cols.size());
        mb_ref_mean_.resize(act_dim_, b);
        mb_ref_ls_.resize(act_dim_, b);
        for (Index j = 0; j < b; ++j) {
            const Index c = cols[static_cast<std::size_t>(j)];
            mb_ref_mean_.col(j) = ref_mean_all_.col(c);
            mb_ref_ls_.col(j) = ref_ls_all_.col(c);
        }
    }
    // bc_batch_size demo pairs drawn with replacement, observations normalised.
    void draw_demo_batch(Rng& rng) {
        const Index b = cfg_.bc_batch_size;
        Matrix<S> raw(obs_dim_, b);
        mb_demo_act_.resize(act_dim_, b);
        for (Index j = 0; j < b; ++j) {
            const Index c = rng.index(demo_obs_.cols());
            raw.col(j) = demo_obs_.col(c);
            mb_demo_act_.col(j) = demo_act_.col(c);
        }
        mb_demo_obs_ = normalizer_.normalize(raw);
    }

    void set_actor_lr(double base) {
        policy_opt_.set_lr(base * actor_lr_scale_);
        head_opt_.set_lr(base * actor_lr_scale_);
    }
    // The adaptive-KL rule on the minibatch just taken.
    void adapt_actor_lr(double base) {
        const double kl = surrogate_.approx_kl;
        if (kl > 2.0 * cfg_.adaptive_kl)
            actor_lr_scale_ /= 1.5;
        else if (kl < 0.5 * cfg_.adaptive_kl)
            actor_lr_scale_ *= 1.5;
        actor_lr_scale_ = std::clamp(actor_lr_scale_, cfg_.adaptive_lr_min / base, cfg_.adaptive_lr_max / base);
        set_actor_lr(base);
    }

    // Value half: (clipped) squared error into the value net.
    void value_step() {
        const Matrix<S>& v = value_.forward(mb_obs_);
        value_loss_ = ppo_value_loss<S>(v, mb_v_, mb_ret_, cfg_.clip_range_value, cfg_.vf_coef);
        detail::network_backward(value_, value_loss_.d_value);
    }

    double clip_gradients() {
        auto gp = policy_.gradients();
        auto gh = head_.gradients();
        auto gv = value_.gradients();
        if (cfg_.max_grad_norm > 0)
            return static_cast<double>(nn::clip_grad_norm({gp, gh, gv}, static_cast<S>(cfg_.max_grad_norm)));
        const S norm = nn::global_grad_norm({gp, gh, gv});
        if (!std::isfinite(norm)) throw NumericError("Ppo::update: non-finite gradient");
        return static_cast<double>(norm);
    }

    PpoConfig cfg_;
    Index obs_dim_, act_dim_;
    PolicyNet policy_;
    ValueNet value_;
    nn::DiagGaussian<S> head_;
    nn::Adam<S> policy_opt_, head_opt_, value_opt_;
    ObservationNormalizer<S> normalizer_;
    Lanes lanes_;
    Index total_steps_ = 0;
    Index updates_ = 0;
    RunningMeanStd reward_stats_{1};
    Eigen::VectorXd return_state_;  // running discounted return per environment (normalize_reward)
    Index reg_updates_ = 0;         // actor updates so far (the decay of the BC and KL weights)
    double actor_lr_scale_ = 1.0;   // the adaptive-KL multiplier of the actor's step size
    double log_std_offset_ = 0.0;   // sigma annealing: log of the factor in force (0 when off)
    Matrix<S> demo_obs_, demo_act_; // demonstrations of the BC term (raw observations)
    std::optional<PolicyNet> ref_policy_;  // the frozen reference of the KL term
    std::optional<PolicyNet> avg_policy_;  // the averaged actor of act_deterministic (deterministic_average > 0)
    Vector<S> ref_log_std_;
    bool has_ref_ = false;
    Matrix<S> ref_mean_all_, ref_ls_all_;

    // minibatch scratch, kept to avoid reallocating every step
    Matrix<S> mb_obs_, mb_u_, mb_mean_, mb_dmean_, mb_ls_, mb_dls_, mb_dz_;
    Matrix<S> mb_ref_mean_, mb_ref_ls_, mb_demo_obs_, mb_demo_act_;
    double mb_entropy_ = 0, mb_ref_kl_ = 0, mb_bc_loss_ = 0;
    Vector<S> mb_logp_, mb_adv_, mb_ret_, mb_v_;
    RowVector<S> mb_new_logp_;
    SurrogateLoss<S> surrogate_;
    ValueLoss<S> value_loss_;
};

static_assert(RLAlgorithm<Ppo<float>>, "Ppo must model mpirl::RLAlgorithm");

}  // namespace mpirl::rl
