// mpirl/irl/common.hpp
// What every IRL method shares: the training options (step budget, rollout
// size, evaluation and checkpoint schedule), the evaluation record, the
// callbacks, a bounded buffer of recent policy pairs, and the online loop
// (OnlineMethod) that runs a method's iterations, evaluates the
// deterministic policy on fresh task variations, calls the hooks and writes
// checkpoints from which a run resumes bit-identically.
#pragma once

#include <chrono>
#include <concepts>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "mpirl/core/environment.hpp"
#include "mpirl/core/error.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/data/dataset.hpp"
#include "mpirl/eval/evaluate.hpp"
#include "mpirl/rl/ppo.hpp"
#include "mpirl/rl/rollout.hpp"
#include "mpirl/rl/vec_env.hpp"

namespace mpirl::irl {

/// Options of the online loop, the same for every method.
struct TrainOptions {
    Index total_steps = 1'000'000;  ///< environment steps of interaction (the budget)
    Index rollout_steps = 2000;     ///< environment steps per iteration, over all envs (paper: 2000)
    Index num_envs = 8;             ///< copies of the target environment stepped together
    /// > 0 (ours): the training envs' first episodes are cut so that their
    /// episodes run out of phase (rl::VecEnvOptions::stagger_period; set it
    /// to the environment's horizon). 0: they run in lockstep.
    Index stagger_period = 0;
    Index eval_interval = 50'000;   ///< env steps between evaluations (also one at step 0 and one at the end); 0: end only
    Index eval_episodes = 10;       ///< deterministic-policy episodes per evaluation (paper: 10)
    /// Evaluation k resets its episodes from Rng(eval_seed + k), so every
    /// method (and every resumed run) is evaluated on the same variations.
    std::uint64_t eval_seed = 0x5eed'e7a1;
    /// evaluate_final(): episodes of the final evaluation (ours: 10 episodes
    /// give up to 16 points of binomial standard error), deterministic and
    /// stochastic policy, all reset from Rng(final_eval_seed), so every
    /// method of a comparison sees the same starts.
    Index final_eval_episodes = 100;
    std::uint64_t final_eval_seed = 0xf1a1'e7a1;
    std::filesystem::path checkpoint_path;  ///< empty: no checkpoints
    Index checkpoint_interval = 0;          ///< env steps between checkpoints (> 0 with a path)

    void validate(std::string_view who) const {
        const std::string w(who);
        if (total_steps < 0) throw InvalidArgument(w + ": total_steps must be >= 0");
        if (rollout_steps < 1) throw InvalidArgument(w + ": rollout_steps must be >= 1");
        if (num_envs < 1) throw InvalidArgument(w + ": num_envs must be >= 1");
        if (stagger_period < 0) throw InvalidArgument(w + ": stagger_period must be >= 0");
        if (eval_interval < 0) throw InvalidArgument(w + ": eval_interval must be >= 0");
        if (eval_episodes < 1) throw InvalidArgument(w + ": eval_episodes must be >= 1");
        if (final_eval_episodes < 1) throw InvalidArgument(w + ": final_eval_episodes must be >= 1");
        if (checkpoint_interval < 0) throw InvalidArgument(w + ": checkpoint_interval must be >= 0");
        if (checkpoint_interval > 0 && checkpoint_path.empty())
            throw InvalidArgument(w + ": checkpoint_interval is set but checkpoint_path is empty");
    }
};

/// One evaluation of the deterministic policy.
struct EvalPoint {
    Index env_steps = 0;        ///< environment steps of training so far
    double success_rate = 0.0;  ///< fraction of episodes whose success flag was ever set
    double mean_return = 0.0;   ///< of the environment's true reward (evaluation only)
    double wall_seconds = 0.0;  ///< training wall time so far (summed over resumed sessions)
};

/// What a callback sees after each iteration.
struct IterationInfo {
    std::string_view method;
    Index iteration = 0;
    Index env_steps = 0;
    Index total_steps = 0;
    double wall_seconds = 0.0;
    double steps_per_second = 0.0;      ///< env steps per wall second in this session
    std::optional<EvalPoint> evaluation;  ///< set when an evaluation ran after this iteration
    std::optional<EvalPoint> latest;      ///< the latest evaluation so far
    std::map<std::string, double> diagnostics;  ///< method-specific ("ppo/approx_kl", "disc/loss", ...)
};

/// A hook run after every iteration; returning true stops training.
using Callback = std::function<bool(const IterationInfo&)>;

/// Stops once an evaluation reaches `rate` (e.g. 1.0).
inline Callback early_stop_at_success(double rate) {
    return [rate](const IterationInfo& it) { return it.evaluation && it.evaluation->success_rate >= rate; };
}

/// Calls `f(point)` after each evaluation (logging, CSV rows, plots).
inline Callback on_evaluation(std::function<void(const EvalPoint&)> f) {
    return [f = std::move(f)](const IterationInfo& it) {
        if (it.evaluation) f(*it.evaluation);
        return false;
    };
}

/// Wall-clock phases of one iteration into IterationInfo::diagnostics as
/// "time/<phase>" in seconds (what the per-phase benchmark reads).
class PhaseTimer {
public:
    explicit PhaseTimer(IterationInfo& info) : info_(&info), last_(std::chrono::steady_clock::now()) {}
    void lap(std::string_view phase) {
        const auto now = std::chrono::steady_clock::now();
        info_->diagnostics["time/" + std::string(phase)] += std::chrono::duration<double>(now - last_).count();
        last_ = now;
    }

private:
    IterationInfo* info_;
    std::chrono::steady_clock::time_point last_;
};

/// A bounded FIFO of the most recent policy (s, a) pairs: the negatives of
/// the discriminators.
template <class S>
class PairBuffer {
public:
    PairBuffer(Index obs_dim, Index act_dim, Index capacity) : obs_(obs_dim, capacity), act_(act_dim, capacity) {
        if (capacity < 1) throw InvalidArgument("PairBuffer: capacity must be >= 1");
    }
    Index size() const { return size_; }
    Index capacity() const { return obs_.cols(); }

