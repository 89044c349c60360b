// Box2D Block Stacking: agreement with the analytic env's tasks and layouts,
// the success test clause by clause, grasping and stacking physics, the
// expert's success rates, bit-identical replays, copies and checkpoints, bad
// input, rendering.
#include <catch2/catch.hpp>

#include <mpirl/core/serialize.hpp>
#include <mpirl/envs/box2d/stacking.hpp>
#include <mpirl/envs/box2d/stacking_expert.hpp>
#include <mpirl/rl/vec_env.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <set>
#include <string>
#include <type_traits>
#include <utility>

using mpirl::Index;
using mpirl::Rng;
using mpirl::VectorD;
using mpirl::envs::BlockColor;
using mpirl::envs::BlockStacking;
using mpirl::envs::Box2DBlockStacking;
using mpirl::envs::Box2DStackingExpert;
using mpirl::envs::Box2DStackingExpertOptions;
using mpirl::envs::Box2DStackingOptions;
using mpirl::envs::Box2DStackingState;

static_assert(mpirl::MultiTaskEnvironment<Box2DBlockStacking>);

namespace {

using Env = Box2DBlockStacking;

// Blocks spread over the table at rest; the gripper high and open.
Box2DStackingState spread_layout() {
    Box2DStackingState s;
    const double ys[5] = {-0.4, -0.2, 0.0, 0.2, 0.4};
    for (std::size_t b = 0; b < 5; ++b) {
        s.block_y[b] = ys[b];
        s.block_z[b] = BlockStacking::block_half;
    }
    s.gripper_y = 0.1;
    s.gripper_z = BlockStacking::start_z;
    s.opening = BlockStacking::max_opening;
    s.grip_command = 1;
    return s;
}

// `pick` resting on `place`, the gripper open and 0.25 above the pick block.
Box2DStackingState stacked_layout(Index task) {
    Box2DStackingState s = spread_layout();
    const auto p = static_cast<std::size_t>(BlockStacking::task_pick(task));
    const auto q = static_cast<std::size_t>(BlockStacking::task_place(task));
    s.block_y[p] = s.block_y[q];
    s.block_z[p] = 3 * BlockStacking::block_half;
    s.gripper_y = s.block_y[q];
    s.gripper_z = s.block_z[p] + 0.25;
    return s;
}

mpirl::envs::BlockStackingState blocks_of(const Box2DStackingState& s) {
    mpirl::envs::BlockStackingState a;
    a.block_y = s.block_y;
    a.block_z = s.block_z;
    return a;
}

VectorD action(double dy, double dz, double grip) {
    VectorD a(3);
    a << dy, dz, grip;
    return a;
}

constexpr double open = 1.0, squeeze = -1.0;

// A proportional move of the palm toward (y, z) with a fixed grip command.
VectorD toward(const Env& env, double y, double z, double grip) {
    const Box2DStackingState s = env.state();
    const double m = env.options().max_step;
    return action(std::clamp(0.5 * (y - s.gripper_y) / m, -1.0, 1.0),
                  std::clamp(0.5 * (z - s.gripper_z) / m, -1.0, 1.0), grip);
}

void run(Env& env, int steps, double y, double z, double grip) {
    for (int t = 0; t < steps; ++t) env.step(toward(env, y, z, grip));
}

std::uint64_t fnv(std::uint64_t h, const VectorD& v) {
    for (Index i = 0; i < v.size(); ++i) {
        unsigned char bytes[sizeof(double)];
        const double x = v(i);
        std::memcpy(bytes, &x, sizeof(double));
        for (unsigned char c : bytes) {
            h ^= c;
            h *= 0x100000001b3ULL;
        }
    }
    return h;
}

// Hash of every observation and action of one noisy expert episode.
std::uint64_t episode_hash(std::uint64_t seed, Index task) {
    Rng rng(seed);
    Env env({}, task);
    Box2DStackingExpertOptions eo;
    eo.noise_std = 0.2;
    Box2DStackingExpert expert(eo);
    VectorD obs = env.reset(rng);
    expert.reset(env, rng);
    std::uint64_t h = fnv(0xcbf29ce484222325ULL, obs);
    for (Index t = 0; t < env.horizon(); ++t) {
        const VectorD a = expert.act(obs, rng);
        obs = env.step(a).obs;
        h = fnv(fnv(h, a), obs);
    }
    return h ^ env.state_hash();
}

struct ExpertStats {
    int successes = 0;
    int held_at_horizon = 0;
};

// With stop_at_success the episodes end at the first success (faster, for
// sweeps); otherwise they run to the horizon.
ExpertStats run_expert(Index task, int episodes, double noise, std::uint64_t seed0, bool stop_at_success = false) {
    ExpertStats st;
    Box2DStackingOptions o;
    o.terminate_on_success = stop_at_success;
    Env env(o, task);
    Box2DStackingExpertOptions eo;
    eo.noise_std = noise;
    Box2DStackingExpert expert(eo);
    for (int ep = 0; ep < episodes; ++ep) {
        Rng rng(seed0 + static_cast<std::uint64_t>(ep));
        VectorD obs = env.reset(rng);
        expert.reset(env, rng);
        bool success = false, last = false;
        for (Index t = 0; t < env.horizon(); ++t) {
            const auto r = env.step(expert.act(obs, rng));
            obs = r.obs;
            success = success || r.success;
            last = r.success;
            if (r.terminated) break;
        }
        st.successes += success;
        st.held_at_horizon += last;
    }
    return st;
}

}  // namespace

