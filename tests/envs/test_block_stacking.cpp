// Block Stacking physics and task: grasp, carry, drop, stack, topple, no
// interpenetration, SPiRL's success test, determinism and input errors.
#include <catch2/catch.hpp>

#include <mpirl/core/serialize.hpp>
#include <mpirl/envs/block_stacking.hpp>
#include <mpirl/envs/block_stacking_expert.hpp>

#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <limits>
#include <set>
#include <string>
#include <utility>

using mpirl::Index;
using mpirl::Rng;
using mpirl::VectorD;
using mpirl::envs::BlockColor;
using mpirl::envs::BlockStacking;
using mpirl::envs::BlockStackingExpert;
using mpirl::envs::BlockStackingExpertOptions;
using mpirl::envs::BlockStackingOptions;
using mpirl::envs::BlockStackingState;

namespace {

constexpr std::size_t blue = 0, green = 1, white = 2, purple = 3, black = 4;
constexpr double h = BlockStacking::block_half;

// All five blocks on the table, far apart: blue -0.48, green -0.24, white 0,
// purple 0.24, black 0.48; gripper open, high above y = -0.36.
BlockStackingState spread_state() {
    BlockStackingState s;
    for (std::size_t k = 0; k < 5; ++k) {
        s.block_y[k] = -0.48 + 0.24 * static_cast<double>(k);
        s.block_z[k] = h;
    }
    s.gripper_y = -0.36;
    s.gripper_z = 0.44;
    return s;
}

// `s` with block k held by the gripper at (y, z): centred, exactly at grasp height.
BlockStackingState holding(BlockStackingState s, std::size_t k, double y, double z) {
    s.gripper_y = y;
    s.gripper_z = z;
    s.opening = BlockStacking::block_width;
    s.grip_command = -1;
    s.held = static_cast<int>(k);
    s.block_y[k] = y;
    s.block_z[k] = z - BlockStacking::grasp_offset;
    return s;
}

VectorD act(double dy, double dz, double grip) {
    VectorD a(3);
    a << dy, dz, grip;
    return a;
}

void steps(BlockStacking& env, const VectorD& a, int n) {
    for (int i = 0; i < n; ++i) env.step(a);
}

bool boxes_intersect(const mpirl::envs::detail::stacking::Box& a, const mpirl::envs::detail::stacking::Box& b) {
    return mpirl::envs::detail::stacking::intersects(a, b);
}

std::uint64_t fnv(std::uint64_t hsh, const void* p, std::size_t n) {
    const auto* c = static_cast<const unsigned char*>(p);
    for (std::size_t i = 0; i < n; ++i) hsh = (hsh ^ c[i]) * 0x100000001b3ULL;
    return hsh;
}

}  // namespace

TEST_CASE("BlockStacking: tasks are the 20 ordered colour pairs, with the paper's named tasks", "[envs][block_stacking]") {
    BlockStacking env;
    REQUIRE(env.num_tasks() == 20);
    std::set<std::pair<int, int>> pairs;
    for (Index i = 0; i < 20; ++i) {
        const BlockColor p = BlockStacking::task_pick(i), q = BlockStacking::task_place(i);
        CHECK(p != q);
        CHECK(BlockStacking::task_index(p, q) == i);
        pairs.insert({static_cast<int>(p), static_cast<int>(q)});
    }
    CHECK(pairs.size() == 20);
    CHECK(BlockStacking::task_name(BlockStacking::target_task) == "purple_on_blue");
    CHECK(BlockStacking::task_name(BlockStacking::multi_tasks[0]) == "purple_on_green");
    CHECK(BlockStacking::task_name(BlockStacking::multi_tasks[1]) == "black_on_blue");
    CHECK(BlockStacking::task_name(BlockStacking::multi_tasks[2]) == "green_on_white");
    CHECK(env.task() == BlockStacking::target_task);
    CHECK(mpirl::envs::block_color_from_name("white") == BlockColor::White);
    CHECK_THROWS_AS(mpirl::envs::block_color_from_name("red"), mpirl::InvalidArgument);
    CHECK_THROWS_AS(BlockStacking::task_index(BlockColor::Blue, BlockColor::Blue), mpirl::InvalidArgument);
    CHECK_THROWS_AS(env.set_task(20), mpirl::InvalidArgument);
    CHECK_THROWS_AS(env.set_task(-1), mpirl::InvalidArgument);
    CHECK_THROWS_AS(BlockStacking::task_pick(20), mpirl::InvalidArgument);
}

