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

#include "mpirl/irl/trainer.hpp"
#include "mpirl/reward/multitask_discriminator.hpp"
#include "mpirl/rl/ppo.hpp"

namespace mpirl::irl {

struct DvdConfig {
    TrainOptions train;
    /// LSTM 2 x 128, head 2 x 256 tanh, lr 1e-3; positives_per_task is
    /// overridden by disc_batch unless that is 0.
    reward::MultiTaskDiscriminatorOptions discriminator;
    reward::DemoConditioning conditioning = reward::DemoConditioning::SampleOne;

    // stage 1
    Stage1Options stage1;            ///< the PPO-based methods' stage 1 (BC, normaliser, critic warm-up)
    Index disc_steps = 200;          ///< offline D gradient steps (docs/algorithms.md: 200), then D is frozen
    /// Pairs per offline D step over all tasks (positives + negatives,
    /// docs/algorithms.md: 128): positives_per_task = max(1, disc_batch / (2 K))
    /// for K tasks in D U D_multi. 0: keep discriminator.positives_per_task.
    Index disc_batch = 128;

    void validate() const {
        ConfigCheck("DvdConfig").at_least(0, {{"disc_steps", disc_steps}, {"disc_batch", disc_batch}});
    }
};

/// What the offline training of DVD's discriminator ended with.
struct DvdOfflineStats {
    Index steps = 0;
    double loss = 0.0;             ///< mean over the last min(steps, 20) steps
    double expert_accuracy = 0.0;  ///< same-task pairs with D > 0.5, same steps
    double other_accuracy = 0.0;   ///< other-task pairs with D < 0.5, same steps

    void save(ArchiveWriter& w, std::string_view key) const {
        const std::string k(key);
        w.write_i64(k + ".steps", steps);
        w.write_f64(k + ".loss", loss);
        w.write_f64(k + ".expert_acc", expert_accuracy);
        w.write_f64(k + ".other_acc", other_accuracy);
    }
    void load(ArchiveReader& r, std::string_view key) {
        const std::string k(key);
        steps = r.read_i64(k + ".steps");
        loss = r.read_f64(k + ".loss");
        expert_accuracy = r.read_f64(k + ".expert_acc");
        other_accuracy = r.read_f64(k + ".other_acc");
    }
};

/// DVD on the Trainer (Env and Agent as there; default agent PPO with 2 x 256 MLPs).
template <Environment Env, class Agent = rl::Ppo<typename Env::Scalar>>
class Dvd : public Trainer<Dvd<Env, Agent>, Env, Agent, DvdConfig> {
    using Base = Trainer<Dvd<Env, Agent>, Env, Agent, DvdConfig>;
    friend Base;

public:
    using S = typename Env::Scalar;
    using Reward = reward::TargetDiscriminatorReward<S>;
    static constexpr std::string_view name = "dvd";

    using Base::Base;  // (env, demos, target_task, cfg, agent or agent config, seed)

    reward::MultiTaskDiscriminator<S>& discriminator() { return disc_; }
    Reward& reward() { return reward_; }
    const DvdOfflineStats& offline_stats() const { return offline_; }

private:
    static reward::MultiTaskDiscriminatorOptions disc_options(const DvdConfig& c, const data::MultiTaskDataset<S>& demos) {
        reward::MultiTaskDiscriminatorOptions o = c.discriminator;
        const Index k = std::max<Index>(1, demos.num_tasks());
        if (c.disc_batch > 0) o.positives_per_task = std::max<Index>(1, c.disc_batch / (2 * k));
        return o;
    }

    /// Run by the trainer's constructor: D's negatives are the pool's pairs.
    static void check_pool(const DvdConfig&, const std::vector<Index>& pool, Index target) {
        if (pool.empty())
            throw InvalidArgument("Dvd: needs multi-task demos (D_multi, at least one task besides the target task " +
                                  std::to_string(target) + "): its discriminator's negatives are other tasks' pairs");
    }

    // ---- the trainer's hooks ----
    /// D's offline training: same-task positives, other-task negatives; no
    /// policy data, ever. D is frozen afterwards.
    void pretrain_reward(const Matrix<S>& all_obs, const Matrix<S>& all_act) {
        disc_.fit_input_scaler(all_obs, all_act);
        const Index steps = this->cfg_.disc_steps, tail = std::min<Index>(steps, 20);
        offline_ = DvdOfflineStats{};
        offline_.steps = steps;
        for (Index k = 0; k < steps; ++k) {
            const auto st = disc_.update_from(this->demos_, nullptr, nullptr, this->rng_);
            if (k >= steps - tail) {
                offline_.loss += st.loss / static_cast<double>(tail);
                offline_.expert_accuracy += st.expert_accuracy / static_cast<double>(tail);
                offline_.other_accuracy += st.other_accuracy / static_cast<double>(tail);
            }
        }
    }

    void reward_diagnostics(const rl::Rollout<S>& rollout, IterationInfo& info) {
        info.diagnostics["reward/D"] = static_cast<double>(rollout.rewards.mean());
    }

    /// Checkpointed with the trainer's state.
    static auto parts(auto& m) { return std::tuple{Part{"disc", m.disc_}, Part{"offline", m.offline_}}; }

    reward::MultiTaskDiscriminator<S> disc_{this->eval_env_.obs_dim(), this->eval_env_.act_dim(), disc_options(this->cfg_, this->demos_), this->rng_};
    Reward reward_{disc_, this->demos_, this->target_, this->cfg_.conditioning};
    DvdOfflineStats offline_;
};

}  // namespace mpirl::irl
