// The demo pipeline on the real environments: the Maze2D and Block Stacking
// experts recorded with collect, written to a demo file, loaded back
// against each environment's dims and name, and replayed from their seeds.
#include <catch2/catch.hpp>

#include <mpirl/data/collect.hpp>
#include <mpirl/data/dataset.hpp>
#include <mpirl/data/hdf5.hpp>
#include <mpirl/envs/block_stacking.hpp>
#include <mpirl/envs/block_stacking_expert.hpp>
#include <mpirl/envs/maze2d.hpp>
#include <mpirl/envs/maze2d_expert.hpp>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <unistd.h>

namespace fs = std::filesystem;
using namespace mpirl;
using envs::BlockStacking;
using envs::Maze2D;

namespace {

// One folder per process, removed at exit (ctest runs cases in parallel).
struct TempDir {
    fs::path path = fs::temp_directory_path() / ("mpirl_test_env_demos_" + std::to_string(::getpid()));
    TempDir() { fs::create_directories(path); }
    ~TempDir() {
        std::error_code ec;
        fs::remove_all(path, ec);
    }
};

fs::path temp_file(const std::string& name) {
    static const TempDir dir;
    const fs::path p = dir.path / name;
    fs::remove(p);
    return p;
}

struct MazeExpert {
    envs::Maze2DExpert expert;
    VectorD operator()(const Maze2D& env, const VectorD&, Rng& rng) { return expert.act(env, rng); }
};

struct StackingExpert {
    envs::BlockStackingExpert expert;
    void reset(const BlockStacking& env, Rng& rng) { expert.reset(env, rng); }
    VectorD operator()(const BlockStacking& env, const VectorD&, Rng& rng) { return expert.act(env, rng); }
};

static_assert(data::ExpertFor<MazeExpert, Maze2D>);
static_assert(data::ExpertFor<StackingExpert, BlockStacking>);

// `per_task` demos of each task in `tasks`, one Rng stream per task (as
// collect_demos does); every demo must succeed.
template <class Env, class Expert>
std::vector<data::Trajectory<double>> expert_demos(Env& env, Expert& expert, const std::vector<Index>& tasks,
                                             Index per_task, std::uint64_t seed) {
    Rng rng(seed);
    std::vector<data::Trajectory<double>> out;
    for (Index task : tasks) {
        env.set_task(task);
        Rng task_rng(rng.split());
        auto res = data::collect(env, expert, per_task, task_rng);
        INFO("task " << task);
        REQUIRE(res.episodes_run == per_task);
        REQUIRE(res.successes == per_task);
        for (auto& d : res.demos) {
            REQUIRE(d.task_id() == task);
            REQUIRE(d.length() == env.horizon());  // fixed horizon: truncated, never terminated
            REQUIRE(d.truncations().back());
            out.push_back(std::move(d));
        }
    }
    return out;
}

// Writes `demos` as float32 (collect_demos' default), loads them back
// against env, and checks the file holds exactly the float casts.
template <class Env>
void round_trip(const fs::path& p, const Env& env, const std::vector<data::Trajectory<double>>& demos,
                const std::string& env_name) {
    std::vector<data::Trajectory<float>> f;
    for (const auto& d : demos) f.push_back(d.cast<float>());
    data::DemoFileMetadata meta;
    meta.env_name = env_name;
    meta.dataset_id = env_name + "-expert-v0";
    const data::DemoFileMetadata written = data::save_demos(p, f, meta);
    REQUIRE(written.obs_dim == env.obs_dim());
    REQUIRE(written.act_dim == env.act_dim());

    data::DemoLoadOptions against;
    against.expected_obs_dim = env.obs_dim();
    against.expected_act_dim = env.act_dim();
    against.expected_env_name = env_name;
    const data::DemoFile<float> back = data::load_demos<float>(p, against);
    REQUIRE(back.metadata.env_name == env_name);
    REQUIRE(back.episodes.size() == f.size());
    for (std::size_t i = 0; i < f.size(); ++i) REQUIRE(back.episodes[i] == f[i]);
}

}  // namespace

