// mpirl/rl/vec_env.hpp
// N copies of any Environment stepped together, so a policy runs one batched
// forward per step; auto-reset keeps the final observation, and whole
// episodes are recorded for the IRL methods (Gymnasium's vector API semantics).
#pragma once

#include <algorithm>
#include <concepts>
#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "mpirl/core/environment.hpp"
#include "mpirl/core/error.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/rl/parallel.hpp"

namespace mpirl::rl {

/// An Environment whose episode state can be checkpointed, so a vectorised
/// env can be saved mid-episode and resumed bit-identically.
///   void save(ArchiveWriter&, std::string_view prefix) const;
///   void load(ArchiveReader&, std::string_view prefix);
template <class E>
concept SaveableEnvironment =
    Environment<E> && requires(const E& ce, E& e, ArchiveWriter& w, ArchiveReader& r, std::string_view p) {
        ce.save(w, p);
        e.load(r, p);
    };

/// One whole episode as the environment saw it: observations s_0..s_T
/// (obs_dim x (T+1), the final observation included), the actions it
/// executed a_0..a_{T-1} (act_dim x T, after the agent's clipping or
/// squashing) and its true rewards. Episodes that began in an earlier rollout
/// are complete too: recording spans rollouts.
template <class S>
struct Episode {
    Matrix<S> obs;
    Matrix<S> act;
    Vector<S> env_rewards;
    bool success = false;     ///< the success condition held after some step (latched)
    bool terminated = false;  ///< ended in a true terminal state (else truncated)
    Index task = -1;          ///< task id for a MultiTaskEnvironment, else -1
    Index env_index = 0;      ///< which copy of the environment ran it
    Index length() const { return act.cols(); }
};

/// Summary of a finished episode (kept even when episodes are not recorded).
struct EpisodeStats {
    double env_return = 0.0;  ///< sum of the environment's true rewards
    Index length = 0;
    bool success = false;     ///< latched over the episode
    bool terminated = false;
    Index env_index = 0;
};

/// What one vectorised step returns; column i belongs to environment i.
template <class S>
struct VecStep {
    Matrix<S> obs;        ///< obs_dim x N: what to act on next (the reset observation where an episode ended)
    Matrix<S> final_obs;  ///< obs_dim x N: what the step reached (differs from obs only where an episode ended)
    Vector<S> reward;     ///< the environment's true reward
    std::vector<std::uint8_t> terminated, truncated, success;
    bool done(Index i) const { return terminated[static_cast<std::size_t>(i)] || truncated[static_cast<std::size_t>(i)]; }
};

struct VecEnvOptions {
    bool record_episodes = true;  ///< keep whole episodes (obs, actions, rewards) for take_episodes()
    int threads = 1;              ///< 1, or 2 to step the second half of the environments on a helper thread
    /// > 0 (ours): after reset(), the first episode of environment i is cut
    /// (truncated) after round(i * stagger_period / N) steps (environment 0
    /// is not cut), so N environments whose episodes last stagger_period
    /// steps then run out of phase, and every rollout mixes early and late
    /// steps of an episode. 0: every environment starts its first episode
    /// together and they stay in lockstep.
    Index stagger_period = 0;
};

/// N environments stepped in lockstep. Owns its environments (by value) and
/// one Rng per environment, split from the Rng given to reset(), so results
/// do not depend on the thread count. Not thread-safe itself.
template <Environment Env>
class VecEnv {
public:
    using Scalar = typename Env::Scalar;
    using S = Scalar;
    using env_type = Env;

    explicit VecEnv(std::vector<Env> envs, VecEnvOptions opt = {}) : envs_(std::move(envs)), opt_(opt) { init(); }

    /// n copies of a prototype environment.
    VecEnv(const Env& prototype, Index n, VecEnvOptions opt = {})
        requires std::copy_constructible<Env>
        : opt_(opt) {
        if (n < 1) throw InvalidArgument("VecEnv: number of environments must be >= 1, got " + std::to_string(n));
        envs_.assign(static_cast<std::size_t>(n), prototype);
        init();
    }