TEST_CASE("Box2D stacking: the analytic env's tasks, dimensions and layouts", "[box2d][stacking]") {
    Env env;
    CHECK(env.obs_dim() == 22);
    CHECK(env.act_dim() == 3);
    CHECK(env.num_tasks() == 20);
    CHECK(env.task() == BlockStacking::target_task);
    CHECK(BlockStacking::task_name(env.task()) == "purple_on_blue");

    // One seed gives both environments the same layout and start.
    for (std::uint64_t seed : {1u, 2u, 3u}) {
        Rng r1(seed), r2(seed);
        BlockStacking analytic;
        const VectorD a = analytic.reset(r1);
        const VectorD b = env.reset(r2);
        CHECK(r1() == r2());  // same number of draws
        CHECK((b.head(BlockStacking::observation_size) - a).cwiseAbs().maxCoeff() < 1e-4);
        CHECK(b.tail(5).cwiseAbs().maxCoeff() == 0.0);  // block angles
    }
}

TEST_CASE("Box2D stacking: reset draws valid layouts from the Rng", "[box2d][stacking]") {
    Env env;
    Rng rng(7);
    std::set<double> first_block_y;
    for (int ep = 0; ep < 30; ++ep) {
        const VectorD obs = env.reset(rng);
        REQUIRE(obs.allFinite());
        CHECK(obs(4) == Approx(BlockStacking::max_opening).margin(1e-5));
        CHECK(obs(5) == 1.0);  // grip command: open
        CHECK(obs(6) == 0.0);  // nothing held
        for (Index a = 0; a < 5; ++a) {
            CHECK(std::abs(obs(7 + 2 * a)) <= BlockStacking::spawn_half_range + 1e-6);
            CHECK(obs(8 + 2 * a) == Approx(0.04).margin(1e-6));
            for (Index b = a + 1; b < 5; ++b)
                CHECK(std::abs(obs(7 + 2 * a) - obs(7 + 2 * b)) >= BlockStacking::min_spacing - 1e-6);
        }
        first_block_y.insert(obs(7));
    }
    CHECK(first_block_y.size() == 30);
}

