// optional: box2d (the tabletop family)
// The experiment runner: a sweep of methods x seeds on one environment and
// target task, run in parallel (one run per core, each single-threaded, so
// results equal running them one by one), with a progress display for the
// whole sweep, resumable from per-run checkpoints (a killed sweep restarted
// with the same command continues and loses no finished run).
//
// Per run (<out>/<method>/seed<k>/): curve.csv (env steps, success rate,
// return, wall time), diagnostics.csv (every per-iteration diagnostic:
// reward terms, discriminator accuracy, PPO's KL, phase times), summary.json,
// config.json. Per sweep (<out>/):
// summary.md (mean +- std of the final success per method), curves.svg
// (success curves with std bands, as the paper's Figure 4), final.svg (bar
// chart), and .png versions when gnuplot is installed.
//
//   run_experiment --env maze2d --methods mpirl,bc,gail,dvd,sqil,goalpro --seeds 4
//                  --steps 500000 --out results/fig4_maze2d
//   run_experiment --env tabletop --target door-open --methods mpirl,bc --out results/fig4_door_open
//   run_experiment --config sweep.ini       (CLI11 config file with the same keys)
//
// Environments: maze2d (LARGE by default; tasks 0-3 are the goal balls),
// block-stacking (tasks by index or name, e.g. purple_on_blue) and, in builds
// with Box2D, tabletop (tasks by index or name, e.g. button-press-wall).
#include <mpirl/core/file.hpp>
#include <mpirl/data/collect.hpp>
#include <mpirl/envs/block_stacking.hpp>
#include <mpirl/envs/block_stacking_expert.hpp>
#include <mpirl/envs/cast.hpp>
#include <mpirl/envs/maze2d.hpp>
#include <mpirl/envs/maze2d_expert.hpp>
#include <mpirl/eval/csv.hpp>
#include <mpirl/eval/plot.hpp>
#include <mpirl/eval/progress.hpp>
#include <mpirl/irl/irl.hpp>
#if MPIRL_EXAMPLE_HAS_BOX2D
#include <mpirl/envs/box2d/tabletop.hpp>
#include <mpirl/envs/box2d/tabletop_expert.hpp>
#endif

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <fcntl.h>
#include <sys/file.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <system_error>
#include <thread>
#include <vector>

namespace fs = std::filesystem;
using mpirl::Index;
using S = float;
using Json = nlohmann::ordered_json;

namespace {

// "oracle" is not an IRL method: PPO on the true reward from the same stage 1
// (the reference that tells a reward's failure from the RL fine-tuning's).
const std::vector<std::string> kMethods = {"mpirl", "mpirl-disc-only", "mpirl-prox-only", "bc",     "gail",
                                           "airl",  "dvd",             "sqil",            "goalpro", "oracle"};

const mpirl::rl::PpoConfig kPpo = mpirl::rl::fine_tuning_ppo_config();  // the IRL methods' default
// Maze2D's default instead: the preset with wide exploration (sigma 1, a
// fixed step with a KL brake, the BC term); it differs from kPpo in the four
// fields set below (parse_command_line), which take its values unless their flags are given.
const mpirl::rl::PpoConfig kMazePpo = mpirl::rl::exploring_fine_tuning_ppo_config();

std::string log_std_mode_name(mpirl::rl::LogStdMode m) {
    return m == mpirl::rl::LogStdMode::StateDependent ? "state" : "shared";
}
std::string action_mode_name(mpirl::rl::ActionMode m) {
    switch (m) {
        case mpirl::rl::ActionMode::Clip: return "clip";
        case mpirl::rl::ActionMode::Squash: return "squash";
        case mpirl::rl::ActionMode::TanhGaussian: return "tanh";
    }
    return "clip";
}
std::string adv_norm_name(mpirl::rl::AdvantageNorm m) {
    switch (m) {
        case mpirl::rl::AdvantageNorm::None: return "none";
        case mpirl::rl::AdvantageNorm::Minibatch: return "minibatch";
        case mpirl::rl::AdvantageNorm::Rollout: return "rollout";
    }
    return "minibatch";
}

struct Settings {
    std::string env = "maze2d";
    std::string layout = "large";
    Index horizon = 0;       // 0: the environment's (Maze2D 1500, Block Stacking 500, tabletop 500)
    std::string block_reward = "sparse";  // Block Stacking's true reward (the Oracle's): sparse or staged
    std::string target;      // index or name; empty: the environment's default target task
    Index target_demos = -1;
    std::vector<std::string> pool_tasks;  // indices or names; empty: the environment's default pool
    bool no_pool = false;
    Index pool_demos = 200;
    Index pool_count = 0;  // > 0: only the first pool_count tasks of the pool
    std::vector<std::string> methods = {"mpirl", "bc", "gail", "dvd", "sqil", "goalpro"};
    int seeds = 4;
    int first_seed = 0;
    Index steps = 500000;
    Index sqil_steps = 0;  // > 0: SQIL's own budget (it converges sooner and costs more per step)
    Index eval_interval = 25000;
    Index eval_episodes = 10;
    Index checkpoint_interval = 50000;
    double lambda = 1.0;
    double sqil_utd = 1.0;
    // PPO (every PPO-based method and the Oracle); defaults are PpoConfig's
    double ppo_lr = kPpo.learning_rate;
    double ppo_ent = kPpo.ent_coef;
    double ppo_log_std = kPpo.init_log_std;
    double ppo_target_kl = kPpo.target_kl;
    std::string ppo_log_std_mode = log_std_mode_name(kPpo.log_std_mode);
    std::string ppo_action = action_mode_name(kPpo.action_mode);
    std::string ppo_adv_norm = adv_norm_name(kPpo.advantage_norm);
    std::string ppo_lr_schedule = "constant";  // constant, linear or halving, over the run's steps
    double ppo_adaptive_kl = kPpo.adaptive_kl;
    double ppo_adaptive_lr_start = kPpo.adaptive_lr_start;
    double ppo_adaptive_lr_max = kPpo.adaptive_lr_max;
    double ppo_sigma_anneal = 1.0;  // sigma's factor at the end of each run (1: no annealing)
    Index ppo_epochs = kPpo.epochs;
    Index ppo_minibatch = kPpo.minibatch_size;
    double ppo_max_grad_norm = kPpo.max_grad_norm;
    double ppo_bc_coef = kPpo.bc_coef;
    double ppo_bc_decay = kPpo.bc_coef_decay;
    double ppo_ref_kl = kPpo.ref_kl_coef;
    double ppo_ref_kl_decay = kPpo.ref_kl_decay;
    Index ppo_critic_warmup = kPpo.critic_warmup_updates;
    double ppo_gamma = kPpo.gamma;
    double ppo_gae_lambda = kPpo.gae_lambda;
    bool ppo_truncation_terminal = !kPpo.bootstrap_truncation;
    Index final_eval_episodes = 100;
    Index rollout_steps = mpirl::irl::TrainOptions{}.rollout_steps;
    Index stagger_period = 0;
    Index disc_updates = 5;
    std::string shaping = "additive";
    int jobs = 0;
    std::string out = "experiment_out";
    Index kill_after_steps = 0;  // testing aid: exit abruptly once a run passes this many steps
};

Json settings_json(const Settings& s) {
    Json j;
    j["env"] = s.env;
    j["layout"] = s.layout;
    j["horizon"] = s.horizon;
    if (s.block_reward != "sparse") j["block_reward"] = s.block_reward;  // absent: the default, as before
    j["target"] = s.target;
    j["target_demos"] = s.target_demos;
    j["pool_tasks"] = s.pool_tasks;
    j["pool_demos"] = s.pool_demos;
    j["pool_count"] = s.pool_count;
    j["methods"] = s.methods;
    j["seeds"] = s.seeds;
    j["first_seed"] = s.first_seed;
    j["steps"] = s.steps;
    j["sqil_steps"] = s.sqil_steps;
    j["eval_interval"] = s.eval_interval;
    j["eval_episodes"] = s.eval_episodes;
    j["checkpoint_interval"] = s.checkpoint_interval;
    j["lambda"] = s.lambda;
    j["sqil_utd"] = s.sqil_utd;
    j["ppo_lr"] = s.ppo_lr;
    j["ppo_ent"] = s.ppo_ent;
    j["ppo_init_log_std"] = s.ppo_log_std;
    j["ppo_target_kl"] = s.ppo_target_kl;
    j["ppo_log_std_mode"] = s.ppo_log_std_mode;
    j["ppo_action"] = s.ppo_action;
    j["ppo_adv_norm"] = s.ppo_adv_norm;
    j["ppo_lr_schedule"] = s.ppo_lr_schedule;
    j["ppo_adaptive_kl"] = s.ppo_adaptive_kl;
    j["ppo_adaptive_lr_start"] = s.ppo_adaptive_lr_start;
    j["ppo_adaptive_lr_max"] = s.ppo_adaptive_lr_max;
    j["ppo_sigma_anneal"] = s.ppo_sigma_anneal;
    j["ppo_epochs"] = s.ppo_epochs;
    j["ppo_minibatch"] = s.ppo_minibatch;
    j["ppo_max_grad_norm"] = s.ppo_max_grad_norm;
    j["ppo_bc_coef"] = s.ppo_bc_coef;
    j["ppo_bc_decay"] = s.ppo_bc_decay;
    j["ppo_ref_kl"] = s.ppo_ref_kl;
    j["ppo_ref_kl_decay"] = s.ppo_ref_kl_decay;
    j["ppo_critic_warmup"] = s.ppo_critic_warmup;
    j["ppo_gamma"] = s.ppo_gamma;
    j["ppo_gae_lambda"] = s.ppo_gae_lambda;
    j["ppo_truncation_terminal"] = s.ppo_truncation_terminal;
    j["final_eval_episodes"] = s.final_eval_episodes;
    j["rollout_steps"] = s.rollout_steps;
    j["stagger_period"] = s.stagger_period;
    j["disc_updates"] = s.disc_updates;
    j["shaping"] = s.shaping;
    return j;
}

/// Writes a whole file atomically and durably (temporary, fsync, rename,
/// fsync of the folder): a killed sweep never leaves a half-written curve or
/// summary behind, and a failed write says why.
void write_text(const fs::path& path, const std::string& text) { mpirl::write_file_atomic(path, text); }

// ------------------------------------------------------------ environments

/// A task given by index or by name (names as the environment spells them).
template <class NameOf>
Index resolve_task(const std::string& text, Index num_tasks, NameOf name_of, const char* what) {
    std::size_t used = 0;
    long v = -1;
    try {
        v = std::stol(text, &used);
    } catch (const std::exception&) {
        used = 0;
    }
    if (!text.empty() && used == text.size()) {
        if (v < 0 || v >= num_tasks)
            throw mpirl::InvalidArgument(std::string(what) + ": task " + text + " outside [0, " +
                                         std::to_string(num_tasks) + ")");
        return static_cast<Index>(v);
    }
    std::string names;
    for (Index t = 0; t < num_tasks; ++t) {
        if (name_of(t) == text) return t;
        names += (t ? ", " : "") + name_of(t);
    }
    throw mpirl::InvalidArgument(std::string(what) + ": unknown task '" + text + "' (tasks: " + names + ")");
}

/// What the runner needs of an environment family: the environment, its
/// default task split and an expert that records demos.
struct MazeFamily {
    using Env = mpirl::envs::Maze2DF;
    static Env make(const Settings& s) {
        auto o = mpirl::envs::Maze2DOptions::preset(s.layout);
        if (s.horizon > 0) o.horizon = s.horizon;
        return Env(o);
    }
    static Index default_target(const Env&) { return 0; }
    static std::string task_name(const Env&, Index t) { return std::to_string(t); }
    static std::vector<Index> default_pool(const Env& env, Index target) {
        std::vector<Index> p;
        for (Index t = 0; t < env.num_tasks(); ++t)
            if (t != target) p.push_back(t);
        return p;
    }
    static Index default_target_demos(const Env&, Index) { return 2; }
    static Index horizon(const Env& env) { return env.options().horizon; }
    static mpirl::TaskDataset<S> demos(Env env, Index task, Index n, mpirl::Rng& rng) {
        env.set_task(task);
        mpirl::envs::Maze2DExpert expert;
        auto act = [&expert](const Env& e, const mpirl::VectorF&, mpirl::Rng& r) { return expert.act(e, r); };
        return mpirl::TaskDataset<S>(mpirl::collect(env, act, n, rng).demos);
    }
};

struct BlockFamily {
    using Inner = mpirl::envs::BlockStacking;
    using Env = mpirl::envs::ScalarCast<Inner, S>;
    static Env make(const Settings& s) {
        mpirl::envs::BlockStackingOptions o;
        if (s.horizon > 0) o.horizon = s.horizon;
        if (s.block_reward == "staged") o.reward = mpirl::envs::BlockStackingReward::Staged;
        return Env(Inner(o));
    }
    static Index default_target(const Env&) { return Inner::target_task; }
    static std::string task_name(const Env&, Index t) { return Inner::task_name(t); }
    static std::vector<Index> default_pool(const Env&, Index) {
        return {Inner::multi_tasks.begin(), Inner::multi_tasks.end()};
    }
    static Index default_target_demos(const Env&, Index) { return 25; }
    static Index horizon(const Env& env) { return env.inner().options().horizon; }
    static mpirl::TaskDataset<S> demos(const Env& env, Index task, Index n, mpirl::Rng& rng) {
        Inner inner = env.inner();
        inner.set_task(task);
        // The expert keeps per-episode state; collect() calls reset() after each env.reset.
        struct Act {
            mpirl::envs::BlockStackingExpert expert;
            void reset(const Inner& e, mpirl::Rng& r) { expert.reset(e, r); }
            mpirl::VectorD operator()(const Inner& e, const mpirl::VectorD&, mpirl::Rng& r) { return expert.act(e, r); }
        } act;
        mpirl::TaskDataset<S> out;
        for (const auto& d : mpirl::collect(inner, act, n, rng).demos) out.add(d.template cast<S>());
        return out;
    }
};

#if MPIRL_EXAMPLE_HAS_BOX2D
/// The Box2D tabletop suite standing in for FactorWorld: every task of the
/// suite in one environment (tasks indexed in suite order), the factors the
/// paper varies (object, goal, table and arm positions, distractors), the
/// scripted experts for demos.
struct TabletopFamily {
    using Inner = mpirl::envs::TabletopEnv;
    using Env = mpirl::envs::ScalarCast<Inner, S>;
    static mpirl::envs::TabletopOptions options(const Settings& s) {
        mpirl::envs::TabletopOptions o;
        o.factors.object_pose.enabled = true;
        o.factors.goal_position.enabled = true;
        o.factors.table_position.enabled = true;
        o.factors.arm_start.enabled = true;
        o.factors.distractors.enabled = true;
        if (s.horizon > 0) o.horizon = s.horizon;
        return o;
    }
    static Env make(const Settings& s) { return Env(Inner(options(s))); }
    static Index index_of(const Env& env, const std::string& name) {
        for (Index t = 0; t < env.num_tasks(); ++t)
            if (env.inner().task_name(t) == name) return t;
        throw mpirl::InvalidArgument("tabletop: no task '" + name + "'");
    }
    static Index default_target(const Env& env) { return index_of(env, "button-press-wall"); }
    static std::string task_name(const Env& env, Index t) { return env.inner().task_name(t); }
    static std::vector<Index> default_pool(const Env& env, Index) {
        std::vector<Index> p;
        for (const auto& n : Inner::paper_pool_tasks()) p.push_back(index_of(env, n));
        return p;
    }
    /// Target demos per task. The paper uses 2 to 25 per FactorWorld task
    /// without listing them; these follow how hard each task is for BC here.
    static Index default_target_demos(const Env& env, Index target) {
        const std::string n = env.inner().task_name(target);
        if (n == "plate-slide-back" || n == "drawer-open") return 2;
        if (n == "door-open" || n == "door-unlock") return 5;
        if (n == "door-lock" || n == "button-press-wall") return 10;
        if (n == "lever-pull") return 25;
        return 10;
    }
    static Index horizon(const Env& env) { return env.inner().options().horizon; }
    static mpirl::TaskDataset<S> demos(const Env& env, Index task, Index n, mpirl::Rng& rng) {
        Inner inner = env.inner();
        inner.set_task(task);
        struct Act {
            mpirl::envs::TabletopExpert expert;
            mpirl::VectorD operator()(const Inner& e, const mpirl::VectorD&, mpirl::Rng&) { return expert.act(e); }
        } act;
        mpirl::TaskDataset<S> out;
        for (const auto& d : mpirl::collect(inner, act, n, rng).demos) out.add(d.template cast<S>());
        return out;
    }
};
#endif

// ------------------------------------------------------------ one run

/// The methods MPIRL's headline compares against: not its ablations, not the oracle.
bool is_baseline(const std::string& m) { return m.rfind("mpirl", 0) != 0 && m != "oracle"; }

/// The env-step budget of one method's runs.
Index steps_of(const Settings& s, const std::string& method) {
    return method == "sqil" && s.sqil_steps > 0 ? s.sqil_steps : s.steps;
}

/// The PPO configuration of every PPO-based method from the --ppo-* flags
/// (the learning-rate schedule runs over the run's own budget).
mpirl::rl::PpoConfig ppo_config(const Settings& s, Index steps) {
    using namespace mpirl::rl;
    PpoConfig c;
    c.learning_rate = s.ppo_lr;
    c.ent_coef = s.ppo_ent;
    c.init_log_std = s.ppo_log_std;
    c.target_kl = s.ppo_target_kl;
    c.log_std_mode = s.ppo_log_std_mode == "state" ? LogStdMode::StateDependent : LogStdMode::StateIndependent;
    c.action_mode = s.ppo_action == "tanh" ? ActionMode::TanhGaussian
                    : s.ppo_action == "squash" ? ActionMode::Squash
                                               : ActionMode::Clip;
    c.advantage_norm = s.ppo_adv_norm == "none" ? AdvantageNorm::None
                       : s.ppo_adv_norm == "rollout" ? AdvantageNorm::Rollout
                                                     : AdvantageNorm::Minibatch;
    if (s.ppo_lr_schedule != "constant") {
        c.lr_anneal_steps = std::max<Index>(steps, 1);
        c.lr_schedule = s.ppo_lr_schedule == "halving" ? LrSchedule::StepHalving : LrSchedule::Linear;
    }
    c.adaptive_kl = s.ppo_adaptive_kl;
    c.adaptive_lr_start = s.ppo_adaptive_lr_start;
    c.adaptive_lr_max = s.ppo_adaptive_lr_max;
    if (s.ppo_sigma_anneal != 1.0) {
        c.sigma_anneal_steps = std::max<Index>(steps, 1);
        c.sigma_final_scale = s.ppo_sigma_anneal;
    }
    c.epochs = s.ppo_epochs;
    c.minibatch_size = s.ppo_minibatch;
    c.max_grad_norm = s.ppo_max_grad_norm;
    c.bc_coef = s.ppo_bc_coef;
    c.bc_coef_decay = s.ppo_bc_decay;
    c.ref_kl_coef = s.ppo_ref_kl;
    c.ref_kl_decay = s.ppo_ref_kl_decay;
    c.critic_warmup_updates = s.ppo_critic_warmup;
    c.gamma = s.ppo_gamma;
    c.gae_lambda = s.ppo_gae_lambda;
    c.bootstrap_truncation = !s.ppo_truncation_terminal;
    return c;
}

struct RunState {
    std::string method;
    int seed = 0;
    fs::path dir;
    std::string name;  // "<method>/seed<k>" (in an analysis "<key>-<label>/<method>/seed<k>"), as --fresh-run takes it
    std::atomic<Index> steps{0};
    std::atomic<double> latest{-1.0};
    std::atomic<int> status{0};  // 0 queued, 1 running, 2 done, 3 failed
    double final_success = 0.0;
    double wall = 0.0;
    std::optional<mpirl::FinalEvaluation> start_eval, final_eval;  // the 100-episode evaluations
    std::vector<mpirl::irl::EvalPoint> history;
    std::string error;
};

void write_curve(const fs::path& path, const std::vector<mpirl::irl::EvalPoint>& h) {
    std::ostringstream o;
    o << "env_steps,success_rate,return,wall_s\n";
    o.precision(10);
    for (const auto& e : h) o << e.env_steps << ',' << e.success_rate << ',' << e.mean_return << ',' << e.wall_seconds << '\n';
    write_text(path, o.str());
}

/// The sweep's tasks resolved against the environment (InvalidArgument
/// naming the flag on a bad value; main checks them before any run starts).
struct Tasks {
    Index target = 0;
    Index target_demos = 0;
    std::vector<Index> pool;
    std::string describe;  // "target (n demos), pool: a, b, c" for the log
};

/// Per-iteration diagnostics of a run (reward terms, discriminator accuracy,
/// PPO's KL, phase times, ...), one row per iteration, one column per key,
/// written as diagnostics.csv next to the curve (empty cell: not reported
/// in that iteration). A resumed run keeps the rows up to its checkpoint.
struct DiagnosticsLog {
    std::vector<std::pair<Index, std::map<std::string, double>>> rows;  // env steps, values
    std::set<std::string> keys;

