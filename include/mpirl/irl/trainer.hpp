// mpirl/irl/trainer.hpp
// The trainer every online method is built on (CRTP): it owns the
// demonstrations, the target task, the multi-task pool, the RL agent, the
// environments, the Rng, the evaluation history and the checkpoints; it runs
// stage 1 (the agent's initialisation from the demos) and the iteration
// skeleton of stage 2 (collect, store, label, update the policy, update the
// reward). A method is its configuration, its reward model and the hooks
// where it differs:
//
//   Reward& reward();                                       // required: labels the rollouts
//   void pretrain_reward(const Matrix<S>& all_obs,          // stage 1, after the agent's
//                        const Matrix<S>& all_act);         //   initialisation
//   void store(const rl::Rollout<S>&);                      // keep what the reward learns from
//   void label(rl::Rollout<S>&);                            // default: reward() labels it
//   void reward_diagnostics(const rl::Rollout<S>&, IterationInfo&);  // after labelling
//   void update_reward(IterationInfo&, PhaseTimer&);        // after the policy update
//   static auto parts(auto& self);                          // what the method owns beyond the
//                                                           //   trainer, as a tuple of Part{key, member}
//
// Each hook has a no-op default here. A method that learns differently
// (SQIL) replaces pretrain() or iterate() as a whole; one without a stage 2
// (BC) says `static constexpr bool offline = true`, and train() then runs
// stage 1 and the step-0 evaluation only. A method inherits the
// trainer's constructors (`using Base::Base;`), builds its reward model in
// its members' initialisers (the trainer's members are ready by then), and
// may check its demos with a static check_pool(cfg, pool, target).
#pragma once

#include <cctype>
#include <cmath>
#include <chrono>
#include <concepts>
#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <string_view>
#include <tuple>
#include <type_traits>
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
#include "mpirl/nn/normalizer.hpp"
#include "mpirl/rl/algorithm.hpp"
#include "mpirl/rl/bc_options.hpp"
#include "mpirl/rl/rollout.hpp"
#include "mpirl/rl/vec_env.hpp"

namespace mpirl::irl {

/// Stage 1, the same for every PPO-based method (and the Oracle), so that
/// at the same seed they all start RL from the same cloned actor.
struct Stage1Options {
    bool bc_pretrain = true;  ///< behaviour-clone the actor mean on the target demos (paper Eq. 5)
    /// On-policy agents: fit the observation normaliser on every demo state
    /// (D U D_multi, which cover the task variations) before BC, and freeze
    /// it, so the cloned policy's inputs do not drift when rollouts arrive.
    /// With 2 target demos alone the running statistics move so far in the
    /// first rollouts that the cloned policy falls apart (measured on Maze2D:
    /// 90% -> 10% deterministic success within 10k steps).
    bool freeze_normalizer_on_demos = true;
    /// With freeze_normalizer_on_demos, the states the normaliser is fitted
    /// on (ours; the default AllDemos):
    /// - AllDemos: every demo state, D U D_multi, each state counting once
    ///   (so the pool, with its hundreds of demos per task, dominates);
    /// - TargetDemos: the target demos' states alone (D, as the BC baseline);
    /// - Balanced: a half-and-half mixture of the target demos' states and
    ///   the pool's (RunningMeanStd::mixture). A feature that only the target
    ///   task moves keeps a scale of its own size, where AllDemos gives it the
    ///   pool's near-zero one and clips it; the pool still widens the scale of
    ///   the rest. Without a pool it is TargetDemos;
    /// - Covering: AllDemos' centre and scales, each feature's scale widened
    ///   where needed to cover the target demos' spread about that centre
    ///   (RunningMeanStd::widened_to_cover): the pool's fit wherever it
    ///   already covers the target demos, and no target feature clipped.
    enum class Normalizer { AllDemos, TargetDemos, Balanced, Covering };
    Normalizer normalizer = Normalizer::AllDemos;
    rl::BcOptions bc;                ///< epochs, minibatch, lr of BC
    Index value_warmup_epochs = 10;  ///< on-policy agents: fit the critic on the first rollout before its first update