    void add(const Eigen::Ref<const Matrix<S>>& obs, const Eigen::Ref<const Matrix<S>>& act) {
        check_shape(obs, obs_.rows(), -1, "PairBuffer observations");
        check_shape(act, act_.rows(), obs.cols(), "PairBuffer actions");
        for (Index j = 0; j < obs.cols(); ++j) {
            obs_.col(next_) = obs.col(j);
            act_.col(next_) = act.col(j);
            next_ = (next_ + 1) % capacity();
            size_ = std::min(size_ + 1, capacity());
        }
    }
    /// The stored pairs (obs_dim x size, act_dim x size), in storage order.
    Matrix<S> observations() const { return obs_.leftCols(size_); }
    Matrix<S> actions() const { return act_.leftCols(size_); }

    void sample(Index n, Rng& rng, Matrix<S>& obs, Matrix<S>& act) const {
        if (size_ == 0) throw StateError("PairBuffer::sample: the buffer is empty");
        obs.resize(obs_.rows(), n);
        act.resize(act_.rows(), n);
        for (Index k = 0; k < n; ++k) {
            const Index j = rng.index(size_);
            obs.col(k) = obs_.col(j);
            act.col(k) = act_.col(j);
        }
    }

    void save(ArchiveWriter& w, std::string_view prefix) const {
        const std::string p(prefix);
        w.write_i64(p + ".size", size_);
        w.write_i64(p + ".next", next_);
        w.write_array(p + ".obs", Matrix<S>(obs_.leftCols(size_)));
        w.write_array(p + ".act", Matrix<S>(act_.leftCols(size_)));
    }
    void load(ArchiveReader& r, std::string_view prefix) {
        const std::string p(prefix);
        const Index size = r.read_i64(p + ".size"), next = r.read_i64(p + ".next");
        if (size < 0 || size > capacity() || next < 0 || next >= capacity())
            r.fail(p + ".size", "does not fit a buffer of capacity " + std::to_string(capacity()));
        const Matrix<S> o = r.read_array<S>(p + ".obs", obs_.rows(), size);
        const Matrix<S> a = r.read_array<S>(p + ".act", act_.rows(), size);
        obs_.leftCols(size) = o;
        act_.leftCols(size) = a;
        size_ = size;
        next_ = next;
    }

private:
    Matrix<S> obs_, act_;
    Index size_ = 0, next_ = 0;
};

/// All (s, a) pairs of the given tasks of a dataset, concatenated.
template <class S>
std::pair<Matrix<S>, Matrix<S>> stack_pairs_of(const MultiTaskDataset<S>& data, const std::vector<Index>& tasks) {
    Index n = 0;
    for (Index t : tasks) n += data.task(t).num_transitions();
    Matrix<S> obs(data.obs_dim(), n), act(data.act_dim(), n);
    Index c = 0;
    for (Index t : tasks)
        for (const auto& d : data.task(t).demos()) {
            obs.middleCols(c, d.length()) = d.observations().leftCols(d.length());
            act.middleCols(c, d.length()) = d.actions();
            c += d.length();
        }
    return {std::move(obs), std::move(act)};
}

/// Checks the demonstrations every method is given: the target task present
/// and non-empty, dimensions those of the environment.
template <class S>
void check_demos(const MultiTaskDataset<S>& demos, Index target_task, Index obs_dim, Index act_dim,
                 std::string_view who) {
    const std::string w(who);
    if (!demos.contains(target_task) || demos.task(target_task).empty())
        throw InvalidArgument(w + ": no demonstrations of the target task " + std::to_string(target_task));
    if (demos.obs_dim() != obs_dim || demos.act_dim() != act_dim)
        throw ShapeError(w + ": demonstrations have obs_dim " + std::to_string(demos.obs_dim()) + ", act_dim " +
                         std::to_string(demos.act_dim()) + "; the environment has " + std::to_string(obs_dim) + ", " +
                         std::to_string(act_dim));
    for (Index t : demos.task_ids())
        if (demos.task(t).empty()) throw InvalidArgument(w + ": task " + std::to_string(t) + " has an empty dataset");
}

/// The other tasks of a dataset (D_multi's task ids).
template <class S>
std::vector<Index> pool_tasks(const MultiTaskDataset<S>& demos, Index target_task) {
    std::vector<Index> out;
    for (Index t : demos.task_ids())
        if (t != target_task) out.push_back(t);
    return out;
}

namespace detail {
template <class A>
concept PpoLike = requires(A& a, rl::Rollout<typename A::Scalar>& r, Rng& rng, const Matrix<typename A::Scalar>& m,
                           const rl::BcOptions& bc) {
    a.bc_pretrain(m, m, bc, rng);
    a.warmup_value(r, Index{1}, rng);
    a.update(r, rng);
    a.normalizer().freeze();
    a.set_demonstrations(m, m);
};

/// Stage 1's actor initialisation, shared by every PPO-based method: fit the
/// observation normaliser on every demo state (D U D_multi) and freeze it,
/// then behaviour-clone the actor mean on the target demos, and hand the
/// target demos to the agent for its demonstration-regularised
/// fine-tuning (PpoConfig::bc_coef; unused when 0). A no-op for agents
/// without a normaliser and BC (SAC).
template <class Agent, class S>
void init_actor_from_demos(Agent& agent, const Matrix<S>& all_obs, const Matrix<S>& target_obs,
                           const Matrix<S>& target_act, bool freeze_normalizer, bool bc_pretrain,
                           const rl::BcOptions& bc, Rng& rng) {
    if constexpr (PpoLike<Agent>) {
        if (freeze_normalizer) {
            agent.normalizer().update(all_obs);
            agent.normalizer().freeze();
        }
        if (bc_pretrain) agent.bc_pretrain(target_obs, target_act, bc, rng);
        agent.set_demonstrations(target_obs, target_act);
    }
}

/// Adds the method-independent diagnostics of a PPO or SAC update.
template <class Stats>
void add_agent_stats(IterationInfo& info, const Stats& st) {
    if constexpr (requires { st.approx_kl; st.explained_variance; }) {
        info.diagnostics["ppo/policy_loss"] = st.policy_loss;
        info.diagnostics["ppo/value_loss"] = st.value_loss;
        info.diagnostics["ppo/approx_kl"] = st.approx_kl;
        info.diagnostics["ppo/clip_fraction"] = st.clip_fraction;
        info.diagnostics["ppo/explained_variance"] = st.explained_variance;
        info.diagnostics["ppo/entropy"] = st.entropy;
        info.diagnostics["ppo/log_std"] = st.log_std_mean;
        if constexpr (requires { st.actor_learning_rate; st.bc_loss; st.ref_kl; }) {
            info.diagnostics["ppo/actor_lr"] = st.actor_learning_rate;
            info.diagnostics["ppo/actor_lr_peak"] = st.actor_lr_peak;
            info.diagnostics["ppo/bc_loss"] = st.bc_loss;
            info.diagnostics["ppo/ref_kl"] = st.ref_kl;
        }
    } else if constexpr (requires { st.critic_loss; st.alpha; }) {
        info.diagnostics["sac/critic_loss"] = st.critic_loss;
        info.diagnostics["sac/actor_loss"] = st.actor_loss;
        info.diagnostics["sac/alpha"] = st.alpha;
        info.diagnostics["sac/q_mean"] = st.q_mean;
    }
}

/// Success rate and true return of the episodes a rollout finished
/// (logging only; no method learns from them).
template <class S>
void add_rollout_stats(IterationInfo& info, const rl::Rollout<S>& r) {
    if (r.episode_stats.empty()) return;
    double succ = 0, ret = 0;
    for (const auto& e : r.episode_stats) {
        succ += e.success ? 1.0 : 0.0;
        ret += e.env_return;
    }
    const double n = static_cast<double>(r.episode_stats.size());
    info.diagnostics["rollout/success"] = succ / n;
    info.diagnostics["rollout/return"] = ret / n;
}
/// Stage 2's policy update, shared by the online methods: PPO-like agents
/// fit the critic on the first rollout (warmup_epochs > 0) and update on the
/// labelled rollout; off-policy agents (SAC) train on it with `reward`
/// labelling their sampled batches. Adds the agent's diagnostics to `info`.
template <class Agent, class S, class Reward>
void update_policy(Agent& agent, rl::Rollout<S>& rollout, Reward& reward, bool first_iteration,
                   Index warmup_epochs, IterationInfo& info, Rng& rng) {
    if constexpr (PpoLike<Agent>) {
        if (first_iteration && warmup_epochs > 0) agent.warmup_value(rollout, warmup_epochs, rng);
        add_agent_stats(info, agent.update(rollout, rng));
    } else {
        add_agent_stats(info, agent.train(rollout, reward, rng));
    }
}
}  // namespace detail

/// The agent configuration an IRL method uses when none is given: PPO's
/// fine-tuning preset (rl::fine_tuning_ppo_config) for PPO agents, the
/// agent's own defaults otherwise.
template <class Agent>
typename Agent::config_type default_agent_config() {
    if constexpr (std::same_as<typename Agent::config_type, rl::PpoConfig>)
        return rl::fine_tuning_ppo_config();
    else
        return {};
}

inline constexpr std::string_view kMethodStateMagic = "MPIRLIRL";
inline constexpr std::uint32_t kMethodStateVersion = 1;

/// The online loop shared by the methods that interact with the
/// environment (CRTP). Derived provides:
///   static constexpr std::string_view name;
///   void pretrain();                        // stage 1 (may be empty)
///   void iterate(IterationInfo& info);      // one iteration: collect, learn; fills diagnostics
///   void save_state(ArchiveWriter&) const;  // everything it owns beyond the base
///   void load_state(ArchiveReader&);
///   Index env_steps() const;                // environment steps taken so far
///   agent(): the acting policy (a Policy: act_deterministic)
template <class Derived, Environment Env>
class OnlineMethod {
public:
    using Scalar = typename Env::Scalar;