    void add(Index env_steps, const std::map<std::string, double>& d) {
        rows.emplace_back(env_steps, d);
        for (const auto& [k, v] : d) keys.insert(k);
    }
    void write(const fs::path& path) const {
        std::ostringstream o;
        o.precision(8);
        o << "env_steps";
        for (const auto& k : keys) o << ',' << k;
        o << '\n';
        for (const auto& [steps, d] : rows) {
            o << steps;
            for (const auto& k : keys) {
                o << ',';
                auto it = d.find(k);
                if (it != d.end()) o << it->second;
            }
            o << '\n';
        }
        write_text(path, o.str());
    }
    /// Reads a log written by write(), keeping rows up to `max_steps`; an
    /// unreadable file is ignored (the log restarts).
    void read(const fs::path& path, Index max_steps) {
        rows.clear();
        keys.clear();
        std::ifstream in(path);
        std::string line;
        if (!std::getline(in, line)) return;
        std::vector<std::string> header;
        {
            std::stringstream ss(line);
            std::string cell;
            while (std::getline(ss, cell, ',')) header.push_back(cell);
        }
        if (header.empty() || header[0] != "env_steps") return;
        while (std::getline(in, line)) {
            std::vector<std::string> cells;
            std::stringstream ss(line);
            std::string cell;
            while (std::getline(ss, cell, ',')) cells.push_back(cell);
            if (cells.empty()) continue;
            try {
                const Index steps = std::stol(cells[0]);
                if (steps > max_steps) break;
                std::map<std::string, double> d;
                for (std::size_t k = 1; k < cells.size() && k < header.size(); ++k)
                    if (!cells[k].empty()) d[header[k]] = std::stod(cells[k]);
                add(steps, d);
            } catch (const std::exception&) {
                rows.clear();
                keys.clear();
                return;
            }
        }
    }
};

template <class Family>
Tasks resolve_tasks(const Settings& s, const typename Family::Env& env) {
    auto name_of = [&env](Index t) { return Family::task_name(env, t); };
    Tasks k;
    k.target = s.target.empty() ? Family::default_target(env)
                                : resolve_task(s.target, env.num_tasks(), name_of, "--target");
    k.target_demos = s.target_demos > 0 ? s.target_demos : Family::default_target_demos(env, k.target);
    for (const auto& p : s.pool_tasks) {
        const Index t = resolve_task(p, env.num_tasks(), name_of, "--pool-tasks");
        if (std::find(k.pool.begin(), k.pool.end(), t) != k.pool.end())
            throw mpirl::InvalidArgument("--pool-tasks: task " + name_of(t) + " is listed twice");
        k.pool.push_back(t);
    }
    if (!s.no_pool && k.pool.empty()) k.pool = Family::default_pool(env, k.target);
    if (s.pool_count > 0) {
        if (s.pool_count > static_cast<Index>(k.pool.size()))
            throw mpirl::InvalidArgument("pool count " + std::to_string(s.pool_count) + " exceeds the pool's " +
                                         std::to_string(k.pool.size()) + " tasks");
        k.pool.resize(static_cast<std::size_t>(s.pool_count));
    }
    if (std::find(k.pool.begin(), k.pool.end(), k.target) != k.pool.end())
        throw mpirl::InvalidArgument("--pool-tasks must not contain the target task " + std::to_string(k.target));
    k.describe = name_of(k.target) + " (" + std::to_string(k.target_demos) + " demos), pool:";
    for (std::size_t i = 0; i < k.pool.size(); ++i) k.describe += (i ? ", " : " ") + name_of(k.pool[i]);
    if (k.pool.empty()) k.describe += " none";
    k.describe += " (" + std::to_string(s.pool_demos) + " demos each)";
    return k;
}

/// Resumes a run from its checkpoint if there is one. A checkpoint that
/// cannot be read fails the run with a message naming the file and how to
/// start that run over (the sweep's other runs are not affected).
template <class Method>
bool resume_or_explain(Method& m, const fs::path& checkpoint, const std::string& run_name) {
    try {
        return m.resume_if_present(checkpoint);
    } catch (const mpirl::Error& e) {
        throw mpirl::FormatError("cannot resume from the checkpoint '" + checkpoint.string() + "' (" + e.what() +
                                 "); to start this run over, run the same command with --fresh-run " + run_name +
                                 " (deletes this run's checkpoint and partial outputs, keeps every finished run)");
    }
}

/// The registry's name of a method of --methods (the MPIRL ablations are MPIRL).
std::string registry_name(const std::string& method) { return method.rfind("mpirl", 0) == 0 ? "mpirl" : method; }

/// The configuration the settings give method `name` (M its registry
/// type): the same for the runs and for the check before any run starts.
template <class M>
typename M::config_type method_config(const Settings& s, const std::string& name, const mpirl::irl::TrainOptions& t,
                                      double horizon) {
    typename M::config_type c;
    c.train = t;
    if constexpr (M::name == "mpirl") {
        c.reward.lambda_prox = s.lambda;
        c.reward.use_proximity = name != "mpirl-disc-only";
        c.reward.use_discriminator = name != "mpirl-prox-only";
        c.proximity_data.gamma = 1.0 / horizon;
        c.disc_updates = s.disc_updates;
        c.reward.shaping = s.shaping == "potential" ? mpirl::ProximityShaping::PotentialDifference
                                                    : mpirl::ProximityShaping::Additive;
    } else if constexpr (M::name == "gail" || M::name == "airl") {
        c.disc_updates = s.disc_updates;
    } else if constexpr (M::name == "goalpro") {
        c.delta = std::exp(-1.0 / horizon);
    }
    return c;
}

/// The agent configuration of method M: SAC's for SQIL, `ppo` (one for
/// every PPO-based method) otherwise.
template <class M>
typename M::agent_type::config_type agent_config(const Settings& s, const mpirl::rl::PpoConfig& ppo) {
    if constexpr (std::same_as<typename M::agent_type::config_type, mpirl::rl::SacConfig>) {
        mpirl::rl::SacConfig sac;
        sac.utd_ratio = s.sqil_utd;
        return sac;
    } else {
        return ppo;
    }
}

template <class Family>
void run_one(const Settings& s, RunState& run) {
    using Env = typename Family::Env;
    Env env = Family::make(s);
    const Tasks tasks = resolve_tasks<Family>(s, env);
    const Index target = tasks.target;
    const Index n_target = tasks.target_demos;
    const std::vector<Index>& pool = tasks.pool;
    // The demos depend on the seed only: every method of a seed sees the same ones.
    const auto seed = static_cast<std::uint64_t>(run.seed);
    mpirl::MultiTaskDataset<S> demos;
    {
        mpirl::Rng rng(1'000'003ULL * seed + 17);
        demos.add(Family::demos(env, target, n_target, rng));
        for (Index t : pool) {
            mpirl::Rng r(1'000'003ULL * seed + 101 + static_cast<std::uint64_t>(t));
            demos.add(Family::demos(env, t, s.pool_demos, r));
        }
    }
    mpirl::irl::TrainOptions t;
    t.total_steps = steps_of(s, run.method);
    t.eval_interval = s.eval_interval;
    t.eval_episodes = s.eval_episodes;
    t.rollout_steps = s.rollout_steps;
    t.stagger_period = s.stagger_period;
    if (s.final_eval_episodes > 0) t.final_eval_episodes = s.final_eval_episodes;
    t.eval_seed = 0x5eed'e7a1ULL + 7919ULL * seed;
    t.checkpoint_path = run.dir / "checkpoint.bin";
    t.checkpoint_interval = s.checkpoint_interval;
    const fs::path curve = run.dir / "curve.csv";

    const fs::path diag_path = run.dir / "diagnostics.csv";
    DiagnosticsLog diag;
    auto go = [&](auto& m) {
        if (resume_or_explain(m, t.checkpoint_path, run.name)) {
            run.steps = m.env_steps();
            diag.read(diag_path, m.env_steps());
        }
        m.add_callback([&](const mpirl::irl::IterationInfo& it) {
            if (it.iteration == 0 && it.evaluation && s.final_eval_episodes > 0) run.start_eval = m.evaluate_final();
            run.steps = it.env_steps;
            if (it.latest) run.latest = it.latest->success_rate;
            if (it.iteration > 0) diag.add(it.env_steps, it.diagnostics);
            if (it.evaluation) {
                write_curve(curve, m.history());
                diag.write(diag_path);
            }
            if (s.kill_after_steps > 0 && it.env_steps >= s.kill_after_steps) {
                std::fprintf(stderr, "run_experiment: --kill-after-steps reached, exiting abruptly\n");
                std::_Exit(9);
            }
            return false;
        });
        const auto last = m.train();
        if (s.final_eval_episodes > 0) {
            if (!run.start_eval && m.history().size() == 1 && m.history().front().env_steps == 0)
                run.start_eval = m.evaluate_final();  // BC (or a resumed run that had not started)
            run.final_eval = m.evaluate_final();
        }
        run.final_success = last.success_rate;
        run.history = m.history();
        run.wall = m.wall_seconds();
        write_curve(curve, run.history);
        diag.write(diag_path);
    };
    const mpirl::rl::PpoConfig ppo = ppo_config(s, steps_of(s, run.method));  // one for every PPO-based method
    mpirl::irl::visit_method<Env>(registry_name(run.method), [&]<class M>() {
        const auto cfg = method_config<M>(s, run.method, t, static_cast<double>(Family::horizon(env)));
        M m(env, std::move(demos), target, cfg, agent_config<M>(s, ppo), seed);
        go(m);
    });
}

void write_run_summary(const RunState& r) {
    Json j;
    j["method"] = r.method;
    j["seed"] = r.seed;
    j["final_success"] = r.final_success;
    j["final_return"] = r.history.empty() ? 0.0 : r.history.back().mean_return;
    j["env_steps"] = r.history.empty() ? 0 : r.history.back().env_steps;
    j["wall_seconds"] = r.wall;
    j["env_steps_per_second"] = r.wall > 0 && !r.history.empty() ? double(r.history.back().env_steps) / r.wall : 0.0;
    j["peak_rss_mib_process"] = mpirl::peak_rss_mib();
    auto eval_json = [](const mpirl::FinalEvaluation& f) {
        Json e;
        e["episodes"] = f.episodes;
        e["deterministic_success"] = f.deterministic.success_rate;
        e["stochastic_success"] = f.stochastic.success_rate;
        e["deterministic_return"] = f.deterministic.mean_return;
        e["stochastic_return"] = f.stochastic.mean_return;
        return e;
    };
    if (r.start_eval) j["stage1_eval"] = eval_json(*r.start_eval);
    if (r.final_eval) j["final_eval"] = eval_json(*r.final_eval);
    write_text(r.dir / "summary.json", j.dump(2) + "\n");
}

bool read_run_summary(RunState& r) {
    const fs::path p = r.dir / "summary.json";
    if (!fs::exists(p) || !fs::exists(r.dir / "curve.csv")) return false;
    try {
        std::ifstream in(p);
        const Json j = Json::parse(in);
        r.final_success = j.at("final_success").get<double>();
        r.wall = j.at("wall_seconds").get<double>();
        auto read_eval = [&](const char* key) -> std::optional<mpirl::FinalEvaluation> {
            if (!j.contains(key)) return std::nullopt;
            mpirl::FinalEvaluation f;
            const double episodes = j.at(key).at("episodes").get<double>();  // as a double: no overflowing cast
            if (!(episodes >= 0 && episodes <= 1e9)) throw mpirl::FormatError("episodes out of range");
            f.episodes = static_cast<Index>(episodes);
            f.deterministic.success_rate = j.at(key).at("deterministic_success").get<double>();
            f.stochastic.success_rate = j.at(key).at("stochastic_success").get<double>();
            return f;
        };
        r.start_eval = read_eval("stage1_eval");
        r.final_eval = read_eval("final_eval");
        const auto table = mpirl::read_csv(r.dir / "curve.csv");
        const auto cs = table.column("env_steps"), cr = table.column("success_rate"), ct = table.column("return"),
                   cw = table.column("wall_s");
        r.history.clear();
        for (const auto& row : table.rows) {
            // a step count outside [0, 1e15] is no curve of ours (and would overflow the cast)
            if (!(row[cs] >= 0 && row[cs] <= 1e15)) return false;
            r.history.push_back({static_cast<Index>(row[cs]), row[cr], row[ct], row[cw]});
        }
        return !r.history.empty();
    } catch (const std::exception&) {
        return false;  // unreadable summary: run it again (from its checkpoint)
    }
}

// ------------------------------------------------------------ sweep outputs

struct MethodStats {
    std::vector<double> x, mean, std;
    double final_mean = 0, final_std = 0;
    int runs = 0;
    // the 100-episode evaluations (mean, std over the runs that have them)
    struct Pair {
        double mean = 0, std = 0;
        int n = 0;
        std::string per_seed;
    };
    Pair final_det, final_sto, start_det, start_sto;
};

MethodStats stats_of(const std::vector<const RunState*>& runs) {
    MethodStats st;
    st.runs = static_cast<int>(runs.size());
    if (runs.empty()) return st;
    std::size_t n = runs.front()->history.size();
    for (const auto* r : runs) n = std::min(n, r->history.size());
    for (std::size_t k = 0; k < n; ++k) {
        double m = 0, v = 0;
        for (const auto* r : runs) m += r->history[k].success_rate / double(runs.size());
        for (const auto* r : runs) v += std::pow(r->history[k].success_rate - m, 2) / double(runs.size());
        st.x.push_back(double(runs.front()->history[k].env_steps));
        st.mean.push_back(m);
        st.std.push_back(std::sqrt(v));
    }
    double m = 0, v = 0;
    for (const auto* r : runs) m += r->final_success / double(runs.size());
    for (const auto* r : runs) v += std::pow(r->final_success - m, 2) / double(runs.size());
    st.final_mean = m;
    st.final_std = std::sqrt(v);
    auto pair_of = [&](auto get) {
        MethodStats::Pair p;
        std::vector<double> xs;
        for (const auto* r : runs)
            if (auto x = get(*r)) {
                xs.push_back(*x);
                char b[16];
                std::snprintf(b, sizeof b, "%s%.0f", p.per_seed.empty() ? "" : " / ", 100 * *x);
                p.per_seed += b;
            }
        p.n = static_cast<int>(xs.size());
        if (xs.empty()) return p;
        for (double x : xs) p.mean += x / double(xs.size());
        for (double x : xs) p.std += std::pow(x - p.mean, 2) / double(xs.size());
        p.std = std::sqrt(p.std);
        return p;
    };
    using OptD = std::optional<double>;
    st.final_det = pair_of([](const RunState& r) { return r.final_eval ? OptD(r.final_eval->deterministic.success_rate) : OptD(); });
    st.final_sto = pair_of([](const RunState& r) { return r.final_eval ? OptD(r.final_eval->stochastic.success_rate) : OptD(); });
    st.start_det = pair_of([](const RunState& r) { return r.start_eval ? OptD(r.start_eval->deterministic.success_rate) : OptD(); });
    st.start_sto = pair_of([](const RunState& r) { return r.start_eval ? OptD(r.start_eval->stochastic.success_rate) : OptD(); });
    return st;
}

/// gnuplot on PATH (looked up directly, no shell).
bool have_gnuplot() {
    static const bool found = [] {
        const char* path = std::getenv("PATH");
        if (path == nullptr) return false;
        std::stringstream ss(path);
        std::string dir;
        while (std::getline(ss, dir, ':')) {
            const fs::path p = fs::path(dir.empty() ? "." : dir) / "gnuplot";
            std::error_code ec;
            if (::access(p.c_str(), X_OK) == 0 && !fs::is_directory(p, ec)) return true;
        }
        return false;
    }();
    return found;
}

/// Runs `gnuplot <script>` inside `dir` without a shell (fork and execvp with
/// an argument vector), stdin from /dev/null, stdout and stderr to
/// dir/gnuplot.log. The scripts name their files relative to `dir`, so no
/// path is ever parsed as shell or gnuplot syntax, whatever --out holds.
/// Returns the PNGs of `pngs` that gnuplot wrote (stale ones are removed
/// first); reports a failure on stderr.
std::vector<std::string> run_gnuplot(const fs::path& dir, const std::string& script, const std::vector<std::string>& pngs) {
    for (const auto& f : pngs) {
        std::error_code ec;
        fs::remove(dir / f, ec);
    }
    const std::string d = dir.string();
    const std::string log = (dir / "gnuplot.log").string();
    std::fflush(nullptr);
    const pid_t pid = ::fork();
    const int fork_errno = errno;
    int status = -1;
    if (pid == 0) {
        if (::chdir(d.c_str()) != 0) ::_exit(126);
        const int in = ::open("/dev/null", O_RDONLY);
        const int err = ::open("gnuplot.log", O_WRONLY | O_CREAT | O_TRUNC, 0644);
        if (in >= 0) ::dup2(in, 0);
        if (err >= 0) {
            ::dup2(err, 1);
            ::dup2(err, 2);
        }
        char* argv[] = {const_cast<char*>("gnuplot"), const_cast<char*>(script.c_str()), nullptr};
        ::execvp("gnuplot", argv);
        ::_exit(127);
    }
    if (pid > 0)
        while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
        }
    std::vector<std::string> written;
    for (const auto& f : pngs) {
        std::error_code ec;
        if (fs::is_regular_file(dir / f, ec) && fs::file_size(dir / f, ec) > 0) written.push_back(f);
    }
    const bool ok = pid > 0 && WIFEXITED(status) && WEXITSTATUS(status) == 0 && written.size() == pngs.size();
    if (!ok) {
        std::string why = pid < 0 ? std::string("cannot start it: ") + std::strerror(fork_errno)
                          : WIFEXITED(status) ? "exit status " + std::to_string(WEXITSTATUS(status))
                          : WIFSIGNALED(status) ? "killed by signal " + std::to_string(WTERMSIG(status))
                                                : std::string("unknown status");
        if (written.size() != pngs.size() && pid > 0 && WIFEXITED(status) && WEXITSTATUS(status) == 0)
            why = "not every PNG was written";
        std::fprintf(stderr, "run_experiment: gnuplot failed (%s; see %s): %zu of %zu PNGs written (the SVGs are complete)\n",
                     why.c_str(), log.c_str(), written.size(), pngs.size());
    }
    return written;
}