    void validate(std::string_view who) const {
        const std::string w(who);
        if (value_warmup_epochs < 0) throw InvalidArgument(w + ": stage1.value_warmup_epochs must be >= 0");
        if (bc_pretrain && (bc.epochs < 0 || bc.minibatch_size < 1))
            throw InvalidArgument(w + ": stage1.bc needs epochs >= 0 and minibatch_size >= 1");
        if (bc_pretrain && !(bc.learning_rate > 0.0)) throw InvalidArgument(w + ": stage1.bc.learning_rate must be > 0");
    }
};

/// The one salt of the agents' Rng: Rng(seed ^ kAgentSeedSalt) builds the
/// default agent of every method, so at the same seed every method (the
/// Oracle and BC included) starts from the same networks.
inline constexpr std::uint64_t kAgentSeedSalt = 0xa9e47'5eedULL;

/// The default agent of a method: built for env's dimensions from
/// `config`, its networks drawn from Rng(seed ^ kAgentSeedSalt).
template <class Agent, class Env>
Agent make_agent(const Env& env, const typename Agent::config_type& config, std::uint64_t seed) {
    Rng r(seed ^ kAgentSeedSalt);
    return Agent(env.obs_dim(), env.act_dim(), config, r);
}

/// The agent configuration a method uses when none is given: what
/// `fine_tuning_default(std::type_identity<Config>)`, found by
/// argument-dependent lookup next to the agent's configuration type,
/// returns (for rl::PpoConfig: rl::fine_tuning_ppo_config()); the
/// configuration's own defaults where there is none (SAC).
template <class Agent>
typename Agent::config_type default_agent_config() {
    using C = typename Agent::config_type;
    if constexpr (requires { fine_tuning_default(std::type_identity<C>{}); })
        return fine_tuning_default(std::type_identity<C>{});
    else
        return C{};
}

/// A piece of a method's state that its checkpoints hold: anything with
/// save(ArchiveWriter&, key) and load(ArchiveReader&, key) (a reward model,
/// a buffer), saved and restored under `key`.
template <class T>
struct Part {
    std::string_view key;
    T& value;
};
template <class T>
Part(std::string_view, T&) -> Part<T>;

/// The trainer of the online methods (see the file comment).
/// @tparam Derived the method (CRTP); names itself `static constexpr std::string_view name`
/// @tparam Env     models Environment (MultiTaskEnvironment: the target task is set on every copy)
/// @tparam Agent   models rl::OnPolicyAgent (PPO: stage 1 clones it, stage 2 updates it on the
///                 labelled rollout) or rl::OffPolicyAgent (SAC: no stage 1, trains on replay
///                 batches the reward labels)
/// @tparam Config  the method's configuration: `train` (TrainOptions), `stage1` (Stage1Options,
///                 where the default pretrain()/iterate() are used) and validate() of its own fields
template <class Derived, Environment Env, class Agent, class Config>
class Trainer {
public:
    using Scalar = typename Env::Scalar;
    using S = Scalar;
    using agent_type = Agent;
    using config_type = Config;
    static_assert(std::same_as<typename Agent::Scalar, S>, "an IRL method's agent must use the environment's Scalar");

    // ---- construction (a method inherits these: `using Base::Base;`) ----

    /// @param env   a prototype of the target environment (its task is set to `target_task`)
    /// @param demos the target-task demos (task `target_task`) and the multi-task pool (every other task)
    /// @param cfg   validated here (check_config), with the method's own
    ///              static check_pool(cfg, pool, target) where it has one
    /// @param agent the RL algorithm, built for env's dimensions
    Trainer(const Env& env, data::MultiTaskDataset<S> demos, Index target_task, Config cfg, Agent agent, std::uint64_t seed)
        : cfg_((check_config(cfg), std::move(cfg))),
          eval_env_(with_task(env, target_task)),
          vec_(eval_env_, cfg_.train.num_envs, rl::VecEnvOptions{.stagger_period = cfg_.train.stagger_period}),
          rng_(seed),
          seed_(seed),
          demos_(std::move(demos)),
          target_(target_task),
          pool_((data::check_demos(demos_, target_task, eval_env_.obs_dim(), eval_env_.act_dim(), who()),
                 data::pool_tasks(demos_, target_task))),
          agent_(std::move(agent)) {
        static_assert(!online() || rl::OnPolicyAgent<Agent, Env> || rl::OffPolicyAgent<Agent, Env>,
                      "an IRL method's agent must model rl::OnPolicyAgent (PPO-like: collect, update, bc_pretrain, "
                      "warmup_value, normalizer, set_demonstrations) or rl::OffPolicyAgent (SAC-like: collect into "
                      "its replay buffer, train on batches labelled by a reward model); see rl/algorithm.hpp");
        next_eval_ = cfg_.train.eval_interval;
        next_checkpoint_ = cfg_.train.checkpoint_interval;
        if (online() && !rl::SaveableEnvironment<Env> && !cfg_.train.checkpoint_path.empty())
            throw InvalidArgument(who() + ": checkpoint_path is set but the environment has no save/load "
                                          "(rl::SaveableEnvironment)");
        if constexpr (requires { Derived::check_pool(cfg_, pool_, target_); }) Derived::check_pool(cfg_, pool_, target_);
    }

