// needs: hdf5; optional: box2d
// Records scripted-expert demonstrations and writes them to a demo file in
// Minari's HDF5 layout; prints the experts' success rate per task.
//
//   collect_demos --env maze2d --tasks all --count 200 --seed 1 --out maze2d_demos.hdf5
//   collect_demos --env block_stacking --tasks paper --count 200 --noise 0.1 --out stacking.hdf5
//
// --env      maze2d (with --layout umaze|medium|large), block_stacking (the
//            analytic env), box2d_stacking (its Box2D version) or tabletop
//            (the Box2D manipulation suite standing in for FactorWorld); the
//            last two need a build with Box2D (MPIRL_WITH_BOX2D)
// --tasks    "all", "paper" (the paper's target and multi-task tasks), or a
//            comma-separated list of task indices or names (purple_on_blue,
//            door-open)
// --count    demos per task; --successful-only keeps only successful ones
// --noise    std of the Gaussian noise the expert adds to its actions
// --out      output file; an existing file is kept unless --overwrite
// --float64  store arrays as float64 (default float32, as D4RL and Minari)
#include <mpirl/data/collect.hpp>
#include <mpirl/data/hdf5.hpp>
#include <mpirl/envs/block_stacking.hpp>
#include <mpirl/envs/block_stacking_expert.hpp>
#include <mpirl/envs/maze2d.hpp>
#include <mpirl/envs/maze2d_expert.hpp>
#if MPIRL_EXAMPLE_HAS_BOX2D
#include <mpirl/envs/box2d/stacking.hpp>
#include <mpirl/envs/box2d/stacking_expert.hpp>
#include <mpirl/envs/box2d/tabletop.hpp>
#include <mpirl/envs/box2d/tabletop_expert.hpp>
#endif

#include <CLI/CLI.hpp>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <functional>
#include <sstream>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