    Index num_envs() const { return static_cast<Index>(envs_.size()); }
    Index obs_dim() const { return obs_dim_; }
    Index act_dim() const { return act_dim_; }
    bool started() const { return started_; }
    /// Environment steps taken so far (N per call of step()).
    Index total_steps() const { return total_steps_; }
    Env& env(Index i) { return envs_.at(static_cast<std::size_t>(i)); }
    const Env& env(Index i) const { return envs_.at(static_cast<std::size_t>(i)); }

    void set_threads(int threads) { lanes_.set_threads(threads); }
    int threads() const { return lanes_.threads(); }
    /// Takes effect for episodes that begin after the call.
    void set_record_episodes(bool on) { opt_.record_episodes = on; }
    /// VecEnvOptions::stagger_period; takes effect at the next reset().
    void set_stagger_period(Index period) { opt_.stagger_period = checked_stagger_period(period); }
    Index stagger_period() const { return opt_.stagger_period; }

    /// Resets every environment, each with its own Rng split from `rng`, and
    /// returns the first observations (obs_dim x N). Discards episodes in
    /// progress (finished ones stay available to take_episodes()).
    const Matrix<S>& reset(Rng& rng) {
        for (auto& r : rngs_) r = rng.split();
        for (Index i = 0; i < num_envs(); ++i) {
            Vector<S> o = envs_[static_cast<std::size_t>(i)].reset(rngs_[static_cast<std::size_t>(i)]);
            check_obs(o, i, "reset");
            obs_.col(i) = o;
            begin_episode(i);
            progress_[static_cast<std::size_t>(i)].cut = stagger_cut(i);
        }
        started_ = true;
        return obs_;
    }

    /// The observations to act on (obs_dim x N).
    const Matrix<S>& observations() const { return obs_; }

    /// Steps every environment with its column of `actions` (act_dim x N);
    /// environments whose episode ends are reset at once. ShapeError for a
    /// wrong-shaped action matrix or observation, NumericError for a
    /// non-finite action, observation or reward, each naming the environment.
    const VecStep<S>& step(const Matrix<S>& actions) {
        if (!started_) throw StateError("VecEnv::step: call reset(rng) first");
        check_shape(actions, act_dim_, num_envs(), "VecEnv::step: actions (act_dim x num_envs)");
        if (!actions.allFinite()) throw NumericError("VecEnv::step: actions contain a non-finite value");
        const Index n = num_envs();
        auto run = [&](Index lo, Index hi) {
            for (Index i = lo; i < hi; ++i) step_one(i, actions);
        };
        const Index half = lanes_.threads() == 2 && n >= 2 ? n / 2 : n;
        lanes_.run_pair([&] { run(0, half); }, [&] { run(half, n); });
        // Bookkeeping stays on this thread and in environment order, so the
        // episode lists do not depend on scheduling.
        for (Index i = 0; i < n; ++i) record(i, actions);
        total_steps_ += n;
        return last_;
    }

    /// Episodes finished since the last call, in the order they finished
    /// (ties in environment order). Empty unless record_episodes is on.
    std::vector<Episode<S>> take_episodes() { return std::exchange(episodes_, {}); }
    /// Statistics of the episodes finished since the last call.
    std::vector<EpisodeStats> take_episode_stats() { return std::exchange(stats_, {}); }

