// mpirl/irl/gail.hpp
// GAIL (Ho & Ermon 2016) as the few-shot baseline of the paper: a
// single-task discriminator D(s, a) (no demo input) with the target demos as
// positives and, as negatives, recent policy pairs and the multi-task pool's
// pairs (extra non-expert data, docs/algorithms.md); PPO by default on a reward
// from D's logit. Stage 1 behaviour-clones the actor on the target demos
// (and optionally pretrains D offline on D vs D_multi); stage 2 repeats:
// roll out, label with D and update the policy, update D.
#pragma once

#include <cmath>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "mpirl/core/environment.hpp"
#include "mpirl/core/error.hpp"
#include "mpirl/core/reward_model.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/data/dataset.hpp"
#include "mpirl/irl/common.hpp"
#include "mpirl/reward/discriminator.hpp"
#include "mpirl/rl/ppo.hpp"
#include "mpirl/rl/rollout.hpp"

namespace mpirl::irl {

struct GailConfig {
    TrainOptions train;
    DiscriminatorOptions discriminator;  ///< 2 x 256 tanh, lr 1e-3 (as MPIRL's reward networks)
    /// The reward from D's logit z. Default -log(1 - D) = softplus(z) > 0:
    /// the usual GAIL choice, a positive reward that grows as D calls a pair
    /// expert. Positive rewards bias the policy towards long episodes, which
    /// is harmless here: episodes run to a fixed horizon (docs/algorithms.md), so
    /// there is no survival bonus to exploit.
    GailRewardForm reward_form = GailRewardForm::NegLogOneMinusD;

    // stage 1
    bool bc_pretrain = true;  ///< behaviour-clone the actor mean on the target demos
    /// PPO-like agents: fit the observation normaliser on every demo state
    /// (D U D_multi) before BC, and freeze it (see MpirlConfig: without it
    /// the cloned policy collapses within the first rollouts).
    bool freeze_normalizer_on_demos = true;
    rl::BcOptions bc;                ///< epochs, minibatch, lr of BC
    Index disc_pretrain_steps = 0;   ///< offline D steps on D (positives) vs D_multi (negatives); needs a pool
    Index value_warmup_epochs = 10;  ///< PPO: fit the critic on the first rollout before its first update

    // stage 2, per iteration
    Index disc_updates = 5;     ///< D gradient steps per iteration
    Index disc_batch = 128;     ///< positives per D step, and as many negatives
    Index policy_buffer = 20000;  ///< recent policy pairs kept as D's negatives
    /// Share of D's negatives drawn from D_multi (uniform over its tasks);
    /// the rest are policy pairs. Ignored (all policy) without a pool.
    double multitask_negative_fraction = 0.5;

    void validate() const {
        train.validate("GailConfig");
        if (!(multitask_negative_fraction >= 0.0 && multitask_negative_fraction <= 1.0))
            throw InvalidArgument("GailConfig: multitask_negative_fraction must lie in [0, 1]");
        if (disc_pretrain_steps < 0 || value_warmup_epochs < 0 || disc_updates < 0 || disc_batch < 1 ||
            policy_buffer < 1)
            throw InvalidArgument("GailConfig: step counts must be >= 0 (disc_batch and policy_buffer >= 1)");
    }
};

/// D's reward as a RewardModel: the form of D's logit at each (s, a).
/// Holds a pointer: the discriminator must outlive it.
template <class S>
struct GailReward {
    Discriminator<S>* disc = nullptr;
    GailRewardForm form = GailRewardForm::NegLogOneMinusD;

    Vector<S> label(const TransitionBatch<S>& batch, Rng&) const { return disc->reward(batch.obs, batch.act, form); }
};

/// GAIL over an environment type and an RL algorithm type.
/// @tparam Env   models Environment (MultiTaskEnvironment: the target task is set on every copy)
/// @tparam Agent an OnlineAlgorithm over Env (default PPO with 2 x 256 MLPs);
///               PPO-like agents get BC pretraining and critic warm-up
template <Environment Env, class Agent = rl::Ppo<typename Env::Scalar>>
class Gail : public OnlineMethod<Gail<Env, Agent>, Env> {
    using Base = OnlineMethod<Gail<Env, Agent>, Env>;
    friend Base;

public:
    using Scalar = typename Env::Scalar;
    using S = Scalar;
    using Reward = GailReward<S>;
    static constexpr std::string_view name = "gail";
    static_assert(std::same_as<typename Agent::Scalar, S>, "Gail: the agent's Scalar must be the environment's");