TEST_CASE("Box2D stacking: the success test of every task, clause by clause", "[box2d][stacking]") {
    for (Index t = 0; t < 20; ++t) {
        INFO("task " << BlockStacking::task_name(t));
        const auto p = static_cast<std::size_t>(BlockStacking::task_pick(t));
        const auto q = static_cast<std::size_t>(BlockStacking::task_place(t));
        const Box2DStackingState good = stacked_layout(t);
        CHECK(Env::success_test(good, t));
        // The same scene fails the reverse task.
        CHECK_FALSE(Env::success_test(good, BlockStacking::task_index(static_cast<BlockColor>(q),
                                                                      static_cast<BlockColor>(p))));
        CHECK_FALSE(Env::success_test(spread_layout(), t));  // nothing stacked

        Box2DStackingState s = good;
        s.block_y[p] += 0.039;
        CHECK(Env::success_test(s, t));
        s.block_y[p] = good.block_y[p] - 0.041;  // slid sideways off the block
        CHECK_FALSE(Env::success_test(s, t));
        s = good;
        s.block_z[p] += 0.006;  // floating above it
        s.gripper_z += 0.006;
        CHECK_FALSE(Env::success_test(s, t));
        s = good;
        s.block_z[p] -= 0.006;  // sunk into it
        CHECK_FALSE(Env::success_test(s, t));
        s = good;
        s.opening = 0.089;  // fingers not open
        CHECK_FALSE(Env::success_test(s, t));
        s.opening = 0.091;
        CHECK(Env::success_test(s, t));
        s = good;
        s.held = static_cast<int>(p);  // still holding it
        CHECK_FALSE(Env::success_test(s, t));
        s = good;
        s.gripper_z = good.block_z[p] + 0.199;  // not clear of the stack
        CHECK_FALSE(Env::success_test(s, t));
        s.gripper_z = good.block_z[p] + 0.201;
        CHECK(Env::success_test(s, t));
    }
}

TEST_CASE("Box2D stacking: a simulated stack succeeds for its task and no other", "[box2d][stacking]") {
    for (Index t = 0; t < 20; ++t) {
        INFO("task " << BlockStacking::task_name(t));
        Env env({}, t);
        env.reset_to(stacked_layout(t));
        const auto r = env.step(action(0, 0, open));
        CHECK(r.success);
        CHECK(r.reward == 1.0);
        for (Index other = 0; other < 20; ++other)
            if (other != t) CHECK_FALSE(Env::success_test(env.state(), other));
    }
}

TEST_CASE("Box2D stacking: stacks stay put for 200 steps", "[box2d][stacking]") {
    Box2DStackingState s = spread_layout();
    // A three-block tower and a pair; the gripper parked between them.
    s.block_y = {0.3, 0.3, 0.3, -0.3, -0.3};
    s.block_z = {0.04, 0.12, 0.20, 0.04, 0.12};
    s.gripper_y = 0.0;
    Env env;
    env.reset_to(s);
    for (int t = 0; t < 200; ++t) env.step(action(0, 0, open));
    const Box2DStackingState e = env.state();
    for (std::size_t b = 0; b < 5; ++b) {
        INFO("block " << b);
        CHECK(e.block_y[b] == Approx(s.block_y[b]).margin(1e-3));
        // Resting contacts overlap by Box2D's linear slop (0.5 mm at this scale).
        CHECK(e.block_z[b] == Approx(s.block_z[b]).margin(2e-3));
        CHECK(std::abs(e.block_angle[b]) < 0.01);
    }
    CHECK(e.block_z[1] - e.block_z[0] == Approx(0.08).margin(1e-3));
    CHECK(BlockStacking::stacked_on(blocks_of(e), 2, 1));
}

TEST_CASE("Box2D stacking: the fingers grasp, lift and carry a block by friction alone", "[box2d][stacking]") {
    Env env;
    env.reset_to(spread_layout());
    constexpr std::size_t white = 2;  // at y = 0
    const double grasp = BlockStacking::block_half + BlockStacking::grasp_offset;
    run(env, 40, 0.0, grasp, open);
    REQUIRE(env.state().gripper_z == Approx(grasp).margin(0.003));
    CHECK(env.state().held == -1);
    run(env, 8, 0.0, grasp, squeeze);
    Box2DStackingState s = env.state();
    CHECK(s.held == static_cast<int>(white));  // both fingers touch it
    CHECK(s.opening == Approx(BlockStacking::block_width).margin(0.002));  // stopped at its width
    CHECK(env.observation()(6) == 1.0);

    run(env, 30, 0.0, 0.4, squeeze);
    run(env, 40, 0.1, 0.4, squeeze);
    s = env.state();
    CHECK(s.gripper_z == Approx(0.4).margin(0.003));
    CHECK(s.gripper_y == Approx(0.1).margin(0.003));
    CHECK(s.block_z[white] == Approx(0.4 - BlockStacking::grasp_offset).margin(0.005));
    CHECK(s.block_y[white] == Approx(0.1).margin(0.005));
    CHECK(s.held == static_cast<int>(white));

    // Opening drops it onto the free table at y = 0.1, upright.
    run(env, 30, 0.1, 0.4, open);
    s = env.state();
    CHECK(s.held == -1);
    CHECK(s.block_z[white] == Approx(0.04).margin(0.002));
    CHECK(s.block_y[white] == Approx(0.1).margin(0.01));
    CHECK(std::abs(s.block_angle[white]) < 0.02);

    // Without closing, going up leaves the block where it is: nothing welds it.
    env.reset_to(spread_layout());
    run(env, 40, 0.0, grasp, open);
    run(env, 30, 0.0, 0.4, open);
    CHECK(env.state().block_z[white] == Approx(0.04).margin(0.002));
}

