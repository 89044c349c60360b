// mpirl/irl/sqil.hpp
// SQIL (Reddy et al. 2020), the paper's off-policy baseline: soft Q-learning
// (here SAC) on batches mixed from three replay buffers with constant
// rewards, 1 for transitions of the target demos D and 0 for the policy's
// own replay and for the multi-task pool D_multi; each batch is 50% D, 40%
// replay and 10% D_multi (docs/algorithms.md). No reward model is learned and no
// behaviour cloning precedes the online stage. Each iteration collects
// rollout_steps environment steps and then takes the gradient steps the
// agent's utd_ratio grants for the steps beyond its learning_starts.
#pragma once

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "mpirl/irl/trainer.hpp"
#include "mpirl/rl/replay_buffer.hpp"
#include "mpirl/rl/sac.hpp"

namespace mpirl::irl {

struct SqilConfig {
    TrainOptions train;
    /// Shares of every SAC batch (normalised to sum to 1). Without a
    /// multi-task pool (or with multitask_fraction 0) the pool's share is
    /// dropped and the other two are renormalised: 50/40 becomes 5/9 D and
    /// 4/9 replay. The update-to-data ratio, learning_starts, batch size and
    /// the other SAC knobs are the agent's (SacConfig).
    double demo_fraction = 0.5;       ///< target demos D, reward 1
    double policy_fraction = 0.4;     ///< the agent's own replay buffer, reward 0
    double multitask_fraction = 0.1;  ///< the other tasks' demos D_multi, reward 0

    void validate() const {
        ConfigCheck("SqilConfig")
            .require(std::isfinite(demo_fraction) && demo_fraction > 0.0, "demo_fraction must be finite and > 0", demo_fraction)
            .require(std::isfinite(policy_fraction) && policy_fraction > 0.0, "policy_fraction must be finite and > 0",
                     policy_fraction)
            .require(std::isfinite(multitask_fraction) && multitask_fraction >= 0.0,
                     "multitask_fraction must be finite and >= 0", multitask_fraction);
    }
};

namespace detail {
/// The reward model handed to an off-policy update whose sources all carry
/// a constant reward: it is never meant to be called, and throws if it is
/// (a source without a constant reward is a misconfiguration).
template <class S>
struct NoRewardModel {
    Vector<S> label(const TransitionBatch<S>&, Rng&) const {
        throw StateError("Sqil: a batch source has no constant reward (SQIL labels every source with 0 or 1)");
    }
};

}  // namespace detail

/// SQIL on the Trainer (Env as there; the agent an rl::OffPolicyAgent, default SAC with 2 x 256 MLPs).
/// The target demos and the D_multi demos are put into their own replay
/// buffers at construction; checkpoints hold the agent (with its replay
/// buffer) but not these two, which are rebuilt from the demonstrations the
/// object is constructed with (load() checks that their sizes match).
template <Environment Env, class Agent = rl::Sac<typename Env::Scalar>>
class Sqil : public Trainer<Sqil<Env, Agent>, Env, Agent, SqilConfig> {
    using Base = Trainer<Sqil<Env, Agent>, Env, Agent, SqilConfig>;
    friend Base;

public:
    using S = typename Env::Scalar;
    static constexpr std::string_view name = "sqil";
    static_assert(rl::OffPolicyAgent<Agent, Env>,
                  "Sqil: the agent must model rl::OffPolicyAgent (a replay buffer, updates on mixed batches)");

    using Base::Base;  // (env, demos, target_task, cfg, agent or agent config, seed)

    /// The target demos' transitions (reward 1) and D_multi's (reward 0).
    const rl::ReplayBuffer<S>& target_buffer() const { return target_buffer_; }
    const rl::ReplayBuffer<S>& pool_buffer() const { return pool_buffer_; }
    /// Whether batches include D_multi (a pool is present and its fraction > 0).
    bool uses_pool() const { return !this->pool_.empty() && this->cfg_.multitask_fraction > 0.0; }

    /// The sources of every batch, in column order: D (reward 1), the
    /// agent's replay (0) and, if used, D_multi (0).
    std::vector<rl::MixSource<S>> mix() const {
        const SqilConfig& c = this->cfg_;
        std::vector<rl::MixSource<S>> m{{&target_buffer_, c.demo_fraction, S(1)},
                                        {&this->agent_.replay_buffer(), c.policy_fraction, S(0)}};
        if (uses_pool()) m.push_back({&pool_buffer_, c.multitask_fraction, S(0)});
        return m;
    }

    /// One batch of n as the updates draw it (for inspection; the agent's
    /// replay buffer must not be empty, i.e. after the first iteration).
    rl::ReplaySample<S> sample_batch(Index n, Rng& rng) const {
        const auto m = mix();
        detail::NoRewardModel<S> none;
        return rl::sample_mixed<S>(std::span<const rl::MixSource<S>>(m), n, none, rng);
    }

private:
    // ---- stage 1: none (the paper's SQIL does no BC pretraining) ----
    void pretrain() {}

    // ---- stage 2 ----
    void iterate(IterationInfo& info) {
        PhaseTimer timer(info);
        Agent& agent = this->agent_;
        const Index before = agent.total_steps();
        const rl::Rollout<S> rollout = agent.collect(this->vec_, this->cfg_.train.rollout_steps, this->rng_);
        timer.lap("collect");
        rl::add_rollout_stats(info.diagnostics, rollout);
        const Index k = agent.earn_updates(before, agent.total_steps());
        if (k > 0) {
            const auto m = mix();
            detail::NoRewardModel<S> none;
            rl::add_update_stats(info.diagnostics, agent.update(std::span<const rl::MixSource<S>>(m), none, this->rng_, k));
        }
        info.diagnostics["sqil/gradient_steps"] = static_cast<double>(k);
        info.diagnostics["sqil/replay_size"] = static_cast<double>(agent.replay_buffer().size());
        timer.lap("policy_update");
    }

    // The demo buffers are rebuilt from the demonstrations at construction,
    // so only their sizes are written (load checks that the demos agree).
    void save_state(ArchiveWriter& w) const {
        w.write_i64("sqil.target_transitions", target_buffer_.size());
        w.write_i64("sqil.pool_transitions", uses_pool() ? pool_buffer_.size() : 0);
        this->agent_.save(w, "agent");  // SAC's save includes its replay buffer and update credit
    }
    void load_state(ArchiveReader& r) {
        if (r.read_i64("sqil.target_transitions") != target_buffer_.size())
            r.fail("sqil.target_transitions", "differs from this object's target demos");
        if (r.read_i64("sqil.pool_transitions") != (uses_pool() ? pool_buffer_.size() : 0))
            r.fail("sqil.pool_transitions", "differs from this object's multi-task demos (or their use)");
        this->agent_.load(r, "agent");
    }

    rl::ReplayBuffer<S> target_buffer_ = rl::demo_replay_buffer(this->demos_, {this->target_});
    rl::ReplayBuffer<S> pool_buffer_ = rl::demo_replay_buffer(this->demos_, this->pool_);
};

}  // namespace mpirl::irl