/// curves.png and final.png through gnuplot; returns the PNGs written.
std::vector<std::string> gnuplot_pngs(const fs::path& out, const std::vector<std::string>& methods,
                                      const std::map<std::string, MethodStats>& stats, const std::string& title,
                                      bool sqil_dashed) {
    std::ostringstream gp;
    gp << "set terminal pngcairo size 900,560 noenhanced\nset datafile separator ','\n";
    gp << "set output 'curves.png'\n";
    gp << "set title '" << title << "'\nset xlabel 'environment steps'\nset ylabel 'success rate'\n";
    gp << "set yrange [0:1]\nset key outside right\nset style fill transparent solid 0.2 noborder\n";
    gp << "plot ";
    bool first = true;
    int idx = 1;
    for (const auto& name : methods) {
        if (!stats.count(name)) continue;
        const MethodStats& st = stats.at(name);
        std::ostringstream d;
        for (std::size_t k = 0; k < st.x.size(); ++k) d << st.x[k] << ',' << st.mean[k] << ',' << st.std[k] << '\n';
        const std::string f = "curve_" + name + ".dat";  // method names are from a fixed list
        write_text(out / f, d.str());
        if (!first) gp << ", ";
        gp << "'" << f << "' using 1:($2-$3):($2+$3) with filledcurves lc " << idx << " notitle, '" << f
           << "' using 1:2 with lines lw 2 " << (name == "bc" || (name == "sqil" && sqil_dashed) ? "dt 2 " : "") << "lc " << idx << " title '" << name
           << "'";
        first = false;
        ++idx;
    }
    gp << "\nset output 'final.png'\nset style fill solid 0.7\nset boxwidth 0.6\n";
    gp << "set xtics rotate by -30\nunset xlabel\nset ylabel 'final success rate'\n";
    std::ostringstream bars;
    for (const auto& name : methods)
        if (stats.count(name)) bars << name << ',' << stats.at(name).final_mean << ',' << stats.at(name).final_std << '\n';
    write_text(out / "final.dat", bars.str());
    gp << "plot 'final.dat' using 0:2:xtic(1) with boxes notitle, '' using 0:2:3 with yerrorbars lc black pt 0 notitle\n";
    write_text(out / "plots.gp", gp.str());
    return run_gnuplot(out, "plots.gp", {"curves.png", "final.png"});
}