TEST_CASE("Box2D stacking: the expert succeeds on the paper's four tasks", "[box2d][stacking][expert]") {
    const Index tasks[4] = {BlockStacking::target_task, BlockStacking::multi_tasks[0], BlockStacking::multi_tasks[1],
                            BlockStacking::multi_tasks[2]};
    for (Index t : tasks) {
        INFO("task " << BlockStacking::task_name(t));
        CHECK(run_expert(t, 50, 0.0, 100 * static_cast<std::uint64_t>(t), true).successes >= 45);
    }
}

TEST_CASE("Box2D stacking: the expert keeps the goal until the horizon", "[box2d][stacking][expert]") {
    // Success at the last step too: it hovers clear of the stack and the stack holds.
    const ExpertStats st = run_expert(BlockStacking::target_task, 10, 0.0, 300);
    CHECK(st.successes >= 9);
    CHECK(st.held_at_horizon >= 9);
}

TEST_CASE("Box2D stacking: the noisy expert still succeeds on the target task", "[box2d][stacking][expert]") {
    CHECK(run_expert(BlockStacking::target_task, 50, 0.1, 5000, true).successes >= 45);
}

TEST_CASE("Box2D stacking: the expert acts the same on the scene and on its observation", "[box2d][stacking][expert]") {
    Env env({}, BlockStacking::target_task);
    Box2DStackingExpertOptions eo;
    eo.noise_std = 0.1;
    Box2DStackingExpert on_scene(eo), on_obs(eo);
    Rng rng(8), r1(9), r2(9);
    VectorD obs = env.reset(rng);
    on_scene.reset(env, r1);
    on_obs.reset(env, r2);
    for (Index t = 0; t < 150; ++t) {
        const VectorD a = on_scene.act(env, r1);
        REQUIRE(on_obs.act(obs, r2) == a);
        REQUIRE(on_obs.stage() == on_scene.stage());
        obs = env.step(a).obs;
    }
    CHECK(on_scene.stage() == Box2DStackingExpert::Stage::Hover);
}

TEST_CASE("Box2D stacking: the expert recovers when its block is taken away mid-carry", "[box2d][stacking][expert]") {
    const Index t = BlockStacking::multi_tasks[2];  // green on white
    const auto pick = static_cast<std::size_t>(BlockStacking::task_pick(t));
    Env env({}, t);
    Box2DStackingExpert expert;
    Rng rng(17);
    VectorD obs = env.reset(rng);
    expert.reset(env, rng);
    Index steps = 0;
    while (expert.stage() != Box2DStackingExpert::Stage::CarryOver && steps < 200) {
        obs = env.step(expert.act(obs, rng)).obs;
        ++steps;
    }
    REQUIRE(expert.stage() == Box2DStackingExpert::Stage::CarryOver);
    REQUIRE(env.state().held == static_cast<int>(pick));

    // Put the block back on the table somewhere free, as if it had slipped.
    Box2DStackingState s = env.state();
    double free_y = -0.5;
    for (double y = -0.5; y <= 0.5; y += 0.01) {
        bool clear = std::abs(y - s.gripper_y) > 0.2;
        for (std::size_t b = 0; b < 5; ++b)
            if (b != pick) clear = clear && std::abs(y - s.block_y[b]) > 0.13;
        if (clear) {
            free_y = y;
            break;
        }
    }
    s.block_y[pick] = free_y;
    s.block_z[pick] = BlockStacking::block_half;
    s.block_angle[pick] = 0.0;
    obs = env.reset_to(s);
    CHECK(obs(6) == 0.0);

    bool success = false;
    while (!success && env.state().t < env.horizon()) {
        const auto r = env.step(expert.act(obs, rng));
        obs = r.obs;
        success = r.success;
    }
    CHECK(success);
}