TEST_CASE("Demo files: Maze2D and Block Stacking expert demos round trip, load against their env and replay",
          "[data][hdf5][envs]") {
    // Maze2D: the U maze with the four corner balls, a short horizon.
    envs::Maze2DOptions mo = envs::Maze2DOptions::preset("umaze");
    mo.horizon = 300;
    Maze2D maze(mo);
    MazeExpert maze_expert;
    const std::vector<Index> maze_tasks{0, 1, 2, 3};
    const auto maze_demos = expert_demos(maze, maze_expert, maze_tasks, 3, 21);
    REQUIRE(maze_demos.front().obs_dim() == 12);

    // Block Stacking: the paper's target and multi-task tasks.
    BlockStacking stack;
    StackingExpert stack_expert;
    const std::vector<Index> stack_tasks{BlockStacking::target_task, BlockStacking::multi_tasks[0],
                                         BlockStacking::multi_tasks[1], BlockStacking::multi_tasks[2]};
    const auto stack_demos = expert_demos(stack, stack_expert, stack_tasks, 3, 22);
    REQUIRE(stack_demos.front().obs_dim() == 17);

    const fs::path maze_file = temp_file("maze2d.hdf5"), stack_file = temp_file("stacking.hdf5");
    round_trip(maze_file, maze, maze_demos, "maze2d-umaze");
    round_trip(stack_file, stack, stack_demos, "block_stacking");

    SECTION("a file is refused against the other environment's dims or name") {
        data::DemoLoadOptions wrong;
        wrong.expected_obs_dim = stack.obs_dim();
        REQUIRE_THROWS_AS(data::load_demos<float>(maze_file, wrong), FormatError);
        REQUIRE_THROWS_WITH(data::load_demos<float>(maze_file, wrong),
                            Catch::Contains("obs_dim") && Catch::Contains("is 12") && Catch::Contains("17"));
        data::DemoLoadOptions wrong_act;
        wrong_act.expected_act_dim = stack.act_dim();
        REQUIRE_THROWS_WITH(data::load_demos<float>(maze_file, wrong_act),
                            Catch::Contains("act_dim") && Catch::Contains("is 2"));
        data::DemoLoadOptions wrong_name;
        wrong_name.expected_env_name = "block_stacking";
        REQUIRE_THROWS_WITH(data::load_demos<float>(maze_file, wrong_name), Catch::Contains("maze2d-umaze"));
        // Two files of different environments do not make one dataset.
        REQUIRE_THROWS_AS(data::load_multi_task_dataset<float>(std::vector<fs::path>{maze_file, stack_file}), FormatError);
    }

    SECTION("the file splits into the target task's D and the pool D_multi") {
        const data::MultiTaskDataset<float> all = data::load_multi_task_dataset<float>(stack_file);
        REQUIRE(all.num_tasks() == 4);
        const data::TaskDataset<float>& d = all.task(BlockStacking::target_task);
        const data::MultiTaskDataset<float> pool = all.without(BlockStacking::target_task);
        REQUIRE(d.size() == 3);
        REQUIRE(pool.task_ids() == std::vector<Index>{5, 13, 16});
        REQUIRE(pool.num_demos() == 9);
        REQUIRE(d.success_rate() == 1.0);
        // Pairs sampled from one task come from that task's demos.
        Rng rng(3);
        const data::PairBatch<float> b = pool.sample_pairs(16, 8, rng);
        for (Index k = 0; k < b.obs.cols(); ++k) {
            bool found = false;
            for (const auto& demo : pool.task(16).demos())
                for (Index t = 0; t < demo.length() && !found; ++t)
                    found = demo.observations().col(t) == b.obs.col(k) && demo.actions().col(t) == b.act.col(k);
            REQUIRE(found);
        }
    }

    SECTION("each demo replays exactly from its recorded seed, after other episodes ran") {
        maze.set_task(2);
        const data::Trajectory<double>& md = maze_demos[7];  // task 2, second demo
        REQUIRE(md.task_id() == 2);
        REQUIRE(data::record_episode(maze, maze_expert, md.seed()) == md);
        stack.set_task(BlockStacking::multi_tasks[1]);
        const data::Trajectory<double>& sd = stack_demos[7];  // black_on_blue, second demo
        REQUIRE(sd.task_id() == BlockStacking::multi_tasks[1]);
        REQUIRE(data::record_episode(stack, stack_expert, sd.seed()) == sd);
    }
}