/// ",a.png,b.png" for the "wrote ..." line: only the PNGs that exist.
std::string png_list(const std::vector<std::string>& pngs) {
    std::string s;
    for (const auto& p : pngs) s += "," + p;
    return s;
}

std::map<std::string, MethodStats> write_sweep_outputs(const Settings& s, const std::vector<std::unique_ptr<RunState>>& runs,
                                                      double sweep_wall, std::vector<std::string>& pngs) {
    const fs::path out(s.out);
    std::map<std::string, MethodStats> stats;
    for (const auto& m : s.methods) {
        std::vector<const RunState*> mine;
        for (const auto& r : runs)
            if (r->method == m && r->status == 2) mine.push_back(r.get());
        if (mine.empty()) continue;
        MethodStats st = stats_of(mine);
        // An offline method (BC), or SQIL on its own shorter budget: its
        // converged success continues as a flat (dashed) line, as in the paper.
        if (!st.x.empty() && st.x.back() < double(s.steps)) {
            st.x.push_back(double(s.steps));
            st.mean.push_back(st.mean.back());
            st.std.push_back(st.std.back());
        }
        stats[m] = st;
    }
    const std::string title = s.env + (s.env == "maze2d" ? " " + s.layout : "") + ": success rate (mean +- std over seeds)";
    std::ostringstream md;
    md << "| method | final success (mean +- std) | seeds |\n|---|---:|---:|\n";
    for (const auto& m : s.methods) {
        auto it = stats.find(m);
        if (it == stats.end()) continue;
        char buf[160];
        std::snprintf(buf, sizeof buf, "| %s | %.1f%% +- %.1f%% | %d |\n", m.c_str(), 100 * it->second.final_mean,
                      100 * it->second.final_std, it->second.runs);
        md << buf;
    }
    bool any_final = false;
    for (const auto& [m, st] : stats) any_final = any_final || st.final_det.n > 0;
    if (any_final) {
        md << "\nFinal evaluation over " << s.final_eval_episodes
           << " fresh episodes (the same starts for every method of a seed): deterministic (mean action) and "
              "stochastic (sampled actions) policy, at the end and after stage 1.\n\n";
        md << "| method | final, deterministic | per seed | final, stochastic | stage 1, deterministic | "
              "stage 1, stochastic |\n|---|---:|---|---:|---:|---:|\n";
        auto cell = [](const MethodStats::Pair& p) {
            if (p.n == 0) return std::string("-");
            char b[64];
            std::snprintf(b, sizeof b, "%.1f%% +- %.1f%%", 100 * p.mean, 100 * p.std);
            return std::string(b);
        };
        for (const auto& m : s.methods) {
            auto it = stats.find(m);
            if (it == stats.end() || it->second.final_det.n == 0) continue;
            const MethodStats& st = it->second;
            md << "| " << m << " | " << cell(st.final_det) << " | " << st.final_det.per_seed << " | "
               << cell(st.final_sto) << " | " << cell(st.start_det) << " | " << cell(st.start_sto) << " |\n";
        }
    }
    if (stats.count("mpirl") && stats.size() > 1) {
        std::string best;
        double best_v = -1;
        for (const auto& [m, st] : stats)
            if (is_baseline(m) && st.final_mean > best_v) {
                best_v = st.final_mean;
                best = m;
            }
        if (!best.empty()) {
            char buf[200];
            std::snprintf(buf, sizeof buf, "\nMPIRL minus the next best method (%s): %+.1f points of final success.\n",
                          best.c_str(), 100 * (stats.at("mpirl").final_mean - best_v));
            md << buf;
        }
    }
    md << "\nSweep wall time: " << mpirl::format_duration(sweep_wall) << " (this invocation).\n";
    write_text(out / "summary.md", md.str());

    mpirl::LinePlot plot;
    plot.title = title;
    plot.x_label = "environment steps";
    plot.y_label = "success rate";
    plot.y_min = 0.0;
    plot.y_max = 1.0;
    mpirl::BarChart bars;
    bars.title = s.env + ": final success rate";
    bars.y_label = "success rate";
    bars.y_max = 1.0;
    bars.series_names = {"final success rate"};
    for (const auto& m : s.methods) {
        auto it = stats.find(m);
        if (it == stats.end()) continue;
        mpirl::PlotSeries ser;
        ser.name = m;
        ser.x = it->second.x;
        ser.y = it->second.mean;
        ser.band = it->second.std;
        ser.dashed = m == "bc" || (m == "sqil" && s.sqil_steps > 0 && s.sqil_steps < s.steps);
        plot.series.push_back(ser);
        bars.groups.push_back({m, {it->second.final_mean}, {it->second.final_std}});
    }
    mpirl::write_svg(out / "curves.svg", plot);
    mpirl::write_svg(out / "final.svg", bars);
    pngs.clear();
    if (have_gnuplot() && !stats.empty())  // nothing to plot when every run failed
        pngs = gnuplot_pngs(out, s.methods, stats, title, s.sqil_steps > 0 && s.sqil_steps < s.steps);
    return stats;
}

/// CLI11 validators with plain messages ("--steps: must be > 0, got '-5'").
CLI::Validator number_at_least(double lo, bool strict) {
    return CLI::Validator(
        [lo, strict](std::string& in) -> std::string {
            try {
                std::size_t used = 0;
                const double v = std::stod(in, &used);
                if (used == in.size() && std::isfinite(v) && (strict ? v > lo : v >= lo)) return {};
            } catch (const std::exception&) {
            }
            char buf[64];
            std::snprintf(buf, sizeof buf, "must be a number %s %g, got '", strict ? ">" : ">=", lo);
            return buf + in + "'";
        },
        strict ? "> " + std::to_string(static_cast<long>(lo)) : ">= " + std::to_string(static_cast<long>(lo)));
}

