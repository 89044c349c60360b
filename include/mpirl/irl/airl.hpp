// mpirl/irl/airl.hpp
// AIRL (Fu et al. 2018) as a baseline: the discriminator
// D = exp f / (exp f + pi(a | s)), f(s, a, s') = g(s, a) + gamma h(s') - h(s)
// (reward/airl.hpp), the target demos' transitions as positives and, as
// negatives, recent policy transitions and the pool's (as GAIL's, the extra
// non-expert data of the few-shot setting); PPO by default on the reward
// log D - log(1 - D) = f - log pi. The stage 1 of the PPO-based methods;
// stage 2 repeats: roll out, label and update the policy, update D. log pi
// of the policy's own transitions is the one recorded at collection; of the
// demos' transitions, the policy's current one (Ppo::log_prob).
#pragma once

#include <cmath>
#include <cstdint>
#include <span>
#include <string_view>

#include "mpirl/core/environment.hpp"
#include "mpirl/core/reward_model.hpp"
#include "mpirl/data/dataset.hpp"
#include "mpirl/irl/trainer.hpp"
#include "mpirl/nn/math.hpp"
#include "mpirl/reward/airl.hpp"
#include "mpirl/rl/ppo.hpp"
#include "mpirl/rl/replay_buffer.hpp"

namespace mpirl::irl {

enum class AirlRewardForm {
    LogitMinusLogPi,  ///< log D - log(1 - D) = f - log pi (Fu et al.; default)
    F,                ///< f(s, a, s') alone (the learned reward without the policy's entropy term)
};

struct AirlConfig {
    TrainOptions train;
    AirlDiscriminatorOptions discriminator;  ///< g and h 2 x 256 tanh, lr 1e-3, gamma 0.99
    AirlRewardForm reward_form = AirlRewardForm::LogitMinusLogPi;
    Stage1Options stage1;          ///< the PPO-based methods' stage 1 (BC, normaliser, critic warm-up)
    Index disc_updates = 5;        ///< D steps per iteration (as GAIL)
    Index disc_batch = 128;        ///< target transitions per D step, and as many negatives
    Index policy_buffer = 20000;   ///< recent policy transitions kept as D's negatives
    double multitask_negative_fraction = 0.5;  ///< share of negatives from D_multi (as GAIL); 0 without a pool

    void validate() const {
        train.validate("AirlConfig");
        stage1.validate("AirlConfig");
        discriminator.validate();
        if (!(multitask_negative_fraction >= 0.0 && multitask_negative_fraction <= 1.0))
            throw InvalidArgument("AirlConfig: multitask_negative_fraction must lie in [0, 1]");
        if (disc_updates < 0 || disc_batch < 1 || policy_buffer < 1)
            throw InvalidArgument("AirlConfig: disc_updates must be >= 0, disc_batch and policy_buffer >= 1");
    }
};

/// An agent whose log pi(a | s) of executed actions AIRL can read.
template <class A>
concept LogProbAgent = requires(A& a, const Matrix<typename A::Scalar>& m) {
    { a.log_prob(m, m) } -> std::convertible_to<RowVector<typename A::Scalar>>;
};

/// AIRL's reward as a RewardModel. Holds pointers into the method.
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

/// AIRL over an environment type and an RL algorithm type.
/// @tparam Env   models Environment (MultiTaskEnvironment: the target task is set on every copy)
/// @tparam Agent rl::OnPolicyAgent or rl::OffPolicyAgent with log_prob(obs, act) (default PPO)
template <Environment Env, class Agent = rl::Ppo<typename Env::Scalar>>
class Airl : public Trainer<Airl<Env, Agent>, Env, Agent, AirlConfig> {
    using Base = Trainer<Airl<Env, Agent>, Env, Agent, AirlConfig>;
    friend Base;

public:
    using S = typename Env::Scalar;
    using Reward = AirlReward<S, Agent>;
    static constexpr std::string_view name = "airl";
    static_assert(LogProbAgent<Agent>, "Airl: the agent must offer log_prob(obs, act) (log pi of executed actions)");

    using Base::Base;  // (env, demos, target_task, cfg, agent or agent config, seed)

