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

#include "mpirl/core/environment.hpp"
#include "mpirl/core/error.hpp"
#include "mpirl/core/reward_model.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/data/dataset.hpp"
#include "mpirl/irl/common.hpp"
#include "mpirl/rl/replay_buffer.hpp"
#include "mpirl/rl/rollout.hpp"
#include "mpirl/rl/sac.hpp"
#include "mpirl/rl/vec_env.hpp"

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
        train.validate("SqilConfig");
        if (!(std::isfinite(demo_fraction) && demo_fraction > 0.0) ||
            !(std::isfinite(policy_fraction) && policy_fraction > 0.0))
            throw InvalidArgument("SqilConfig: demo_fraction and policy_fraction must be finite and > 0");
        if (!(std::isfinite(multitask_fraction) && multitask_fraction >= 0.0))
            throw InvalidArgument("SqilConfig: multitask_fraction must be finite and >= 0");
    }
};

namespace detail {
/// What SQIL needs of its agent: SAC's collect (which adds every
/// transition to the agent's own replay buffer), mixed-batch updates and
/// its schedule (utd_ratio, learning_starts).
template <class A, class Env>
concept SacLike = requires(A& a, const A& ca, rl::VecEnv<Env>& vec, Rng& rng, Index n,
                           std::span<const rl::MixSource<typename A::Scalar>> mix) {
    { a.collect(vec, n, rng) } -> std::same_as<rl::Rollout<typename A::Scalar>>;
    { ca.replay_buffer() } -> std::convertible_to<const rl::ReplayBuffer<typename A::Scalar>&>;
    { ca.total_steps() } -> std::convertible_to<Index>;
    { ca.config().utd_ratio } -> std::convertible_to<double>;
    { ca.config().learning_starts } -> std::convertible_to<Index>;
};

/// The reward model handed to an off-policy update whose sources all carry
/// a constant reward: it is never meant to be called, and throws if it is
/// (a source without a constant reward is a misconfiguration).
template <class S>
struct NoRewardModel {
    Vector<S> label(const TransitionBatch<S>&, Rng&) const {
        throw StateError("Sqil: a batch source has no constant reward (SQIL labels every source with 0 or 1)");
    }
};

/// A replay buffer holding every (s, a, s') of the given tasks' demos with
/// terminal = 0 (demos end by truncation; a terminal demo state would also
/// cut the value of expert behaviour short, the trap a fixed horizon avoids).
/// The demos' rewards are not stored (SQIL replaces them by constants).
template <class S>
rl::ReplayBuffer<S> demo_buffer(const MultiTaskDataset<S>& data, const std::vector<Index>& tasks) {
    Index n = 0;
    for (Index t : tasks) n += data.task(t).num_transitions();
    rl::ReplayBuffer<S> buf(data.obs_dim(), data.act_dim(), std::max<Index>(n, 1));
    for (Index t : tasks) {
        TransitionBatch<S> tr = data.task(t).all_transitions();
        tr.env_reward.setZero();
        const std::vector<std::uint8_t> terminal(static_cast<std::size_t>(tr.size()), 0);
        buf.add(tr, std::span<const std::uint8_t>(terminal));
    }
    return buf;
}
}  // namespace detail

/// SQIL over an environment type and an off-policy algorithm type.
/// @tparam Env   models Environment (MultiTaskEnvironment: the target task is set on every copy)
/// @tparam Agent SAC (default, 2 x 256 MLPs) or any agent modelling detail::SacLike
///
/// The target demos and the D_multi demos are put into their own replay
/// buffers at construction; checkpoints hold the agent (with its replay
/// buffer) but not these two, which are rebuilt from the demonstrations the
/// object is constructed with (load() checks that their sizes match).
template <Environment Env, class Agent = rl::Sac<typename Env::Scalar>>
class Sqil : public OnlineMethod<Sqil<Env, Agent>, Env> {
    using Base = OnlineMethod<Sqil<Env, Agent>, Env>;
    friend Base;

public:
    using Scalar = typename Env::Scalar;
    using S = Scalar;
    static constexpr std::string_view name = "sqil";
    static_assert(std::same_as<typename Agent::Scalar, S>, "Sqil: the agent's Scalar must be the environment's");
    static_assert(detail::SacLike<Agent, Env>, "Sqil: the agent must be off-policy (SAC-like: replay buffer, mixed updates)");

    /// @param env         a prototype of the target environment
    /// @param demos       target-task demos (task `target_task`) and the multi-task pool (every other task)
    /// @param agent       the off-policy algorithm, built for env's dimensions
    Sqil(const Env& env, MultiTaskDataset<S> demos, Index target_task, SqilConfig cfg, Agent agent,
         std::uint64_t seed)
        : Base(with_task(env, target_task), (cfg.validate(), cfg.train), seed, "Sqil"),
          cfg_(std::move(cfg)),
          demos_(std::move(demos)),
          target_(target_task),
          pool_((check_demos(demos_, target_task, this->eval_env_.obs_dim(), this->eval_env_.act_dim(), "Sqil"),
                 pool_tasks(demos_, target_task))),
          agent_(std::move(agent)),
          target_buffer_(detail::demo_buffer(demos_, {target_task})),
          pool_buffer_(detail::demo_buffer(demos_, pool_)) {
        for (Index i = 0; i < this->vec_.num_envs(); ++i) this->vec_.env(i) = this->eval_env_;
    }