    /// Saves everything needed to resume mid-episode: environment states,
    /// per-environment Rngs, current observations, episodes in progress and
    /// finished episodes not yet taken.
    void save(ArchiveWriter& w, std::string_view prefix) const
        requires SaveableEnvironment<Env>
    {
        const std::string b(prefix);
        w.write_i64(b + ".num_envs", num_envs());
        w.write_bool(b + ".started", started_);
        w.write_i64(b + ".total_steps", total_steps_);
        w.write_array(b + ".obs", obs_);
        for (Index i = 0; i < num_envs(); ++i) {
            const std::string e = b + ".env" + std::to_string(i);
            const auto& p = progress_[static_cast<std::size_t>(i)];
            envs_[static_cast<std::size_t>(i)].save(w, e);
            w.write_rng(e + ".rng", rngs_[static_cast<std::size_t>(i)]);
            w.write_i64(e + ".len", p.len);
            w.write_i64(e + ".task", p.task);
            w.write_bool(e + ".success", p.success);
            w.write_f64(e + ".return", p.ret);
            w.write_bool(e + ".recorded", p.recording);
            w.write_i64(e + ".cut", p.cut);
            if (p.recording) {
                w.write_array(e + ".obs", p.obs.leftCols(p.len + 1));
                w.write_array(e + ".act", p.act.leftCols(p.len));
                w.write_array(e + ".rew", p.rew.head(p.len));
            }
        }
        w.write_i64(b + ".pending_stats", static_cast<std::int64_t>(stats_.size()));
        for (std::size_t k = 0; k < stats_.size(); ++k) {
            const std::string e = b + ".stats" + std::to_string(k);
            w.write_f64(e + ".return", stats_[k].env_return);
            w.write_i64(e + ".length", stats_[k].length);
            w.write_bool(e + ".success", stats_[k].success);
            w.write_bool(e + ".terminated", stats_[k].terminated);
            w.write_i64(e + ".env", stats_[k].env_index);
        }
        w.write_i64(b + ".pending_episodes", static_cast<std::int64_t>(episodes_.size()));
        for (std::size_t k = 0; k < episodes_.size(); ++k) {
            const std::string e = b + ".episode" + std::to_string(k);
            const auto& ep = episodes_[k];
            w.write_array(e + ".obs", ep.obs);
            w.write_array(e + ".act", ep.act);
            w.write_array(e + ".rew", ep.env_rewards);
            w.write_bool(e + ".success", ep.success);
            w.write_bool(e + ".terminated", ep.terminated);
            w.write_i64(e + ".task", ep.task);
            w.write_i64(e + ".env", ep.env_index);
        }
    }

    /// Restores what save() wrote into a VecEnv built with the same number
    /// and kind of environments. After a FormatError the VecEnv is in an
    /// unspecified state: reset() it before use.
    void load(ArchiveReader& r, std::string_view prefix)
        requires SaveableEnvironment<Env>
    {
        const std::string b(prefix);
        const auto n = r.read_i64(b + ".num_envs");
        if (n != num_envs())
            r.fail(b + ".num_envs", "is " + std::to_string(n) + ", this VecEnv has " + std::to_string(num_envs()));
        const bool started = r.read_bool(b + ".started");
        const auto total = r.read_i64(b + ".total_steps");
        if (total < 0) r.fail(b + ".total_steps", "is negative");
        Matrix<S> obs = r.read_array<S>(b + ".obs", obs_dim_, num_envs());
        for (Index i = 0; i < num_envs(); ++i) {
            const std::string e = b + ".env" + std::to_string(i);
            auto& p = progress_[static_cast<std::size_t>(i)];
            envs_[static_cast<std::size_t>(i)].load(r, e);
            r.read_rng(e + ".rng", rngs_[static_cast<std::size_t>(i)]);
            const auto len = r.read_i64(e + ".len");
            if (len < 0) r.fail(e + ".len", "is negative");
            // len + 1 is an array extent below: keep it a valid one.
            if (static_cast<std::uint64_t>(len) >= ArchiveLimits::max_extent) r.fail(e + ".len", "is implausibly large");
            p.len = static_cast<Index>(len);
            p.task = static_cast<Index>(r.read_i64(e + ".task"));
            p.success = r.read_bool(e + ".success");
            p.ret = r.read_f64(e + ".return");
            p.recording = r.read_bool(e + ".recorded");
            const auto cut = r.read_i64(e + ".cut");
            if (cut < 0) r.fail(e + ".cut", "is negative");
            p.cut = static_cast<Index>(cut);
            if (p.recording) {
                p.obs = r.read_array<S>(e + ".obs", obs_dim_, p.len + 1);
                p.act = r.read_array<S>(e + ".act", act_dim_, p.len);
                p.rew = r.read_array<S>(e + ".rew", p.len, 1);
            } else {
                p.obs.resize(0, 0);
                p.act.resize(0, 0);
                p.rew.resize(0);
            }
        }
        // Counts are bounded by the bytes left in the file before they size
        // anything (5 records per stats entry, 7 per episode).
        std::vector<EpisodeStats> stats(r.read_count(b + ".pending_stats", 5));
        for (std::size_t k = 0; k < stats.size(); ++k) {
            const std::string e = b + ".stats" + std::to_string(k);
            stats[k].env_return = r.read_f64(e + ".return");
            stats[k].length = static_cast<Index>(r.read_i64(e + ".length"));
            stats[k].success = r.read_bool(e + ".success");
            stats[k].terminated = r.read_bool(e + ".terminated");
            stats[k].env_index = static_cast<Index>(r.read_i64(e + ".env"));
        }
        std::vector<Episode<S>> eps(r.read_count(b + ".pending_episodes", 7));
        for (std::size_t k = 0; k < eps.size(); ++k) {
            const std::string e = b + ".episode" + std::to_string(k);
            eps[k].obs = r.read_array<S>(e + ".obs", obs_dim_, -1);
            // At least the first observation: with none, cols() - 1 would
            // accept actions of any length, and users index obs by step.
            if (eps[k].obs.cols() < 1) r.fail(e + ".obs", "holds no observation");
            eps[k].act = r.read_array<S>(e + ".act", act_dim_, eps[k].obs.cols() - 1);
            eps[k].env_rewards = r.read_array<S>(e + ".rew", eps[k].act.cols(), 1);
            eps[k].success = r.read_bool(e + ".success");
            eps[k].terminated = r.read_bool(e + ".terminated");
            eps[k].task = static_cast<Index>(r.read_i64(e + ".task"));
            eps[k].env_index = static_cast<Index>(r.read_i64(e + ".env"));
        }
        started_ = started;
        total_steps_ = static_cast<Index>(total);
        obs_ = std::move(obs);
        stats_ = std::move(stats);
        episodes_ = std::move(eps);
    }

private:
    struct Progress {  // the episode in progress in one environment
        Matrix<S> obs, act;
        Vector<S> rew;
        Index len = 0;
        Index task = -1;
        bool success = false;
        bool recording = false;  // record_episodes as it was when this episode began
        Index cut = 0;           // > 0: this episode is truncated after this many steps (stagger_period)
        double ret = 0.0;
        // what step_one hands to record(): the raw result of the last step
        StepResult<S> result;
        bool reset_done = false;
        Vector<S> reset_obs;
    };

