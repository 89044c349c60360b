// mpirl/irl/bc.hpp
// Behaviour cloning, the paper's offline baseline: the actor mean is fitted
// to the target demos D alone (MSE, paper Eq. 5), with no environment
// interaction and no D_multi. It offers the surface of the online methods
// (train, history, callbacks, checkpoints, evaluate) so an experiment runner
// treats it alike: train() clones once and evaluates the deterministic
// policy, and the history holds that one point at env step 0, to be drawn
// as a flat line over the other methods' curves.
#pragma once

#include <chrono>
#include <concepts>
#include <cstdint>
#include <filesystem>
#include <limits>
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
#include "mpirl/irl/common.hpp"
#include "mpirl/irl/trainer.hpp"
#include "mpirl/rl/ppo.hpp"

namespace mpirl::irl {

/// BC's defaults: 300 passes over the demos, enough for 2 Maze2D demos of
/// 1500 steps to converge (what examples/maze2d_fewshot_bc.cpp uses).
inline rl::BcOptions default_bc_options() {
    rl::BcOptions o;
    o.epochs = 300;
    return o;
}

struct BcConfig {
    /// Of these only eval_episodes, eval_seed and the checkpoint settings
    /// are used (BC takes no environment steps); all are validated.
    TrainOptions train;
    /// Epochs, minibatch and learning rate of the cloning. With
    /// update_normalizer on (the default) the observation normaliser is fitted
    /// on the target demo states alone; off, the agent's is kept as given.
    /// Either way it is frozen before cloning.
    rl::BcOptions bc = default_bc_options();

    void validate() const {
        train.validate("BcConfig");
        if (bc.epochs < 1 || bc.minibatch_size < 1)
            throw InvalidArgument("BcConfig: bc.epochs and bc.minibatch_size must be >= 1");
        if (!(bc.learning_rate > 0.0)) throw InvalidArgument("BcConfig: bc.learning_rate must be > 0");
    }
};

namespace detail {
/// What BC needs of its agent: cloning of the deterministic action, an
/// observation normaliser (PPO's bc_pretrain and normalizer()) and checkpoints.
template <class A>
concept Clonable = requires(A& a, const A& ca, const Matrix<typename A::Scalar>& m, const rl::BcOptions& bc, Rng& rng,
                            ArchiveWriter& w, ArchiveReader& r) {
    { a.bc_pretrain(m, m, bc, rng) } -> std::convertible_to<double>;
    a.normalizer().update(m);
    a.normalizer().freeze();
    { a.act_deterministic(m) } -> std::convertible_to<Matrix<typename A::Scalar>>;
    ca.save(w, "agent");
    a.load(r, "agent");
};
}  // namespace detail

/// Behaviour cloning over an environment type and an agent type.
/// @tparam Env   models Environment (MultiTaskEnvironment: evaluation runs on the target task)
/// @tparam Agent the acting policy (default PPO with 2 x 256 MLPs, the paper's); models detail::Clonable
template <Environment Env, class Agent = rl::Ppo<typename Env::Scalar>>
class Bc {
public:
    using Scalar = typename Env::Scalar;
    using S = Scalar;
    using agent_type = Agent;
    using config_type = BcConfig;
    static constexpr std::string_view name = "bc";
    static_assert(std::same_as<typename Agent::Scalar, S>, "Bc: the agent's Scalar must be the environment's");
    static_assert(detail::Clonable<Agent>, "Bc: the agent must offer bc_pretrain and an observation normaliser");

    /// @param env         a prototype of the target environment (used for evaluation only)
    /// @param demos       must hold the target task `target_task`; other tasks are ignored
    /// @param agent       the policy to clone into, built for env's dimensions
    Bc(const Env& env, const MultiTaskDataset<S>& demos, Index target_task, BcConfig cfg, Agent agent,
       std::uint64_t seed)
        : cfg_((cfg.validate(), std::move(cfg))),
          eval_env_(with_task(env, target_task)),
          target_(target_task),
          demos_((check_demos(demos, target_task, eval_env_.obs_dim(), eval_env_.act_dim(), "Bc"),
                  demos.task(target_task))),
          agent_(std::move(agent)),
          rng_(seed) {}

    /// The same with the default agent built from `agent_config`.
    Bc(const Env& env, const MultiTaskDataset<S>& demos, Index target_task, BcConfig cfg = {},
       typename Agent::config_type agent_config = default_agent_config<Agent>(), std::uint64_t seed = 0)
        requires std::constructible_from<Agent, Index, Index, typename Agent::config_type, Rng&>
        : Bc(env, demos, target_task, std::move(cfg), make_agent<Agent>(env, agent_config, seed), seed) {}

    const BcConfig& config() const { return cfg_; }
    const TrainOptions& train_options() const { return cfg_.train; }
    Agent& agent() { return agent_; }
    const Agent& agent() const { return agent_; }
    Env& eval_env() { return eval_env_; }
    Index target_task() const { return target_; }
    /// The target demos (the only data BC sees).
    const TaskDataset<S>& demos() const { return demos_; }
    /// Always 0: BC never steps the environment.
    Index env_steps() const { return 0; }
    /// Always 0: BC has no online iterations.
    Index iteration() const { return 0; }
    const std::vector<EvalPoint>& history() const { return history_; }
    bool pretrained() const { return cloned_; }
    double wall_seconds() const { return wall_; }
    /// The last epoch's mean loss of the cloning (NaN before it).
    double bc_loss() const { return loss_; }