TEST_CASE("BlockStacking: reset places blocks on the table at least 0.12 apart, in random colour order", "[envs][block_stacking]") {
    BlockStacking env;
    Rng rng(3);
    double closest = 1.0;
    std::set<int> leftmost;
    for (int e = 0; e < 2000; ++e) {
        const VectorD obs = env.reset(rng);
        const BlockStackingState& s = env.state();
        REQUIRE(obs.size() == env.obs_dim());
        REQUIRE(obs == BlockStacking::observe(s));
        int left = 0;
        for (std::size_t k = 0; k < 5; ++k) {
            REQUIRE(s.block_z[k] == h);
            REQUIRE(std::abs(s.block_y[k]) <= BlockStacking::spawn_half_range);
            if (s.block_y[k] < s.block_y[static_cast<std::size_t>(left)]) left = static_cast<int>(k);
            for (std::size_t j = 0; j < k; ++j) {
                const double d = std::abs(s.block_y[k] - s.block_y[j]);
                REQUIRE(d >= BlockStacking::min_spacing - 1e-12);
                closest = std::min(closest, d);
            }
        }
        leftmost.insert(left);
        REQUIRE(s.gripper_y == 0.0);
        REQUIRE(s.gripper_z == BlockStacking::start_z);
        REQUIRE(s.opening == BlockStacking::max_opening);
        REQUIRE(s.held == -1);
        REQUIRE(s.t == 0);
    }
    CHECK(closest < 0.125);       // tight layouts do occur
    CHECK(leftmost.size() == 5);  // every colour can be anywhere
}

TEST_CASE("BlockStacking: observation layout", "[envs][block_stacking]") {
    BlockStacking env;
    BlockStackingState s = holding(spread_state(), purple, 0.1, 0.3);
    s.velocity_y = 0.25;
    s.velocity_z = -0.5;
    env.set_state(s);
    const VectorD o = env.observation();
    REQUIRE(o.size() == 17);
    CHECK(o(0) == 0.1);
    CHECK(o(1) == 0.3);
    CHECK(o(2) == 0.25);
    CHECK(o(3) == -0.5);
    CHECK(o(4) == BlockStacking::block_width);
    CHECK(o(5) == -1.0);
    CHECK(o(6) == 1.0);
    for (std::size_t k = 0; k < 5; ++k) {
        CHECK(o(7 + 2 * static_cast<Index>(k)) == s.block_y[k]);
        CHECK(o(8 + 2 * static_cast<Index>(k)) == s.block_z[k]);
    }
    const BlockStackingState d = BlockStacking::decode(o);
    CHECK(d == s);  // t is 0 in both
}

TEST_CASE("BlockStacking: the open gripper closing around an aligned block grasps it, then the block moves with the gripper", "[envs][block_stacking]") {
    BlockStacking env;
    BlockStackingState s = spread_state();
    const double offset = GENERATE(0.0, 0.015, -0.015);  // within the open fingers' clearance
    s.gripper_y = s.block_y[white] - offset;
    s.gripper_z = s.block_z[white] + BlockStacking::grasp_offset;
    env.set_state(s);
    env.step(act(0, 0, -1));
    CHECK(env.state().held == -1);  // 0.12 -> 0.09: not yet touching
    CHECK(env.state().opening == Approx(0.09));
    env.step(act(0, 0, -1));
    REQUIRE(env.state().held == static_cast<int>(white));
    CHECK(env.state().opening == BlockStacking::block_width);
    CHECK(env.state().block_y[white] == env.state().gripper_y);  // the fingers centred it
    // Carry: up and sideways, the block keeps its place between the fingers.
    const double dz0 = env.state().gripper_z - env.state().block_z[white];
    for (int i = 0; i < 6; ++i) {
        env.step(act(0, 1, -1));
        CHECK(env.state().gripper_z - env.state().block_z[white] == Approx(dz0).margin(1e-12));
    }
    CHECK(env.state().block_z[white] == Approx(h + 0.3));
    env.step(act(-1, 0, 0.9));  // 0.9 maps to "open": the fingers part and release it
    CHECK(env.state().held == -1);
    CHECK(env.state().block_z[white] == Approx(h));  // it fell straight down
}