    static Index checked_stagger_period(Index period) {
        if (period < 0) throw InvalidArgument("VecEnv: stagger_period must be >= 0, got " + std::to_string(period));
        return period;
    }

    // The length the first episode of environment i is cut to (0: not cut).
    Index stagger_cut(Index i) const {
        if (opt_.stagger_period <= 0 || i == 0) return 0;
        const Index n = num_envs();
        return std::max<Index>(1, (i * opt_.stagger_period + n / 2) / n);
    }

    void init() {
        if (envs_.empty()) throw InvalidArgument("VecEnv: needs at least one environment");
        checked_stagger_period(opt_.stagger_period);
        obs_dim_ = static_cast<Index>(envs_.front().obs_dim());
        act_dim_ = static_cast<Index>(envs_.front().act_dim());
        if (obs_dim_ < 1 || act_dim_ < 1) throw InvalidArgument("VecEnv: obs_dim and act_dim must be >= 1");
        for (std::size_t i = 1; i < envs_.size(); ++i)
            if (static_cast<Index>(envs_[i].obs_dim()) != obs_dim_ || static_cast<Index>(envs_[i].act_dim()) != act_dim_)
                throw ShapeError("VecEnv: environment " + std::to_string(i) + " has different obs_dim/act_dim");
        const Index n = num_envs();
        rngs_.assign(envs_.size(), Rng(0));
        progress_.assign(envs_.size(), Progress{});
        obs_ = Matrix<S>::Zero(obs_dim_, n);
        last_.obs = Matrix<S>::Zero(obs_dim_, n);
        last_.final_obs = Matrix<S>::Zero(obs_dim_, n);
        last_.reward = Vector<S>::Zero(n);
        last_.terminated.assign(envs_.size(), 0);
        last_.truncated.assign(envs_.size(), 0);
        last_.success.assign(envs_.size(), 0);
        lanes_.set_threads(opt_.threads);
    }

