// mpirl/irl/airl.hpp
// AIRL (Fu et al. 2018) as a baseline: the discriminator
// D = exp f / (exp f + pi(a | s)), f(s, a, s') = g(s, a) + gamma h(s') - h(s)
// (reward/airl.hpp), the target demos' transitions as positives and, as
// negatives, recent policy transitions and the pool's (as GAIL's, the extra
// non-expert data of the few-shot setting); PPO by default on the reward
// log D - log(1 - D) = f - log pi. The stage 1 of the PPO-based methods;
// stage 2 repeats: roll out, label and update the policy, update D. log pi
// of the policy's own transitions is the one recorded at collection (of the
// raw sample: recomputing it from a saturated executed action would misstate
// it by orders of magnitude); of the demos' transitions, the policy's
// current one (log_prob, rl::LogProbAgent).
#pragma once

#include <cmath>
#include <cstdint>
#include <span>
#include <string_view>

#include "mpirl/irl/trainer.hpp"
#include "mpirl/nn/math.hpp"
#include "mpirl/reward/airl.hpp"
#include "mpirl/rl/ppo.hpp"
#include "mpirl/rl/replay_buffer.hpp"

namespace mpirl::irl {

struct AirlConfig {
    TrainOptions train;
    reward::AirlDiscriminatorOptions discriminator;  ///< g and h 2 x 256 tanh, lr 1e-3, gamma 0.99
    reward::AirlRewardForm reward_form = reward::AirlRewardForm::LogitMinusLogPi;
    Stage1Options stage1;          ///< the PPO-based methods' stage 1 (BC, normaliser, critic warm-up)
    Index disc_updates = 5;        ///< D steps per iteration (as GAIL)
    Index disc_batch = 128;        ///< target transitions per D step, and as many negatives
    Index policy_buffer = 20000;   ///< recent policy transitions kept as D's negatives
    double multitask_negative_fraction = 0.5;  ///< share of negatives from D_multi (as GAIL); 0 without a pool

    void validate() const {
        discriminator.validate();
        const double f = multitask_negative_fraction;
        ConfigCheck("AirlConfig")
            .require(f >= 0.0 && f <= 1.0, "multitask_negative_fraction must lie in [0, 1]", f)
            .at_least(0, {{"disc_updates", disc_updates}})
            .at_least(1, {{"disc_batch", disc_batch}, {"policy_buffer", policy_buffer}});
    }
};

/// AIRL on the Trainer (Env and Agent as there, the agent also an rl::LogProbAgent; default PPO).
template <Environment Env, class Agent = rl::Ppo<typename Env::Scalar>>
class Airl : public Trainer<Airl<Env, Agent>, Env, Agent, AirlConfig> {
    using Base = Trainer<Airl<Env, Agent>, Env, Agent, AirlConfig>;
    friend Base;
    static_assert(rl::LogProbAgent<Agent>, "Airl: the agent must offer log_prob(obs, act) (log pi of executed actions)");
    static constexpr bool on_policy = rl::OnPolicyAgent<Agent, Env>;

public:
    using S = typename Env::Scalar;
    using Reward = reward::AirlReward<S, Agent>;
    static constexpr std::string_view name = "airl";
    using Base::Base;  // (env, demos, target_task, cfg, agent or agent config, seed)

    reward::AirlDiscriminator<S>& discriminator() { return disc_; }
    Reward& reward() { return reward_; }

private:
    /// `n` transitions of `buffer` with log pi of the current policy, or
    /// (`recorded`: the policy's own, on-policy agents) log pi as collected.
    reward::AirlBatch<S> batch_of(const rl::ReplayBuffer<S>& buffer, Index n, bool recorded = false) {
        rl::ReplaySample<S> s = buffer.sample(n, this->rng_);
        reward::AirlBatch<S> b{std::move(s.batch.obs), std::move(s.batch.act), std::move(s.batch.next_obs),
                               std::move(s.terminal), {}};
        b.log_pi = recorded && on_policy ? RowVector<S>(s.batch.env_reward.transpose()) : this->agent_.log_prob(b.obs, b.act);
        return b;
    }