TEST_CASE("BlockStacking: no grasp when misaligned or closed too early", "[envs][block_stacking]") {
    BlockStacking env;
    SECTION("sideways misalignment: the open finger lands on the block and the grasp closes on nothing") {
        BlockStackingState s = spread_state();
        s.gripper_y = s.block_y[green] + 0.05;
        env.set_state(s);
        steps(env, act(0, -1, 1), 10);
        // The left finger rests on the block's top face.
        CHECK(env.state().gripper_z == Approx(2 * h + BlockStacking::finger_length));
        steps(env, act(0, 0, -1), 5);
        CHECK(env.state().held == -1);
        CHECK(env.state().block_y[green] == spread_state().block_y[green]);
    }
    SECTION("vertical misalignment: fingers around the block but too low on it") {
        BlockStackingState s = spread_state();
        s.gripper_y = s.block_y[green];
        s.gripper_z = s.block_z[green] + BlockStacking::grasp_offset + 0.035;  // grasp point 0.035 too high
        env.set_state(s);
        steps(env, act(0, 0, -1), 4);
        CHECK(env.state().held == -1);
        CHECK(env.state().opening == Approx(BlockStacking::block_width));  // the fingers squeeze it, no more
        steps(env, act(0, 1, -1), 6);  // lifting slides the fingers off
        CHECK(env.state().held == -1);
        CHECK(env.state().block_z[green] == h);
        CHECK(env.state().opening < BlockStacking::block_width);  // and they close once clear
    }
    SECTION("closed too early: closed fingers stop on top of the block") {
        BlockStackingState s = spread_state();
        s.gripper_y = s.block_y[green];
        env.set_state(s);
        steps(env, act(0, 0, -1), 5);
        CHECK(env.state().opening == 0.0);
        steps(env, act(0, -1, -1), 10);
        CHECK(env.state().gripper_z == Approx(2 * h + BlockStacking::finger_length));
        CHECK(env.state().held == -1);
        CHECK(env.state().block_z[green] == h);
    }
}

TEST_CASE("BlockStacking: the gripper and a carried block are stopped at contact, never pushing blocks", "[envs][block_stacking]") {
    BlockStacking env;
    SECTION("lowering a carried block onto the table") {
        env.set_state(holding(spread_state(), purple, -0.36, 0.40));
        steps(env, act(0, -1, -1), 10);
        CHECK(env.state().block_z[purple] == Approx(h));
        CHECK(env.state().gripper_z == Approx(h + BlockStacking::grasp_offset));
        CHECK(env.state().velocity_z == Approx(0.0).margin(1e-12));
        CHECK(env.state().held == static_cast<int>(purple));
    }
    SECTION("carrying sideways into a block") {
        env.set_state(holding(spread_state(), purple, -0.36, 0.17));
        steps(env, act(1, 0, -1), 5);
        // The right finger's outer face (gripper y + 0.05) stops at green's left face (-0.28).
        CHECK(env.state().gripper_y == Approx(-0.28 - BlockStacking::block_width / 2 - BlockStacking::finger_thickness));
        CHECK(env.state().block_y[green] == -0.24);
        CHECK(env.state().block_z[green] == h);
    }
    SECTION("the empty gripper cannot pass through a block sideways") {
        BlockStackingState s = spread_state();
        s.gripper_z = 0.2;  // fingertips at 0.06, below the block tops
        env.set_state(s);
        steps(env, act(1, 0, 1), 5);
        CHECK(env.state().gripper_y == Approx(-0.28 - BlockStacking::max_opening / 2 - BlockStacking::finger_thickness));
        CHECK(env.state().block_y[green] == -0.24);
        CHECK(env.state().velocity_y == Approx(0.0).margin(1e-12));
    }
    SECTION("walls and ceiling bound the gripper") {
        env.set_state(spread_state());
        steps(env, act(0, 1, 1), 10);
        CHECK(env.state().gripper_z == BlockStacking::ceiling);
        steps(env, act(-1, 0, 1), 10);
        CHECK(env.state().gripper_y == Approx(-BlockStacking::table_half_width + BlockStacking::max_opening / 2 +
                                              BlockStacking::finger_thickness));
    }
}