    /// @param env         a prototype of the target environment
    /// @param demos       target-task demos (task `target_task`) and the multi-task pool (every other task)
    /// @param agent       the RL algorithm, built for env's dimensions
    Gail(const Env& env, MultiTaskDataset<S> demos, Index target_task, GailConfig cfg, Agent agent,
         std::uint64_t seed)
        : Base(with_task(env, target_task), (cfg.validate(), cfg.train), seed, "Gail"),
          cfg_(std::move(cfg)),
          demos_(std::move(demos)),
          target_(target_task),
          agent_(std::move(agent)),
          disc_(this->eval_env_.obs_dim(), this->eval_env_.act_dim(), cfg_.discriminator, this->rng_),
          policy_(this->eval_env_.obs_dim(), this->eval_env_.act_dim(), cfg_.policy_buffer),
          pool_((check_demos(demos_, target_task, this->eval_env_.obs_dim(), this->eval_env_.act_dim(), "Gail"),
                 pool_tasks(demos_, target_task))),
          reward_{&disc_, cfg_.reward_form} {
        if (cfg_.disc_pretrain_steps > 0 && pool_.empty())
            throw InvalidArgument("Gail: disc_pretrain_steps > 0 needs multi-task demos (D_multi) besides the target task");
        for (Index i = 0; i < this->vec_.num_envs(); ++i) this->vec_.env(i) = this->eval_env_;
    }

    /// The same with the default agent built from `agent_config`.
    Gail(const Env& env, MultiTaskDataset<S> demos, Index target_task, GailConfig cfg = {},
         typename Agent::config_type agent_config = default_agent_config<Agent>(), std::uint64_t seed = 0)
        requires std::constructible_from<Agent, Index, Index, typename Agent::config_type, Rng&>
        : Gail(env, std::move(demos), target_task, std::move(cfg), make_agent(env, agent_config, seed), seed) {}

    Gail(const Gail&) = delete;  // the reward model points into this object
    Gail& operator=(const Gail&) = delete;