TEST_CASE("Box2D stacking: the expert succeeds on every task", "[box2d][stacking][expert][slow]") {
    for (Index t = 0; t < 20; ++t) {
        INFO("task " << BlockStacking::task_name(t));
        CHECK(run_expert(t, 50, 0.0, 7000 + 100 * static_cast<std::uint64_t>(t), true).successes >= 45);
    }
}

TEST_CASE("Box2D stacking: one seed replays bit-identically", "[box2d][stacking]") {
    const Index t = BlockStacking::multi_tasks[1];
    const std::uint64_t a = episode_hash(42, t);
    CHECK(a == episode_hash(42, t));
    CHECK(a != episode_hash(43, t));
}

TEST_CASE("Box2D stacking: step_into writes what step returns", "[box2d][stacking]") {
    Env a({}, 3), b({}, 3);
    Rng ra(5), rb(5), actions(6);
    a.reset(ra);
    b.reset(rb);
    VectorD obs;  // sized by the first step_into
    for (int t = 0; t < 100; ++t) {
        VectorD act(3);
        actions.fill_uniform(act, -1.0, 1.0);
        const auto r = a.step(act);
        const auto q = b.step_into(act, obs);
        REQUIRE(q.obs.size() == 0);
        REQUIRE(obs == r.obs);
        REQUIRE(q.success == r.success);
        REQUIRE(q.reward == r.reward);
    }
    CHECK(a.state_hash() == b.state_hash());
    VectorD wrong(3);
    CHECK_THROWS_AS(Env::write_observation(a.state(), wrong), mpirl::ShapeError);
}

TEST_CASE("Box2D stacking: episodes run to the horizon unless told to stop at success", "[box2d][stacking]") {
    Box2DStackingOptions o;
    o.horizon = 30;
    const Index t = BlockStacking::target_task;
    Env env(o, t);
    env.reset_to(stacked_layout(t));
    for (int i = 0; i < 29; ++i) {
        const auto r = env.step(action(0, 0, open));
        REQUIRE(r.success);
        REQUIRE_FALSE(r.terminated);
        REQUIRE_FALSE(r.truncated);
    }
    CHECK_FALSE(env.episode_over());
    const auto last = env.step(action(0, 0, open));
    CHECK(last.truncated);
    CHECK_FALSE(last.terminated);
    CHECK(env.episode_over());
    CHECK_THROWS_AS(env.step(action(0, 0, open)), mpirl::StateError);

    o.terminate_on_success = true;
    Env stop(o, t);
    stop.reset_to(stacked_layout(t));
    const auto r = stop.step(action(0, 0, open));
    CHECK(r.terminated);
    CHECK_FALSE(r.truncated);
    CHECK_THROWS_AS(stop.step(action(0, 0, open)), mpirl::StateError);
}

TEST_CASE("Box2D stacking: the staged reward pays SPiRL's stage values", "[box2d][stacking]") {
    Box2DStackingOptions o;
    o.reward = mpirl::envs::BlockStackingReward::Staged;
    const Index t = BlockStacking::target_task;
    Env env(o, t);
    env.reset_to(stacked_layout(t));
    CHECK(env.step(action(0, 0, open)).reward == 2.0);
    env.reset_to(spread_layout());
    CHECK(env.step(action(0, 0, open)).reward == 0.0);
}