    /// The same with the default agent built from `agent_config` (make_agent).
    Trainer(const Env& env, data::MultiTaskDataset<S> demos, Index target_task, Config cfg = {},
            typename Agent::config_type agent_config = default_agent_config<Agent>(), std::uint64_t seed = 0)
        requires std::constructible_from<Agent, Index, Index, typename Agent::config_type, Rng&>
        : Trainer(env, std::move(demos), target_task, std::move(cfg), make_agent<Agent>(env, agent_config, seed), seed) {}

    Trainer(const Trainer&) = delete;  // the methods' reward models point into them
    Trainer& operator=(const Trainer&) = delete;

    /// Checks a configuration as the constructor does: cfg.train, cfg.stage1
    /// (where the method has one), then the method's own cfg.validate() (if any);
    /// InvalidArgument naming "<Method>Config" and the field.
    static void check_config(const Config& c) {
        const std::string w = who() + "Config";
        c.train.validate(w);
        if constexpr (requires { c.stage1; }) c.stage1.validate(w);
        if constexpr (requires { c.validate(); }) c.validate();
    }

    /// The method's name in messages: its display_name where it has one
    /// ("GoalPro"), else its registry name capitalised ("Gail").
    static std::string who() {
        if constexpr (requires { Derived::display_name; }) {
            return std::string(Derived::display_name);
        } else {
            std::string s(Derived::name);
            if (!s.empty()) s[0] = static_cast<char>(std::toupper(static_cast<unsigned char>(s[0])));
            return s;
        }
    }

    // ---- access ----
    const Config& config() const { return cfg_; }
    const TrainOptions& train_options() const { return cfg_.train; }
    Agent& agent() { return agent_; }
    const Agent& agent() const { return agent_; }
    /// Environment steps taken so far (the agent's count).
    Index env_steps() const { return agent_.total_steps(); }
    Index target_task() const { return target_; }
    /// The target demos (task target_task()) and the pool D_multi (every other task).
    const data::MultiTaskDataset<S>& demos() const { return demos_; }
    /// D_multi's task ids.
    const std::vector<Index>& pool() const { return pool_; }
    const std::vector<EvalPoint>& history() const { return history_; }
    Index iteration() const { return iteration_; }
    bool pretrained() const { return pretrained_; }
    double wall_seconds() const { return wall_; }
    Env& eval_env() { return eval_env_; }

    /// Adds a hook run after every iteration (see Callback).
    void add_callback(Callback cb) { callbacks_.push_back(std::move(cb)); }

    /// Evaluates the deterministic policy on `episodes` fresh variations
    /// drawn from `rng` (the training state is untouched).
    eval::EvalResult evaluate(Rng& rng, Index episodes) {
        return eval::evaluate_policy(eval_env_, agent_, rng, eval::EvalOptions{.episodes = episodes});
    }

    /// The final evaluation of the current policy: final_eval_episodes fresh
    /// variations from Rng(final_eval_seed), the deterministic and the
    /// stochastic policy on the same starts (the training state is untouched).
    eval::FinalEvaluation evaluate_final() {
        return mpirl::eval::evaluate_final(eval_env_, agent_, cfg_.train.final_eval_episodes, cfg_.train.final_eval_seed);
    }