    /// Adds a hook, called once with the evaluation after the cloning.
    void add_callback(Callback cb) { callbacks_.push_back(std::move(cb)); }

    /// Evaluates the deterministic policy on `episodes` fresh variations
    /// drawn from `rng`.
    /// As Trainer::evaluate_final: the final evaluation of the clone.
    FinalEvaluation evaluate_final() {
        return mpirl::evaluate_final(eval_env_, agent_, cfg_.train.final_eval_episodes, cfg_.train.final_eval_seed);
    }

    EvalResult evaluate(Rng& rng, Index episodes) {
        return evaluate_policy(eval_env_, agent_, rng, EvalOptions{.episodes = episodes});
    }

    /// Mean squared error between the deterministic actions on the target
    /// demo states and the demo actions (clipped to [-1, 1], as cloned).
    double demo_mse() {
        const PairBatch<S> p = demos_.all_pairs();
        const Matrix<S> target = p.act.cwiseMax(S(-1)).cwiseMin(S(1));
        const Matrix<S> diff = agent_.act_deterministic(p.obs) - target;
        return static_cast<double>(diff.template cast<double>().squaredNorm()) / static_cast<double>(diff.size());
    }

    /// Clones (once), then evaluates the deterministic policy on
    /// eval_episodes variations from Rng(eval_seed), as an online method's
    /// first evaluation; runs the callbacks and, with a checkpoint path and
    /// interval, writes the checkpoint. Later calls return that evaluation.
    /// The callbacks see iteration 0, env_steps 0 and total_steps 0 (BC's
    /// budget of environment steps), with "bc/loss", "bc/mse_before" and
    /// "bc/mse_after" in the diagnostics; their return value is ignored.
    EvalPoint train() {
        if (!history_.empty()) return history_.back();
        const auto t0 = std::chrono::steady_clock::now();
        const double wall_before = wall_;
        auto now = [&] { return wall_before + std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
        IterationInfo info;
        info.method = name;
        if (!cloned_) {
            info.diagnostics["bc/mse_before"] = demo_mse();
            clone();
            info.diagnostics["bc/mse_after"] = demo_mse();
            info.diagnostics["time/bc"] = now() - wall_before;
        }
        info.diagnostics["bc/loss"] = loss_;
        wall_ = now();
        Rng er(cfg_.train.eval_seed);
        const EvalResult r = evaluate(er, cfg_.train.eval_episodes);
        wall_ = now();
        history_.push_back(EvalPoint{0, r.success_rate, r.mean_return, wall_});
        info.evaluation = info.latest = history_.back();
        info.wall_seconds = wall_;
        for (auto& cb : callbacks_) (void)cb(info);  // nothing is left to stop
        if (!cfg_.train.checkpoint_path.empty() && cfg_.train.checkpoint_interval > 0) save(cfg_.train.checkpoint_path);
        return history_.back();
    }

    /// The agent, Rng, history and cloning state into one file, written
    /// atomically (the online methods' archive: their magic, a "method" record).
    void save(const std::filesystem::path& path) const {
        ArchiveWriter w;
        w.write_string("method", std::string(name));
        w.write_bool("pretrained", cloned_);
        w.write_f64("wall", wall_);
        write_history(w, history_);
        w.write_rng("rng", rng_);
        w.write_i64("bc.demo_transitions", demos_.num_transitions());
        w.write_f64("bc.loss", loss_);
        agent_.save(w, "agent");
        w.save(path, kMethodStateMagic, kMethodStateVersion);
    }

    /// Restores what save() wrote into an object built with the same
    /// configuration and target demos; FormatError names what differs.
    void load(const std::filesystem::path& path) try {
        ArchiveReader r = open_checkpoint(path, name);
        const bool cloned = r.read_bool("pretrained");
        const double wall = r.read_f64("wall");
        std::vector<EvalPoint> history = read_history(r, 1);  // BC evaluates once
        Rng rng;
        r.read_rng("rng", rng);
        if (r.read_i64("bc.demo_transitions") != demos_.num_transitions())
            r.fail("bc.demo_transitions", "differs from this object's target demos");
        const double loss = r.read_f64("bc.loss");
        agent_.load(r, "agent");
        r.expect_end();
        cloned_ = cloned;
        wall_ = wall;
        history_ = std::move(history);
        rng_ = rng;
        loss_ = loss;
    } catch (...) {
        mpirl::detail::rethrow_as_file_error(path.string());
    }

    /// Loads `path` if it exists (resuming a run); returns whether it did.
    bool resume_if_present(const std::filesystem::path& path) { return irl::resume_if_present(*this, path); }

private:
    void clone() {
        const PairBatch<S> p = demos_.all_pairs();
        rl::BcOptions o = cfg_.bc;
        if (o.update_normalizer) agent_.normalizer().update(p.obs);  // a no-op if already frozen
        agent_.normalizer().freeze();
        o.update_normalizer = false;
        loss_ = agent_.bc_pretrain(p.obs, p.act, o, rng_);
        cloned_ = true;
    }

    BcConfig cfg_;
    Env eval_env_;
    Index target_;
    TaskDataset<S> demos_;
    Agent agent_;
    Rng rng_;
    std::vector<EvalPoint> history_;
    std::vector<Callback> callbacks_;
    bool cloned_ = false;
    double wall_ = 0.0;
    double loss_ = std::numeric_limits<double>::quiet_NaN();
};

}  // namespace mpirl::irl
