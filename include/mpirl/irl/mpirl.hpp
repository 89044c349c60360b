// mpirl/irl/mpirl.hpp
// MPIRL (paper section 5): a multi-task discriminator D(tau, s, a) with an
// LSTM demo encoder, a proximity reward P(s) in [-1, 0] trained on
// backward-relabelled pseudo-labels, the reward R = D + lambda * P, and an RL
// algorithm (PPO by default) trained on it. Stage 1 behaviour-clones the
// actor on the target demos and pretrains P (and optionally D offline);
// stage 2 repeats: roll out, label with R and update the policy, update D,
// update P, relabel. The ablations are options of the reward
// (MpirlRewardOptions::use_discriminator / use_proximity).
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
#include "mpirl/reward/mpirl_reward.hpp"
#include "mpirl/reward/multitask_discriminator.hpp"
#include "mpirl/reward/proximity_dataset.hpp"
#include "mpirl/reward/proximity_model.hpp"
#include "mpirl/rl/algorithm.hpp"
#include "mpirl/rl/checkpoint.hpp"
#include "mpirl/rl/ppo.hpp"
#include "mpirl/rl/rollout.hpp"

namespace mpirl::irl {

struct MpirlConfig {
    TrainOptions train;
    MpirlRewardOptions reward;                     ///< lambda_prox (default 1), shaping, ablations
    MultiTaskDiscriminatorOptions discriminator;   ///< LSTM 2 x 128, head 2 x 256 tanh, lr 1e-3
    DemoConditioning conditioning = DemoConditioning::SampleOne;
    ProximityModelOptions proximity;               ///< 2 x 256 tanh, lr 1e-3
    ProximityOptions proximity_data;               ///< gamma (default 1/1500, Maze2D's horizon), relabel batch, mode
    double c_thresh = 0.5;                         ///< D above this marks an expert state in relabelling

    // stage 1
    bool bc_pretrain = true;       ///< behaviour-clone the actor mean on the target demos (paper Eq. 5)
    /// PPO-like agents: fit the observation normaliser on every demo state
    /// (D U D_multi, which cover the task variations) before BC, and freeze
    /// it, so the cloned policy's inputs do not drift when rollouts arrive.
    /// With 2 target demos alone the running statistics move so far in the
    /// first rollouts that the cloned policy falls apart (measured on Maze2D:
    /// 90% -> 10% deterministic success within 10k steps).
    bool freeze_normalizer_on_demos = true;
    rl::BcOptions bc;              ///< epochs, minibatch, lr of BC
    Index prox_pretrain_epochs = 10;    ///< epochs of P pretraining, relabelling after each
    Index prox_epoch_iterations = 50;   ///< gradient steps per epoch (paper: 50)
    Index disc_pretrain_steps = 200;    ///< offline D steps on D U D_multi before stage 2 (0: none)
    Index value_warmup_epochs = 10;     ///< PPO: fit the critic on the first rollout before its first update

    // stage 2, per iteration
    Index disc_updates = 5;         ///< D gradient steps per iteration
    Index prox_iterations = 50;     ///< P gradient steps per iteration (one epoch)
    Index relabel_passes = 1;       ///< relabelling passes (of proximity_data.relabel_batch anchors) per iteration
    Index policy_buffer = 20000;    ///< recent policy pairs kept as D's negatives

    void validate() const {
        train.validate("MpirlConfig");
        if (!(c_thresh > 0.0 && c_thresh < 1.0)) throw InvalidArgument("MpirlConfig: c_thresh must lie in (0, 1)");
        if (prox_pretrain_epochs < 0 || prox_epoch_iterations < 1 || disc_pretrain_steps < 0 ||
            value_warmup_epochs < 0 || disc_updates < 0 || prox_iterations < 0 || relabel_passes < 0 ||
            policy_buffer < 1)
            throw InvalidArgument("MpirlConfig: step counts must be >= 0 (policy_buffer and prox_epoch_iterations >= 1)");
    }
};


/// MPIRL over an environment type and an RL algorithm type.
/// @tparam Env   models Environment (MultiTaskEnvironment: the target task is set on every copy)
/// @tparam Agent an OnlineAlgorithm over Env (default PPO with 2 x 256 MLPs, the paper's);
///               PPO-like agents get BC pretraining and critic warm-up
template <Environment Env, class Agent = rl::Ppo<typename Env::Scalar>>
class Mpirl : public OnlineMethod<Mpirl<Env, Agent>, Env> {
    using Base = OnlineMethod<Mpirl<Env, Agent>, Env>;
    friend Base;

public:
    using Scalar = typename Env::Scalar;
    using S = Scalar;
    using Reward = MpirlReward<S>;
    static constexpr std::string_view name = "mpirl";
    static_assert(std::same_as<typename Agent::Scalar, S>, "Mpirl: the agent's Scalar must be the environment's");