    const TrainOptions& train_options() const { return opt_; }
    const std::vector<EvalPoint>& history() const { return history_; }
    Index iteration() const { return iteration_; }
    bool pretrained() const { return pretrained_; }
    double wall_seconds() const { return wall_; }
    Env& eval_env() { return eval_env_; }

    /// Adds a hook run after every iteration (see Callback).
    void add_callback(Callback cb) { callbacks_.push_back(std::move(cb)); }

    /// Evaluates the deterministic policy on `episodes` fresh variations
    /// drawn from `rng` (the training state is untouched).
    EvalResult evaluate(Rng& rng, Index episodes) {
        return evaluate_policy(eval_env_, self().agent(), rng, EvalOptions{episodes, 10'000'000});
    }

    /// The final evaluation of the current policy: final_eval_episodes fresh
    /// variations from Rng(final_eval_seed), the deterministic and the
    /// stochastic policy on the same starts (the training state is untouched).
    FinalEvaluation evaluate_final() {
        return mpirl::evaluate_final(eval_env_, self().agent(), opt_.final_eval_episodes, opt_.final_eval_seed);
    }

    /// Runs stage 1 (once) and then iterations until total_steps env steps
    /// are spent or a callback stops it. Evaluates at step 0, every
    /// eval_interval steps and at the end; checkpoints every
    /// checkpoint_interval steps and at the end. Returns the last evaluation.
    EvalPoint train() {
        const auto t0 = std::chrono::steady_clock::now();
        const double wall_before = wall_;
        const Index steps_before = self().env_steps();
        auto now = [&] { return wall_before + std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
        if (!pretrained_) {
            self().pretrain();
            pretrained_ = true;
            wall_ = now();
        }
        bool stop = false;
        if (history_.empty()) {
            IterationInfo info;
            info.method = Derived::name;
            info.evaluation = info.latest = evaluate_now(now());
            info.total_steps = opt_.total_steps;
            info.wall_seconds = wall_;
            for (auto& cb : callbacks_) stop = cb(info) || stop;
        }
        while (!stop && self().env_steps() < opt_.total_steps) {
            IterationInfo info;
            info.method = Derived::name;
            self().iterate(info);
            ++iteration_;
            const Index steps = self().env_steps();
            wall_ = now();
            const bool last = steps >= opt_.total_steps;
            if (last || (opt_.eval_interval > 0 && steps >= next_eval_)) info.evaluation = evaluate_now(wall_);
            info.iteration = iteration_;
            info.env_steps = steps;
            info.total_steps = opt_.total_steps;
            info.wall_seconds = wall_;
            const double session = wall_ - wall_before;
            info.steps_per_second = session > 0 ? double(steps - steps_before) / session : 0.0;
            if (!history_.empty()) info.latest = history_.back();
            for (auto& cb : callbacks_) stop = cb(info) || stop;
            if (!opt_.checkpoint_path.empty() && opt_.checkpoint_interval > 0 &&
                (last || stop || steps >= next_checkpoint_)) {
                while (next_checkpoint_ <= steps) next_checkpoint_ += opt_.checkpoint_interval;
                save(opt_.checkpoint_path);
            }
        }
        if (history_.empty() || history_.back().env_steps != self().env_steps()) evaluate_now(now());
        return history_.back();
    }

    /// The whole method (agent, environments, reward models, datasets,
    /// buffers, Rngs, history) into one file, written atomically.
    void save(const std::filesystem::path& path) const {
        ArchiveWriter w;
        w.write_string("method", std::string(Derived::name));
        w.write_i64("iteration", iteration_);
        w.write_bool("pretrained", pretrained_);
        w.write_f64("wall", wall_);
        w.write_i64("next_eval", next_eval_);
        w.write_i64("next_checkpoint", next_checkpoint_);
        w.write_i64("evaluations", evaluations_);
        w.write_u64("history.size", history_.size());
        for (std::size_t k = 0; k < history_.size(); ++k) {
            const std::string p = "history." + std::to_string(k);
            w.write_i64(p + ".steps", history_[k].env_steps);
            w.write_f64(p + ".success", history_[k].success_rate);
            w.write_f64(p + ".return", history_[k].mean_return);
            w.write_f64(p + ".wall", history_[k].wall_seconds);
        }
        w.write_rng("rng", rng_);
        if constexpr (rl::SaveableEnvironment<Env>)
            vec_.save(w, "vec_env");
        else
            throw StateError(std::string(Derived::name) +
                             ": checkpoints need an environment with save/load (rl::SaveableEnvironment)");
        self().save_state(w);
        w.save(path, kMethodStateMagic, kMethodStateVersion);
    }

    /// Restores what save() wrote into a method built with the same
    /// configuration and demonstrations; FormatError names what differs.
    void load(const std::filesystem::path& path) try {
        ArchiveReader r(path, kMethodStateMagic, 1, kMethodStateVersion);
        const std::string m = r.read_string("method");
        if (m != Derived::name)
            r.fail("method", "is '" + m + "', this is " + std::string(Derived::name));
        iteration_ = r.read_i64("iteration");
        pretrained_ = r.read_bool("pretrained");
        wall_ = r.read_f64("wall");
        next_eval_ = r.read_i64("next_eval");
        next_checkpoint_ = r.read_i64("next_checkpoint");
        evaluations_ = r.read_i64("evaluations");
        const std::size_t n = r.read_count("history.size", 4);  // 4 records per evaluation
        if (n > (1u << 24)) r.fail("history.size", "is implausibly large");
        history_.clear();
        for (std::size_t k = 0; k < n; ++k) {
            const std::string p = "history." + std::to_string(k);
            EvalPoint e;
            e.env_steps = r.read_i64(p + ".steps");
            e.success_rate = r.read_f64(p + ".success");
            e.mean_return = r.read_f64(p + ".return");
            e.wall_seconds = r.read_f64(p + ".wall");
            history_.push_back(e);
        }
        r.read_rng("rng", rng_);
        if constexpr (rl::SaveableEnvironment<Env>)
            vec_.load(r, "vec_env");
        else
            throw StateError(std::string(Derived::name) +
                             ": checkpoints need an environment with save/load (rl::SaveableEnvironment)");
        self().load_state(r);
        r.expect_end();
    } catch (...) {
        mpirl::detail::rethrow_as_file_error(path.string());
    }

    /// Loads `path` if it exists (resuming a run); returns whether it did.
    bool resume_if_present(const std::filesystem::path& path) {
        if (!std::filesystem::exists(path)) return false;
        load(path);
        return true;
    }

protected:
    OnlineMethod(const Env& env, TrainOptions opt, std::uint64_t seed, std::string_view who)
        : opt_((opt.validate(who), std::move(opt))),
          eval_env_(env),
          vec_(env, opt_.num_envs, rl::VecEnvOptions{.stagger_period = opt_.stagger_period}),
          rng_(seed),
          seed_(seed) {
        next_eval_ = opt_.eval_interval;
        next_checkpoint_ = opt_.checkpoint_interval;
        if (!rl::SaveableEnvironment<Env> && !opt_.checkpoint_path.empty())
            throw InvalidArgument(std::string(who) +
                                  ": checkpoint_path is set but the environment has no save/load (rl::SaveableEnvironment)");
    }

    EvalPoint evaluate_now(double wall) {
        Rng er(opt_.eval_seed + static_cast<std::uint64_t>(evaluations_));
        ++evaluations_;
        const EvalResult r = evaluate(er, opt_.eval_episodes);
        EvalPoint e{self().env_steps(), r.success_rate, r.mean_return, wall};
        history_.push_back(e);
        if (opt_.eval_interval > 0)
            while (next_eval_ <= e.env_steps) next_eval_ += opt_.eval_interval;
        return e;
    }

    /// The Rng of stage 1's behaviour cloning: its own stream of the seed, so
    /// that every PPO-based method (and the Oracle) of a seed starts from the
    /// same cloned actor, whatever else its constructor drew.
    Rng stage1_rng() const { return Rng(seed_ ^ 0xbc'0c1011'5eedULL); }

    Derived& self() { return static_cast<Derived&>(*this); }
    const Derived& self() const { return static_cast<const Derived&>(*this); }

    TrainOptions opt_;
    Env eval_env_;
    rl::VecEnv<Env> vec_;
    Rng rng_;
    std::uint64_t seed_;
    std::vector<EvalPoint> history_;
    std::vector<Callback> callbacks_;
    Index iteration_ = 0;
    Index next_eval_ = 0, next_checkpoint_ = 0, evaluations_ = 0;
    bool pretrained_ = false;
    double wall_ = 0.0;
};

/// Sets the target task on a multi-task environment (a no-op otherwise).
template <class Env>
Env with_task(Env env, Index task) {
    if constexpr (MultiTaskEnvironment<Env>) {
        if (task < 0 || task >= env.num_tasks())
            throw InvalidArgument("target task " + std::to_string(task) + " outside [0, " +
                                  std::to_string(env.num_tasks()) + ")");
        env.set_task(task);
    }
    return env;
}

}  // namespace mpirl::irl