namespace {

using mpirl::Index;

struct Args {
    std::string env = "maze2d";
    std::string layout = "large";
    std::string tasks = "paper";
    Index count = 10;
    std::uint64_t seed = 1;
    double noise = 0.0;
    std::string out;
    std::string dataset_id;
    bool overwrite = false;
    bool successful_only = false;
    bool float64 = false;
};

// The experts keep their own episode state; these adapters give them the
// `expert(env, obs, rng)` form collect() takes. The ones with a per-episode
// reset expose it so collect() calls it after each env.reset.
template <class Expert>
struct ActOnEnv {
    Expert expert;
    template <class Env>
    mpirl::VectorD operator()(const Env& env, const mpirl::VectorD&, mpirl::Rng& rng) {
        return expert.act(env, rng);
    }
};

template <class Expert>
struct ResetAndActOnEnv {
    Expert expert;
    template <class Env>
    void reset(const Env& env, mpirl::Rng& rng) {
        expert.reset(env, rng);
    }
    template <class Env>
    mpirl::VectorD operator()(const Env& env, const mpirl::VectorD&, mpirl::Rng& rng) {
        return expert.act(env, rng);
    }
};

/// --seed: decimal digits only, within [0, 2^64 - 1] (CLI11 alone would wrap
/// "-1" and saturate "18446744073709551616" to 2^64 - 1 without a word).
const CLI::Validator kSeed(
    [](std::string& in) -> std::string {
        std::uint64_t v = 0;
        const char* end = in.data() + in.size();
        const auto r = std::from_chars(in.data(), end, v);
        if (!in.empty() && std::all_of(in.begin(), in.end(), [](char c) { return c >= '0' && c <= '9'; }) &&
            r.ec == std::errc() && r.ptr == end)
            return {};
        return "must be an integer in [0, 18446744073709551615], got '" + in + "'";
    },
    "UINT64");

/// The most demos per task --count accepts.
constexpr Index kMaxCount = 1'000'000;

std::vector<Index> parse_tasks(const std::string& spec, Index num_tasks, const std::vector<Index>& paper,
                               const std::function<std::string(Index)>& name) {
    if (spec == "all") {
        std::vector<Index> all;
        for (Index t = 0; t < num_tasks; ++t) all.push_back(t);
        return all;
    }
    if (spec == "paper") return paper;
    std::vector<Index> out;
    std::stringstream ss(spec);
    if (spec.empty()) throw mpirl::InvalidArgument("--tasks: empty list");
    if (spec.back() == ',') throw mpirl::InvalidArgument("--tasks: empty item in '" + spec + "'");
    for (std::string item; std::getline(ss, item, ',');) {
        if (item.empty()) throw mpirl::InvalidArgument("--tasks: empty item in '" + spec + "'");
        Index task = -1;
        for (Index t = 0; t < num_tasks; ++t)
            if (name(t) == item) task = t;
        if (task < 0) {
            std::size_t used = 0;
            long v = -1;
            try {
                v = std::stol(item, &used);
            } catch (const std::exception&) {
                used = 0;
            }
            if (used != item.size() || item.empty() || v < 0 || v >= num_tasks)
                throw mpirl::InvalidArgument("unknown task '" + item + "' (give an index in [0, " +
                                             std::to_string(num_tasks) + "), a task name, 'all' or 'paper')");
            task = static_cast<Index>(v);
        }
        if (std::find(out.begin(), out.end(), task) != out.end())
            throw mpirl::InvalidArgument("task '" + item + "' is listed twice");
        out.push_back(task);
    }
    if (out.empty()) throw mpirl::InvalidArgument("no tasks given");
    return out;
}

// Collects `count` demos per task, prints the experts' record and writes the file.
template <class Env, class Expert>
int run(Env& env, Expert& expert, const Args& args, const std::vector<Index>& tasks,
        const std::function<std::string(Index)>& name) {
    static_assert(mpirl::MultiTaskEnvironment<Env>);
    static_assert(mpirl::data::ExpertFor<Expert, Env>);
    mpirl::data::CollectOptions opt;
    opt.successful_only = args.successful_only;

    mpirl::Rng rng(args.seed);
    std::vector<mpirl::data::Trajectory<double>> demos;
    Index runs = 0, wins = 0;
    std::printf("%-22s %6s %6s %9s %8s\n", "task", "demos", "runs", "success", "steps");
    for (Index task : tasks) {
        env.set_task(task);
        // One stream per task, so a task's demos do not depend on the tasks before it.
        mpirl::Rng task_rng(rng.split());
        auto res = mpirl::data::collect(env, expert, args.count, task_rng, opt);
        Index steps = 0;
        for (const auto& d : res.demos) steps += d.length();
        std::printf("%-22s %6zu %6ld %8.1f%% %8.1f\n", name(task).c_str(), res.demos.size(),
                    static_cast<long>(res.episodes_run), 100.0 * res.success_rate(),
                    res.demos.empty() ? 0.0 : static_cast<double>(steps) / static_cast<double>(res.demos.size()));
        if (static_cast<Index>(res.demos.size()) < args.count)
            std::printf("  warning: only %zu of %ld successful demos after %ld episodes\n", res.demos.size(),
                        static_cast<long>(args.count), static_cast<long>(res.episodes_run));
        runs += res.episodes_run;
        wins += res.successes;
        for (auto& d : res.demos) demos.push_back(std::move(d));
    }
    std::printf("expert success rate: %.1f%% over %ld episodes\n",
                runs ? 100.0 * static_cast<double>(wins) / static_cast<double>(runs) : 0.0, static_cast<long>(runs));
    if (demos.empty()) throw mpirl::StateError("no demos to write");

    mpirl::data::DemoFileMetadata meta;
    meta.env_name = args.env == "maze2d" ? "maze2d-" + args.layout : args.env;
    meta.dataset_id = args.dataset_id.empty() ? meta.env_name + "-expert-v0" : args.dataset_id;
    std::ostringstream algo;
    algo << "scripted expert (action noise " << args.noise << ", seed " << args.seed
         << (args.successful_only ? ", successful episodes only" : "") << ")";
    meta.algorithm_name = algo.str();
    for (Index t = 0; t < env.num_tasks(); ++t) meta.task_names.push_back(name(t));
    mpirl::data::DemoSaveOptions save;
    save.overwrite = args.overwrite;
    mpirl::data::DemoFileMetadata written;
    if (args.float64) {
        written = mpirl::data::save_demos(args.out, demos, meta, save);
    } else {
        std::vector<mpirl::data::Trajectory<float>> f;
        f.reserve(demos.size());
        for (const auto& d : demos) f.push_back(d.cast<float>());
        written = mpirl::data::save_demos(args.out, f, meta, save);
    }
    std::printf("wrote %ld demos (%ld steps, obs_dim %ld, act_dim %ld) to %s\n",
                static_cast<long>(written.total_episodes), static_cast<long>(written.total_steps),
                static_cast<long>(written.obs_dim), static_cast<long>(written.act_dim), args.out.c_str());
    return 0;
}

}  // namespace