/// The items of a list flag ("a,b,c"); an empty list or an empty item
/// ("a,,b", "a,") is an InvalidArgument naming the flag.
std::vector<std::string> split_list(const std::string& text, const std::string& flag, char sep = ',') {
    if (text.empty()) throw mpirl::InvalidArgument(flag + ": empty list");
    std::vector<std::string> out;
    std::size_t start = 0;
    for (;;) {
        const std::size_t end = text.find(sep, start);
        std::string item = text.substr(start, end == std::string::npos ? std::string::npos : end - start);
        if (item.empty()) throw mpirl::InvalidArgument(flag + ": empty item in '" + text + "'");
        out.push_back(std::move(item));
        if (end == std::string::npos) return out;
        start = end + 1;
    }
}

/// The most runs in parallel --jobs accepts (0: one per core, at most this).
constexpr int kMaxJobs = 256;

/// An exclusive lock on an output folder: flock(LOCK_EX | LOCK_NB) on
/// <dir>/.lock, which holds the owner's PID. Taken before the folder's
/// settings are checked, so two runners never share a folder; released when
/// the object dies, or by the kernel when the process does (kill -9 leaves
/// no stale lock).
class FolderLock {
public:
    explicit FolderLock(const fs::path& dir) {
        const fs::path p = dir / ".lock";
        fd_ = ::open(p.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
        if (fd_ < 0) throw mpirl::IoError("cannot open the lock file '" + p.string() + "': " + std::strerror(errno));
        if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
            const int err = errno;
            std::string holder;
            for (int attempt = 0; attempt < 20 && holder.empty(); ++attempt) {  // the holder writes its PID just after locking
                char buf[32] = {};
                const ssize_t n = ::pread(fd_, buf, sizeof buf - 1, 0);
                for (ssize_t k = 0; k < n; ++k)
                    if (buf[k] >= '0' && buf[k] <= '9') holder += buf[k];
                if (holder.empty()) std::this_thread::sleep_for(std::chrono::milliseconds(25));
            }
            ::close(fd_);
            fd_ = -1;
            if (err != EWOULDBLOCK)
                throw mpirl::IoError("cannot lock '" + p.string() + "': " + std::strerror(err));
            throw mpirl::StateError("'" + dir.string() + "' is in use by another run_experiment (pid " +
                                    (holder.empty() ? std::string("unknown") : holder) + ", lock file " + p.string() +
                                    "); wait for it to finish, or use another --out");
        }
        const std::string pid = std::to_string(::getpid()) + "\n";
        if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, pid.data(), pid.size(), 0) != static_cast<ssize_t>(pid.size()))
            std::fprintf(stderr, "run_experiment: cannot write the PID into '%s' (the lock is held anyway)\n", p.c_str());
    }
    FolderLock(const FolderLock&) = delete;
    FolderLock& operator=(const FolderLock&) = delete;
    ~FolderLock() {
        if (fd_ < 0) return;
        if (::ftruncate(fd_, 0) != 0) {
        }
        ::close(fd_);
    }

private:
    int fd_ = -1;
};

/// The fields the library's config checks name, and the flags that set them,
/// so a config the library rejects is reported by flag.
const std::vector<std::pair<std::string, std::string>> kFieldFlags = {
    {"learning_rate", "--ppo-lr"},
    {"ent_coef", "--ppo-ent"},
    {"init_log_std", "--ppo-init-log-std"},
    {"target_kl", "--ppo-target-kl"},
    {"adaptive_kl", "--ppo-adaptive-kl"},
    {"adaptive_lr_start", "--ppo-adaptive-lr-start"},
    {"adaptive_lr_max", "--ppo-adaptive-lr-max"},
    {"sigma_final_scale", "--ppo-sigma-anneal"},
    {"sigma_anneal_steps", "--ppo-sigma-anneal"},
    {"epochs", "--ppo-epochs"},
    {"minibatch_size", "--ppo-minibatch"},
    {"max_grad_norm", "--ppo-max-grad-norm"},
    {"bc_coef", "--ppo-bc-coef"},
    {"bc_coef_decay", "--ppo-bc-decay"},
    {"ref_kl_coef", "--ppo-ref-kl"},
    {"ref_kl_decay", "--ppo-ref-kl-decay"},
    {"critic_warmup_updates", "--ppo-critic-warmup"},
    {"gamma", "--ppo-gamma"},
    {"gae_lambda", "--ppo-gae-lambda"},
    {"lr_anneal_steps", "--ppo-lr-schedule"},
    {"total_steps", "--steps"},
    {"rollout_steps", "--rollout-steps"},
    {"stagger_period", "--stagger-period"},
    {"eval_interval", "--eval-interval"},
    {"eval_episodes", "--eval-episodes"},
    {"final_eval_episodes", "--final-eval-episodes"},
    {"checkpoint_interval", "--checkpoint-interval"},
    {"disc_updates", "--disc-updates"},
    {"utd_ratio", "--sqil-utd"},
};

/// The flags whose fields a library message names ("--ppo-bc-decay, ..."), or "".
std::string flags_named_in(const std::string& message) {
    auto is_word = [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_'; };
    std::string flags;
    for (const auto& [field, flag] : kFieldFlags)
        for (std::size_t at = message.find(field); at != std::string::npos; at = message.find(field, at + 1)) {
            const std::size_t end = at + field.size();
            if ((at > 0 && is_word(message[at - 1])) || (end < message.size() && is_word(message[end]))) continue;
            if (flags.find(flag) == std::string::npos) flags += (flags.empty() ? "" : ", ") + flag;
            break;
        }
    return flags;
}

template <class Family>
void check_configs_of(const Settings& s);

/// Every run's configuration, assembled once from the flags and checked by
/// the library's own validation before any run starts (and before anything is
/// written), so a bad value fails at once, naming its flag, instead of in
/// every run. Also the checks the library cannot make.
void check_configs(const Settings& s) {
    auto num = [](double x) {
        std::ostringstream o;
        o << x;
        return o.str();
    };
    if (!std::isfinite(s.ppo_log_std))
        throw mpirl::InvalidArgument("--ppo-init-log-std: must be a finite number, got " + num(s.ppo_log_std));
    {
        const mpirl::rl::PpoConfig c = ppo_config(s, s.steps);
        if (c.log_std_mode == mpirl::rl::LogStdMode::StateDependent &&
            !(c.init_log_std > c.log_std_min && c.init_log_std < c.log_std_max))
            throw mpirl::InvalidArgument("--ppo-init-log-std: with --ppo-log-std-mode state it must lie strictly inside (" +
                                         num(c.log_std_min) + ", " + num(c.log_std_max) + "), the state-dependent "
                                         "log-std's bounds, got " + num(s.ppo_log_std));
        if (!(c.init_log_std >= -20 && c.init_log_std <= 20))
            throw mpirl::InvalidArgument("--ppo-init-log-std: must lie in [-20, 20] (sigma e^-20 to e^20), got " +
                                         num(s.ppo_log_std));
    }
    if (s.env == "maze2d") return check_configs_of<MazeFamily>(s);
    if (s.env == "block-stacking") return check_configs_of<BlockFamily>(s);
#if MPIRL_EXAMPLE_HAS_BOX2D
    return check_configs_of<TabletopFamily>(s);
#endif
}

/// The configurations run_one builds for each method (keep the two in step).
template <class Family>
void check_configs_of(const Settings& s) {
    const typename Family::Env env = Family::make(s);
    const double horizon = static_cast<double>(Family::horizon(env));
    for (const auto& name : s.methods) {
        try {
            mpirl::irl::TrainOptions t;
            t.total_steps = steps_of(s, name);
            t.eval_interval = s.eval_interval;
            t.eval_episodes = s.eval_episodes;
            t.rollout_steps = s.rollout_steps;
            t.stagger_period = s.stagger_period;
            if (s.final_eval_episodes > 0) t.final_eval_episodes = s.final_eval_episodes;
            t.checkpoint_path = "checkpoint.bin";
            t.checkpoint_interval = s.checkpoint_interval;
            mpirl::Rng rng(0);
            mpirl::irl::visit_method<typename Family::Env>(registry_name(name), [&]<class M>() {
                method_config<M>(s, name, t, horizon).validate();
                // The agents' constructors validate their configs; the runner sets
                // neither the widths nor SAC's capacity, so a tiny probe checks the same.
                auto agent = agent_config<M>(s, ppo_config(s, steps_of(s, name)));
                agent.hidden = {1};
                if constexpr (requires { agent.buffer_capacity; }) agent.buffer_capacity = 1;
                typename M::agent_type probe(1, 1, agent, rng);
            });
        } catch (const mpirl::InvalidArgument& e) {
            const std::string flags = flags_named_in(e.what());
            throw mpirl::InvalidArgument((flags.empty() ? std::string("invalid settings") : flags) + ": " + e.what() +
                                         " (checked for --methods " + name + " before any run started)");
        }
    }
}

/// The runs --fresh-run names, checked against the sweep(s) before anything
/// runs; each sweep deletes the partial state of its own.
struct FreshRuns {
    std::set<std::string> names;
};

/// Deletes the partial state of the named runs of one sweep (checkpoint,
/// curve, diagnostics, temporaries) so they start over; a finished run is
/// refused (its results are kept).
void start_runs_over(const Settings& s, const std::string& prefix, const FreshRuns& fresh) {
    const fs::path out(s.out);
    for (const auto& m : s.methods)
        for (int k = 0; k < s.seeds; ++k) {
            const int seed = s.first_seed + k;
            const std::string name = prefix + m + "/seed" + std::to_string(seed);
            if (!fresh.names.count(name)) continue;
            RunState r;
            r.dir = out / m / ("seed" + std::to_string(seed));
            if (read_run_summary(r))
                throw mpirl::InvalidArgument("--fresh-run " + name + ": that run is finished (" +
                                             (r.dir / "summary.json").string() +
                                             "); --fresh-run only restarts unfinished runs. To redo a finished run, "
                                             "delete its folder " + r.dir.string());
        }
    for (const auto& m : s.methods)
        for (int k = 0; k < s.seeds; ++k) {
            const int seed = s.first_seed + k;
            const std::string name = prefix + m + "/seed" + std::to_string(seed);
            if (!fresh.names.count(name)) continue;
            const fs::path dir = out / m / ("seed" + std::to_string(seed));
            std::string removed;
            std::error_code ec;
            if (fs::is_directory(dir, ec))
                for (const auto& e : fs::directory_iterator(dir)) {
                    const std::string f = e.path().filename().string();
                    const bool partial = f == "checkpoint.bin" || f == "curve.csv" || f == "diagnostics.csv" ||
                                         f == "summary.json" || (f.size() > 4 && f.compare(f.size() - 4, 4, ".tmp") == 0);
                    if (!partial) continue;
                    fs::remove(e.path());
                    removed += (removed.empty() ? "" : ", ") + f;
                }
            std::printf("--fresh-run %s: %s; it starts over\n", name.c_str(),
                        removed.empty() ? "nothing to delete" : ("deleted " + removed).c_str());
        }
}

}  // namespace

/// The sweep's tasks in words; InvalidArgument on a bad task, pool or count.
std::string describe_tasks(const Settings& s) {
    if (s.env == "maze2d") return resolve_tasks<MazeFamily>(s, MazeFamily::make(s)).describe;
    if (s.env == "block-stacking") return resolve_tasks<BlockFamily>(s, BlockFamily::make(s)).describe;
#if MPIRL_EXAMPLE_HAS_BOX2D
    return resolve_tasks<TabletopFamily>(s, TabletopFamily::make(s)).describe;
#else
    throw mpirl::InvalidArgument("--env tabletop: this build has no Box2D (configure with MPIRL_WITH_BOX2D=ON)");
#endif
}

