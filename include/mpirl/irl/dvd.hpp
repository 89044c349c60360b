// mpirl/irl/dvd.hpp
// DVD (Chen et al. 2021, "Learning Generalizable Robotic Reward Functions
// from 'In-The-Wild' Human Videos") as the paper's baseline: MPIRL's
// multi-task discriminator D(tau, s, a) trained offline only, on D U D_multi
// with same-task positives and other-task negatives, then frozen; PPO by
// default on the reward D(tau_T, s, a) of a target demo tau_T. Stage 1
// behaviour-clones the actor on the target demos and trains D; stage 2 is
// plain RL on the fixed reward.
#pragma once

#include <algorithm>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "mpirl/core/environment.hpp"
#include "mpirl/core/error.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/data/dataset.hpp"
#include "mpirl/irl/common.hpp"
#include "mpirl/reward/multitask_discriminator.hpp"
#include "mpirl/rl/ppo.hpp"
#include "mpirl/rl/rollout.hpp"

namespace mpirl::irl {

struct DvdConfig {
    TrainOptions train;
    /// LSTM 2 x 128, head 2 x 256 tanh, lr 1e-3; positives_per_task is
    /// overridden by disc_batch unless that is 0.
    MultiTaskDiscriminatorOptions discriminator;
    DemoConditioning conditioning = DemoConditioning::SampleOne;

    // stage 1
    bool bc_pretrain = true;  ///< behaviour-clone the actor mean on the target demos
    /// PPO-like agents: fit the observation normaliser on every demo state
    /// (D U D_multi) before BC, and freeze it (see MpirlConfig: without it
    /// the cloned policy collapses within the first rollouts).
    bool freeze_normalizer_on_demos = true;
    rl::BcOptions bc;                ///< epochs, minibatch, lr of BC
    Index disc_steps = 200;          ///< offline D gradient steps (docs/algorithms.md: 200), then D is frozen
    /// Pairs per offline D step over all tasks (positives + negatives,
    /// docs/algorithms.md: 128): positives_per_task = max(1, disc_batch / (2 K))
    /// for K tasks in D U D_multi. 0: keep discriminator.positives_per_task.
    Index disc_batch = 128;
    Index value_warmup_epochs = 10;  ///< PPO: fit the critic on the first rollout before its first update

    void validate() const {
        train.validate("DvdConfig");
        if (disc_steps < 0 || disc_batch < 0 || value_warmup_epochs < 0)
            throw InvalidArgument("DvdConfig: disc_steps, disc_batch and value_warmup_epochs must be >= 0");
    }
};

/// What the offline training of DVD's discriminator ended with.
struct DvdOfflineStats {
    Index steps = 0;
    double loss = 0.0;             ///< mean over the last min(steps, 20) steps
    double expert_accuracy = 0.0;  ///< same-task pairs with D > 0.5, same steps
    double other_accuracy = 0.0;   ///< other-task pairs with D < 0.5, same steps
};

/// DVD over an environment type and an RL algorithm type.
/// @tparam Env   models Environment (MultiTaskEnvironment: the target task is set on every copy)
/// @tparam Agent an OnlineAlgorithm over Env (default PPO with 2 x 256 MLPs);
///               PPO-like agents get BC pretraining and critic warm-up
template <Environment Env, class Agent = rl::Ppo<typename Env::Scalar>>
class Dvd : public OnlineMethod<Dvd<Env, Agent>, Env> {
    using Base = OnlineMethod<Dvd<Env, Agent>, Env>;
    friend Base;

public:
    using Scalar = typename Env::Scalar;
    using S = Scalar;
    using Reward = TargetDiscriminatorReward<S>;
    static constexpr std::string_view name = "dvd";
    static_assert(std::same_as<typename Agent::Scalar, S>, "Dvd: the agent's Scalar must be the environment's");

    /// @param env         a prototype of the target environment
    /// @param demos       target-task demos (task `target_task`) and the multi-task pool (every other
    ///                    task; at least one, else InvalidArgument: the offline D needs other-task negatives)
    /// @param agent       the RL algorithm, built for env's dimensions
    Dvd(const Env& env, MultiTaskDataset<S> demos, Index target_task, DvdConfig cfg, Agent agent, std::uint64_t seed)
        : Base(with_task(env, target_task), (cfg.validate(), cfg.train), seed, "Dvd"),
          cfg_(std::move(cfg)),
          demos_(std::move(demos)),
          target_(target_task),
          agent_(std::move(agent)),
          disc_(this->eval_env_.obs_dim(), this->eval_env_.act_dim(), disc_options(cfg_, demos_), this->rng_),
          reward_((check_inputs(), disc_), demos_, target_task, cfg_.conditioning) {
        for (Index i = 0; i < this->vec_.num_envs(); ++i) this->vec_.env(i) = this->eval_env_;
    }