    template <class V>
    void check_obs(const V& o, Index i, const char* when) const {
        if (o.size() != obs_dim_ || o.cols() != 1)
            throw ShapeError("VecEnv: environment " + std::to_string(i) + " returned an observation of shape " +
                             mpirl::detail::shape_string(o.rows(), o.cols()) + " from " + when + ", expected " +
                             std::to_string(obs_dim_) + "x1");
        if (!o.allFinite())
            throw NumericError("VecEnv: environment " + std::to_string(i) + " returned a non-finite observation from " +
                               when + " (episode step " + std::to_string(progress_[static_cast<std::size_t>(i)].len) +
                               ")");
    }

    // Runs on either lane: touches only environment i's own state.
    void step_one(Index i, const Matrix<S>& actions) {
        const auto k = static_cast<std::size_t>(i);
        auto& p = progress_[k];
        const Vector<S> a = actions.col(i);
        p.result = envs_[k].step(a);
        check_obs(p.result.obs, i, "step");
        if (!std::isfinite(p.result.reward))
            throw NumericError("VecEnv: environment " + std::to_string(i) + " returned a non-finite reward");
        if (p.cut > 0 && p.len + 1 >= p.cut && !p.result.terminated) p.result.truncated = true;
        p.reset_done = p.result.terminated || p.result.truncated;
        if (p.reset_done) {
            p.reset_obs = envs_[k].reset(rngs_[k]);
            check_obs(p.reset_obs, i, "reset");
        }
    }

    void begin_episode(Index i) {
        auto& p = progress_[static_cast<std::size_t>(i)];
        p.len = 0;
        p.cut = 0;
        p.success = false;
        p.ret = 0.0;
        if constexpr (MultiTaskEnvironment<Env>)
            p.task = static_cast<Index>(envs_[static_cast<std::size_t>(i)].task());
        else
            p.task = -1;
        p.recording = opt_.record_episodes;
        if (p.recording) {
            if (p.obs.rows() != obs_dim_ || p.obs.cols() < 1) p.obs.resize(obs_dim_, 64);
            p.obs.col(0) = obs_.col(i);
        }
    }

    void record(Index i, const Matrix<S>& actions) {
        const auto k = static_cast<std::size_t>(i);
        auto& p = progress_[k];
        const StepResult<S>& res = p.result;
        last_.final_obs.col(i) = res.obs;
        last_.reward(i) = res.reward;
        last_.terminated[k] = res.terminated;
        last_.truncated[k] = res.truncated;
        last_.success[k] = res.success;
        if (p.recording) {
            if (p.obs.cols() < p.len + 2) p.obs.conservativeResize(obs_dim_, std::max<Index>(64, 2 * (p.len + 2)));
            if (p.act.rows() != act_dim_ || p.act.cols() < p.len + 1)
                p.act.conservativeResize(act_dim_, std::max<Index>(64, 2 * (p.len + 1)));
            if (p.rew.size() < p.len + 1) p.rew.conservativeResize(std::max<Index>(64, 2 * (p.len + 1)));
            p.obs.col(p.len + 1) = res.obs;
            p.act.col(p.len) = actions.col(i);
            p.rew(p.len) = res.reward;
        }
        ++p.len;
        p.ret += static_cast<double>(res.reward);
        p.success = p.success || res.success;
        if (p.reset_done) {
            stats_.push_back({p.ret, p.len, p.success, res.terminated, i});
            if (p.recording) {
                Episode<S> ep;
                ep.obs = p.obs.leftCols(p.len + 1);
                ep.act = p.act.leftCols(p.len);
                ep.env_rewards = p.rew.head(p.len);
                ep.success = p.success;
                ep.terminated = res.terminated;
                ep.task = p.task;
                ep.env_index = i;
                episodes_.push_back(std::move(ep));
            }
            obs_.col(i) = p.reset_obs;
            begin_episode(i);
        } else {
            obs_.col(i) = res.obs;
        }
        last_.obs.col(i) = obs_.col(i);
    }

    std::vector<Env> envs_;
    VecEnvOptions opt_;
    Lanes lanes_;
    Index obs_dim_ = 0, act_dim_ = 0;
    std::vector<Rng> rngs_;
    std::vector<Progress> progress_;
    Matrix<S> obs_;
    VecStep<S> last_;
    std::vector<Episode<S>> episodes_;
    std::vector<EpisodeStats> stats_;
    bool started_ = false;
    Index total_steps_ = 0;
};

}  // namespace mpirl::rl