/// True if a config echo on disk describes the same sweep (or run) as `now`:
/// the method list and seed count may grow, SQIL's own budget is checked
/// per run, and keys a newer runner added count as equal at their defaults.
bool same_sweep(Json old, Json now) {
    const Json defaults = settings_json(Settings{});
    for (const char* k : {"methods", "seeds", "sqil_steps"}) {
        old.erase(k);
        now.erase(k);
    }
    std::vector<std::string> added;
    for (auto it = now.begin(); it != now.end(); ++it)
        if (!old.contains(it.key()) && defaults.contains(it.key()) && it.value() == defaults[it.key()])
            added.push_back(it.key());
    for (const auto& k : added) now.erase(k);
    return old == now;
}

// ------------------------------------------------------------ analyses (--vary)

/// One value of the varied setting: its label and the settings it gives.
struct Variant {
    std::string label;
    Settings s;
};

const std::vector<std::string> kVaryKeys = {"target", "target-demos", "pool-count", "pool-tasks", "lambda"};

/// Parses --vary KEY=V1,V2,... (pool-tasks: task lists separated by '/')
/// and --vary-labels; each variant's sweep goes to <out>/<key>-<label>.
std::vector<Variant> variants_of(const Settings& base, const std::string& vary, const std::string& labels_text,
                                 bool vary_given, bool labels_given) {
    if (!vary_given) {
        if (labels_given) throw mpirl::InvalidArgument("--vary-labels needs --vary");
        return {};
    }
    const auto eq = vary.find('=');
    const std::string key = vary.substr(0, eq);
    if (eq == std::string::npos || std::find(kVaryKeys.begin(), kVaryKeys.end(), key) == kVaryKeys.end())
        throw mpirl::InvalidArgument("--vary: expected KEY=V1,V2,... with KEY one of target, target-demos, "
                                     "pool-count, pool-tasks, lambda; got '" + vary + "'");
    const std::vector<std::string> values =
        split_list(vary.substr(eq + 1), "--vary " + key, key == "pool-tasks" ? '/' : ',');
    const std::vector<std::string> labels =
        labels_given ? split_list(labels_text, "--vary-labels") : std::vector<std::string>{};
    if (!labels.empty() && labels.size() != values.size())
        throw mpirl::InvalidArgument("--vary-labels: " + std::to_string(labels.size()) + " labels for " +
                                     std::to_string(values.size()) + " values");
    std::vector<Variant> out;
    for (std::size_t i = 0; i < values.size(); ++i) {
        Variant v{labels.empty() ? values[i] : labels[i], base};
        const std::string& x = values[i];
        auto number = [&](double lo, bool integer) {
            std::size_t used = 0;
            double d = 0;
            try {
                d = std::stod(x, &used);
            } catch (const std::exception&) {
                used = 0;
            }
            // a count must also fit the integer it becomes (1e47 demos would overflow the cast)
            constexpr long kMaxCount = 1'000'000'000;
            const std::string low = std::to_string(static_cast<long>(lo));
            if (used != x.size() || !std::isfinite(d) || d < lo ||
                (integer && (d != std::floor(d) || d > static_cast<double>(kMaxCount))))
                throw mpirl::InvalidArgument("--vary " + key + ": '" + x + "' is not " +
                                             (integer ? "an integer in [" + low + ", " + std::to_string(kMaxCount) + "]"
                                                      : "a number >= " + low));
            return d;
        };
        if (key == "target") v.s.target = x;
        if (key == "target-demos") v.s.target_demos = static_cast<Index>(number(1, true));
        if (key == "pool-count") v.s.pool_count = static_cast<Index>(number(1, true));
        if (key == "lambda") v.s.lambda = number(0, false);
        if (key == "pool-tasks") {
            if (base.no_pool) throw mpirl::InvalidArgument("--vary pool-tasks and --no-pool exclude each other");
            v.s.pool_tasks = split_list(x, "--vary pool-tasks");
        }
        if (v.label.find_first_of("/\\\\ ") != std::string::npos)
            throw mpirl::InvalidArgument("--vary-labels: '" + v.label + "' must not contain '/', '\\\\' or spaces");
        for (const auto& other : out)
            if (other.label == v.label)
                throw mpirl::InvalidArgument(std::string(labels.empty() ? "--vary " + key : "--vary-labels") + ": '" +
                                             v.label + "' is listed twice (each value gets its own folder)");
        v.s.out = (fs::path(base.out) / (key + "-" + v.label)).string();
        out.push_back(std::move(v));
    }
    return out;
}

/// One sweep (methods x seeds) into s.out; fills *stats_out with the
/// per-method results when given. Returns the exit status.
/// Runs are named "<prefix><method>/seed<k>" (the prefix: an analysis's
/// "<key>-<label>/"); `fresh` names the ones to start over.
int run_sweep(const Settings& s, std::map<std::string, MethodStats>* stats_out, const std::string& prefix = "",
              const FreshRuns& fresh = {}) {
    // Bad tasks and settings are reported before anything is written or run.
    const std::string task_line = describe_tasks(s);
    check_configs(s);

    const fs::path out(s.out);
    fs::create_directories(out);
    const FolderLock lock(out);  // before the settings check: one runner per folder
    // The config echo; a resumed sweep must be the same sweep.
    const Json cfg = settings_json(s);
    const fs::path cfg_path = out / "config.json";
    if (fs::exists(cfg_path)) {
        std::ifstream in(cfg_path);
        Json old;
        try {
            old = Json::parse(in);
        } catch (const std::exception&) {
        }
        if (!old.is_null() && !same_sweep(old, cfg))
            throw mpirl::InvalidArgument("'" + s.out + "' holds a sweep with other settings (" + cfg_path.string() +
                                         "); use another --out");
    }
    write_text(cfg_path, cfg.dump(2) + "\n");
    start_runs_over(s, prefix, fresh);

    std::vector<std::unique_ptr<RunState>> runs;
    for (const auto& m : s.methods)
        for (int k = 0; k < s.seeds; ++k) {
            auto r = std::make_unique<RunState>();
            r->method = m;
            r->seed = s.first_seed + k;
            r->dir = out / m / ("seed" + std::to_string(r->seed));
            r->name = prefix + m + "/seed" + std::to_string(r->seed);
            fs::create_directories(r->dir);
            if (read_run_summary(*r)) {
                r->status = 2;
                r->steps = r->history.back().env_steps;
                r->latest = r->final_success;
            }
            Json rc = cfg;
            rc["method"] = m;
            rc["seed"] = r->seed;
            rc["steps"] = steps_of(s, m);
            if (r->status == 2 && fs::exists(r->dir / "config.json")) {
                Json old;
                try {
                    std::ifstream in(r->dir / "config.json");
                    old = Json::parse(in);
                } catch (const std::exception&) {
                }
                if (!old.is_null() && !same_sweep(old, rc))
                    throw mpirl::InvalidArgument("'" + r->dir.string() + "' holds a finished run with other settings; "
                                                 "use another --out");
            }
            write_text(r->dir / "config.json", rc.dump(2) + "\n");
            runs.push_back(std::move(r));
        }
    Index already = 0;
    for (const auto& r : runs) already += r->status == 2;
    std::printf("%s: %zu runs (%ld finished before), %d in parallel, %ld env steps each -> %s\n", s.env.c_str(),
                runs.size(), static_cast<long>(already), s.jobs, static_cast<long>(s.steps), s.out.c_str());
    std::printf("target %s\n", task_line.c_str());

    const auto t0 = std::chrono::steady_clock::now();
    std::atomic<std::size_t> next{0};
    std::mutex err_mutex;
    auto worker = [&] {
        for (;;) {
            const std::size_t i = next++;
            if (i >= runs.size()) return;
            RunState& r = *runs[i];
            if (r.status == 2) continue;
            r.status = 1;
            try {
                if (s.env == "maze2d")
                    run_one<MazeFamily>(s, r);
                else if (s.env == "block-stacking")
                    run_one<BlockFamily>(s, r);
#if MPIRL_EXAMPLE_HAS_BOX2D
                else
                    run_one<TabletopFamily>(s, r);
#endif
                write_run_summary(r);
                r.status = 2;
            } catch (const std::exception& e) {
                std::lock_guard<std::mutex> lock(err_mutex);
                r.error = e.what();
                r.status = 3;
            } catch (...) {
                std::lock_guard<std::mutex> lock(err_mutex);
                r.error = "unknown error";
                r.status = 3;
            }
        }
    };
    // No more threads than runs to do; a thread that cannot be created
    // (std::system_error: the system's thread limit) is reported, and the
    // sweep goes on with the ones that were, or stops cleanly without any.
    const int to_do = static_cast<int>(runs.size() - static_cast<std::size_t>(already));
    const int want = std::min(s.jobs, to_do);
    std::vector<std::thread> pool;
    std::string thread_error;
    for (int k = 0; k < want; ++k) {
        try {
            pool.emplace_back(worker);
        } catch (const std::system_error& e) {
            thread_error = e.what();
            break;
        }
    }
    if (!thread_error.empty()) {
        if (pool.empty())
            throw mpirl::StateError("cannot start a worker thread (" + thread_error + "); no run was started. "
                                    "Lower --jobs or free system resources, then run the same command again");
        std::fprintf(stderr, "run_experiment: started %zu of %d worker threads (%s); the sweep runs on %zu\n",
                     pool.size(), want, thread_error.c_str(), pool.size());
    }

    // Progress for the whole sweep.
    Index total = 0;
    for (const auto& r : runs) total += steps_of(s, r->method);
    const Index start_steps = [&] {
        Index sum = 0;
        for (const auto& r : runs) sum += r->status == 2 ? steps_of(s, r->method) : r->steps.load();
        return sum;
    }();
    auto line = [&](bool final_line) {
        Index done_steps = 0, done_runs = 0, failed = 0;
        std::string active;
        for (const auto& r : runs) {
            // a finished run counts in full (BC's budget is never stepped)
            done_steps += r->status == 2 ? steps_of(s, r->method) : std::min<Index>(r->steps, steps_of(s, r->method));
            done_runs += r->status == 2;
            failed += r->status == 3;
            if (r->status == 1) {
                char buf[96];
                std::snprintf(buf, sizeof buf, " | %s/s%d %s %.0f%%", r->method.c_str(), r->seed,
                              mpirl::format_count(double(r->steps)).c_str(), 100.0 * std::max(0.0, r->latest.load()));
                active += buf;
            }
        }
        const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        const double rate = el > 0 ? double(done_steps - start_steps) / el : 0.0;
        const double eta = rate > 0 ? double(total - done_steps) / rate : -1.0;
        std::fprintf(stderr, "%sruns %ld/%zu done%s | %s steps/s | elapsed %s | ETA %s%s", final_line ? "\r" : "\r",
                     static_cast<long>(done_runs), runs.size(),
                     failed ? (" (" + std::to_string(failed) + " failed)").c_str() : "",
                     mpirl::format_count(rate).c_str(), mpirl::format_duration(el).c_str(),
                     mpirl::format_duration(eta).c_str(), active.c_str());
        std::fprintf(stderr, final_line ? "\n" : "\033[K");
        std::fflush(stderr);
    };
    for (;;) {
        bool all = true;
        for (const auto& r : runs) all = all && r->status >= 2;
        if (all) break;
        line(false);
        std::this_thread::sleep_for(std::chrono::milliseconds(1000));
    }
    for (auto& th : pool) th.join();
    line(true);
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

    int failed = 0;
    for (const auto& r : runs)
        if (r->status == 3) {
            ++failed;
            std::fprintf(stderr, "run %s failed: %s\n", r->name.c_str(), r->error.c_str());
        }
    std::vector<std::string> pngs;
    const auto stats = write_sweep_outputs(s, runs, wall, pngs);
    if (stats_out) *stats_out = stats;
    std::printf("%s", [&] {
        std::ifstream in(out / "summary.md");
        std::stringstream b;
        b << in.rdbuf();
        return b.str();
    }().c_str());
    std::printf("wrote %s/{summary.md,curves.svg,final.svg%s} and per-run curve.csv, summary.json, config.json\n",
                s.out.c_str(), png_list(pngs).c_str());
    std::printf("wall time %s, peak memory %.0f MiB\n", mpirl::format_duration(wall).c_str(), mpirl::peak_rss_mib());
    return failed == 0 ? 0 : 2;
}