    /// Runs stage 1 (once) and then iterations until total_steps env steps
    /// are spent or a callback stops it. Evaluates at step 0, every
    /// eval_interval steps and at the end; checkpoints every
    /// checkpoint_interval steps and at the end. Returns the last evaluation.
    /// An offline method (BC) stops after the step-0 evaluation, with a
    /// checkpoint there; its callbacks see total_steps 0.
    EvalPoint train() {
        const TrainOptions& opt = cfg_.train;
        const auto t0 = std::chrono::steady_clock::now();
        const double wall_before = wall_;
        const Index steps_before = env_steps();
        auto now = [&] { return wall_before + std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
        if (!pretrained_) {
            self().pretrain();
            pretrained_ = true;
            wall_ = now();
        }
        bool stop = false;
        const bool checkpoints = !opt.checkpoint_path.empty() && opt.checkpoint_interval > 0;
        if (history_.empty()) {
            IterationInfo info;
            info.method = Derived::name;
            info.diagnostics = std::move(stage1_diagnostics_);
            info.evaluation = info.latest = evaluate_now(now());
            info.total_steps = online() ? opt.total_steps : 0;
            info.wall_seconds = wall_;
            for (auto& cb : callbacks_) stop = cb(info) || stop;
            if (!online()) wall_ = now();  // an offline method's wall time includes its one evaluation
            if (!online() && checkpoints) save(opt.checkpoint_path);
        }
        if constexpr (online()) train_online(stop, wall_before, steps_before, now);
        if (history_.empty() || history_.back().env_steps != env_steps()) evaluate_now(now());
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
        if constexpr (online()) vec_state(w);  // an offline method has no environment state
        self().save_state(w);
        w.save(path, kMethodStateMagic, kMethodStateVersion);
    }

    /// Restores what save() wrote into a method built with the same
    /// configuration and demonstrations; FormatError names what differs
    /// (another method's checkpoint included).
    void load(const std::filesystem::path& path) try {
        ArchiveReader r(path, kMethodStateMagic, 1, kMethodStateVersion);
        if (const std::string m = r.read_string("method"); m != Derived::name)
            r.fail("method", "is '" + m + "', this is " + std::string(Derived::name));
        iteration_ = r.read_i64("iteration");
        pretrained_ = r.read_bool("pretrained");
        wall_ = r.read_f64("wall");
        next_eval_ = r.read_i64("next_eval");
        next_checkpoint_ = r.read_i64("next_checkpoint");
        evaluations_ = r.read_i64("evaluations");
        history_.resize(r.read_count("history.size", 4));  // 4 records per evaluation
        for (std::size_t k = 0; k < history_.size(); ++k) {
            const std::string p = "history." + std::to_string(k);
            history_[k] = EvalPoint{r.read_i64(p + ".steps"), r.read_f64(p + ".success"), r.read_f64(p + ".return"),
                                    r.read_f64(p + ".wall")};
        }
        r.read_rng("rng", rng_);
        if constexpr (online()) vec_state(r);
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
    /// Stage 2's loop of train().
    void train_online(bool stop, double wall_before, Index steps_before, auto& now) {
        const TrainOptions& opt = cfg_.train;
        while (!stop && env_steps() < opt.total_steps) {
            IterationInfo info;
            info.method = Derived::name;
            self().iterate(info);
            ++iteration_;
            const Index steps = env_steps();
            wall_ = now();
            const bool last = steps >= opt.total_steps;
            if (last || (opt.eval_interval > 0 && steps >= next_eval_)) info.evaluation = evaluate_now(wall_);
            info.iteration = iteration_;
            info.env_steps = steps;
            info.total_steps = opt.total_steps;
            info.wall_seconds = wall_;
            const double session = wall_ - wall_before;
            info.steps_per_second = session > 0 ? double(steps - steps_before) / session : 0.0;
            if (!history_.empty()) info.latest = history_.back();
            for (auto& cb : callbacks_) stop = cb(info) || stop;
            if (!opt.checkpoint_path.empty() && opt.checkpoint_interval > 0 &&
                (last || stop || steps >= next_checkpoint_)) {
                while (next_checkpoint_ <= steps) next_checkpoint_ += opt.checkpoint_interval;
                save(opt.checkpoint_path);
            }
        }
    }

    // ---- stage 1 ----

    /// The agent's initialisation from the demos, then pretrain_reward().
    /// On-policy agents: the observation normaliser fitted on every demo
    /// state (D U D_multi) and frozen, the actor mean behaviour-cloned on the
    /// target demos (with stage1_rng(), so every PPO-based method of a seed
    /// starts from the same clone), and the target demos handed to the agent
    /// for its demonstration-regularised fine-tuning (PpoConfig::bc_coef;
    /// unused when 0). Off-policy agents start from their own initialisation.
    void pretrain() {
        auto [t_obs, t_act] = data::stack_pairs_of(demos_, {target_});
        auto [all_obs, all_act] = data::stack_pairs_of(demos_, demos_.task_ids());
        if constexpr (rl::OnPolicyAgent<Agent, Env>) {
            const Stage1Options& s1 = cfg_.stage1;
            if (s1.freeze_normalizer_on_demos) {
                fit_stage1_normalizer(t_obs, all_obs);
                agent_.normalizer().freeze();
            }
            Rng bc_rng = stage1_rng();
            if (s1.bc_pretrain) agent_.bc_pretrain(t_obs, t_act, s1.bc, bc_rng);
            agent_.set_demonstrations(t_obs, t_act);
        }
        self().pretrain_reward(all_obs, all_act);
    }

    /// The agent's normaliser fitted per Stage1Options::normalizer.
    template <class Obs>
    void fit_stage1_normalizer(const Obs& t_obs, const Obs& all_obs) {
        using N = Stage1Options::Normalizer;
        auto& norm = agent_.normalizer();
        switch (cfg_.stage1.normalizer) {
            case N::AllDemos: norm.update(all_obs); return;
            case N::TargetDemos: norm.update(t_obs); return;
            case N::Covering: {
                nn::RunningMeanStd all_stats(all_obs.rows()), target_stats(t_obs.rows());
                all_stats.update(all_obs);
                target_stats.update(t_obs);
                norm.force_set(nn::RunningMeanStd::widened_to_cover(all_stats, target_stats));
                return;
            }
            case N::Balanced: {
                std::vector<Index> pool;
                for (Index id : demos_.task_ids())
                    if (id != target_) pool.push_back(id);
                const auto [p_obs, p_act] = data::stack_pairs_of(demos_, pool);
                if (p_obs.cols() == 0) {
                    norm.update(t_obs);
                    return;
                }
                nn::RunningMeanStd target_stats(t_obs.rows()), pool_stats(p_obs.rows());
                target_stats.update(t_obs);
                pool_stats.update(p_obs);
                norm.force_set(nn::RunningMeanStd::mixture(target_stats, pool_stats, 0.5));
                return;
            }
        }
    }

    // ---- stage 2 ----

    /// One iteration: collect rollout_steps, store(), label() (with reward()),
    /// reward_diagnostics(), update the policy, update_reward().
    void iterate(IterationInfo& info) {
        PhaseTimer timer(info);
        rl::Rollout<S> rollout = agent_.collect(vec_, cfg_.train.rollout_steps, rng_);
        timer.lap("collect");
        rl::add_rollout_stats(info.diagnostics, rollout);
        if constexpr (overrides_store()) {
            self().store(rollout);
            timer.lap("store");
        }
        self().label(rollout);
        self().reward_diagnostics(rollout, info);
        info.diagnostics["reward/mean"] = static_cast<double>(rollout.rewards.mean());
        timer.lap("label");
        update_policy(rollout, info);
        timer.lap("policy_update");
        self().update_reward(info, timer);
    }

    /// On-policy agents fit the critic on the first rollout
    /// (stage1.value_warmup_epochs > 0) and update on the labelled rollout;
    /// off-policy agents train on their replay with reward() labelling the
    /// sampled batches. Adds the agent's diagnostics to `info`.
    void update_policy(rl::Rollout<S>& rollout, IterationInfo& info) {
        if constexpr (rl::OnPolicyAgent<Agent, Env>) {
            const Index warmup = cfg_.stage1.value_warmup_epochs;
            if (iteration_ == 0 && warmup > 0) agent_.warmup_value(rollout, warmup, rng_);
            rl::add_update_stats(info.diagnostics, agent_.update(rollout, rng_));
        } else {
            rl::add_update_stats(info.diagnostics, agent_.train(rollout, self().reward(), rng_));
        }
    }

    void save_state(ArchiveWriter& w) const {
        agent_.save(w, "agent");
        std::apply([&](const auto&... p) { (p.value.save(w, p.key), ...); }, Derived::parts(self()));
    }
    void load_state(ArchiveReader& r) {
        agent_.load(r, "agent");
        std::apply([&](const auto&... p) { (p.value.load(r, p.key), ...); }, Derived::parts(self()));
    }

    // ---- the hooks' defaults ----
    void pretrain_reward(const Matrix<S>&, const Matrix<S>&) {}
    void store(const rl::Rollout<S>&) {}
    void label(rl::Rollout<S>& rollout) { rl::label_rollout(rollout, self().reward(), rng_); }
    void reward_diagnostics(const rl::Rollout<S>&, IterationInfo&) {}
    void update_reward(IterationInfo&, PhaseTimer&) {}
    static std::tuple<> parts(const Trainer&) { return {}; }

    /// Of n negatives, how many come from the pool D_multi: round(fraction n), 0 without a pool.
    Index pool_share(double fraction, Index n) const {
        return pool_.empty() ? 0 : static_cast<Index>(std::lround(fraction * static_cast<double>(n)));
    }

    /// The Rng of stage 1's behaviour cloning: its own stream of the seed, so
    /// that every PPO-based method (and the Oracle) of a seed starts from the
    /// same cloned actor, whatever else its constructor drew.
    Rng stage1_rng() const { return Rng(seed_ ^ 0xbc'0c1011'5eedULL); }

    /// Whether the method has a stage 2 (every method but one that says `offline = true`).
    static constexpr bool online() {
        if constexpr (requires { Derived::offline; })
            return !Derived::offline;
        else
            return true;
    }

    Derived& self() { return static_cast<Derived&>(*this); }
    const Derived& self() const { return static_cast<const Derived&>(*this); }

    Config cfg_;
    Env eval_env_;
    rl::VecEnv<Env> vec_;
    Rng rng_;
    std::uint64_t seed_;
    data::MultiTaskDataset<S> demos_;
    Index target_;
    std::vector<Index> pool_;
    Agent agent_;
    /// What stage 1 reports to the step-0 callbacks (BC's losses).
    std::map<std::string, double> stage1_diagnostics_;

private:
    // The training environments' state in a checkpoint.
    void vec_state(ArchiveWriter& w) const {
        if constexpr (rl::SaveableEnvironment<Env>) vec_.save(w, "vec_env");
        else throw StateError(who() + ": checkpoints need an environment with save/load (rl::SaveableEnvironment)");
    }
    void vec_state(ArchiveReader& r) {
        if constexpr (rl::SaveableEnvironment<Env>) vec_.load(r, "vec_env");
        else throw StateError(who() + ": checkpoints need an environment with save/load (rl::SaveableEnvironment)");
    }

    // Whether the method has its own store() (the "store" phase is timed only then).
    static constexpr bool overrides_store() {
        return !std::is_same_v<decltype(&Derived::store), decltype(&Trainer::store)>;
    }

    EvalPoint evaluate_now(double wall) {
        Rng er(cfg_.train.eval_seed + static_cast<std::uint64_t>(evaluations_));
        ++evaluations_;
        const eval::EvalResult r = evaluate(er, cfg_.train.eval_episodes);
        EvalPoint e{env_steps(), r.success_rate, r.mean_return, wall};
        history_.push_back(e);
        if (cfg_.train.eval_interval > 0)
            while (next_eval_ <= e.env_steps) next_eval_ += cfg_.train.eval_interval;
        return e;
    }

    std::vector<EvalPoint> history_;
    std::vector<Callback> callbacks_;
    Index iteration_ = 0;
    Index next_eval_ = 0, next_checkpoint_ = 0, evaluations_ = 0;
    bool pretrained_ = false;
    double wall_ = 0.0;
};

}  // namespace mpirl::irl
