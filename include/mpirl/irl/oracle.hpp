// mpirl/irl/oracle.hpp
// The reference the learned rewards are measured against: the same stage 1
// as the PPO-based IRL methods (normaliser fitted on every demo state and
// frozen, BC of the actor on the target demos), then RL on the environment's
// own reward. It is not an IRL method (it reads the true reward, which no
// IRL method may); it answers "how far can the RL fine-tuning itself go from
// this start in this budget", which separates a reward's failure from the
// RL algorithm's.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "mpirl/core/environment.hpp"
#include "mpirl/core/error.hpp"
#include "mpirl/core/reward_model.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/data/dataset.hpp"
#include "mpirl/irl/common.hpp"
#include "mpirl/rl/ppo.hpp"
#include "mpirl/rl/rollout.hpp"

namespace mpirl::irl {

struct OracleConfig {
    TrainOptions train;
    bool bc_pretrain = true;                 ///< behaviour-clone the actor mean on the target demos
    bool freeze_normalizer_on_demos = true;  ///< as MpirlConfig: fit on every demo state, then freeze
    rl::BcOptions bc;                        ///< epochs, minibatch, lr of BC
    Index value_warmup_epochs = 10;          ///< PPO: fit the critic on the first rollout before its first update

    void validate() const {
        train.validate("OracleConfig");
        if (value_warmup_epochs < 0) throw InvalidArgument("OracleConfig: value_warmup_epochs must be >= 0");
    }
};

/// RL on the environment's true reward from the IRL methods' stage 1.
/// @tparam Env   models Environment (MultiTaskEnvironment: the target task is set on every copy)
/// @tparam Agent an OnlineAlgorithm over Env (default PPO with 2 x 256 MLPs)
template <Environment Env, class Agent = rl::Ppo<typename Env::Scalar>>
class Oracle : public OnlineMethod<Oracle<Env, Agent>, Env> {
    using Base = OnlineMethod<Oracle<Env, Agent>, Env>;
    friend Base;

public:
    using Scalar = typename Env::Scalar;
    using S = Scalar;
    static constexpr std::string_view name = "oracle";
    static_assert(std::same_as<typename Agent::Scalar, S>, "Oracle: the agent's Scalar must be the environment's");

    /// @param demos the target-task demos (BC) and any pool (used only to fit the normaliser, as the IRL methods do)
    Oracle(const Env& env, MultiTaskDataset<S> demos, Index target_task, OracleConfig cfg, Agent agent,
           std::uint64_t seed)
        : Base(with_task(env, target_task), (cfg.validate(), cfg.train), seed, "Oracle"),
          cfg_(std::move(cfg)),
          demos_(std::move(demos)),
          target_(target_task),
          agent_(std::move(agent)) {
        check_demos(demos_, target_task, this->eval_env_.obs_dim(), this->eval_env_.act_dim(), "Oracle");
        for (Index i = 0; i < this->vec_.num_envs(); ++i) this->vec_.env(i) = this->eval_env_;
    }

    /// The same with the default agent built from `agent_config`.
    Oracle(const Env& env, MultiTaskDataset<S> demos, Index target_task, OracleConfig cfg = {},
           typename Agent::config_type agent_config = default_agent_config<Agent>(), std::uint64_t seed = 0)
        requires std::constructible_from<Agent, Index, Index, typename Agent::config_type, Rng&>
        : Oracle(env, std::move(demos), target_task, std::move(cfg), make_agent(env, agent_config, seed), seed) {}

    const OracleConfig& config() const { return cfg_; }
    Agent& agent() { return agent_; }
    const Agent& agent() const { return agent_; }
    Index env_steps() const { return agent_.total_steps(); }
    Index target_task() const { return target_; }

private:
    static Agent make_agent(const Env& env, const typename Agent::config_type& c, std::uint64_t seed) {
        Rng r(seed ^ 0xa9e47'5eedULL);  // MPIRL's: at the same seed the Oracle starts from MPIRL's networks
        return Agent(env.obs_dim(), env.act_dim(), c, r);
    }

    void pretrain() {
        auto [t_obs, t_act] = stack_pairs_of(demos_, {target_});
        auto [all_obs, all_act] = stack_pairs_of(demos_, demos_.task_ids());
        Rng bc_rng = this->stage1_rng();
        detail::init_actor_from_demos(agent_, all_obs, t_obs, t_act, cfg_.freeze_normalizer_on_demos, cfg_.bc_pretrain,
                                      cfg_.bc, bc_rng);
    }

    void iterate(IterationInfo& info) {
        PhaseTimer timer(info);
        rl::Rollout<S> rollout = agent_.collect(this->vec_, this->opt_.rollout_steps, this->rng_);
        timer.lap("collect");
        detail::add_rollout_stats(info, rollout);
        rl::label_rollout(rollout, reward_, this->rng_);
        info.diagnostics["reward/mean"] = static_cast<double>(rollout.rewards.mean());
        timer.lap("label");
        detail::update_policy(agent_, rollout, reward_, this->iteration_ == 0, cfg_.value_warmup_epochs, info,
                              this->rng_);
        timer.lap("policy_update");
    }

    void save_state(ArchiveWriter& w) const { agent_.save(w, "agent"); }
    void load_state(ArchiveReader& r) { agent_.load(r, "agent"); }

    OracleConfig cfg_;
    MultiTaskDataset<S> demos_;
    Index target_;
    Agent agent_;
    EnvironmentReward<S> reward_{};
};

}  // namespace mpirl::irl
