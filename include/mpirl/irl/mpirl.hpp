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

#include "mpirl/irl/trainer.hpp"
#include "mpirl/reward/mpirl_reward.hpp"
#include "mpirl/reward/multitask_discriminator.hpp"
#include "mpirl/reward/proximity_dataset.hpp"
#include "mpirl/reward/proximity_model.hpp"
#include "mpirl/rl/ppo.hpp"

namespace mpirl::irl {

struct MpirlConfig {
    TrainOptions train;
    reward::MpirlRewardOptions reward;                     ///< lambda_prox (default 1), shaping, ablations
    reward::MultiTaskDiscriminatorOptions discriminator;   ///< LSTM 2 x 128, head 2 x 256 tanh, lr 1e-3
    reward::DemoConditioning conditioning = reward::DemoConditioning::SampleOne;
    reward::ProximityModelOptions proximity;               ///< 2 x 256 tanh, lr 1e-3
    reward::ProximityOptions proximity_data;               ///< gamma (default 1/1500, Maze2D's horizon), relabel batch, mode
    double c_thresh = 0.5;                         ///< D above this marks an expert state in relabelling
    /// Ours as an option (goal_prox_il cuts its demos at the goal): P's
    /// expert states are each target demo's states up to the first one in
    /// which success holds, plus this many more; -1 (the default) keeps the
    /// whole demo. D always sees whole demos; demos without a recorded
    /// success step (data::Trajectory::first_success) are kept whole.
    Index target_cut_after_success = -1;

    // stage 1
    Stage1Options stage1;               ///< BC of the actor (paper Eq. 5), normaliser, critic warm-up
    Index prox_pretrain_epochs = 10;    ///< epochs of P pretraining, relabelling after each
    Index prox_epoch_iterations = 50;   ///< gradient steps per epoch (paper: 50)
    Index disc_pretrain_steps = 200;    ///< offline D steps on D U D_multi before stage 2 (0: none)

    // stage 2, per iteration
    Index disc_updates = 5;         ///< D gradient steps per iteration
    Index prox_iterations = 50;     ///< P gradient steps per iteration (one epoch)
    Index relabel_passes = 1;       ///< relabelling passes (of proximity_data.relabel_batch anchors) per iteration
    Index policy_buffer = 20000;    ///< recent policy pairs kept as D's negatives
    /// Ours as an option (robot-learning's GAIL): D's policy negatives are the
    /// current rollout's pairs only, not a FIFO of the last policy_buffer.
    bool current_rollout_negatives = false;

    void validate() const {
        ConfigCheck("MpirlConfig")
            .require(c_thresh > 0.0 && c_thresh < 1.0, "c_thresh must lie in (0, 1)", c_thresh)
            .require(target_cut_after_success >= -1, "target_cut_after_success must be >= -1 (-1: no cut)",
                     static_cast<double>(target_cut_after_success))
            .at_least(0, {{"prox_pretrain_epochs", prox_pretrain_epochs}, {"disc_pretrain_steps", disc_pretrain_steps},
                          {"disc_updates", disc_updates}, {"prox_iterations", prox_iterations},
                          {"relabel_passes", relabel_passes}})
            .at_least(1, {{"prox_epoch_iterations", prox_epoch_iterations}, {"policy_buffer", policy_buffer}});
    }
};

/// MPIRL on the Trainer (Env and Agent as there; default agent PPO with 2 x 256 MLPs, the
/// paper's; an off-policy agent such as rl::Sac<float> works too).
template <Environment Env, class Agent = rl::Ppo<typename Env::Scalar>>
class Mpirl : public Trainer<Mpirl<Env, Agent>, Env, Agent, MpirlConfig> {
    using Base = Trainer<Mpirl<Env, Agent>, Env, Agent, MpirlConfig>;
    friend Base;

public:
    using S = typename Env::Scalar;
    using Reward = reward::MpirlReward<S>;
    static constexpr std::string_view name = "mpirl";

    using Base::Base;  // (env, demos, target_task, cfg, agent or agent config, seed)