int main(int argc, char** argv) try {
    Args args;
    CLI::App app{"Record scripted-expert demonstrations to a Minari-layout HDF5 file"};
    app.add_option("--env", args.env,
                   "maze2d, block_stacking, box2d_stacking or tabletop (the last two need a build with Box2D)")
        ->check(CLI::IsMember({"maze2d", "block_stacking", "box2d_stacking", "tabletop"}))
        ->capture_default_str();
    app.add_option("--layout", args.layout, "Maze2D layout: umaze, medium or large")
        ->check(CLI::IsMember({"umaze", "medium", "large"}))
        ->capture_default_str();
    app.add_option("--tasks", args.tasks, "all, paper, or a comma-separated list of indices or names")
        ->capture_default_str();
    app.add_option("--count", args.count, "demos per task, 1 to " + std::to_string(kMaxCount))
        ->check(CLI::Validator(
            [](std::string& in) -> std::string {
                long long v = 0;
                const char* end = in.data() + in.size();
                const auto r = std::from_chars(in.data(), end, v);
                if (r.ec == std::errc() && r.ptr == end && v >= 1 && v <= kMaxCount) return {};
                return "must be an integer in [1, " + std::to_string(kMaxCount) + "], got '" + in + "'";
            },
            "1.." + std::to_string(kMaxCount)))
        ->capture_default_str();
    app.add_option("--seed", args.seed, "seed of the whole collection")->check(kSeed)->capture_default_str();
    app.add_option("--noise", args.noise, "std of the expert's Gaussian action noise")
        ->check(CLI::Validator(
            [](std::string& in) -> std::string {
                try {
                    std::size_t used = 0;
                    const double v = std::stod(in, &used);
                    if (used == in.size() && std::isfinite(v) && v >= 0) return {};
                } catch (const std::exception&) {
                }
                return "must be a finite number >= 0, got '" + in + "'";
            },
            ">= 0"))
        ->capture_default_str();
    app.add_option("--out", args.out, "output HDF5 file")->required();
    app.add_option("--dataset-id", args.dataset_id, "Minari dataset id (default <env>-expert-v0)");
    app.add_flag("--overwrite", args.overwrite, "replace an existing output file");
    app.add_flag("--successful-only", args.successful_only, "keep only successful episodes (up to 10x count runs)");
    app.add_flag("--float64", args.float64, "store arrays as float64 instead of float32");
    CLI11_PARSE(app, argc, argv);

#if !MPIRL_EXAMPLE_HAS_BOX2D
    if (args.env == "box2d_stacking" || args.env == "tabletop") {
        std::fprintf(stderr,
                     "error: --env %s needs Box2D, and this collect_demos was built without it "
                     "(configure with -DMPIRL_WITH_BOX2D=ON and Box2D 2.4 installed)\n",
                     args.env.c_str());
        return 1;
    }
#endif

    if (args.out.empty()) {
        std::fprintf(stderr, "error: --out: empty path\n");
        return 1;
    }
    if (std::filesystem::is_directory(args.out)) {
        std::fprintf(stderr, "error: --out '%s' is a folder; give a file name\n", args.out.c_str());
        return 1;
    }
    // Refuse before spending minutes collecting; save_demos checks again.
    if (!args.overwrite && std::filesystem::exists(args.out)) {
        std::fprintf(stderr, "error: '%s' exists; pass --overwrite to replace it\n", args.out.c_str());
        return 1;
    }
    const std::filesystem::path dir = std::filesystem::path(args.out).parent_path();
    if (!dir.empty() && !std::filesystem::is_directory(dir)) {
        std::fprintf(stderr, "error: the folder '%s' does not exist\n", dir.string().c_str());
        return 1;
    }

    using namespace mpirl::envs;
    if (args.env == "maze2d") {
        Maze2D env(Maze2DOptions::preset(args.layout));
        Maze2DExpertOptions eo;
        eo.action_noise = args.noise;
        ActOnEnv<Maze2DExpert> expert{Maze2DExpert(eo)};
        const auto name = [&env](Index t) {
            const MazeCell c = env.goal_cell(t);
            return "ball_" + std::to_string(t) + "_at_" + std::to_string(c.row) + "_" + std::to_string(c.col);
        };
        // The paper uses every ball: one target and three multi-task goals.
        std::vector<Index> all;
        for (Index t = 0; t < env.num_tasks(); ++t) all.push_back(t);
        return run(env, expert, args, parse_tasks(args.tasks, env.num_tasks(), all, name), name);
    }
#if MPIRL_EXAMPLE_HAS_BOX2D
    if (args.env == "tabletop") {
        TabletopEnv env;  // every task of the suite, indexed in suite order
        TabletopExpertOptions eo;
        eo.action_noise = args.noise;
        ResetAndActOnEnv<TabletopExpert> expert{TabletopExpert(eo)};
        const auto name = [&env](Index t) { return env.task_name(t); };
        // The paper's seven target tasks, then its multi-task pool.
        std::vector<std::string> paper_names = TabletopEnv::paper_target_tasks();
        for (const auto& t : TabletopEnv::paper_pool_tasks()) paper_names.push_back(t);
        std::vector<Index> paper;
        for (const auto& n : paper_names)
            for (Index t = 0; t < env.num_tasks(); ++t)
                if (env.task_name(t) == n) paper.push_back(t);
        return run(env, expert, args, parse_tasks(args.tasks, env.num_tasks(), paper, name), name);
    }
#endif
    const std::vector<Index> paper{BlockStacking::target_task, BlockStacking::multi_tasks[0],
                                   BlockStacking::multi_tasks[1], BlockStacking::multi_tasks[2]};
    const auto name = [](Index t) { return BlockStacking::task_name(t); };
    const auto tasks = parse_tasks(args.tasks, BlockStacking::num_task_pairs, paper, name);
    if (args.env == "block_stacking") {
        BlockStacking env;
        BlockStackingExpertOptions eo;
        eo.noise_std = args.noise;
        ResetAndActOnEnv<BlockStackingExpert> expert{BlockStackingExpert(eo)};
        return run(env, expert, args, tasks, name);
    }
#if MPIRL_EXAMPLE_HAS_BOX2D
    Box2DBlockStacking env;
    Box2DStackingExpertOptions eo;
    eo.noise_std = args.noise;
    ResetAndActOnEnv<Box2DStackingExpert> expert{Box2DStackingExpert(eo)};
    return run(env, expert, args, tasks, name);
#else
    throw mpirl::InvalidArgument("unknown --env '" + args.env + "'");  // rejected above
#endif
} catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
}
