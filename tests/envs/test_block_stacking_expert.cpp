// The scripted Block Stacking expert: success rates over seeded episodes on
// every task, holding the goal until the horizon, closed-loop recovery,
// disturbed subgoals and option checks.
#include <catch2/catch.hpp>

#include <mpirl/envs/block_stacking.hpp>
#include <mpirl/envs/block_stacking_expert.hpp>

#include <cstdint>
#include <utility>

using mpirl::Index;
using mpirl::Rng;
using mpirl::VectorD;
using mpirl::envs::BlockStacking;
using mpirl::envs::BlockStackingExpert;
using mpirl::envs::BlockStackingExpertOptions;
using mpirl::envs::BlockStackingState;
using Stage = BlockStackingExpert::Stage;

namespace {

struct Episode {
    bool success = false;        // latched over the episode
    bool success_at_end = false;
    Index first_success = -1;
};

// One episode of `task` from seed `seed`. With `stop_when_settled`, the
// episode ends once success has latched and the expert has hovered for 10
// steps (the rest of the horizon is the same hover; tests that need it run
// to the horizon).
Episode run_episode(Index task, std::uint64_t seed, const BlockStackingExpertOptions& eo, bool stop_when_settled) {
    BlockStacking env;
    env.set_task(task);
    BlockStackingExpert expert(eo);
    Rng rng(seed);
    env.reset(rng);
    expert.reset(env, rng);
    Episode ep;
    Index hovering = 0;
    for (Index t = 0; t < env.horizon(); ++t) {
        const auto r = env.step(expert.act(env, rng));
        if (r.success && !ep.success) ep.first_success = t + 1;
        ep.success = ep.success || r.success;
        ep.success_at_end = r.success;
        hovering = expert.stage() == Stage::Hover ? hovering + 1 : 0;
        if (stop_when_settled && ep.success && hovering >= 10) break;
    }
    return ep;
}

}  // namespace

TEST_CASE("BlockStackingExpert: at least 95% success over 100 seeded episodes on each of the 20 tasks", "[envs][block_stacking]") {
    const BlockStackingExpertOptions eo;  // defaults: disturbed subgoals on, no action noise
    int total = 0;
    for (Index task = 0; task < 20; ++task) {
        int wins = 0;
        for (std::uint64_t e = 0; e < 100; ++e) wins += run_episode(task, 1000 * task + e, eo, true).success;
        INFO(BlockStacking::task_name(task) << ": " << wins << "/100");
        CHECK(wins >= 95);
        total += wins;
    }
    CHECK(total >= 1900);
}

TEST_CASE("BlockStackingExpert: with action noise it still succeeds on the paper's tasks", "[envs][block_stacking]") {
    BlockStackingExpertOptions eo;
    eo.noise_std = 0.2;
    const std::array<Index, 4> tasks{BlockStacking::target_task, BlockStacking::multi_tasks[0],
                                     BlockStacking::multi_tasks[1], BlockStacking::multi_tasks[2]};
    for (Index task : tasks) {
        int wins = 0;
        for (std::uint64_t e = 0; e < 100; ++e) wins += run_episode(task, 77 + 131 * task + e, eo, true).success;
        INFO(BlockStacking::task_name(task) << " with noise 0.2: " << wins << "/100");
        CHECK(wins >= 95);
    }
}

TEST_CASE("BlockStackingExpert: after success it hovers clear of the stack until the horizon", "[envs][block_stacking]") {
    const std::array<Index, 4> tasks{BlockStacking::target_task, BlockStacking::multi_tasks[0],
                                     BlockStacking::multi_tasks[1], BlockStacking::multi_tasks[2]};
    for (Index task : tasks) {
        for (std::uint64_t e = 0; e < 25; ++e) {
            BlockStacking env;
            env.set_task(task);
            BlockStackingExpertOptions eo;
            eo.noise_std = 0.1;
            BlockStackingExpert expert(eo);
            Rng rng(500 + e);
            env.reset(rng);
            expert.reset(env, rng);
            bool latched = false;
            Index t = 0;
            for (;; ++t) {
                const auto r = env.step(expert.act(env, rng));
                if (latched) REQUIRE(r.success);  // once done, the expert never undoes it
                latched = latched || r.success;
                if (r.truncated) break;
                REQUIRE_FALSE(r.terminated);
            }
            CHECK(latched);
            CHECK(t + 1 == env.horizon());
            CHECK(expert.stage() == Stage::Hover);
        }
    }
}