TEST_CASE("Box2D stacking: bad actions, tasks, options and states are rejected", "[box2d][stacking]") {
    Env env;
    CHECK_THROWS_AS(env.step(action(0, 0, 0)), mpirl::StateError);  // before reset
    CHECK_THROWS_AS(env.state(), mpirl::StateError);
    Rng rng(1);
    env.reset(rng);
    CHECK_THROWS_AS(env.step(VectorD::Zero(2)), mpirl::ShapeError);
    CHECK_THROWS_AS(env.step(VectorD::Zero(4)), mpirl::ShapeError);
    CHECK_THROWS_WITH(env.step(VectorD::Zero(0)), Catch::Contains("3 entries"));
    CHECK_THROWS_AS(env.step(action(std::numeric_limits<double>::quiet_NaN(), 0, 0)), mpirl::NumericError);
    CHECK_THROWS_AS(env.step(action(0, 0, std::numeric_limits<double>::infinity())), mpirl::NumericError);
    // Out-of-range actions are clipped, not rejected.
    CHECK(env.step(action(5, -5, 3)).obs.allFinite());

    CHECK_THROWS_AS(env.set_task(-1), mpirl::InvalidArgument);
    CHECK_THROWS_WITH(env.set_task(20), Catch::Contains("task 20 outside [0, 20)"));
    CHECK_THROWS_AS(Env({}, 20), mpirl::InvalidArgument);
    CHECK_THROWS_AS(Env::success_test(spread_layout(), 20), mpirl::InvalidArgument);

    Env moved = std::move(env);  // the simulation moves with it
    CHECK(moved.observation().allFinite());
    CHECK_THROWS_AS(env.state(), mpirl::StateError);  // NOLINT(bugprone-use-after-move): what is left is empty
    env = std::move(moved);

    Box2DStackingOptions o;
    o.substeps = 0;
    CHECK_THROWS_AS(Env(o), mpirl::InvalidArgument);
    o = {};
    o.grip_force = -1;
    CHECK_THROWS_WITH(Env(o), Catch::Contains("grip_force"));
    o = {};
    o.horizon = 0;
    CHECK_THROWS_AS(Env(o), mpirl::InvalidArgument);
    o = {};
    o.max_step = std::numeric_limits<double>::quiet_NaN();
    CHECK_THROWS_AS(Env(o), mpirl::InvalidArgument);
    // Finite doubles that are inf or zero as the floats Box2D computes with.
    o = {};
    o.control_dt = 1e39;
    CHECK_THROWS_WITH(Env(o), Catch::Contains("control_dt") && Catch::Contains("as a float"));
    o = {};
    o.arm_force = 1e38;  // a float, but not once scaled to Box2D units
    CHECK_THROWS_WITH(Env(o), Catch::Contains("arm_force (in Box2D units)"));
    o = {};
    o.gravity = 1e39;
    CHECK_THROWS_WITH(Env(o), Catch::Contains("gravity"));
    o = {};
    o.block_mass = 1e-300;
    CHECK_THROWS_WITH(Env(o), Catch::Contains("block_mass"));

    Box2DStackingState s = spread_layout();
    s.block_z[3] = std::numeric_limits<double>::quiet_NaN();
    CHECK_THROWS_AS(env.reset_to(s), mpirl::NumericError);
    s = spread_layout();
    s.opening = 0.5;
    CHECK_THROWS_WITH(env.reset_to(s), Catch::Contains("opening"));
    s = spread_layout();
    s.gripper_z = 0.05;  // fingertips below the table
    CHECK_THROWS_AS(env.reset_to(s), mpirl::InvalidArgument);
    s = spread_layout();
    s.block_y[0] = 0.7;
    CHECK_THROWS_WITH(env.reset_to(s), Catch::Contains("block blue"));
    s = spread_layout();
    s.block_y[1] = s.block_y[0] + 0.05;
    CHECK_THROWS_WITH(env.reset_to(s), Catch::Contains("block green interpenetrates block blue"));
    s = spread_layout();
    s.gripper_y = s.block_y[4];
    s.gripper_z = 0.15;
    s.opening = 0.05;  // fingers through the block
    CHECK_THROWS_WITH(env.reset_to(s), Catch::Contains("interpenetrates the gripper"));
    CHECK_THROWS_AS(env.step(action(0, 0, 0)), mpirl::StateError);  // a failed reset_to leaves no world
    s = spread_layout();
    s.t = env.horizon();
    CHECK_THROWS_WITH(env.reset_to(s), Catch::Contains("horizon"));

    env.reset(rng);
    Box2DStackingExpert expert;
    CHECK_THROWS_AS(expert.act(env.observation(), rng), mpirl::StateError);  // before reset
    expert.reset(env, rng);
    CHECK_THROWS_AS(expert.act(VectorD::Zero(17), rng), mpirl::ShapeError);
    VectorD bad = env.observation();
    bad(3) = std::numeric_limits<double>::infinity();
    CHECK_THROWS_AS(expert.act(bad, rng), mpirl::NumericError);
    CHECK_THROWS_AS(expert.reset(-1, 0.05, rng), mpirl::InvalidArgument);
    Box2DStackingExpertOptions eo;
    eo.gain = 2.0;
    CHECK_THROWS_AS(Box2DStackingExpert(eo), mpirl::InvalidArgument);
}

