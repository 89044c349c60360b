// mpirl/irl/goalpro.hpp
// Goal proximity (Lee et al. 2021, "Generalizable Imitation Learning from
// Observation via Inferring Goal Proximity") as a baseline: a proximity
// network trained to delta^(T - t) at step t of a target demo of length T and
// to 0 at policy states, and PPO by default on the reward P(s') - P(s) (the
// gain in proximity of each step). Stage 1 behaviour-clones the actor on the
// target demos and fits P on the demo states alone; stage 2 repeats: roll
// out, label with P and update the policy, update P on demo against policy
// states. Lee et al.'s ensemble uncertainty penalty is left out.
//
// P is a ProximityModel (outputs in [-1, 0]) regressed onto the labels
// shifted by -1: delta^(T - t) - 1 at demo states, -1 at policy states. The
// reward P(s') - P(s) is a difference, so the shift leaves it unchanged.
#pragma once

#include <cmath>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "mpirl/irl/trainer.hpp"
#include "mpirl/reward/proximity_model.hpp"
#include "mpirl/rl/ppo.hpp"

namespace mpirl::irl {

struct GoalProConfig {
    TrainOptions train;
    /// 2 x 256 tanh, lr 1e-3; batch_size states per step (half demo, half
    /// policy states online).
    reward::ProximityModelOptions proximity;
    /// Per-step decay of the proximity label delta^(T - t). Default
    /// exp(-1/1500) ~ 0.99933, for Maze2D's 1500-step horizon (demos run to
    /// the horizon, so T = 1500): of all delta it makes the label's slope at
    /// the first demo state largest (d/dt delta^(T - t) at t = 0 peaks at
    /// delta = exp(-1/T)); the first state is labelled e^-1 ~ 0.37, well
    /// clear of the policy states' 0. A smaller delta such as 0.995 labels
    /// the first ~1000 steps of a demo below 0.007, as good as 0: no signal
    /// far from the goal. For another horizon H use about exp(-1/H).
    double delta = 0.99933;

    // stage 1
    Stage1Options stage1;                  ///< the PPO-based methods' stage 1 (BC, normaliser, critic warm-up)
    Index prox_pretrain_iterations = 500;  ///< P steps on the demo states alone before the first rollout

    // stage 2, per iteration
    Index prox_iterations = 50;    ///< P steps per iteration (half demo, half policy states)
    Index policy_buffer = 20000;   ///< recent policy states kept as P's negatives

    void validate() const {
        ConfigCheck("GoalProConfig")
            .require(delta > 0.0 && delta <= 1.0, "delta must lie in (0, 1]", delta)
            .at_least(2, {{"proximity.batch_size", proximity.batch_size}})  // half demo, half policy states
            .at_least(0, {{"prox_pretrain_iterations", prox_pretrain_iterations}, {"prox_iterations", prox_iterations}})
            .at_least(1, {{"policy_buffer", policy_buffer}});
    }
};

/// GoalPro on the Trainer (Env and Agent as there; default agent PPO with 2 x 256 MLPs).
template <Environment Env, class Agent = rl::Ppo<typename Env::Scalar>>
class GoalPro : public Trainer<GoalPro<Env, Agent>, Env, Agent, GoalProConfig> {
    using Base = Trainer<GoalPro<Env, Agent>, Env, Agent, GoalProConfig>;
    friend Base;

public:
    using S = typename Env::Scalar;
    using Reward = reward::GoalProximityReward<S>;
    static constexpr std::string_view name = "goalpro";
    static constexpr std::string_view display_name = "GoalPro";  // in messages

    using Base::Base;  // (env, demos, target_task, cfg, agent or agent config, seed)