TEST_CASE("BlockStacking: released blocks fall onto the highest support and stack", "[envs][block_stacking]") {
    BlockStacking env;
    SECTION("onto the table") {
        env.set_state(holding(spread_state(), purple, -0.36, 0.45));
        env.step(act(0, 0, 1));
        CHECK(env.state().held == -1);
        CHECK(env.state().block_z[purple] == Approx(h));
        CHECK(env.state().block_y[purple] == -0.36);
    }
    SECTION("onto a block: stacks, keeping an offset that overlaps by at least half") {
        const double off = GENERATE(0.0, 0.03, -0.039);
        env.set_state(holding(spread_state(), purple, -0.48 + off, 0.45));
        env.step(act(0, 0, 1));
        CHECK(env.state().block_z[purple] == Approx(3 * h));
        CHECK(env.state().block_y[purple] == Approx(-0.48 + off));
    }
    SECTION("onto a tower: the highest support wins") {
        BlockStackingState s = holding(spread_state(), purple, 0.0, 0.6);
        s.block_y[black] = 0.0;
        s.block_z[black] = 3 * h;  // black on white
        env.set_state(s);
        env.step(act(0, 0, 1));
        CHECK(env.state().block_z[purple] == Approx(5 * h));
        CHECK(env.state().block_z[black] == Approx(3 * h));
    }
    SECTION("bridging two blocks: the centre of mass lies between the supports") {
        BlockStackingState s = spread_state();
        s.block_y[green] = -0.36;  // blue -0.48 and green -0.36: gap 0.04 between them
        s = holding(s, purple, -0.42, 0.45);
        env.set_state(s);
        env.step(act(0, 0, 1));
        CHECK(env.state().block_z[purple] == Approx(3 * h));
        CHECK(env.state().block_y[purple] == Approx(-0.42));
    }
    SECTION("a floating block set by set_state falls at the next step") {
        BlockStackingState s = spread_state();
        s.block_z[white] = 0.3;
        env.set_state(s);
        env.step(act(0, 0, 1));
        CHECK(env.state().block_z[white] == Approx(h));
    }
}

TEST_CASE("BlockStacking: a block overlapping its support by less than half its width topples off", "[envs][block_stacking]") {
    BlockStacking env;
    const double sign = GENERATE(1.0, -1.0);
    const double off = sign * 0.041;  // overlap 0.039 < 0.04
    env.set_state(holding(spread_state(), purple, 0.0 + off, 0.45));
    env.step(act(0, 0, 1));
    const auto& s = env.state();
    CHECK(s.block_z[purple] == Approx(h));                     // on the table
    CHECK(s.block_y[purple] == Approx(sign * 2 * h));          // beside white, faces touching
    CHECK(s.block_y[white] == 0.0);
    CHECK(s.block_z[white] == h);
    CHECK(!BlockStacking::stacked_on(s, purple, white));
}

TEST_CASE("BlockStacking: a toppling block leaning on a finger waits for the finger to move", "[envs][block_stacking]") {
    BlockStacking env;
    // Released off-centre over white, the block starts to slide towards +y, where the open
    // right finger is in the way at that height.
    // Purple held resting on white, 0.045 off-centre (overlap 0.035).
    env.set_state(holding(spread_state(), purple, 0.045, 3 * h + BlockStacking::grasp_offset));
    env.step(act(0, 0, 1));  // fingers part by 0.03: the right finger is 0.015 from purple's face
    CHECK(env.state().held == -1);
    CHECK(env.state().block_z[purple] == Approx(3 * h));  // slid against the finger, still up
    CHECK(env.state().block_y[purple] > 0.045);
    steps(env, act(0, 1, 1), 4);  // the finger lifts away: the block falls off
    CHECK(env.state().block_z[purple] == Approx(h));
    CHECK(env.state().block_y[purple] == Approx(2 * h));
}