    AirlDiscriminator<S>& discriminator() { return disc_; }
    Reward& reward() { return reward_; }

private:
    /// `n` transitions of `buffer` with log pi of the current policy, or
    /// (`recorded`: the policy's own, on-policy agents) log pi as collected.
    AirlBatch<S> batch_of(const rl::ReplayBuffer<S>& buffer, Index n, bool recorded = false) {
        rl::ReplaySample<S> s = buffer.sample(n, this->rng_);
        AirlBatch<S> b{std::move(s.batch.obs), std::move(s.batch.act), std::move(s.batch.next_obs),
                       std::move(s.terminal), {}};
        if (recorded && rl::OnPolicyAgent<Agent, Env>)
            b.log_pi = s.batch.env_reward.transpose();
        else
            b.log_pi = this->agent_.log_prob(b.obs, b.act);
        return b;
    }

    /// One D step: disc_batch target transitions against as many negatives,
    /// policy transitions and (with a pool) multitask_negative_fraction of D_multi's.
    DiscriminatorStats disc_step() {
        const Index n = this->cfg_.disc_batch;
        const Index n_pool = this->pool_.empty() ? 0
                             : static_cast<Index>(std::lround(this->cfg_.multitask_negative_fraction * double(n)));
        const AirlBatch<S> pos = batch_of(target_buffer_, n);
        AirlBatch<S> neg = batch_of(policy_, n - n_pool, true);
        if (n_pool > 0) neg.append(batch_of(pool_buffer_, n_pool));
        return disc_.update(pos, neg);
    }

    // ---- the trainer's hooks ----
    void pretrain_reward(const Matrix<S>& all_obs, const Matrix<S>& all_act) { disc_.fit_input_scaler(all_obs, all_act); }

    /// The policy's transitions with, in the buffer's reward column, log pi
    /// of each at collection (on-policy agents record it; off-policy ones do
    /// not, and it is recomputed for each D batch).
    void store(const rl::Rollout<S>& rollout) {
        const TransitionBatch<S> t{rollout.obs, rollout.env_actions, rollout.next_obs,
                                   rl::OnPolicyAgent<Agent, Env> ? rollout.log_probs : Vector<S>::Zero(rollout.size())};
        policy_.add(t, std::span<const std::uint8_t>(rollout.terminated));
    }

    /// r = f - log pi; on-policy agents with log pi as the rollout recorded it
    /// (of the raw sample: a saturated action's tanh loses the raw sample,
    /// so recomputing log pi from the executed action would misstate it by
    /// orders of magnitude).
    void label(rl::Rollout<S>& rollout) {
        Vector<S> r = disc_.f(rollout.obs, rollout.env_actions, rollout.next_obs);
        if (reward_.form == AirlRewardForm::LogitMinusLogPi) r -= log_pi_of(rollout).transpose();
        check_finite(r, "Airl: rewards");
        rollout.rewards = std::move(r);
        rollout.labelled = true;
    }

    /// log pi of a rollout's actions: as recorded (on-policy agents), else recomputed.
    RowVector<S> log_pi_of(const rl::Rollout<S>& rollout) {
        if constexpr (rl::OnPolicyAgent<Agent, Env>)
            return rollout.log_probs.transpose();
        else
            return this->agent_.log_prob(rollout.obs, rollout.env_actions);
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

    void update_reward(IterationInfo& info, PhaseTimer& timer) {
        run_disc_steps(this->cfg_.disc_updates, [this] { return disc_step(); }, info);
        timer.lap("disc_update");
    }

    /// Checkpointed with the trainer's state.
    static auto parts(auto& m) { return std::tuple{Part{"disc", m.disc_}, Part{"policy_transitions", m.policy_}}; }

    AirlDiscriminator<S> disc_{this->eval_env_.obs_dim(), this->eval_env_.act_dim(), this->cfg_.discriminator, this->rng_};
    rl::ReplayBuffer<S> policy_{this->eval_env_.obs_dim(), this->eval_env_.act_dim(), this->cfg_.policy_buffer};
    rl::ReplayBuffer<S> target_buffer_ = rl::demo_replay_buffer(this->demos_, {this->target_});
    rl::ReplayBuffer<S> pool_buffer_ = rl::demo_replay_buffer(this->demos_, this->pool_);
    Reward reward_{&disc_, &this->agent_, this->cfg_.reward_form};
};

}  // namespace mpirl::irl