TEST_CASE("BlockStackingExpert: closed loop, it re-targets a moved block and recovers from a wrong grasp", "[envs][block_stacking]") {
    const Index task = BlockStacking::target_task;
    const auto pick = static_cast<std::size_t>(BlockStacking::task_pick(task));
    const auto place = static_cast<std::size_t>(BlockStacking::task_place(task));
    const Stage when = GENERATE(Stage::MoveOver, Stage::Grasp);
    for (std::uint64_t seed = 0; seed < 10; ++seed) {
        BlockStacking env;
        BlockStackingExpert expert;
        Rng rng(seed);
        env.reset(rng);
        expert.reset(env, rng);
        bool swapped = false, success = false, held_wrong = false;
        for (Index t = 0; t < env.horizon(); ++t) {
            if (!swapped && expert.stage() == when) {
                // Swap the pick block with another one that is not the place block: on the way
                // over, the target moves; at the grasp, the fingers close on the wrong colour.
                BlockStackingState s = env.state();
                const std::size_t other = (pick + 1) % 5 == place ? (pick + 2) % 5 : (pick + 1) % 5;
                std::swap(s.block_y[pick], s.block_y[other]);
                std::swap(s.block_z[pick], s.block_z[other]);
                env.set_state(s);
                swapped = true;
            }
            success = env.step(expert.act(env, rng)).success || success;
            held_wrong = held_wrong || (env.state().held >= 0 && env.state().held != static_cast<int>(pick));
        }
        CHECK(swapped);
        CHECK(held_wrong == (when == Stage::Grasp));  // the swap at the grasp really misleads it
        CHECK(success);
    }
}

TEST_CASE("BlockStackingExpert: acting on the observation equals acting on the state", "[envs][block_stacking]") {
    BlockStacking env;
    env.set_task(BlockStacking::multi_tasks[2]);
    BlockStackingExpertOptions eo;
    eo.noise_std = 0.1;
    BlockStackingExpert by_state(eo), by_obs(eo);
    Rng env_rng(9), rng_a(1), rng_b(1);
    VectorD obs = env.reset(env_rng);
    by_state.reset(env, rng_a);
    by_obs.reset(env, rng_b);
    for (Index t = 0; t < 200; ++t) {
        const VectorD a = by_state.act(env.state(), rng_a);
        const VectorD b = by_obs.act(obs, rng_b);
        REQUIRE(a == b);
        obs = env.step(a).obs;
    }
}

TEST_CASE("BlockStackingExpert: disturbed subgoals vary the demos of one layout, without them the expert is deterministic", "[envs][block_stacking]") {
    const auto actions = [](const BlockStackingExpertOptions& eo, std::uint64_t expert_seed) {
        BlockStacking env;
        Rng layout(4);
        env.reset(layout);
        BlockStackingExpert expert(eo);
        Rng rng(expert_seed);
        expert.reset(env, rng);
        std::vector<double> out;
        for (Index t = 0; t < 150; ++t) {
            const VectorD a = expert.act(env, rng);
            out.insert(out.end(), a.data(), a.data() + 3);
            env.step(a);
        }
        return out;
    };
    const BlockStackingExpertOptions disturbed;
    CHECK(actions(disturbed, 1) != actions(disturbed, 2));
    CHECK(actions(disturbed, 1) == actions(disturbed, 1));
    BlockStackingExpertOptions plain;
    plain.disturbances = false;
    plain.retreat_margin_min = plain.retreat_margin_max = 0.1;
    plain.travel_height_min = plain.travel_height_max = 0.4;
    CHECK(actions(plain, 1) == actions(plain, 2));
}

TEST_CASE("BlockStackingExpert: bad options and calls are reported", "[envs][block_stacking]") {
    BlockStackingExpertOptions bad;
    bad.gain = 1.5;
    CHECK_THROWS_WITH(BlockStackingExpert(bad), Catch::Contains("gain"));
    bad = {};
    bad.noise_std = -0.1;
    CHECK_THROWS_WITH(BlockStackingExpert(bad), Catch::Contains("noise_std"));
    bad = {};
    bad.travel_height_min = 0.5;
    bad.travel_height_max = 0.4;
    CHECK_THROWS_AS(BlockStackingExpert(bad), mpirl::InvalidArgument);
    BlockStackingExpert expert;
    BlockStacking env;
    Rng rng(0);
    env.reset(rng);
    CHECK_THROWS_AS(expert.act(env, rng), mpirl::StateError);  // before reset
    CHECK_THROWS_AS(expert.reset(25, 0.05, rng), mpirl::InvalidArgument);
    expert.reset(env, rng);
    CHECK_THROWS_AS(expert.act(VectorD::Zero(3), rng), mpirl::ShapeError);
}