    reward::MultiTaskDiscriminator<S>& discriminator() { return disc_; }
    reward::TargetDiscriminatorReward<S>& discriminator_reward() { return disc_reward_; }
    reward::ProximityModel<S>& proximity() { return prox_; }
    reward::ProximityDataset<S>& proximity_data() { return dprox_; }
    Reward& reward() { return reward_; }
    const data::PairBuffer<S>& policy_pairs() const { return policy_; }

private:
    /// One relabelling pass of P's data, with D's expert flags (D > c_thresh).
    Index relabel_once() {
        return dprox_.relabel([this](const Matrix<S>& s) { return prox_.predict(s); },
                              [this](const Matrix<S>& s, const Matrix<S>& a) {
                                  const Vector<S> d = disc_reward_.probability(s, a, this->rng_);
                                  std::vector<std::uint8_t> flags(static_cast<std::size_t>(d.size()));
                                  for (Index i = 0; i < d.size(); ++i)
                                      flags[static_cast<std::size_t>(i)] = d(i) > static_cast<S>(this->cfg_.c_thresh);
                                  return flags;
                              },
                              this->rng_);
    }

    /// How many of a target demo's states P's data takes as expert states.
    Index prox_states_of(const data::Trajectory<S>& d) const {
        const Index cut = this->cfg_.target_cut_after_success;
        if (cut < 0 || d.first_success() < 0) return d.length();
        return std::min(d.length(), d.first_success() + 2 + cut);  // observation first_success + 1 is the first success
    }

    // ---- the trainer's hooks ----
    /// P's data (target and pool demos), D's offline pretraining, then P's
    /// pretraining epochs, each followed by a relabelling pass (with D's
    /// expert flags once D is pretrained).
    void pretrain_reward(const Matrix<S>& all_obs, const Matrix<S>& all_act) {
        const MpirlConfig& c = this->cfg_;
        disc_.fit_input_scaler(all_obs, all_act);
        prox_.fit_input_scaler(all_obs);
        for (const auto& d : this->demos_.task(this->target_).demos()) {
            const Index n = prox_states_of(d);
            dprox_.add_target(d.observations().leftCols(n), d.actions().leftCols(n));
        }
        for (Index t : this->pool_)
            for (const auto& d : this->demos_.task(t).demos())
                dprox_.add_multitask(d.observations().leftCols(d.length()), d.actions());
        const bool pool = !this->pool_.empty();
        if (pool)
            for (Index k = 0; k < c.disc_pretrain_steps; ++k) disc_.update_from(this->demos_, nullptr, nullptr, this->rng_);
        const bool disc_ready = c.disc_pretrain_steps > 0 && pool;
        for (Index e = 0; e < c.prox_pretrain_epochs; ++e) {
            prox_.train(dprox_, c.prox_epoch_iterations, this->rng_);
            if (disc_ready)
                relabel_once();
            else
                dprox_.relabel([this](const Matrix<S>& s) { return prox_.predict(s); }, this->rng_);
        }
    }

    /// Policy pairs for D's negatives; policy episodes for P's data, at P's prediction (or -1).
    void store(const rl::Rollout<S>& rollout) {
        if (this->cfg_.current_rollout_negatives)
            policy_.replace(rollout.obs, rollout.env_actions);
        else
            policy_.add(rollout.obs, rollout.env_actions);
        const bool predicted = this->cfg_.proximity_data.policy_label == reward::PolicyLabel::Prediction;
        for (const auto& ep : rollout.episodes) {
            const Index T = ep.length();
            if (T == 0) continue;
            const Matrix<S> states = ep.obs.leftCols(T);
            dprox_.add_policy(states, ep.act, predicted ? prox_.predict(states) : Vector<S>::Constant(T, S(-1)));
        }
    }