TEST_CASE("Box2D stacking: random actions keep the state finite and the blocks on the table", "[box2d][stacking]") {
    Env env({}, 5);
    Rng rng(99);
    for (int ep = 0; ep < 4; ++ep) {
        VectorD obs = env.reset(rng);
        for (Index t = 0; t < env.horizon(); ++t) {
            VectorD a(3);
            rng.fill_uniform(a, -1.0, 1.0);
            obs = env.step(a).obs;
        }
        REQUIRE(obs.allFinite());
        for (Index b = 0; b < 5; ++b) {
            CHECK(std::abs(obs(7 + 2 * b)) < Env::wall_y);
            CHECK(obs(8 + 2 * b) > 0.03);
            CHECK(obs(8 + 2 * b) < 0.7);
        }
        CHECK(obs(4) >= -1e-3);
        CHECK(obs(4) <= BlockStacking::max_opening + 1e-3);
        CHECK(std::abs(obs(0)) <= Env::palm_y_limit + 0.01);
        CHECK(obs(1) <= Env::palm_z_max + 0.01);
    }
}

TEST_CASE("Box2D stacking: rendering draws the blocks in their colours and writes a PNG", "[box2d][stacking]") {
    Env env;
    const Box2DStackingState s = spread_layout();
    env.reset_to(s);
    const int width = 650;  // 500 pixels per metre over the 1.3 m scene
    const mpirl::Image img = env.render(width);
    CHECK(img.width() == width);
    for (std::size_t b = 0; b < 5; ++b) {
        const int x = static_cast<int>((s.block_y[b] + 0.65) * 500.0);
        const int y = static_cast<int>((0.78 - s.block_z[b]) * 500.0);
        CHECK(img.pixel(x, y) == BlockStacking::block_rgb(static_cast<BlockColor>(b)));
    }
    CHECK_THROWS_AS(env.render(10), mpirl::InvalidArgument);

    const auto path = std::filesystem::temp_directory_path() / "mpirl_test_box2d_stacking.png";
    env.save_png(path, 200);
    std::ifstream in(path, std::ios::binary);
    char magic[4] = {};
    in.read(magic, 4);
    CHECK(std::string(magic + 1, 3) == "PNG");
    in.close();
    std::filesystem::remove(path);
    CHECK_THROWS_AS(env.save_png(std::filesystem::path("no_such_folder_x") / "a.png"), mpirl::IoError);
}

namespace {

// A noisy expert episode run for `steps` steps from a reset (a mid-episode
// state to copy or save); the expert's state stays with the caller.
void run_partway(Env& env, Box2DStackingExpert& expert, Rng& rng, Index steps) {
    VectorD obs = env.reset(rng);
    expert.reset(env, rng);
    for (Index t = 0; t < steps; ++t) obs = env.step(expert.act(obs, rng)).obs;
}

// Steps both environments with one stream of actions to the end of the
// episode; true if every observation, flag and state hash agrees.
bool same_future(Env& a, Env& b, std::uint64_t seed) {
    Rng actions(seed);
    while (!a.episode_over()) {
        if (b.episode_over()) return false;
        VectorD act(3);
        actions.fill_uniform(act, -1.0, 1.0);
        const auto ra = a.step(act), rb = b.step(act);
        if (ra.obs != rb.obs || ra.success != rb.success || ra.reward != rb.reward || ra.truncated != rb.truncated ||
            a.state_hash() != b.state_hash())
            return false;
    }
    return b.episode_over();
}

std::filesystem::path temp_archive(const char* tag) {
    return std::filesystem::temp_directory_path() /
           (std::string("mpirl_box2d_stacking_") + tag + "_" +
            std::to_string(std::chrono::steady_clock::now().time_since_epoch().count()) + ".bin");
}

}  // namespace

static_assert(std::is_copy_constructible_v<Box2DBlockStacking>);
static_assert(mpirl::rl::SaveableEnvironment<Box2DBlockStacking>);