/// The sweeps of an analysis (--vary), one after the other, then a table and a
/// grouped bar chart of the final success per value and method (Figure 5).
int run_analysis(const Settings& base, const std::string& vary, const std::vector<Variant>& variants,
                 const FreshRuns& fresh) {
    for (const auto& v : variants) {  // every value is checked before the first sweep
        describe_tasks(v.s);
        check_configs(v.s);
    }
    const fs::path out(base.out);
    fs::create_directories(out);
    const FolderLock lock(out);  // each sweep also locks its own folder
    Json cfg = settings_json(base);
    cfg["vary"] = vary;
    {
        Json labels = Json::array();
        for (const auto& v : variants) labels.push_back(v.label);
        cfg["vary_labels"] = labels;
    }
    const fs::path cfg_path = out / "config.json";
    if (fs::exists(cfg_path)) {
        Json old;
        try {
            std::ifstream in(cfg_path);
            old = Json::parse(in);
        } catch (const std::exception&) {
        }
        if (!old.is_null() && !same_sweep(old, cfg))
            throw mpirl::InvalidArgument("'" + base.out + "' holds an analysis with other settings (" +
                                         cfg_path.string() + "); use another --out");
    }
    write_text(cfg_path, cfg.dump(2) + "\n");
    const auto t0 = std::chrono::steady_clock::now();
    int status = 0;
    std::vector<std::map<std::string, MethodStats>> results;
    for (const auto& v : variants) {
        std::printf("\n== %s: %s ==\n", vary.substr(0, vary.find('=')).c_str(), v.label.c_str());
        std::map<std::string, MethodStats> st;
        status = std::max(status, run_sweep(v.s, &st, fs::path(v.s.out).filename().string() + "/", fresh));
        results.push_back(std::move(st));
    }
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const std::string key = vary.substr(0, vary.find('='));

    // MPIRL against the best other method of each row (the paper's headline).
    const bool headline = std::find(base.methods.begin(), base.methods.end(), "mpirl") != base.methods.end() &&
                          std::any_of(base.methods.begin(), base.methods.end(),
                                      [](const std::string& m) { return is_baseline(m); });
    std::ostringstream md;
    md << "| " << key;
    for (const auto& m : base.methods) md << " | " << m;
    if (headline) md << " | MPIRL minus next best";
    md << " |\n|---";
    for (std::size_t k = 0; k < base.methods.size() + (headline ? 1 : 0); ++k) md << "|---:";
    md << "|\n";
    double gap_sum = 0;
    int gap_rows = 0;
    mpirl::BarChart bars;
    bars.title = base.env + ": final success rate by " + key;
    bars.y_label = "final success rate";
    bars.y_max = 1.0;
    bars.series_names = base.methods;
    std::ostringstream dat;
    for (std::size_t i = 0; i < variants.size(); ++i) {
        md << "| " << variants[i].label;
        mpirl::BarGroup g;
        g.label = variants[i].label;
        dat << variants[i].label;
        for (const auto& m : base.methods) {
            auto it = results[i].find(m);
            const double mean = it == results[i].end() ? 0.0 : it->second.final_mean;
            const double sd = it == results[i].end() ? 0.0 : it->second.final_std;
            char buf[64];
            if (it == results[i].end())
                std::snprintf(buf, sizeof buf, "n/a");
            else
                std::snprintf(buf, sizeof buf, "%.1f%% +- %.1f%%", 100 * mean, 100 * sd);
            md << " | " << buf;
            g.values.push_back(mean);
            g.errors.push_back(sd);
            dat << ',' << mean << ',' << sd;
        }
        if (headline && results[i].count("mpirl")) {
            std::string best;
            double best_v = -1;
            for (const auto& [m, st] : results[i])
                if (is_baseline(m) && st.final_mean > best_v) {
                    best_v = st.final_mean;
                    best = m;
                }
            if (!best.empty()) {
                const double gap = results[i].at("mpirl").final_mean - best_v;
                char buf[96];
                std::snprintf(buf, sizeof buf, "%+.1f (vs %s)", 100 * gap, best.c_str());
                md << " | " << buf;
                gap_sum += gap;
                ++gap_rows;
            } else {
                md << " | n/a";
            }
        }
        md << " |\n";
        dat << '\n';
        bars.groups.push_back(std::move(g));
    }
    if (gap_rows > 0) {
        char buf[160];
        std::snprintf(buf, sizeof buf, "\nMPIRL minus the next best method, averaged over the %d rows: %+.1f points.\n",
                      gap_rows, 100 * gap_sum / gap_rows);
        md << buf;
    }
    md << "\nSeeds per cell: " << base.seeds << ". Wall time: " << mpirl::format_duration(wall)
       << " (this invocation).\n";
    write_text(out / "analysis.md", md.str());
    mpirl::write_svg(out / "analysis.svg", bars);
    std::vector<std::string> pngs;
    if (have_gnuplot()) {
        write_text(out / "analysis.dat", dat.str());
        std::ostringstream gp;
        gp << "set terminal pngcairo size 1000,560 noenhanced\nset datafile separator ','\n";
        gp << "set output 'analysis.png'\n";
        gp << "set title '" << bars.title << "'\nset ylabel 'final success rate'\nset xlabel '" << key << "'\n";
        gp << "set yrange [0:1]\nset style data histogram\nset style histogram errorbars gap 1 lw 1\n";
        gp << "set xtics rotate by -25 left\nset bmargin 6\n";
        gp << "set style fill solid 0.7 border -1\nset key outside right\nplot ";
        for (std::size_t k = 0; k < base.methods.size(); ++k)
            gp << (k ? ", " : "") << "'analysis.dat' using " << 2 + 2 * k << ':' << 3 + 2 * k
               << (k == 0 ? ":xtic(1)" : "") << " title '" << base.methods[k] << "'";
        gp << "\n";
        write_text(out / "analysis.gp", gp.str());
        pngs = run_gnuplot(out, "analysis.gp", {"analysis.png"});
    }
    std::printf("\n%s", md.str().c_str());
    std::printf("wrote %s/{analysis.md,analysis.svg%s} and one sweep folder per value\n", base.out.c_str(),
                png_list(pngs).c_str());
    return status;
}

/// The command line, parsed and checked flag by flag (nothing written or run yet).
struct CommandLine {
    Settings s;
    std::string vary_text;
    std::vector<Variant> variants;
    FreshRuns fresh;
};