    /// The reward's terms on the rollout, and probes of D and P (ours): D's
    /// mean on target-demo pairs and on pool-demo pairs, P's mean on target
    /// states, and P's drift from its labels on stored policy states. The
    /// probes draw from their own stream, so they change no result.
    void reward_diagnostics(const rl::Rollout<S>& rollout, IterationInfo& info) {
        const auto terms = reward_.terms(rollout.transitions(), this->rng_);
        info.diagnostics["reward/D"] = static_cast<double>(terms.discriminator.mean());
        info.diagnostics["reward/P"] = static_cast<double>(terms.proximity.mean());
        constexpr Index n = 256;
        Rng probe(0x5851f42d4c957f2dULL ^ static_cast<std::uint64_t>(this->env_steps()));
        const auto target = this->demos_.sample_pairs(this->target_, n, probe);
        const bool pool = !this->pool_.empty();
        Matrix<S> obs = target.obs, act = target.act;
        if (pool) {
            Matrix<S> po, pa;
            data::sample_pairs_over(this->demos_, this->pool_, n, probe, po, pa);
            obs.conservativeResize(Eigen::NoChange, 2 * n);
            act.conservativeResize(Eigen::NoChange, 2 * n);
            obs.rightCols(n) = po;
            act.rightCols(n) = pa;
        }
        const Vector<S> d = disc_reward_.probability(obs, act, probe);
        info.diagnostics["disc/D_target_demos"] = static_cast<double>(d.head(n).mean());
        if (pool) info.diagnostics["disc/D_pool_demos"] = static_cast<double>(d.tail(n).mean());
        info.diagnostics["prox/P_target_demos"] = static_cast<double>(prox_.predict(target.obs).mean());
        info.diagnostics["prox/flagged_states"] = static_cast<double>(dprox_.num_flagged());
        if (dprox_.num_policy_states() > 0) {
            Matrix<S> ps;
            Vector<S> labels;
            dprox_.sample_policy(n, probe, ps, labels);
            info.diagnostics["prox/label_minus_P_policy"] = static_cast<double>((labels - prox_.predict(ps)).mean());
        }
    }

    /// D's steps (policy pairs are negatives for every task), P's steps on
    /// the current labels, then relabelling.
    void update_reward(IterationInfo& info, PhaseTimer& timer) {
        const MpirlConfig& c = this->cfg_;
        if (c.reward.use_discriminator || c.reward.use_proximity) {
            const Matrix<S> po = policy_.observations(), pa = policy_.actions();
            run_disc_steps(c.disc_updates, [&] { return disc_.update_from(this->demos_, &po, &pa, this->rng_); }, info);
        }
        timer.lap("disc_update");
        if (c.reward.use_proximity) {
            if (c.prox_iterations > 0) info.diagnostics["prox/loss"] = prox_.train(dprox_, c.prox_iterations, this->rng_);
            timer.lap("prox_update");
            Index flagged = 0;
            for (Index k = 0; k < c.relabel_passes; ++k) flagged += relabel_once();
            info.diagnostics["prox/new_expert_states"] = static_cast<double>(flagged);
            timer.lap("relabel");
        }
    }

    /// Checkpointed with the trainer's state.
    static auto parts(auto& m) { return std::tuple{Part{"disc", m.disc_}, Part{"prox", m.prox_}, Part{"dprox", m.dprox_},
                                                 Part{"policy_pairs", m.policy_}}; }

    reward::MultiTaskDiscriminator<S> disc_{this->eval_env_.obs_dim(), this->eval_env_.act_dim(), this->cfg_.discriminator, this->rng_};
    reward::ProximityModel<S> prox_{this->eval_env_.obs_dim(), this->cfg_.proximity, this->rng_};
    reward::ProximityDataset<S> dprox_{this->eval_env_.obs_dim(), this->eval_env_.act_dim(), this->cfg_.proximity_data};
    data::PairBuffer<S> policy_{this->eval_env_.obs_dim(), this->eval_env_.act_dim(), this->cfg_.policy_buffer};
    reward::TargetDiscriminatorReward<S> disc_reward_{disc_, this->demos_, this->target_, this->cfg_.conditioning};
    Reward reward_{disc_reward_, prox_, this->cfg_.reward};
};

}  // namespace mpirl::irl