TEST_CASE("Box2D stacking: a copy replays the episode into the same state and continues identically",
          "[box2d][stacking]") {
    Box2DStackingOptions o;
    o.horizon = 200;
    Env env(o, BlockStacking::multi_tasks[0]);
    Box2DStackingExpertOptions eo;
    eo.noise_std = 0.1;
    Box2DStackingExpert expert(eo);
    Rng rng(21);
    run_partway(env, expert, rng, 57);  // lowering the held block onto the place block
    REQUIRE(env.state().held >= 0);
    Env copy(env);
    REQUIRE(copy.state_hash() == env.state_hash());
    REQUIRE(copy.observation() == env.observation());
    REQUIRE(copy.state().t == 57);
    REQUIRE(copy.task() == env.task());
    REQUIRE(same_future(env, copy, 4));

    // Copy assignment; and copies of a reset_to scene and of an ended episode.
    Env other;
    env.reset_to(stacked_layout(env.task()));
    for (int t = 0; t < 5; ++t) env.step(action(0.3, -0.2, squeeze));
    other = env;
    REQUIRE(other.state_hash() == env.state_hash());
    REQUIRE(same_future(env, other, 5));
    REQUIRE(other.episode_over());
    Env ended(other);
    REQUIRE(ended.episode_over());
    CHECK_THROWS_AS(ended.step(action(0, 0, open)), mpirl::StateError);

    // A copy before the first reset is a fresh environment; rl::VecEnv makes copies.
    Env fresh;
    Env c(fresh);
    CHECK_THROWS_AS(c.step(action(0, 0, open)), mpirl::StateError);
    mpirl::rl::VecEnv<Env> vec(env, 3);
    CHECK(vec.num_envs() == 3);
}

TEST_CASE("Box2D stacking: save and load mid-episode continue bit-identically", "[box2d][stacking]") {
    Box2DStackingOptions o;
    o.horizon = 150;
    const Index task = BlockStacking::target_task;
    Env env(o, task);
    Box2DStackingExpert expert;
    Rng rng(31);
    run_partway(env, expert, rng, 32);  // carrying the block
    REQUIRE(env.state().held >= 0);
    const auto path = temp_archive("save");
    mpirl::ArchiveWriter w;
    env.save(w, "env");
    w.save(path, "MPIRLENV", 1);

    Env restored(o, 0);  // another task: load restores it
    mpirl::ArchiveReader r(path, "MPIRLENV", 1, 1);
    restored.load(r, "env");
    CHECK(restored.task() == task);
    CHECK(restored.state_hash() == env.state_hash());
    CHECK(restored.state().t == 32);
    REQUIRE(same_future(env, restored, 6));

    // Other options refuse the checkpoint and leave the environment as it was.
    Box2DStackingOptions longer = o;
    longer.horizon = 300;
    Env wrong_horizon(longer, task);
    mpirl::ArchiveReader r2(path, "MPIRLENV", 1, 1);
    CHECK_THROWS_WITH(wrong_horizon.load(r2, "env"), Catch::Contains("horizon"));
    Box2DStackingOptions finer = o;
    finer.substeps = 10;  // other physics: the replay ends in another state
    Env wrong_physics(finer, task);
    Rng r5(1);
    wrong_physics.reset(r5);
    const std::uint64_t before = wrong_physics.state_hash();
    mpirl::ArchiveReader r3(path, "MPIRLENV", 1, 1);
    CHECK_THROWS_AS(wrong_physics.load(r3, "env"), mpirl::FormatError);
    mpirl::ArchiveReader r4(path, "MPIRLENV", 1, 1);
    CHECK_THROWS_WITH(wrong_physics.load(r4, "env"), Catch::Contains("state_hash"));
    CHECK(wrong_physics.state_hash() == before);
    std::filesystem::remove(path);

    // An environment never reset saves and loads as such.
    Env unused(o, 7);
    mpirl::ArchiveWriter w2;
    unused.save(w2, "env");
    w2.save(path, "MPIRLENV", 1);
    mpirl::ArchiveReader r6(path, "MPIRLENV", 1, 1);
    env.load(r6, "env");
    CHECK(env.task() == 7);
    CHECK_THROWS_AS(env.step(action(0, 0, open)), mpirl::StateError);
    std::filesystem::remove(path);
}