    /// The same with the default agent built from `agent_config`.
    Sqil(const Env& env, MultiTaskDataset<S> demos, Index target_task, SqilConfig cfg = {},
         typename Agent::config_type agent_config = {}, std::uint64_t seed = 0)
        requires std::constructible_from<Agent, Index, Index, typename Agent::config_type, Rng&>
        : Sqil(env, std::move(demos), target_task, std::move(cfg), make_agent(env, agent_config, seed), seed) {}

    const SqilConfig& config() const { return cfg_; }
    Agent& agent() { return agent_; }
    const Agent& agent() const { return agent_; }
    Index env_steps() const { return agent_.total_steps(); }
    Index target_task() const { return target_; }
    const MultiTaskDataset<S>& demos() const { return demos_; }
    /// The target demos' transitions (reward 1) and D_multi's (reward 0).
    const rl::ReplayBuffer<S>& target_buffer() const { return target_buffer_; }
    const rl::ReplayBuffer<S>& pool_buffer() const { return pool_buffer_; }
    /// Whether batches include D_multi (a pool is present and its fraction > 0).
    bool uses_pool() const { return !pool_.empty() && cfg_.multitask_fraction > 0.0; }

    /// The sources of every batch, in column order: D (reward 1), the
    /// agent's replay (0) and, if used, D_multi (0).
    std::vector<rl::MixSource<S>> mix() const {
        std::vector<rl::MixSource<S>> m{{&target_buffer_, cfg_.demo_fraction, S(1)},
                                        {&agent_.replay_buffer(), cfg_.policy_fraction, S(0)}};
        if (uses_pool()) m.push_back({&pool_buffer_, cfg_.multitask_fraction, S(0)});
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
    static Agent make_agent(const Env& env, const typename Agent::config_type& c, std::uint64_t seed) {
        Rng r(seed ^ 0x5e1'1a9e47ULL);
        return Agent(env.obs_dim(), env.act_dim(), c, r);
    }

    // Gradient steps earned by the env steps (before, after]: utd_ratio per
    // step beyond learning_starts, fractions carried over (as Sac::train).
    Index take_credit(Index before, Index after) {
        const Index counted = after - std::max(before, agent_.config().learning_starts);
        if (counted <= 0) return 0;
        credit_ += static_cast<double>(counted) * agent_.config().utd_ratio;
        const auto k = static_cast<Index>(std::floor(credit_));
        credit_ -= static_cast<double>(k);
        return k;
    }

    // ---- stage 1: none (the paper's SQIL does no BC pretraining) ----
    void pretrain() {}

    // ---- stage 2 ----
    void iterate(IterationInfo& info) {
        PhaseTimer timer(info);
        const Index before = agent_.total_steps();
        const rl::Rollout<S> rollout = agent_.collect(this->vec_, this->opt_.rollout_steps, this->rng_);
        timer.lap("collect");
        detail::add_rollout_stats(info, rollout);
        const Index k = take_credit(before, agent_.total_steps());
        if (k > 0) {
            const auto m = mix();
            detail::NoRewardModel<S> none;
            detail::add_agent_stats(info, agent_.update(std::span<const rl::MixSource<S>>(m), none, this->rng_, k));
        }
        info.diagnostics["sqil/gradient_steps"] = static_cast<double>(k);
        info.diagnostics["sqil/replay_size"] = static_cast<double>(agent_.replay_buffer().size());
        timer.lap("policy_update");
    }

    // The demo buffers are rebuilt from the demonstrations at construction,
    // so only their sizes are written (load checks that the demos agree).
    void save_state(ArchiveWriter& w) const {
        w.write_i64("sqil.target_transitions", target_buffer_.size());
        w.write_i64("sqil.pool_transitions", uses_pool() ? pool_buffer_.size() : 0);
        w.write_f64("sqil.update_credit", credit_);
        agent_.save(w, "agent");  // SAC's save includes its replay buffer
    }
    void load_state(ArchiveReader& r) {
        if (r.read_i64("sqil.target_transitions") != target_buffer_.size())
            r.fail("sqil.target_transitions", "differs from this object's target demos");
        if (r.read_i64("sqil.pool_transitions") != (uses_pool() ? pool_buffer_.size() : 0))
            r.fail("sqil.pool_transitions", "differs from this object's multi-task demos (or their use)");
        const double credit = r.read_f64("sqil.update_credit");
        if (!(credit >= 0.0 && credit < 1.0)) r.fail("sqil.update_credit", "must lie in [0, 1)");
        agent_.load(r, "agent");
        credit_ = credit;
    }

    SqilConfig cfg_;
    MultiTaskDataset<S> demos_;
    Index target_;
    std::vector<Index> pool_;
    Agent agent_;
    rl::ReplayBuffer<S> target_buffer_, pool_buffer_;
    double credit_ = 0.0;
};

}  // namespace mpirl::irl