/// Parses the flags into `cl`. Returns the exit status when CLI11 ends the
/// program (--help, a malformed flag: reported on `out` / `err`), else
/// nullopt. A bad value is an mpirl::InvalidArgument naming its flag. The
/// checks that build environments and configurations (describe_tasks,
/// check_configs) come after, in run_sweep and run_analysis.
std::optional<int> parse_command_line(int argc, const char* const* argv, CommandLine& cl, std::ostream& out,
                                      std::ostream& err) {
    Settings& s = cl.s;
    std::string& vary_text = cl.vary_text;
    std::string methods_text, pool_text, vary_labels_text;
    CLI::App app{"Run a sweep of IRL methods x seeds on one environment (paper section 6)"};
    app.set_config("--config", "", "read options from a config file (INI/TOML, keys as the long flags)");
    app.add_option("--env", s.env, "environment: maze2d, block-stacking or tabletop (builds with Box2D)")
        ->capture_default_str()
        ->check(CLI::IsMember({"maze2d", "block-stacking", "tabletop"}));
    app.add_option("--layout", s.layout, "Maze2D layout: umaze, medium or large")
        ->capture_default_str()
        ->check(CLI::IsMember({"umaze", "medium", "large"}));
    app.add_option("--horizon", s.horizon, "episode length (default: the environment's, Maze2D 1500, Block Stacking 500)")
        ->check(number_at_least(0, true));
    app.add_option("--block-reward", s.block_reward,
                   "Block Stacking's true reward, the Oracle's (logged for the others): sparse (1 while stacked) "
                   "or staged (SPiRL's stage values 0.125 / 0.25 / 0.75 / 2)")
        ->capture_default_str()
        ->check(CLI::IsMember({"sparse", "staged"}));
    app.add_option("--target", s.target,
                   "target task, index or name (default: Maze2D 0, Block Stacking purple_on_blue, tabletop "
                   "button-press-wall)");
    app.add_option("--target-demos", s.target_demos,
                   "target-task demos (default: Maze2D 2, Block Stacking 25, tabletop 2 to 25 by task)")
        ->check(number_at_least(0, true));
    app.add_option("--pool-tasks", pool_text, "comma-separated multi-task pool, indices or names (default: the "
                                              "environment's: Maze2D the other balls, Block Stacking the paper's "
                                              "three, tabletop the paper's ten)");
    app.add_flag("--no-pool", s.no_pool, "no multi-task pool at all");
    app.add_option("--pool-demos", s.pool_demos, "demos per pool task")->capture_default_str()->check(number_at_least(0, true));
    app.add_option("--methods", methods_text,
                   "comma-separated: mpirl, mpirl-disc-only, mpirl-prox-only, bc, gail, airl, dvd, sqil, goalpro, and "
                   "oracle (PPO on the true reward, a reference) (default mpirl,bc,gail,dvd,sqil,goalpro)");
    app.add_option("--seeds", s.seeds, "seeds per method")->capture_default_str()->check(CLI::Range(1, 1000));
    app.add_option("--first-seed", s.first_seed, "first seed")->capture_default_str()->check(number_at_least(0, false));
    app.add_option("--steps", s.steps, "environment steps per run")->capture_default_str()->check(number_at_least(0, true));
    app.add_option("--eval-interval", s.eval_interval, "env steps between evaluations")
        ->capture_default_str()
        ->check(number_at_least(0, true));
    app.add_option("--eval-episodes", s.eval_episodes, "episodes per evaluation")->capture_default_str()->check(number_at_least(0, true));
    app.add_option("--checkpoint-interval", s.checkpoint_interval, "env steps between checkpoints")
        ->capture_default_str()
        ->check(number_at_least(0, true));
    app.add_option("--lambda", s.lambda, "MPIRL's proximity weight")->capture_default_str()->check(number_at_least(0, false));
    app.add_option("--sqil-utd", s.sqil_utd, "SQIL's SAC gradient steps per env step")
        ->capture_default_str()
        ->check(number_at_least(0, true));
    app.add_option("--ppo-lr", s.ppo_lr, "PPO's learning rate (every PPO-based method)")
        ->capture_default_str()
        ->check(number_at_least(0, true));
    app.add_option("--ppo-ent", s.ppo_ent, "PPO's entropy coefficient (every PPO-based method)")
        ->capture_default_str()
        ->check(number_at_least(0, false));
    app.add_option("--ppo-init-log-std", s.ppo_log_std,
                   "PPO's initial log standard deviation after BC (0: sigma 1; every PPO-based method; "
                   "Maze2D's default: 0)")
        ->capture_default_str();
    app.add_option("--ppo-target-kl", s.ppo_target_kl,
                   "PPO stops an update's epochs once the approximate KL exceeds 1.5 x this (0: off; Maze2D's "
                   "default: 0.1)")
        ->capture_default_str()
        ->check(number_at_least(0, false));
    app.add_option("--ppo-log-std-mode", s.ppo_log_std_mode,
                   "PPO's log-std: shared (one learned vector) or state (a bounded output of the policy network)")
        ->capture_default_str()
        ->check(CLI::IsMember({"shared", "state"}));
    app.add_option("--ppo-action", s.ppo_action,
                   "PPO's action: clip (clip(u), tanh-bounded mean), squash (tanh(u)) or tanh (tanh-squashed "
                   "Gaussian, Jacobian in the log-prob)")
        ->capture_default_str()
        ->check(CLI::IsMember({"clip", "squash", "tanh"}));
    app.add_option("--ppo-adv-norm", s.ppo_adv_norm, "PPO's advantage standardisation: minibatch, rollout or none")
        ->capture_default_str()
        ->check(CLI::IsMember({"minibatch", "rollout", "none"}));
    app.add_option("--ppo-lr-schedule", s.ppo_lr_schedule,
                   "PPO's learning-rate schedule over each run's steps: constant, linear or halving (every fifth)")
        ->capture_default_str()
        ->check(CLI::IsMember({"constant", "linear", "halving"}));
    app.add_option("--ppo-adaptive-kl", s.ppo_adaptive_kl,
                   "PPO adapts the actor's step size per minibatch to keep the approximate KL near this (0: off; "
                   "Maze2D's default: 0)")
        ->capture_default_str()
        ->check(number_at_least(0, false));
    app.add_option("--ppo-adaptive-lr-start", s.ppo_adaptive_lr_start,
                   "the actor's step size the adaptive-KL rule starts from (0: --ppo-lr)")
        ->capture_default_str()
        ->check(number_at_least(0, false));
    app.add_option("--ppo-adaptive-lr-max", s.ppo_adaptive_lr_max,
                   "the largest step size the adaptive-KL rule may give the actor")
        ->capture_default_str()
        ->check(number_at_least(0, true));
    app.add_option("--ppo-sigma-anneal", s.ppo_sigma_anneal,
                   "PPO samples with sigma times a factor falling log-linearly from 1 to this over each run's steps "
                   "(1: off)")
        ->capture_default_str()
        ->check(number_at_least(0, true));
    app.add_option("--rollout-steps", s.rollout_steps,
                   "environment steps per iteration, over the 8 envs (paper: 2000)")
        ->capture_default_str()
        ->check(number_at_least(0, true));
    app.add_option("--stagger-period", s.stagger_period,
                   "cut the training envs' first episodes so their episodes run out of phase; "
                   "set it to the horizon (Maze2D 1500, Block Stacking and tabletop 500; 0: lockstep)")
        ->capture_default_str()
        ->check(number_at_least(0, false));
    app.add_option("--ppo-epochs", s.ppo_epochs, "PPO's epochs per update")->capture_default_str()->check(number_at_least(0, true));
    app.add_option("--ppo-minibatch", s.ppo_minibatch, "PPO's minibatch size")
        ->capture_default_str()
        ->check(number_at_least(0, true));
    app.add_option("--ppo-max-grad-norm", s.ppo_max_grad_norm, "PPO's global gradient-norm clip (0: off)")
        ->capture_default_str()
        ->check(number_at_least(0, false));
    app.add_option("--ppo-bc-coef", s.ppo_bc_coef,
                   "weight of a BC term on the target demos in PPO's loss (DAPG-style; 0: off; Maze2D's default: "
                   "0.7)")
        ->capture_default_str()
        ->check(number_at_least(0, false));
    app.add_option("--ppo-bc-decay", s.ppo_bc_decay, "the BC weight is multiplied by this after every PPO update")
        ->capture_default_str()
        ->check(CLI::Range(0.0, 1.0));
    app.add_option("--ppo-ref-kl", s.ppo_ref_kl, "weight of KL(pi || pi_BC), the frozen stage-1 policy (0: off)")
        ->capture_default_str()
        ->check(number_at_least(0, false));
    app.add_option("--ppo-ref-kl-decay", s.ppo_ref_kl_decay, "the KL weight is multiplied by this after every update")
        ->capture_default_str()
        ->check(CLI::Range(0.0, 1.0));
    app.add_option("--ppo-critic-warmup", s.ppo_critic_warmup,
                   "the first this many PPO updates train the critic only")
        ->capture_default_str()
        ->check(number_at_least(0, false));
    app.add_option("--ppo-gamma", s.ppo_gamma, "PPO's discount per step")->capture_default_str()->check(CLI::Range(0.0, 1.0));
    app.add_option("--ppo-gae-lambda", s.ppo_gae_lambda, "PPO's GAE lambda")->capture_default_str()->check(CLI::Range(0.0, 1.0));
    app.add_flag("--ppo-truncation-terminal,!--ppo-truncation-bootstrap", s.ppo_truncation_terminal,
                 "PPO treats time-limit truncation as terminal (no bootstrap; the default), or bootstraps it");
    app.add_option("--final-eval-episodes", s.final_eval_episodes,
                   "episodes of each run's final evaluation (deterministic and stochastic; 0: none)")
        ->capture_default_str()
        ->check(number_at_least(0, false));
    app.add_option("--disc-updates", s.disc_updates, "discriminator steps per iteration (MPIRL and GAIL)")
        ->capture_default_str()
        ->check(number_at_least(0, false));
    app.add_option("--prox-shaping", s.shaping, "MPIRL's proximity term: additive (lambda P(s), the paper) or "
                                                "potential (lambda (P(s') - P(s)))")
        ->capture_default_str()
        ->check(CLI::IsMember({"additive", "potential"}));
    app.add_option("--sqil-steps", s.sqil_steps, "SQIL's own env-step budget (default: --steps); its curve then "
                                                 "continues flat, dashed")
        ->check(number_at_least(0, true));
    app.add_option("--pool-count", s.pool_count, "use only the first N tasks of the pool")
        ->check(number_at_least(0, true));
    app.add_option("--vary", vary_text,
                   "one sweep per value, then a table and a bar chart (Figure 5; Figure 4 over several targets). "
                   "KEY=V1,V2,... with KEY target, target-demos, pool-count, lambda, or pool-tasks (task lists "
                   "separated by '/')");
    app.add_option("--vary-labels", vary_labels_text, "comma-separated names of the --vary values (folders, axis)");
    app.add_option("--jobs", s.jobs, "runs in parallel, at most " + std::to_string(kMaxJobs) +
                                         " (default 0: the number of cores)")
        ->check(CLI::Range(0, kMaxJobs));
    app.add_option("--out", s.out, "output folder (one runner at a time: <out>/.lock)")->capture_default_str();
    std::vector<std::string> fresh_runs;
    app.add_option("--fresh-run", fresh_runs,
                   "start this unfinished run over, deleting its checkpoint and partial outputs first: NAME as the "
                   "runner prints it (<method>/seed<k>; in an analysis <key>-<label>/<method>/seed<k>); repeatable "
                   "or comma-separated")
        ->delimiter(',');
    app.add_option("--kill-after-steps", s.kill_after_steps, "testing aid: exit abruptly once a run passes this step")
        ->group("");
    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        return app.exit(e, out, err);
    } catch (const std::logic_error& e) {
        // CLI11 reads a flag's "=value" with std::stoll, which throws its own
        // std::out_of_range for a number past its range (e.g.
        // "--no-pool=18446744073709551616"):
        // name the word it came from.
        std::string word;
        for (int i = 1; i < argc && word.empty(); ++i) {
            const std::string w = argv[i];
            const auto eq = w.find('=');
            if (w.rfind("--", 0) != 0 || eq == std::string::npos) continue;
            const CLI::Option* o = app.get_option_no_throw(w.substr(0, eq));
            if (o != nullptr && o->get_expected_max() == 0) word = w;
        }
        throw mpirl::InvalidArgument("command line: cannot read the value of " +
                                     (word.empty() ? std::string("a flag") : "'" + word + "'") +
                                     " (a switch takes true, false or a small integer; " + e.what() + ")");
    }
    // Maze2D's PPO defaults (kMazePpo), for the PPO flags not given.
    if (s.env == "maze2d") {
        if (!app.count("--ppo-init-log-std")) s.ppo_log_std = kMazePpo.init_log_std;
        if (!app.count("--ppo-adaptive-kl")) s.ppo_adaptive_kl = kMazePpo.adaptive_kl;
        if (!app.count("--ppo-target-kl")) s.ppo_target_kl = kMazePpo.target_kl;
        if (!app.count("--ppo-bc-coef")) s.ppo_bc_coef = kMazePpo.bc_coef;
    }
    // Every flag is checked here, before anything is written or run. The
    // seeds first: run names (--fresh-run below) count up from --first-seed.
    if (s.first_seed > INT_MAX - (s.seeds - 1))
        throw mpirl::InvalidArgument("--first-seed: " + std::to_string(s.first_seed) + " + " + std::to_string(s.seeds) +
                                     " seeds exceeds the largest seed " + std::to_string(INT_MAX));
    if (app.count("--methods")) s.methods = split_list(methods_text, "--methods");
    for (std::size_t i = 0; i < s.methods.size(); ++i) {
        const auto& m = s.methods[i];
        if (std::find(kMethods.begin(), kMethods.end(), m) == kMethods.end())
            throw mpirl::InvalidArgument("--methods: unknown method '" + m + "' (known: mpirl, mpirl-disc-only, "
                                         "mpirl-prox-only, bc, gail, airl, dvd, sqil, goalpro, oracle)");
        if (std::find(s.methods.begin(), s.methods.begin() + static_cast<std::ptrdiff_t>(i), m) !=
            s.methods.begin() + static_cast<std::ptrdiff_t>(i))
            throw mpirl::InvalidArgument("--methods: '" + m + "' is listed twice");
    }
    if (s.methods.empty()) throw mpirl::InvalidArgument("--methods: no method given");
    if (app.count("--pool-tasks")) s.pool_tasks = split_list(pool_text, "--pool-tasks");
    if (s.no_pool && !s.pool_tasks.empty()) throw mpirl::InvalidArgument("--no-pool and --pool-tasks exclude each other");
    if (s.out.empty()) throw mpirl::InvalidArgument("--out: empty path");
    if (s.jobs == 0) s.jobs = static_cast<int>(std::clamp(std::thread::hardware_concurrency(), 1u, unsigned(kMaxJobs)));
    cl.variants = variants_of(s, vary_text, vary_labels_text, app.count("--vary") > 0, app.count("--vary-labels") > 0);
    const std::vector<Variant>& variants = cl.variants;
    FreshRuns& fresh = cl.fresh;
    {
        std::set<std::string> known;
        auto add_runs = [&known](const Settings& v, const std::string& prefix) {
            for (const auto& m : v.methods)
                for (int k = 0; k < v.seeds; ++k) known.insert(prefix + m + "/seed" + std::to_string(v.first_seed + k));
        };
        if (variants.empty()) add_runs(s, "");
        for (const auto& v : variants) add_runs(v.s, fs::path(v.s.out).filename().string() + "/");
        for (const auto& name : fresh_runs) {
            if (name.empty()) throw mpirl::InvalidArgument("--fresh-run: empty run name");
            if (!known.count(name))
                throw mpirl::InvalidArgument("--fresh-run: no run '" + name + "' in this " +
                                             (variants.empty() ? "sweep" : "analysis") + " (runs are named like '" +
                                             *known.begin() + "', as the runner prints them)");
            fresh.names.insert(name);
        }
    }
    return std::nullopt;
}

#ifndef MPIRL_RUN_EXPERIMENT_NO_MAIN  // defined by tests/fuzz, which calls parse_command_line
int main(int argc, char** argv) try {
    CommandLine cl;
    if (const auto status = parse_command_line(argc, argv, cl, std::cout, std::cerr)) return *status;
    if (cl.variants.empty()) return run_sweep(cl.s, nullptr, "", cl.fresh);
    return run_analysis(cl.s, cl.vary_text, cl.variants, cl.fresh);
} catch (const std::exception& e) {
    std::fprintf(stderr, "run_experiment: %s\n", e.what());
    return 1;
}
#endif