    /// log pi of a rollout's actions: as recorded (on-policy agents), else recomputed.
    RowVector<S> log_pi_of(const rl::Rollout<S>& rollout) {
        if constexpr (on_policy) return rollout.log_probs.transpose();
        else return this->agent_.log_prob(rollout.obs, rollout.env_actions);
    }

    // ---- the trainer's hooks ----
    void pretrain_reward(const Matrix<S>& all_obs, const Matrix<S>& all_act) { disc_.fit_input_scaler(all_obs, all_act); }

    /// The policy's transitions, with log pi at collection in the buffer's
    /// reward column (on-policy agents; off-policy ones recompute it per batch).
    void store(const rl::Rollout<S>& rollout) {
        const TransitionBatch<S> t{rollout.obs, rollout.env_actions, rollout.next_obs,
                                   on_policy ? rollout.log_probs : Vector<S>::Zero(rollout.size())};
        policy_.add(t, std::span<const std::uint8_t>(rollout.terminated));
    }

    /// r = f - log pi (or f alone), log pi as log_pi_of gives it.
    void label(rl::Rollout<S>& rollout) {
        Vector<S> r = disc_.f(rollout.obs, rollout.env_actions, rollout.next_obs);
        if (reward_.form == reward::AirlRewardForm::LogitMinusLogPi) r -= log_pi_of(rollout).transpose();
        check_finite(r, "Airl: rewards");
        rollout.rewards = std::move(r);
        rollout.labelled = true;
    }

    void reward_diagnostics(const rl::Rollout<S>& rollout, IterationInfo& info) {
        const Vector<S> f = disc_.f(rollout.obs, rollout.env_actions, rollout.next_obs);
        const RowVector<S> lp = log_pi_of(rollout);
        double d = 0;
        for (Index j = 0; j < f.size(); ++j) d += nn::sigmoid(double(f(j)) - double(lp(j)));
        info.diagnostics["reward/f"] = static_cast<double>(f.mean());
        info.diagnostics["reward/log_pi"] = static_cast<double>(lp.mean());
        info.diagnostics["reward/D"] = d / static_cast<double>(f.size());
    }

    /// D's steps: disc_batch target transitions against as many negatives,
    /// policy transitions and (with a pool) multitask_negative_fraction of D_multi's.
    void update_reward(IterationInfo& info, PhaseTimer& timer) {
        const Index n = this->cfg_.disc_batch, n_pool = this->pool_share(this->cfg_.multitask_negative_fraction, n);
        run_disc_steps(this->cfg_.disc_updates, [&] {
            const reward::AirlBatch<S> pos = batch_of(target_buffer_, n);
            reward::AirlBatch<S> neg = batch_of(policy_, n - n_pool, true);
            if (n_pool > 0) neg.append(batch_of(pool_buffer_, n_pool));
            return disc_.update(pos, neg);
        }, info);
        timer.lap("disc_update");
    }

    static auto parts(auto& m) { return std::tuple{Part{"disc", m.disc_}, Part{"policy_transitions", m.policy_}}; }

    reward::AirlDiscriminator<S> disc_{this->eval_env_.obs_dim(), this->eval_env_.act_dim(), this->cfg_.discriminator, this->rng_};
    rl::ReplayBuffer<S> policy_{this->eval_env_.obs_dim(), this->eval_env_.act_dim(), this->cfg_.policy_buffer};
    rl::ReplayBuffer<S> target_buffer_ = rl::demo_replay_buffer(this->demos_, {this->target_});
    rl::ReplayBuffer<S> pool_buffer_ = rl::demo_replay_buffer(this->demos_, this->pool_);
    Reward reward_{&disc_, &this->agent_, this->cfg_.reward_form};
};

}  // namespace mpirl::irl