    /// @param env         a prototype of the target environment
    /// @param demos       target-task demos (task `target_task`) and the multi-task pool (every other task)
    /// @param agent       the RL algorithm, built for env's dimensions
    Mpirl(const Env& env, MultiTaskDataset<S> demos, Index target_task, MpirlConfig cfg, Agent agent,
          std::uint64_t seed)
        : Base(with_task(env, target_task), (cfg.validate(), cfg.train), seed, "Mpirl"),
          cfg_(std::move(cfg)),
          demos_(std::move(demos)),
          target_(target_task),
          agent_(std::move(agent)),
          disc_(this->eval_env_.obs_dim(), this->eval_env_.act_dim(), cfg_.discriminator, this->rng_),
          prox_(this->eval_env_.obs_dim(), cfg_.proximity, this->rng_),
          dprox_(this->eval_env_.obs_dim(), this->eval_env_.act_dim(), cfg_.proximity_data),
          policy_(this->eval_env_.obs_dim(), this->eval_env_.act_dim(), cfg_.policy_buffer),
          disc_reward_((check_demos(demos_, target_task, this->eval_env_.obs_dim(), this->eval_env_.act_dim(), "Mpirl"),
                        disc_),
                       demos_, target_task, cfg_.conditioning),
          reward_(disc_reward_, prox_, cfg_.reward) {
        for (Index i = 0; i < this->vec_.num_envs(); ++i) this->vec_.env(i) = this->eval_env_;
    }

    /// The same with the default agent built from `agent_config`.
    Mpirl(const Env& env, MultiTaskDataset<S> demos, Index target_task, MpirlConfig cfg = {},
          typename Agent::config_type agent_config = default_agent_config<Agent>(), std::uint64_t seed = 0)
        requires std::constructible_from<Agent, Index, Index, typename Agent::config_type, Rng&>
        : Mpirl(env, std::move(demos), target_task, std::move(cfg), make_agent(env, agent_config, seed), seed) {}

    Mpirl(const Mpirl&) = delete;  // the reward models hold pointers into this object
    Mpirl& operator=(const Mpirl&) = delete;