    const GailConfig& config() const { return cfg_; }
    Agent& agent() { return agent_; }
    const Agent& agent() const { return agent_; }
    Index env_steps() const { return agent_.total_steps(); }
    Index target_task() const { return target_; }
    const MultiTaskDataset<S>& demos() const { return demos_; }
    Discriminator<S>& discriminator() { return disc_; }
    Reward& reward() { return reward_; }
    const PairBuffer<S>& policy_pairs() const { return policy_; }

private:
    static Agent make_agent(const Env& env, const typename Agent::config_type& c, std::uint64_t seed) {
        Rng r(seed ^ 0xa9e47'5eedULL);
        return Agent(env.obs_dim(), env.act_dim(), c, r);
    }

    /// `n` pairs of the pool, each from a task drawn uniformly.
    void sample_pool(Index n, Matrix<S>& obs, Matrix<S>& act) {
        obs.resize(demos_.obs_dim(), n);
        act.resize(demos_.act_dim(), n);
        for (Index k = 0; k < n; ++k) {
            const Index t = pool_[static_cast<std::size_t>(this->rng_.index(static_cast<Index>(pool_.size())))];
            const auto p = demos_.task(t).sample_pairs(1, this->rng_);
            obs.col(k) = p.obs.col(0);
            act.col(k) = p.act.col(0);
        }
    }

    /// One D step: disc_batch target pairs against disc_batch negatives
    /// (policy pairs and, with a pool, its multitask_negative_fraction share of D_multi pairs).
    DiscriminatorStats disc_step(bool offline) {
        const Index n = cfg_.disc_batch;
        const auto pos = demos_.task(target_).sample_pairs(n, this->rng_);
        Index n_pool = 0;
        if (offline)
            n_pool = n;
        else if (!pool_.empty())
            n_pool = static_cast<Index>(std::lround(cfg_.multitask_negative_fraction * static_cast<double>(n)));
        const Index n_policy = n - n_pool;
        Matrix<S> neg_obs(demos_.obs_dim(), n), neg_act(demos_.act_dim(), n);
        if (n_policy > 0) {
            policy_.sample(n_policy, this->rng_, tmp_obs_, tmp_act_);
            neg_obs.leftCols(n_policy) = tmp_obs_;
            neg_act.leftCols(n_policy) = tmp_act_;
        }
        if (n_pool > 0) {
            sample_pool(n_pool, tmp_obs_, tmp_act_);
            neg_obs.rightCols(n_pool) = tmp_obs_;
            neg_act.rightCols(n_pool) = tmp_act_;
        }
        return disc_.update(pos.obs, pos.act, neg_obs, neg_act);
    }

    // ---- stage 1 ----
    void pretrain() {
        auto [t_obs, t_act] = stack_pairs_of(demos_, {target_});
        auto [all_obs, all_act] = stack_pairs_of(demos_, demos_.task_ids());
        disc_.fit_input_scaler(all_obs, all_act);
        Rng bc_rng = this->stage1_rng();
        detail::init_actor_from_demos(agent_, all_obs, t_obs, t_act, cfg_.freeze_normalizer_on_demos, cfg_.bc_pretrain,
                                      cfg_.bc, bc_rng);
        for (Index k = 0; k < cfg_.disc_pretrain_steps; ++k) disc_step(true);
    }

    // ---- stage 2 ----
    void iterate(IterationInfo& info) {
        PhaseTimer timer(info);
        rl::Rollout<S> rollout = agent_.collect(this->vec_, this->opt_.rollout_steps, this->rng_);
        timer.lap("collect");
        detail::add_rollout_stats(info, rollout);
        policy_.add(rollout.obs, rollout.env_actions);
        timer.lap("store");
        // 1. label with D's reward and update the policy
        rl::label_rollout(rollout, reward_, this->rng_);
        info.diagnostics["reward/D"] =
            static_cast<double>(disc_.probability(rollout.obs, rollout.env_actions).mean());
        info.diagnostics["reward/mean"] = static_cast<double>(rollout.rewards.mean());
        timer.lap("label");
        detail::update_policy(agent_, rollout, reward_, this->iteration_ == 0, cfg_.value_warmup_epochs, info,
                              this->rng_);
        timer.lap("policy_update");
        // 2. update D: target demos against policy and D_multi pairs
        double loss = 0, acc_e = 0, acc_o = 0;
        for (Index k = 0; k < cfg_.disc_updates; ++k) {
            const DiscriminatorStats st = disc_step(false);
            loss += st.loss;
            acc_e += st.expert_accuracy;
            acc_o += st.other_accuracy;
        }
        if (cfg_.disc_updates > 0) {
            const double m = static_cast<double>(cfg_.disc_updates);
            info.diagnostics["disc/loss"] = loss / m;
            info.diagnostics["disc/expert_acc"] = acc_e / m;
            info.diagnostics["disc/other_acc"] = acc_o / m;
        }
        timer.lap("disc_update");
    }

    void save_state(ArchiveWriter& w) const {
        agent_.save(w, "agent");
        disc_.save(w, "disc");
        policy_.save(w, "policy_pairs");
    }
    void load_state(ArchiveReader& r) {
        agent_.load(r, "agent");
        disc_.load(r, "disc");
        policy_.load(r, "policy_pairs");
    }

    GailConfig cfg_;
    MultiTaskDataset<S> demos_;
    Index target_;
    Agent agent_;
    Discriminator<S> disc_;
    PairBuffer<S> policy_;
    std::vector<Index> pool_;
    Reward reward_;
    Matrix<S> tmp_obs_, tmp_act_;
};

}  // namespace mpirl::irl