    reward::ProximityModel<S>& proximity() { return prox_; }
    Reward& reward() { return reward_; }
    /// Every target-demo state s_0..s_T (obs_dim x n) and its shifted label delta^(T - t) - 1.
    const Matrix<S>& demo_states() const { return demo_.states; }
    const Vector<S>& demo_labels() const { return demo_.labels; }

private:
    struct DemoLabels {
        Matrix<S> states;  // obs_dim x n
        Vector<S> labels;
    };
    /// Labels s_t of every target demo (t = 0..T, the final observation
    /// included) with delta^(T - t) - 1. Demos run to the horizon and the
    /// expert holds the goal once there, so a demo's late states all lie at
    /// the goal with labels rising to 0 at T: P fits their mean there, which
    /// is still above every state on the way, so P peaks at the goal and
    /// rises along the path, which is what the reward needs.
    static DemoLabels label_demo_states(const data::TaskDataset<S>& td, double delta) {
        Index n = 0;
        for (const auto& d : td.demos()) n += d.length() + 1;
        DemoLabels out{Matrix<S>(td.obs_dim(), n), Vector<S>(n)};
        Index c = 0;
        for (const auto& d : td.demos()) {
            const Index T = d.length();
            out.states.middleCols(c, T + 1) = d.observations().leftCols(T + 1);
            for (Index t = 0; t <= T; ++t)
                out.labels(c + t) = static_cast<S>(std::pow(delta, static_cast<double>(T - t)) - 1.0);
            c += T + 1;
        }
        return out;
    }

    /// Fills `n` columns of the batch, from `offset` on, with demo states and their labels.
    void sample_demo_states(Index n, Index offset) {
        for (Index k = 0; k < n; ++k) {
            const Index j = this->rng_.index(demo_.states.cols());
            batch_states_.col(offset + k) = demo_.states.col(j);
            batch_labels_(offset + k) = demo_.labels(j);
        }
    }

    // ---- the trainer's hooks ----
    /// P's steps on the demo states alone.
    void pretrain_reward(const Matrix<S>& all_obs, const Matrix<S>&) {
        prox_.fit_input_scaler(all_obs);
        const Index b = this->cfg_.proximity.batch_size;
        batch_states_.resize(this->demos_.obs_dim(), b);
        batch_labels_.resize(b);
        for (Index k = 0; k < this->cfg_.prox_pretrain_iterations; ++k) {
            sample_demo_states(b, 0);
            prox_.train_step(batch_states_, batch_labels_);
        }
    }

    /// One P step: half demo states with their labels, half recent policy states labelled -1.
    double prox_step() {
        const Index b = this->cfg_.proximity.batch_size, nd = b / 2, np = b - nd;
        batch_states_.resize(this->demos_.obs_dim(), b);
        batch_labels_.resize(b);
        sample_demo_states(nd, 0);
        policy_.sample(np, this->rng_, tmp_obs_, tmp_act_);
        batch_states_.rightCols(np) = tmp_obs_;
        batch_labels_.tail(np).setConstant(S(-1));
        return prox_.train_step(batch_states_, batch_labels_);
    }

    void store(const rl::Rollout<S>& rollout) { policy_.add(rollout.obs, rollout.env_actions); }

    void reward_diagnostics(const rl::Rollout<S>& rollout, IterationInfo& info) {
        info.diagnostics["reward/P"] = static_cast<double>(prox_.predict(rollout.obs).mean());
    }

    /// P's steps: demo states towards their labels, policy states towards -1.
    void update_reward(IterationInfo& info, PhaseTimer& timer) {
        const Index steps = this->cfg_.prox_iterations;
        double loss = 0;
        for (Index k = 0; k < steps; ++k) loss += prox_step();
        if (steps > 0) info.diagnostics["prox/loss"] = loss / static_cast<double>(steps);
        timer.lap("prox_update");
    }

    /// Checkpointed with the trainer's state.
    static auto parts(auto& m) { return std::tuple{Part{"prox", m.prox_}, Part{"policy_states", m.policy_}}; }

    reward::ProximityModel<S> prox_{this->eval_env_.obs_dim(), this->cfg_.proximity, this->rng_};
    data::PairBuffer<S> policy_{this->eval_env_.obs_dim(), this->eval_env_.act_dim(), this->cfg_.policy_buffer};  // recent policy states (their actions are kept but unused)
    Reward reward_{&prox_};
    const DemoLabels demo_ = label_demo_states(this->demos_.task(this->target_), this->cfg_.delta);
    Matrix<S> batch_states_, tmp_obs_, tmp_act_;
    Vector<S> batch_labels_;
};

}  // namespace mpirl::irl