TEST_CASE("BlockStacking: blocks never interpenetrate under random actions", "[envs][block_stacking]") {
    using mpirl::envs::detail::stacking::Box;
    BlockStacking env;
    Rng rng(11);
    int grasps = 0, stacks = 0, releases = 0;
    for (int e = 0; e < 60; ++e) {
        env.set_task(static_cast<Index>(e % 20));
        env.reset(rng);
        // Three kinds of behaviour: a very noisy expert (many grasps, drops
        // and bumps near blocks), sticky random actions, i.i.d. random actions.
        BlockStackingExpertOptions eo;
        eo.noise_std = 0.3 + 0.2 * (e % 4);
        BlockStackingExpert expert(eo);
        expert.reset(env, rng);
        VectorD sticky = act(0, 0, 0);
        int prev_held = -1;
        for (Index t = 0; t < env.horizon(); ++t) {
            VectorD a(3);
            if (e % 3 == 0) {
                a = expert.act(env, rng);
                if (rng.bernoulli(0.03)) a(2) = rng.uniform(-1, 1);  // untimely grip changes
            } else if (e % 3 == 1) {
                if (rng.bernoulli(0.1)) sticky = act(rng.uniform(-1, 1), rng.uniform(-1, 0.6), rng.uniform(-1, 1));
                a = sticky;
            } else {
                a = act(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
            }
            env.step(a);
            const BlockStackingState& s = env.state();
            if (s.held >= 0 && prev_held < 0) ++grasps;
            if (s.held < 0 && prev_held >= 0) ++releases;
            prev_held = s.held;
            const auto g = BlockStacking::gripper_boxes(s);
            for (std::size_t k = 0; k < 5; ++k) {
                const Box bk = BlockStacking::block_box(s, k);
                REQUIRE(bk.z0 >= -1e-9);
                REQUIRE(bk.y0 >= -BlockStacking::table_half_width - 1e-9);
                REQUIRE(bk.y1 <= BlockStacking::table_half_width + 1e-9);
                if (bk.z0 > 1e-9 && static_cast<int>(k) != s.held) ++stacks;
                for (std::size_t j = 0; j < k; ++j) REQUIRE_FALSE(boxes_intersect(bk, BlockStacking::block_box(s, j)));
                for (const Box& b : g) REQUIRE_FALSE(boxes_intersect(bk, b));
            }
            for (const Box& b : g) {
                REQUIRE(b.z0 >= -1e-9);
                REQUIRE(std::abs(b.y0) <= BlockStacking::table_half_width + 1e-9);
                REQUIRE(std::abs(b.y1) <= BlockStacking::table_half_width + 1e-9);
            }
        }
    }
    // The run must actually exercise grasps, blocks resting on blocks and releases.
    INFO("grasps " << grasps << ", block-steps on other blocks " << stacks << ", releases " << releases);
    CHECK(grasps >= 20);
    CHECK(stacks >= 100);
    CHECK(releases >= 5);
}

TEST_CASE("BlockStacking: SPiRL's success test, clause by clause", "[envs][block_stacking]") {
    BlockStacking env;  // target task: purple on blue
    BlockStackingState s = spread_state();
    s.block_y[purple] = -0.48 + 0.01;
    s.block_z[purple] = 3 * h;
    s.gripper_y = -0.47;
    s.gripper_z = 3 * h + 0.25;
    REQUIRE(env.success(s));
    SECTION("each clause failing") {
        BlockStackingState f = s;
        f.block_y[purple] = -0.48 + 0.041;
        CHECK_FALSE(env.success(f));  // |dy| >= 0.04
        f = s;
        f.block_z[purple] = 3 * h + 0.006;
        CHECK_FALSE(env.success(f));  // |dz - 0.08| >= 0.005
        f = s;
        f.opening = 0.06;
        CHECK_FALSE(env.success(f));  // gripper not open
        f = s;
        f.gripper_z = 3 * h + 0.199;
        CHECK_FALSE(env.success(f));  // not 0.2 above the top block
        BlockStacking other;
        other.set_task(BlockStacking::task_index(BlockColor::Blue, BlockColor::Purple));
        CHECK_FALSE(other.success(s));  // the reverse stack
        other.set_task(BlockStacking::multi_tasks[0]);
        CHECK_FALSE(other.success(s));  // purple on green
    }
    SECTION("through step: success is per step, the episode goes on") {
        env.set_state(s);
        auto r = env.step(act(0, 0, 1));
        CHECK(r.success);
        CHECK(r.reward == 1.0);
        CHECK_FALSE(r.terminated);
        CHECK_FALSE(r.truncated);
        env.step(act(0, -1, 1));
        r = env.step(act(0, -1, 1));  // down to 0.15 above the block: fails the clearance
        CHECK_FALSE(r.success);
        CHECK(r.reward == 0.0);
    }
    SECTION("terminate_on_success ends the episode") {
        BlockStackingOptions o;
        o.terminate_on_success = true;
        BlockStacking t(o);
        t.set_state(s);
        const auto r = t.step(act(0, 0, 1));
        CHECK(r.success);
        CHECK(r.terminated);
        CHECK_FALSE(r.truncated);
        CHECK_THROWS_AS(t.step(act(0, 0, 1)), mpirl::StateError);
    }
}

TEST_CASE("BlockStacking: staged reward follows SPiRL's stages", "[envs][block_stacking]") {
    BlockStackingOptions o;
    o.reward = mpirl::envs::BlockStackingReward::Staged;
    BlockStacking env(o);  // purple on blue
    const auto reward_after_noop = [&](const BlockStackingState& s, double grip) {
        env.set_state(s);
        return env.step(act(0, 0, grip)).reward;
    };
    BlockStackingState s = spread_state();
    CHECK(reward_after_noop(s, 1) == 0.0);
    s.gripper_y = 0.24;
    s.gripper_z = h + 0.19;  // pre-grasp pose over purple
    CHECK(reward_after_noop(s, 1) == 0.125);
    CHECK(reward_after_noop(holding(spread_state(), purple, 0.0, 0.4), -1) == 0.25);
    CHECK(reward_after_noop(holding(spread_state(), purple, -0.48, 0.4), -1) == 0.75);
    BlockStackingState done = spread_state();
    done.block_y[purple] = -0.48;
    done.block_z[purple] = 3 * h;
    done.gripper_y = -0.48;
    done.gripper_z = 0.4;
    CHECK(reward_after_noop(done, 1) == 2.0);
}

TEST_CASE("BlockStacking: SPiRL's grip mapping with its dead band", "[envs][block_stacking]") {
    CHECK(BlockStacking::map_grip(0.9, 0) == 1);
    CHECK(BlockStacking::map_grip(-0.9, 1) == -1);
    CHECK(BlockStacking::map_grip(0.1, 1) == 0);
    CHECK(BlockStacking::map_grip(-0.3, 1) == 0);
    CHECK(BlockStacking::map_grip(0.5, -1) == -1);  // dead band keeps the previous command
    CHECK(BlockStacking::map_grip(-0.69, 1) == 1);
    CHECK(BlockStacking::map_grip(0.7, 0) == 1);
    BlockStacking env;
    env.set_state(spread_state());
    env.step(act(0, 0, 0.6));
    CHECK(env.state().opening == BlockStacking::max_opening);  // still open
    steps(env, act(0, 0, 0.0), 5);
    CHECK(env.state().grip_command == 0);
    CHECK(env.state().opening == Approx(BlockStacking::closed_opening));
    steps(env, act(0, 0, -0.4), 3);
    CHECK(env.state().opening == Approx(BlockStacking::closed_opening));  // dead band: still 0
    steps(env, act(0, 0, -1.0), 3);
    CHECK(env.state().opening == 0.0);
}

TEST_CASE("BlockStacking: kinematics, velocity and the horizon", "[envs][block_stacking]") {
    BlockStacking env;
    Rng rng(1);
    env.reset(rng);
    auto r = env.step(act(2.0, -0.5, 1));  // clipped to 1
    CHECK(env.state().gripper_y == Approx(0.05));
    CHECK(env.state().gripper_z == Approx(BlockStacking::start_z - 0.025));
    CHECK(env.state().velocity_y == Approx(0.5));
    CHECK(env.state().velocity_z == Approx(-0.25));
    CHECK(r.obs(2) == Approx(0.5));
    for (Index t = 1; t < 499; ++t) {
        r = env.step(act(0, 0, 1));
        REQUIRE_FALSE(r.truncated);
        REQUIRE_FALSE(r.terminated);
    }
    r = env.step(act(0, 0, 1));
    CHECK(r.truncated);
    CHECK_FALSE(r.terminated);
    CHECK(env.state().t == 500);
    CHECK_THROWS_AS(env.step(act(0, 0, 1)), mpirl::StateError);
}

TEST_CASE("BlockStacking: step_into matches step and reuses the observation vector", "[envs][block_stacking]") {
    BlockStacking a, b;
    Rng ra(8), rb(8), acts(9);
    a.reset(ra);
    b.reset(rb);
    VectorD obs(17);
    const double* storage = obs.data();
    for (Index t = 0; t < a.horizon(); ++t) {
        const VectorD act_t = act(acts.uniform(-1, 1), acts.uniform(-1, 1), acts.uniform(-1, 1));
        const auto ra_t = a.step(act_t);
        const auto rb_t = b.step_into(act_t, obs);
        REQUIRE(ra_t.obs == obs);
        REQUIRE(rb_t.obs.size() == 0);
        REQUIRE(ra_t.reward == rb_t.reward);
        REQUIRE(ra_t.success == rb_t.success);
        REQUIRE(ra_t.truncated == rb_t.truncated);
    }
    CHECK(obs.data() == storage);
    CHECK(b.episode_over());
    CHECK_THROWS_AS(b.step_into(act(0, 0, 0), obs), mpirl::StateError);
}

TEST_CASE("BlockStacking: bad inputs throw errors naming the problem", "[envs][block_stacking]") {
    BlockStacking env;
    CHECK_THROWS_AS(env.step(act(0, 0, 0)), mpirl::StateError);  // before reset
    Rng rng(0);
    env.reset(rng);
    CHECK_THROWS_AS(env.step(VectorD::Zero(2)), mpirl::ShapeError);
    CHECK_THROWS_AS(env.step(VectorD::Zero(4)), mpirl::ShapeError);
    CHECK_THROWS_WITH(env.step(act(0, std::numeric_limits<double>::quiet_NaN(), 0)), Catch::Contains("NaN"));
    CHECK_THROWS_AS(env.step(act(std::numeric_limits<double>::infinity(), 0, 0)), mpirl::NumericError);
    BlockStackingOptions bad;
    bad.horizon = 0;
    CHECK_THROWS_AS(BlockStacking(bad), mpirl::InvalidArgument);
    bad = {};
    bad.max_step = -1;
    CHECK_THROWS_WITH(BlockStacking(bad), Catch::Contains("max_step"));
    CHECK_THROWS_AS(BlockStacking({}, 20), mpirl::InvalidArgument);
    CHECK_THROWS_AS(BlockStacking::decode(VectorD::Zero(16)), mpirl::ShapeError);

    BlockStackingState s = spread_state();
    s.block_y[green] = s.block_y[blue] + 0.05;
    CHECK_THROWS_WITH(env.set_state(s), Catch::Contains("interpenetrates"));
    s = spread_state();
    s.gripper_z = 0.1;  // fingertips below the table
    CHECK_THROWS_WITH(env.set_state(s), Catch::Contains("workspace"));
    s = holding(spread_state(), purple, 0.0, 0.4);
    s.block_y[purple] = 0.01;
    CHECK_THROWS_WITH(env.set_state(s), Catch::Contains("centred"));
    s = spread_state();
    s.gripper_y = std::numeric_limits<double>::quiet_NaN();
    CHECK_THROWS_WITH(env.set_state(s), Catch::Contains("gripper_y"));
    s = spread_state();
    s.t = 500;
    CHECK_THROWS_AS(env.set_state(s), mpirl::InvalidArgument);
}

TEST_CASE("BlockStacking: same seed gives the same trajectory (hashed), a different seed another", "[envs][block_stacking]") {
    const auto run = [](std::uint64_t seed) {
        BlockStacking env;
        BlockStackingExpertOptions eo;
        eo.noise_std = 0.3;
        BlockStackingExpert expert(eo);
        Rng rng(seed);
        std::uint64_t hsh = 0xcbf29ce484222325ULL;
        for (int e = 0; e < 3; ++e) {
            env.set_task(static_cast<Index>(e * 7));
            VectorD obs = env.reset(rng);
            expert.reset(env, rng);
            hsh = fnv(hsh, obs.data(), sizeof(double) * static_cast<std::size_t>(obs.size()));
            for (Index t = 0; t < env.horizon(); ++t) {
                const VectorD a = expert.act(env, rng);
                const auto r = env.step(a);
                hsh = fnv(hsh, a.data(), sizeof(double) * 3);
                hsh = fnv(hsh, r.obs.data(), sizeof(double) * static_cast<std::size_t>(r.obs.size()));
                hsh = fnv(hsh, &r.reward, sizeof(double));
            }
        }
        return hsh;
    };
    CHECK(run(5) == run(5));
    CHECK(run(5) != run(6));
}

TEST_CASE("BlockStacking: save and load restore the episode exactly", "[envs][block_stacking]") {
    BlockStacking env;
    env.set_task(BlockStacking::multi_tasks[1]);
    BlockStackingExpert expert;
    Rng rng(21);
    env.reset(rng);
    expert.reset(env, rng);
    for (int t = 0; t < 20; ++t) env.step(expert.act(env, rng));
    // A name no concurrent run of this test shares.
    const auto path = std::filesystem::temp_directory_path() /
                      ("mpirl_block_stacking_" +
                       std::to_string(std::chrono::steady_clock::now().time_since_epoch().count()) + ".bin");
    mpirl::ArchiveWriter w;
    env.save(w, "env");
    w.save(path, "MPIRLENV", 1);
    BlockStacking copy;
    mpirl::ArchiveReader r(path, "MPIRLENV", 1, 1);
    copy.load(r, "env");
    std::filesystem::remove(path);
    CHECK(copy.state() == env.state());
    CHECK(copy.task() == env.task());
    const VectorD a = act(0.3, 0.7, -1);
    CHECK(copy.step(a).obs == env.step(a).obs);

    // A checkpoint taken when the episode is over restores an ended episode.
    while (!env.episode_over()) env.step(a);
    mpirl::ArchiveWriter w2;
    env.save(w2, "env");
    w2.save(path, "MPIRLENV", 1);
    mpirl::ArchiveReader r2(path, "MPIRLENV", 1, 1);
    copy.load(r2, "env");
    std::filesystem::remove(path);
    CHECK(copy.episode_over());
    CHECK(copy.state() == env.state());
}

TEST_CASE("BlockStacking: render draws the table, blocks in their colours and the gripper", "[envs][block_stacking]") {
    BlockStackingState s = holding(spread_state(), purple, 0.1, 0.4);
    const mpirl::Image img = BlockStacking::render(s, 520);
    CHECK(img.width() == 520);
    const double scale = 520 / 1.3;
    const auto at = [&](double y, double z) {
        return img.pixel(static_cast<int>((y + 0.65) * scale), static_cast<int>((0.78 - z) * scale));
    };
    CHECK(at(s.block_y[blue], h) == BlockStacking::block_rgb(BlockColor::Blue));
    CHECK(at(s.block_y[black], h) == BlockStacking::block_rgb(BlockColor::Black));
    CHECK(at(s.block_y[purple], s.block_z[purple]) == BlockStacking::block_rgb(BlockColor::Purple));
    CHECK(at(0.1, 0.41) == mpirl::Rgb{95, 100, 110});  // palm
    CHECK(at(0.3, -0.03) == mpirl::Rgb{150, 112, 80});  // table
    const auto png = mpirl::encode_png(img);
    CHECK(png.size() > 100);
    CHECK_THROWS_AS(BlockStacking::render(s, 10), mpirl::InvalidArgument);
}