    const MpirlConfig& config() const { return cfg_; }
    Agent& agent() { return agent_; }
    const Agent& agent() const { return agent_; }
    Index env_steps() const { return agent_.total_steps(); }
    Index target_task() const { return target_; }
    const MultiTaskDataset<S>& demos() const { return demos_; }
    MultiTaskDiscriminator<S>& discriminator() { return disc_; }
    TargetDiscriminatorReward<S>& discriminator_reward() { return disc_reward_; }
    ProximityModel<S>& proximity() { return prox_; }
    ProximityDataset<S>& proximity_data() { return dprox_; }
    Reward& reward() { return reward_; }

private:
    static Agent make_agent(const Env& env, const typename Agent::config_type& c, std::uint64_t seed) {
        Rng r(seed ^ 0xa9e47'5eedULL);
        return Agent(env.obs_dim(), env.act_dim(), c, r);
    }

    Vector<S> is_expert_flags(const Matrix<S>& s, const Matrix<S>& a) {
        const Vector<S> d = disc_reward_.probability(s, a, this->rng_);
        Vector<S> f(d.size());
        for (Index i = 0; i < d.size(); ++i) f(i) = d(i) > static_cast<S>(cfg_.c_thresh) ? S(1) : S(0);
        return f;
    }

    Index relabel_once() {
        return dprox_.relabel([this](const Matrix<S>& s) { return prox_.predict(s); },
                              [this](const Matrix<S>& s, const Matrix<S>& a) {
                                  const Vector<S> f = is_expert_flags(s, a);
                                  std::vector<std::uint8_t> out(static_cast<std::size_t>(f.size()));
                                  for (Index i = 0; i < f.size(); ++i) out[static_cast<std::size_t>(i)] = f(i) > S(0);
                                  return out;
                              },
                              this->rng_);
    }

    // ---- stage 1 ----
    void pretrain() {
        const std::vector<Index> pool = pool_tasks(demos_, target_);
        auto [t_obs, t_act] = stack_pairs_of(demos_, {target_});
        auto [all_obs, all_act] = stack_pairs_of(demos_, demos_.task_ids());
        disc_.fit_input_scaler(all_obs, all_act);
        prox_.fit_input_scaler(all_obs);
        for (const auto& d : demos_.task(target_).demos())
            dprox_.add_target(d.observations().leftCols(d.length()), d.actions());
        for (Index t : pool)
            for (const auto& d : demos_.task(t).demos())
                dprox_.add_multitask(d.observations().leftCols(d.length()), d.actions());
        Rng bc_rng = this->stage1_rng();
        detail::init_actor_from_demos(agent_, all_obs, t_obs, t_act, cfg_.freeze_normalizer_on_demos, cfg_.bc_pretrain,
                                      cfg_.bc, bc_rng);
        if (!pool.empty())
            for (Index k = 0; k < cfg_.disc_pretrain_steps; ++k) disc_.update_from(demos_, nullptr, nullptr, this->rng_);
        const bool disc_ready = cfg_.disc_pretrain_steps > 0 && !pool.empty();
        for (Index e = 0; e < cfg_.prox_pretrain_epochs; ++e) {
            prox_.train(dprox_, cfg_.prox_epoch_iterations, this->rng_);
            if (disc_ready)
                relabel_once();
            else
                dprox_.relabel([this](const Matrix<S>& s) { return prox_.predict(s); }, this->rng_);
        }
    }

    // ---- stage 2 ----
    void iterate(IterationInfo& info) {
        PhaseTimer timer(info);
        rl::Rollout<S> rollout = agent_.collect(this->vec_, this->opt_.rollout_steps, this->rng_);
        timer.lap("collect");
        detail::add_rollout_stats(info, rollout);
        policy_.add(rollout.obs, rollout.env_actions);
        for (const auto& ep : rollout.episodes) {
            const Index T = ep.length();
            if (T == 0) continue;
            const Matrix<S> states = ep.obs.leftCols(T);
            dprox_.add_policy(states, ep.act, prox_.predict(states));
        }
        timer.lap("store");
        // 2. label with R = D + lambda P and update the policy
        rl::label_rollout(rollout, reward_, this->rng_);
        {
            const auto tr = rollout.transitions();
            const auto terms = reward_.terms(tr, this->rng_);
            info.diagnostics["reward/D"] = static_cast<double>(terms.discriminator.mean());
            info.diagnostics["reward/P"] = static_cast<double>(terms.proximity.mean());
            info.diagnostics["reward/mean"] = static_cast<double>(rollout.rewards.mean());
        }
        timer.lap("label");
        detail::update_policy(agent_, rollout, reward_, this->iteration_ == 0, cfg_.value_warmup_epochs, info,
                              this->rng_);
        timer.lap("policy_update");
        // 3. update D (policy pairs are negatives for every task)
        if (cfg_.reward.use_discriminator || cfg_.reward.use_proximity) {
            const Matrix<S> po = policy_.observations(), pa = policy_.actions();
            double loss = 0, acc_e = 0, acc_o = 0;
            for (Index k = 0; k < cfg_.disc_updates; ++k) {
                const auto st = disc_.update_from(demos_, &po, &pa, this->rng_);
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
        }
        timer.lap("disc_update");
        // 4. update P on the current labels; 5. relabel
        if (cfg_.reward.use_proximity) {
            if (cfg_.prox_iterations > 0)
                info.diagnostics["prox/loss"] = prox_.train(dprox_, cfg_.prox_iterations, this->rng_);
            timer.lap("prox_update");
            Index flagged = 0;
            for (Index k = 0; k < cfg_.relabel_passes; ++k) flagged += relabel_once();
            info.diagnostics["prox/new_expert_states"] = static_cast<double>(flagged);
            timer.lap("relabel");
        }
    }

    void save_state(ArchiveWriter& w) const {
        agent_.save(w, "agent");
        disc_.save(w, "disc");
        prox_.save(w, "prox");
        dprox_.save(w, "dprox");
        policy_.save(w, "policy_pairs");
    }
    void load_state(ArchiveReader& r) {
        agent_.load(r, "agent");
        disc_.load(r, "disc");
        prox_.load(r, "prox");
        dprox_.load(r, "dprox");
        policy_.load(r, "policy_pairs");
    }

    MpirlConfig cfg_;
    MultiTaskDataset<S> demos_;
    Index target_;
    Agent agent_;
    MultiTaskDiscriminator<S> disc_;
    ProximityModel<S> prox_;
    ProximityDataset<S> dprox_;
    PairBuffer<S> policy_;
    TargetDiscriminatorReward<S> disc_reward_;
    Reward reward_;
};

}  // namespace mpirl::irl