    /// The same with the default agent built from `agent_config`.
    Dvd(const Env& env, MultiTaskDataset<S> demos, Index target_task, DvdConfig cfg = {},
        typename Agent::config_type agent_config = default_agent_config<Agent>(), std::uint64_t seed = 0)
        requires std::constructible_from<Agent, Index, Index, typename Agent::config_type, Rng&>
        : Dvd(env, std::move(demos), target_task, std::move(cfg), make_agent(env, agent_config, seed), seed) {}

    Dvd(const Dvd&) = delete;  // the reward model holds pointers into this object
    Dvd& operator=(const Dvd&) = delete;

    const DvdConfig& config() const { return cfg_; }
    Agent& agent() { return agent_; }
    const Agent& agent() const { return agent_; }
    Index env_steps() const { return agent_.total_steps(); }
    Index target_task() const { return target_; }
    const MultiTaskDataset<S>& demos() const { return demos_; }
    MultiTaskDiscriminator<S>& discriminator() { return disc_; }
    Reward& reward() { return reward_; }
    const DvdOfflineStats& offline_stats() const { return offline_; }

private:
    static Agent make_agent(const Env& env, const typename Agent::config_type& c, std::uint64_t seed) {
        Rng r(seed ^ 0xa9e47'5eedULL);
        return Agent(env.obs_dim(), env.act_dim(), c, r);
    }

    static MultiTaskDiscriminatorOptions disc_options(const DvdConfig& c, const MultiTaskDataset<S>& demos) {
        MultiTaskDiscriminatorOptions o = c.discriminator;
        const Index k = std::max<Index>(1, demos.num_tasks());
        if (c.disc_batch > 0) o.positives_per_task = std::max<Index>(1, c.disc_batch / (2 * k));
        return o;
    }

    void check_inputs() const {
        check_demos(demos_, target_, this->eval_env_.obs_dim(), this->eval_env_.act_dim(), "Dvd");
        if (pool_tasks(demos_, target_).empty())
            throw InvalidArgument("Dvd: needs multi-task demos (D_multi, at least one task besides the target task " +
                                  std::to_string(target_) + "): its discriminator's negatives are other tasks' pairs");
    }

    // ---- stage 1 ----
    void pretrain() {
        auto [t_obs, t_act] = stack_pairs_of(demos_, {target_});
        auto [all_obs, all_act] = stack_pairs_of(demos_, demos_.task_ids());
        disc_.fit_input_scaler(all_obs, all_act);
        Rng bc_rng = this->stage1_rng();
        detail::init_actor_from_demos(agent_, all_obs, t_obs, t_act, cfg_.freeze_normalizer_on_demos, cfg_.bc_pretrain,
                                      cfg_.bc, bc_rng);
        // same-task positives, other-task negatives; no policy data, ever
        const Index tail = std::min<Index>(cfg_.disc_steps, 20);
        offline_ = DvdOfflineStats{};
        offline_.steps = cfg_.disc_steps;
        for (Index k = 0; k < cfg_.disc_steps; ++k) {
            const auto st = disc_.update_from(demos_, nullptr, nullptr, this->rng_);
            if (k >= cfg_.disc_steps - tail) {
                offline_.loss += st.loss / static_cast<double>(tail);
                offline_.expert_accuracy += st.expert_accuracy / static_cast<double>(tail);
                offline_.other_accuracy += st.other_accuracy / static_cast<double>(tail);
            }
        }
    }

    // ---- stage 2: RL on the frozen D ----
    void iterate(IterationInfo& info) {
        PhaseTimer timer(info);
        rl::Rollout<S> rollout = agent_.collect(this->vec_, this->opt_.rollout_steps, this->rng_);
        timer.lap("collect");
        detail::add_rollout_stats(info, rollout);
        rl::label_rollout(rollout, reward_, this->rng_);
        info.diagnostics["reward/D"] = static_cast<double>(rollout.rewards.mean());
        info.diagnostics["reward/mean"] = static_cast<double>(rollout.rewards.mean());
        timer.lap("label");
        detail::update_policy(agent_, rollout, reward_, this->iteration_ == 0, cfg_.value_warmup_epochs, info,
                              this->rng_);
        timer.lap("policy_update");
    }

    void save_state(ArchiveWriter& w) const {
        agent_.save(w, "agent");
        disc_.save(w, "disc");
        w.write_i64("offline.steps", offline_.steps);
        w.write_f64("offline.loss", offline_.loss);
        w.write_f64("offline.expert_acc", offline_.expert_accuracy);
        w.write_f64("offline.other_acc", offline_.other_accuracy);
    }
    void load_state(ArchiveReader& r) {
        agent_.load(r, "agent");
        disc_.load(r, "disc");
        offline_.steps = r.read_i64("offline.steps");
        offline_.loss = r.read_f64("offline.loss");
        offline_.expert_accuracy = r.read_f64("offline.expert_acc");
        offline_.other_accuracy = r.read_f64("offline.other_acc");
    }

    DvdConfig cfg_;
    MultiTaskDataset<S> demos_;
    Index target_;
    Agent agent_;
    MultiTaskDiscriminator<S> disc_;
    Reward reward_;
    DvdOfflineStats offline_;
};

}  // namespace mpirl::irl
