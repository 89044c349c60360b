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

#include "mpirl/irl/trainer.hpp"
#include "mpirl/reward/discriminator.hpp"
#include "mpirl/rl/ppo.hpp"

namespace mpirl::irl {

struct GailConfig {
    TrainOptions train;
    reward::DiscriminatorOptions discriminator;  ///< 2 x 256 tanh, lr 1e-3 (as MPIRL's reward networks)
    /// The reward from D's logit z. Default -log(1 - D) = softplus(z) > 0:
    /// the usual GAIL choice, a positive reward that grows as D calls a pair
    /// expert. Positive rewards bias the policy towards long episodes, which
    /// is harmless here: episodes run to a fixed horizon (docs/algorithms.md), so
    /// there is no survival bonus to exploit.
    reward::GailRewardForm reward_form = reward::GailRewardForm::NegLogOneMinusD;

    // stage 1
    Stage1Options stage1;            ///< the PPO-based methods' stage 1 (BC, normaliser, critic warm-up)
    Index disc_pretrain_steps = 0;   ///< offline D steps on D (positives) vs D_multi (negatives); needs a pool

    // stage 2, per iteration
    Index disc_updates = 5;     ///< D gradient steps per iteration
    Index disc_batch = 128;     ///< positives per D step, and as many negatives
    Index policy_buffer = 20000;  ///< recent policy pairs kept as D's negatives
    /// Ours as an option (robot-learning's GAIL): D's policy negatives are the
    /// current rollout's pairs only, not a FIFO of the last policy_buffer.
    bool current_rollout_negatives = false;
    /// Share of D's negatives drawn from D_multi (uniform over its tasks);
    /// the rest are policy pairs. Ignored (all policy) without a pool.
    double multitask_negative_fraction = 0.5;

    void validate() const {
        const double f = multitask_negative_fraction;
        ConfigCheck("GailConfig")
            .require(f >= 0.0 && f <= 1.0, "multitask_negative_fraction must lie in [0, 1]", f)
            .at_least(0, {{"disc_pretrain_steps", disc_pretrain_steps}, {"disc_updates", disc_updates}})
            .at_least(1, {{"disc_batch", disc_batch}, {"policy_buffer", policy_buffer}});
    }
};

/// GAIL on the Trainer (Env and Agent as there; default agent PPO with 2 x 256 MLPs).
template <Environment Env, class Agent = rl::Ppo<typename Env::Scalar>>
class Gail : public Trainer<Gail<Env, Agent>, Env, Agent, GailConfig> {
    using Base = Trainer<Gail<Env, Agent>, Env, Agent, GailConfig>;
    friend Base;

public:
    using S = typename Env::Scalar;
    using Reward = reward::GailReward<S>;
    static constexpr std::string_view name = "gail";

    using Base::Base;  // (env, demos, target_task, cfg, agent or agent config, seed)

    /// Run by the trainer's constructor: D's offline pretraining needs a pool.
    static void check_pool(const GailConfig& c, const std::vector<Index>& pool, Index) {
        if (c.disc_pretrain_steps > 0 && pool.empty())
            throw InvalidArgument("Gail: disc_pretrain_steps > 0 needs multi-task demos (D_multi) besides the target task");
    }

    reward::Discriminator<S>& discriminator() { return disc_; }
    Reward& reward() { return reward_; }
    const data::PairBuffer<S>& policy_pairs() const { return policy_; }

private:
    /// One D step: disc_batch target pairs against disc_batch negatives
    /// (policy pairs and, with a pool, its multitask_negative_fraction share of D_multi pairs).
    reward::DiscriminatorStats disc_step(bool offline) {
        const Index n = this->cfg_.disc_batch;
        const auto pos = this->demos_.task(this->target_).sample_pairs(n, this->rng_);
        const Index n_pool = offline ? n : this->pool_share(this->cfg_.multitask_negative_fraction, n);
        const Index n_policy = n - n_pool;
        Matrix<S> neg_obs(this->demos_.obs_dim(), n), neg_act(this->demos_.act_dim(), n);
        if (n_policy > 0) {
            policy_.sample(n_policy, this->rng_, tmp_obs_, tmp_act_);
            neg_obs.leftCols(n_policy) = tmp_obs_;
            neg_act.leftCols(n_policy) = tmp_act_;
        }
        if (n_pool > 0) {
            data::sample_pairs_over(this->demos_, this->pool_, n_pool, this->rng_, tmp_obs_, tmp_act_);
            neg_obs.rightCols(n_pool) = tmp_obs_;
            neg_act.rightCols(n_pool) = tmp_act_;
        }
        return disc_.update(pos.obs, pos.act, neg_obs, neg_act, &this->rng_);
    }

    // ---- the trainer's hooks ----
    void pretrain_reward(const Matrix<S>& all_obs, const Matrix<S>& all_act) {
        disc_.fit_input_scaler(all_obs, all_act);
        for (Index k = 0; k < this->cfg_.disc_pretrain_steps; ++k) disc_step(true);
    }

    void store(const rl::Rollout<S>& rollout) {
        if (this->cfg_.current_rollout_negatives)
            policy_.replace(rollout.obs, rollout.env_actions);
        else
            policy_.add(rollout.obs, rollout.env_actions);
    }

    void reward_diagnostics(const rl::Rollout<S>& rollout, IterationInfo& info) {
        info.diagnostics["reward/D"] = static_cast<double>(disc_.probability(rollout.obs, rollout.env_actions).mean());
    }

    /// D's steps: target demos against policy and D_multi pairs.
    void update_reward(IterationInfo& info, PhaseTimer& timer) {
        run_disc_steps(this->cfg_.disc_updates, [this] { return disc_step(false); }, info);
        timer.lap("disc_update");
    }

    /// Checkpointed with the trainer's state.
    static auto parts(auto& m) { return std::tuple{Part{"disc", m.disc_}, Part{"policy_pairs", m.policy_}}; }

    reward::Discriminator<S> disc_{this->eval_env_.obs_dim(), this->eval_env_.act_dim(), this->cfg_.discriminator, this->rng_};
    data::PairBuffer<S> policy_{this->eval_env_.obs_dim(), this->eval_env_.act_dim(), this->cfg_.policy_buffer};
    Reward reward_{&disc_, this->cfg_.reward_form};
    Matrix<S> tmp_obs_, tmp_act_;
};

}  // namespace mpirl::irl
