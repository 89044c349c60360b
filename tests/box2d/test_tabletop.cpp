// The Box2D tabletop suite: success tests of every task, scripted experts
// under all factors of variation, factor sampling, determinism, observation
// layout, contact physics (distractors, springs, the rim, the mass, size and
// friction factors), the value-set preset and bad input.
#include <catch2/catch.hpp>

#include <mpirl/envs/box2d/tabletop.hpp>
#include <mpirl/envs/box2d/tabletop_expert.hpp>
#include <mpirl/envs/box2d/tabletop_render.hpp>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <set>
#include <string>
#include <utility>
#include <vector>

using namespace mpirl;
using namespace mpirl::envs;
namespace tt = mpirl::envs::detail::tabletop;

static_assert(Environment<TabletopEnv>);
static_assert(MultiTaskEnvironment<TabletopEnv>);

namespace {

Vector<double> action(double dx, double dy, double grip) {
    Vector<double> a(3);
    a << dx, dy, grip;
    return a;
}

TabletopOptions all_factors() {
    TabletopOptions o;
    o.factors = FactorConfig::all();
    return o;
}

// ---- putting a scene into a chosen state (for the success tests) ----

void set_slider_fraction(tt::Scene& sc, double f) {
    b2Body* b = sc.slider->GetBodyB();
    const b2Vec2 axis = sc.slider->GetBodyA()->GetWorldVector(sc.slider->GetLocalAxisA());
    const b2Vec2 rest = b->GetPosition() - sc.slider->GetJointTranslation() * axis;
    b->SetTransform(rest + static_cast<float>(f) * sc.travel * axis, b->GetAngle());
}

void set_joint_angle(b2RevoluteJoint* j, double angle) {
    b2Body* b = j->GetBodyB();
    const b2Vec2 c = j->GetAnchorA();
    const float delta = static_cast<float>(angle) - j->GetJointAngle();
    const b2Rot r(delta);
    b->SetTransform(c + b2Mul(r, b->GetPosition() - c), b->GetAngle() + delta);
}

void move_body(b2Body* b, b2Vec2 p) {
    b->SetTransform(p, b->GetAngle());
    b->SetLinearVelocity(b2Vec2(0, 0));
}

/// Puts the task's scene in a state that meets its success condition
/// (`succeed`) or just misses it, without stepping.
void place(TabletopEnv& env, bool succeed) {
    tt::Scene& sc = env.mutable_scene();
    const b2Vec2 off = succeed ? tt::U(0.03, 0.0) : tt::U(0.065, 0.0);
    switch (sc.task) {
        case tt::TaskId::Reach: move_body(sc.effector, sc.goal + off); return;
        case tt::TaskId::Push:
        case tt::TaskId::PickPlace:
        case tt::TaskId::PlateSlide:
        case tt::TaskId::PlateSlideBack:
        case tt::TaskId::PlateSlideSide:
        case tt::TaskId::SweepInto: move_body(sc.object, sc.goal + (succeed ? tt::U(0.02, 0.0) : off)); return;
        case tt::TaskId::ButtonPress:
        case tt::TaskId::ButtonPressWall:
        case tt::TaskId::DrawerOpen:
        case tt::TaskId::WindowOpen:
        case tt::TaskId::HandlePress:
        case tt::TaskId::HandlePressSide: set_slider_fraction(sc, succeed ? 0.85 : 0.7); return;
        case tt::TaskId::DrawerClose:
        case tt::TaskId::WindowClose:
        case tt::TaskId::HandlePull: set_slider_fraction(sc, succeed ? 0.05 : 0.2); return;
        case tt::TaskId::DoorClose: set_joint_angle(sc.hinge, -(succeed ? 0.05 : 0.2) * sc.range); return;
        case tt::TaskId::FaucetClose: set_joint_angle(sc.hinge, (succeed ? 0.05 : 0.2) * sc.range); return;
        case tt::TaskId::DoorOpen: set_joint_angle(sc.hinge, -(tt::kDoorOpenAngle + (succeed ? 0.05 : -0.1))); return;
        case tt::TaskId::DoorLock: set_joint_angle(sc.latch, -(succeed ? 0.85 : 0.7) * tt::kPi / 2); return;
        case tt::TaskId::DoorUnlock: set_joint_angle(sc.latch, -(succeed ? 0.05 : 0.2) * tt::kPi / 2); return;
        case tt::TaskId::LeverPull:
        case tt::TaskId::FaucetOpen:
        case tt::TaskId::DialTurn: set_joint_angle(sc.hinge, (succeed ? 0.85 : 0.7) * sc.range); return;
    }
}

struct Rollout {
    int successes = 0;
    std::uint64_t hash = 0xcbf29ce484222325ULL;
};

/// Runs the expert for `episodes` full episodes; hashes states and observations.
Rollout run_expert(TabletopEnv& env, std::uint64_t seed, int episodes) {
    Rollout r;
    TabletopExpert expert;
    Rng rng(seed);
    auto mix = [&r](std::uint64_t x) { r.hash = (r.hash ^ x) * 0x100000001b3ULL; };
    for (int ep = 0; ep < episodes; ++ep) {
        Vector<double> obs = env.reset(rng);
        bool done = false;
        while (!done) {
            const StepResult<double> s = env.step(expert.act(env));
            done = s.terminated || s.truncated;
            mix(env.state_hash());
            for (Index i = 0; i < s.obs.size(); ++i) {
                std::uint64_t bits;
                const double v = s.obs(i);
                std::memcpy(&bits, &v, sizeof bits);
                mix(bits);
            }
        }
        if (env.episode_success()) ++r.successes;
    }
    return r;
}

}  // namespace

TEST_CASE("Tabletop: the suite has the paper's target and pool tasks", "[box2d][tabletop]") {
    const std::vector<std::string> names = TabletopEnv::all_task_names();
    REQUIRE(names.size() >= 16);
    const std::set<std::string> have(names.begin(), names.end());
    for (const char* t : {"plate-slide-back", "door-lock", "door-unlock", "door-open", "drawer-open", "lever-pull",
                          "button-press-wall", "reach", "push", "pick-place", "dial-turn", "drawer-close",
                          "button-press", "window-open", "sweep-into", "faucet-open", "plate-slide",
                          "window-close", "handle-press", "door-close", "faucet-close", "handle-press-side",
                          "handle-pull", "plate-slide-side"}) {
        INFO(t);
        REQUIRE(have.count(t) == 1);
    }
    TabletopEnv env;
    REQUIRE(env.num_tasks() == static_cast<Index>(names.size()));
    REQUIRE(env.obs_dim() == 24);
    REQUIRE(env.act_dim() == 3);
}

TEST_CASE("Tabletop: each task's success test accepts a succeeding state and rejects a near miss",
          "[box2d][tabletop]") {
    for (const auto& name : TabletopEnv::all_task_names()) {
        if (name == "sweep-into") continue;  // its success needs a step: tested below
        INFO(name);
        TabletopEnv env(name, all_factors());
        Rng rng(7);
        env.reset(rng);
        REQUIRE_FALSE(env.success());  // no task starts solved
        place(env, true);
        REQUIRE(env.success());
        REQUIRE(env.progress() == Approx(1.0));
        place(env, false);
        REQUIRE_FALSE(env.success());
        REQUIRE(env.progress() < 1.0);
    }
}

TEST_CASE("Tabletop: sweep-into counts the puck once it falls into the hole", "[box2d][tabletop]") {
    TabletopEnv env("sweep-into");
    Rng rng(3);
    env.reset(rng);
    tt::Scene& sc = env.mutable_scene();
    move_body(sc.object, sc.goal + tt::U(0.06, 0.0));
    REQUIRE_FALSE(env.step(action(0, 0, -1)).success);
    move_body(sc.object, sc.goal + tt::U(0.02, 0.0));
    REQUIRE(env.step(action(0, 0, -1)).success);
    REQUIRE(sc.captured);
    // once in, it stays in whatever the effector does
    for (int k = 0; k < 20; ++k) REQUIRE(env.step(action(1, 1, -1)).success);
}

TEST_CASE("Tabletop: every scripted expert succeeds in 10 of 10 episodes with all factors on",
          "[box2d][tabletop]") {
    for (const auto& name : TabletopEnv::all_task_names()) {
        INFO(name);
        TabletopEnv env(name, all_factors());
        CHECK(run_expert(env, 2000, 10).successes == 10);
    }
}

TEST_CASE("Tabletop: every scripted expert succeeds in >= 95% of 50 episodes with all factors on",
          "[box2d][tabletop][slow]") {
    for (Split split : {Split::Train, Split::Eval}) {
        for (const auto& name : TabletopEnv::all_task_names()) {
            INFO(name << (split == Split::Train ? " (train)" : " (eval)"));
            TabletopOptions o = all_factors();
            o.split = split;
            TabletopEnv env(name, o);
            const Rollout r = run_expert(env, 1000 + static_cast<std::uint64_t>(split == Split::Eval), 50);
            CHECK(r.successes >= 48);
        }
    }
}

TEST_CASE("Tabletop: experts keep the task solved after success", "[box2d][tabletop]") {
    for (const auto& name : TabletopEnv::all_task_names()) {
        INFO(name);
        TabletopEnv env(name, all_factors());
        TabletopExpert expert;
        Rng rng(11);
        env.reset(rng);
        int steps = 0;
        StepResult<double> s;
        do {
            s = env.step(expert.act(env));
            ++steps;
        } while (!s.truncated);
        REQUIRE(steps == 500);  // no termination on success by default
        REQUIRE(env.episode_success());
        REQUIRE(env.success());  // still solved at the horizon
    }
}

TEST_CASE("Tabletop: terminate_on_success ends the episode at the first success", "[box2d][tabletop]") {
    TabletopOptions o;
    o.terminate_on_success = true;
    TabletopEnv env("reach", o);
    TabletopExpert expert;
    Rng rng(5);
    env.reset(rng);
    StepResult<double> s;
    do s = env.step(expert.act(env));
    while (!s.terminated && !s.truncated);
    REQUIRE(s.terminated);
    REQUIRE(s.success);
    REQUIRE(env.elapsed_steps() < 100);
    REQUIRE_THROWS_AS(env.step(action(0, 0, 0)), StateError);
}

TEST_CASE("Tabletop: replays of one seed are bit-identical, other seeds differ", "[box2d][tabletop]") {
    for (const char* name : {"pick-place", "door-unlock", "plate-slide"}) {
        INFO(name);
        TabletopOptions o = all_factors();
        o.horizon = 150;
        TabletopEnv a(name, o), b(name, o);
        const Rollout ra = run_expert(a, 99, 3);
        const Rollout rb = run_expert(b, 99, 3);
        REQUIRE(ra.hash == rb.hash);
        TabletopEnv c(name, o);
        REQUIRE(run_expert(c, 100, 3).hash != ra.hash);
    }
}

TEST_CASE("Tabletop: the observation follows the documented layout", "[box2d][tabletop]") {
    TabletopEnv env("reach", all_factors());
    Rng rng(21);
    const Vector<double> o0 = env.reset(rng);
    REQUIRE(o0.size() == 24);
    REQUIRE(o0.segment(11, 11) == o0.segment(0, 11));  // previous frame = reset frame
    REQUIRE(o0(22) == 0.0);
    REQUIRE(o0(23) == 0.0);
    REQUIRE(o0.segment(7, 4).isZero());  // reach has no second object
    const tt::Scene& sc = env.scene();
    REQUIRE(o0(0) == Approx(tt::M(sc.effector->GetPosition().x)));
    REQUIRE(o0(3) == Approx(tt::M(sc.goal.x)));
    REQUIRE(o0(5) * o0(5) + o0(6) * o0(6) == Approx(1.0));
    const StepResult<double> s1 = env.step(action(1, 0, 1));
    REQUIRE(s1.obs.segment(11, 11) == o0.segment(0, 11));
    REQUIRE(s1.obs(0) > o0(0));
    REQUIRE(s1.obs(2) == Approx(0.5));  // the grip closes over two steps
    const StepResult<double> s2 = env.step(action(0, 0, 1));
    REQUIRE(s2.obs.segment(11, 11) == s1.obs.segment(0, 11));
    REQUIRE(s2.obs(2) == Approx(1.0));

    TabletopEnv push("push");
    const Vector<double> p0 = push.reset(rng);
    REQUIRE(p0(3) == Approx(tt::M(push.scene().object->GetPosition().x)));
    REQUIRE(p0(7) == Approx(tt::M(push.scene().goal.x)));  // the goal marker fills slot 2
    Vector<double> into;
    const StepResult<double> r = push.step_into(action(0.5, 0.5, -1), into);
    REQUIRE(r.obs.size() == 0);
    REQUIRE(into.size() == 24);
    REQUIRE(into == push.observation());
}

TEST_CASE("Tabletop: an action of 1 moves the effector by max_step and the table bounds it", "[box2d][tabletop]") {
    TabletopEnv env("reach");
    Rng rng(1);
    const Vector<double> o = env.reset(rng);
    const Vector<double> n = env.step(action(1, 0, -1)).obs;
    REQUIRE(n(0) - o(0) == Approx(0.02).margin(0.002));
    REQUIRE(n(1) == Approx(o(1)).margin(1e-4));
    const Vector<double> big = env.step(action(5, 0, -1)).obs;  // clipped to 1
    REQUIRE(big(0) - n(0) == Approx(0.02).margin(0.002));
    for (int k = 0; k < 60; ++k) env.step(action(-1, -1, -1));
    const Vector<double> corner = env.observation();
    REQUIRE(corner(0) >= -0.5 + tt::kEffRadius - 1e-3);
    REQUIRE(corner(1) >= -0.4 + tt::kEffRadius - 1e-3);
}

TEST_CASE("Tabletop: walls stop the effector and a held object passes over low walls", "[box2d][tabletop]") {
    SECTION("the wall of button-press-wall blocks the way to the button") {
        TabletopEnv env("button-press-wall", [] {
            TabletopOptions o;
            o.factors = FactorConfig::none();
            return o;
        }());
        Rng rng(2);
        env.reset(rng);
        tt::Scene& sc = env.mutable_scene();
        move_body(sc.effector, sc.fx.point(0.0, -0.2));
        for (int k = 0; k < 40; ++k) env.step(action(0, 1, -1));
        const double wall_front = -tt::geom::button_hy - tt::geom::wall_gap - 2 * tt::geom::wall_half_thick;
        const double y_local = tt::M(sc.effector->GetPosition().y - sc.fx.o.y);
        REQUIRE(y_local < wall_front - tt::kEffRadius + 0.005);
        REQUIRE_FALSE(env.success());
    }
    SECTION("pick-place: pushed, the puck stops at the bin; held, it goes in") {
        TabletopOptions o;
        o.factors = FactorConfig::none();
        TabletopEnv env("pick-place", o);
        Rng rng(2);
        env.reset(rng);
        tt::Scene& sc = env.mutable_scene();
        const b2Vec2 west = sc.goal - tt::U(tt::geom::bin_half + 0.08, 0.0);  // outside the bin's west wall
        move_body(sc.object, west);
        move_body(sc.effector, west - tt::U(tt::geom::puck_r + tt::kEffRadius + 0.005, 0.0));
        for (int k = 0; k < 30; ++k) env.step(action(1, 0, -1));  // push it east, into the wall
        REQUIRE(tt::M(sc.object->GetPosition().x - sc.goal.x) < -tt::geom::bin_half - tt::geom::puck_r + 0.01);
        REQUIRE_FALSE(env.success());
        // grasp it from its east side and carry it over the wall (a pinned
        // object trails behind the effector)
        move_body(sc.object, west);
        move_body(sc.effector, west + tt::U(tt::geom::puck_r + tt::kEffRadius + 0.003, 0.0));
        env.step(action(0, 0, 1));
        env.step(action(0, 0, 1));
        REQUIRE(env.holding());
        for (int k = 0; k < 7; ++k) env.step(action(1, 0, 1));
        REQUIRE(env.success());
    }
    SECTION("the grip holds only a body within grasp range") {
        TabletopOptions o;
        o.factors = FactorConfig::none();
        TabletopEnv env("push", o);
        Rng rng(2);
        env.reset(rng);
        tt::Scene& sc = env.mutable_scene();
        const b2Vec2 p = sc.object->GetPosition();
        move_body(sc.effector, p - tt::U(tt::geom::puck_r + tt::kEffRadius + 0.03, 0.0));
        env.step(action(0, 0, 1));
        env.step(action(0, 0, 1));
        REQUIRE_FALSE(env.holding());
        env.step(action(0, 0, -1));
        env.step(action(0, 0, -1));
        move_body(sc.effector, p - tt::U(tt::geom::puck_r + tt::kEffRadius + 0.005, 0.0));
        env.step(action(0, 0, 1));
        env.step(action(0, 0, 1));
        REQUIRE(env.holding());
        for (int k = 0; k < 5; ++k) env.step(action(-1, 0, 1));  // away from the puck: it trails behind
        REQUIRE(tt::M(sc.object->GetPosition().x - p.x) < -0.08);
        REQUIRE(std::abs(tt::M(sc.object->GetPosition().y - p.y)) < 0.01);
        env.step(action(0, 0, -1));
        REQUIRE_FALSE(env.holding());
    }
}

TEST_CASE("Tabletop: factor values stay within each split's ranges and the splits differ", "[box2d][tabletop]") {
    FactorConfig f = FactorConfig::all();
    f.object_pose.train = {{{-0.05, 0.0}, {0.0, 0.04}, {-0.2, 0.0}}};
    f.object_pose.eval = {{{0.0, 0.05}, {-0.04, 0.0}, {0.0, 0.2}}};
    f.table_position.train = {{{-0.05, 0.05}, {0.0, 0.05}}};
    f.table_position.eval = {{{-0.08, 0.08}, {-0.05, 0.0}}};
    f.object_size.train = {{{0.8, 1.0}}};
    f.object_size.eval = {{{1.0, 1.2}}};
    f.mass.train = {{{0.5, 1.0}}};
    f.mass.eval = {{{1.0, 2.0}}};
    f.friction.train = {{{0.5, 1.0}}};
    f.friction.eval = {{{1.0, 2.0}}};
    f.distractors.train = {1, 2, 0.02, 0.03, {true, false, false}};
    f.distractors.eval = {3, 3, 0.03, 0.04, {false, true, true}};
    f.goal_position.train = {{{-0.08, 0.0}, {0.0, 0.05}}};
    f.goal_position.eval = {{{0.0, 0.08}, {-0.05, 0.0}}};
    f.arm_start.train = {{{-0.12, 0.0}, {-0.05, 0.0}}};
    f.arm_start.eval = {{{0.0, 0.12}, {0.0, 0.05}}};
    auto in = [](double v, const Interval& r) { return v >= r.lo && v <= r.hi; };
    const tt::TaskSpec& spec = tt::task_spec(tt::TaskId::Push);
    for (Split split : {Split::Train, Split::Eval}) {
        TabletopOptions o;
        o.factors = f;
        o.split = split;
        TabletopEnv env("push", o);
        Rng rng(31);
        const bool train = split == Split::Train;
        const auto& op = train ? f.object_pose.train : f.object_pose.eval;
        const auto& tp = train ? f.table_position.train : f.table_position.eval;
        const auto& dr = train ? f.distractors.train : f.distractors.eval;
        const auto& gp = train ? f.goal_position.train : f.goal_position.eval;
        const auto& ap = train ? f.arm_start.train : f.arm_start.eval;
        for (int k = 0; k < 60; ++k) {
            const Vector<double> obs = env.reset(rng);
            const FactorValues& v = env.factor_values();
            REQUIRE(in(v.goal_dx, gp[0]));
            REQUIRE(in(v.goal_dy, gp[1]));
            REQUIRE(in(v.arm_dx, ap[0]));
            REQUIRE(in(v.arm_dy, ap[1]));
            REQUIRE(in(v.object_dx, op[0]));
            REQUIRE(in(v.object_dy, op[1]));
            REQUIRE(in(v.object_dtheta, op[2]));
            REQUIRE(in(v.table_dx, tp[0]));
            REQUIRE(in(v.table_dy, tp[1]));
            REQUIRE(in(v.size_scale, (train ? f.object_size.train : f.object_size.eval)[0]));
            REQUIRE(in(v.mass_scale, (train ? f.mass.train : f.mass.eval)[0]));
            REQUIRE(in(v.friction_scale, (train ? f.friction.train : f.friction.eval)[0]));
            const tt::Scene& sc = env.scene();
            const auto n = static_cast<int>(sc.distractors.size());
            REQUIRE(n >= dr.min_count);
            REQUIRE(n <= dr.max_count);
            for (std::size_t j = 0; j < sc.distractors.size(); ++j) {
                const DistractorSpec& d = sc.distractor_specs[j];
                REQUIRE(d.size >= dr.min_size);
                REQUIRE(d.size <= dr.max_size);
                const bool allowed = (d.shape == DistractorSpec::Shape::Box && dr.shapes.box) ||
                                     (d.shape == DistractorSpec::Shape::Circle && dr.shapes.circle) ||
                                     (d.shape == DistractorSpec::Shape::Polygon && dr.shapes.polygon);
                REQUIRE(allowed);
                REQUIRE(std::abs(d.x) <= 0.5 - d.size);
                REQUIRE(std::abs(d.y) <= 0.4 - d.size);
                // clear of every other body at reset
                for (const b2Body* b = sc.world->GetBodyList(); b != nullptr; b = b->GetNext())
                    if (b != sc.distractors[j]) REQUIRE_FALSE(tt::World::colliding_overlap(sc.distractors[j], b));
            }
            // the effector starts within its bounds, the table moved everything
            REQUIRE(tt::M(sc.table_center.x) == Approx(v.table_dx));
            REQUIRE(sc.lo.x <= sc.eff_start.x);
            REQUIRE(sc.eff_start.x <= sc.hi.x);
            // the effector starts at its nominal start shifted by the arm
            // factor, and the goal (marker, slot 2) sits at its nominal place
            // shifted by the goal factor (both on the shifted table)
            const double tx = tt::M(sc.table_center.x), ty = tt::M(sc.table_center.y);
            REQUIRE(obs(0) - tx == Approx(v.arm_dx).margin(1e-5));
            REQUIRE(obs(1) - ty == Approx(tt::kEffStartY + v.arm_dy).margin(1e-5));
            REQUIRE(tt::M(sc.effector->GetPosition().x) == Approx(obs(0)));
            REQUIRE(tt::M(sc.goal.x) - tx == Approx(spec.gx + v.goal_dx).margin(1e-5));
            REQUIRE(tt::M(sc.goal.y) - ty == Approx(spec.gy + v.goal_dy).margin(1e-5));
            REQUIRE(obs(7) == Approx(tt::M(sc.goal.x)).margin(1e-6));
            REQUIRE(obs(8) == Approx(tt::M(sc.goal.y)).margin(1e-6));
        }
    }
}

TEST_CASE("Tabletop: finite value sets per split are disjoint and schedules resample as asked", "[box2d][tabletop]") {
    FactorConfig f = FactorConfig::all();
    f.object_pose.values = 4;
    f.distractors.values = 3;
    std::set<double> seen[2];
    std::set<std::uint64_t> layouts[2];
    for (int s = 0; s < 2; ++s) {
        TabletopOptions o;
        o.factors = f;
        o.split = s == 0 ? Split::Train : Split::Eval;
        TabletopEnv env("reach", o);
        Rng rng(8);
        for (int k = 0; k < 80; ++k) {
            env.reset(rng);
            seen[s].insert(env.factor_values().object_dx);
            layouts[s].insert(env.factor_values().distractor_seed);
        }
    }
    REQUIRE(seen[0].size() == 4);
    REQUIRE(seen[1].size() == 4);
    REQUIRE(layouts[0].size() == 3);
    REQUIRE(layouts[1].size() == 3);
    for (double v : seen[0]) REQUIRE(seen[1].count(v) == 0);
    for (auto v : layouts[0]) REQUIRE(layouts[1].count(v) == 0);

    FactorConfig g = FactorConfig::none();
    g.arm_start.enabled = true;
    g.arm_start.resample = Resample::every_k(3);
    g.mass.enabled = true;
    g.mass.resample = Resample::fixed();
    TabletopOptions o;
    o.factors = g;
    TabletopEnv env("reach", o);
    Rng rng(4);
    std::vector<double> arm, mass;
    for (int k = 0; k < 9; ++k) {
        env.reset(rng);
        arm.push_back(env.factor_values().arm_dx);
        mass.push_back(env.factor_values().mass_scale);
    }
    for (int k = 0; k < 9; ++k) {
        REQUIRE(mass[static_cast<std::size_t>(k)] == mass[0]);
        const std::size_t block = static_cast<std::size_t>(k / 3 * 3);
        REQUIRE(arm[static_cast<std::size_t>(k)] == arm[block]);
    }
    REQUIRE(arm[0] != arm[3]);
    REQUIRE(arm[3] != arm[6]);
    // disabled factors keep their nominal values
    REQUIRE(env.factor_values().object_dx == 0.0);
    REQUIRE(env.factor_values().size_scale == 1.0);
}

TEST_CASE("Tabletop: set_task switches the scene at the next reset", "[box2d][tabletop]") {
    TabletopOptions o;
    o.tasks = {"door-open", "reach", "drawer-close"};
    TabletopEnv env(o);
    REQUIRE(env.num_tasks() == 3);
    REQUIRE(env.task_name(2) == "drawer-close");
    Rng rng(0);
    env.reset(rng);
    REQUIRE(env.scene().task == tt::TaskId::DoorOpen);
    env.set_task(1);
    REQUIRE(env.task() == 1);
    REQUIRE(env.scene().task == tt::TaskId::DoorOpen);
    env.reset(rng);
    REQUIRE(env.scene().task == tt::TaskId::Reach);
    env.set_task("drawer-close");
    REQUIRE(env.task() == 2);
    REQUIRE_THROWS_AS(env.set_task("push"), InvalidArgument);
    REQUIRE_THROWS_AS(env.set_task(3), InvalidArgument);
}

TEST_CASE("Tabletop: bad input is reported", "[box2d][tabletop]") {
    TabletopEnv env("push");
    REQUIRE_THROWS_AS(env.step(action(0, 0, 0)), StateError);  // before reset
    Rng rng(0);
    env.reset(rng);
    REQUIRE_THROWS_AS(env.step(Vector<double>::Zero(2)), ShapeError);
    REQUIRE_THROWS_AS(env.step(Vector<double>::Zero(4)), ShapeError);
    REQUIRE_THROWS_WITH(env.step(Vector<double>::Zero(2)), Catch::Contains("3 entries"));
    REQUIRE_THROWS_AS(env.step(action(std::numeric_limits<double>::quiet_NaN(), 0, 0)), NumericError);
    REQUIRE_THROWS_AS(env.step(action(0, std::numeric_limits<double>::infinity(), 0)), NumericError);

    REQUIRE_THROWS_AS(TabletopEnv("pusch"), InvalidArgument);
    REQUIRE_THROWS_WITH(TabletopEnv("pusch"), Catch::Contains("valid names") && Catch::Contains("door-unlock"));

    TabletopOptions bad;
    bad.factors.object_pose.train[0] = {0.1, -0.1};
    REQUIRE_THROWS_WITH(TabletopEnv("push", bad), Catch::Contains("object_pose.train[0]"));
    bad = {};
    bad.factors.object_size.eval[0] = {0.1, 0.2};
    REQUIRE_THROWS_AS(TabletopEnv("push", bad), InvalidArgument);
    bad = {};
    bad.factors.distractors.train.min_count = 3;
    bad.factors.distractors.train.max_count = 2;
    REQUIRE_THROWS_AS(TabletopEnv("push", bad), InvalidArgument);
    bad = {};
    bad.factors.distractors.eval.shapes = {false, false, false};
    REQUIRE_THROWS_AS(TabletopEnv("push", bad), InvalidArgument);
    bad = {};
    bad.factors.mass.resample = Resample::every_k(0);
    REQUIRE_THROWS_AS(TabletopEnv("push", bad), InvalidArgument);
    bad = {};
    bad.horizon = 0;
    REQUIRE_THROWS_AS(TabletopEnv("push", bad), InvalidArgument);
    bad = {};
    bad.max_step = -0.01;
    REQUIRE_THROWS_AS(TabletopEnv("push", bad), InvalidArgument);

    // valid ranges that cannot be placed: InvalidArgument at reset, not a hang
    TabletopOptions crowded;
    crowded.factors.distractors.enabled = true;
    crowded.factors.distractors.train = {8, 8, 0.1, 0.1, {}};
    crowded.factors.distractors.max_tries = 50;
    TabletopEnv full("drawer-open", crowded);
    REQUIRE_THROWS_WITH(full.reset(rng), Catch::Contains("could not place distractor"));
}

TEST_CASE("Tabletop: options that overflow or flush to zero as a float are rejected", "[box2d][tabletop]") {
    // 1e39 is a finite double but inf as a float: it used to pass and the
    // environment then returned NaN observations without an error.
    auto rejects = [](TabletopOptions o, const std::string& field) {
        INFO(field);
        REQUIRE_THROWS_MATCHES(TabletopEnv("push", o), InvalidArgument,
                               Catch::Matchers::Predicate<InvalidArgument>([&](const InvalidArgument& e) {
                                   return std::string(e.what()).find(field) != std::string::npos &&
                                          std::string(e.what()).find("as a float") != std::string::npos;
                               }, "names the option and the float range"));
    };
    for (const double v : {1e39, 7e38, 1e-300, -1e39}) {
        TabletopOptions o;
        o.step_seconds = v;
        rejects(o, "step_seconds");
        o = {};
        o.grip_rate = v;
        rejects(o, "grip_rate");
        o = {};
        o.grasp_range = v;
        rejects(o, "grasp_range");
    }
    TabletopOptions o;
    o.step_seconds = 1e-37;  // a normal float, but not once split into substeps
    o.substeps = 1000;
    rejects(o, "step_seconds / substeps");
    o = {};
    o.substeps = 1'000'000;
    REQUIRE_THROWS_WITH(TabletopEnv("push", o), Catch::Contains("substeps must be <= 1000"));
    o = {};
    o.factors.mass.values = std::size_t{1} << 40;
    REQUIRE_THROWS_WITH(TabletopEnv("push", o), Catch::Contains("mass.values must be <="));
    // Still fine: a long step as a float.
    o = {};
    o.step_seconds = 0.5;
    TabletopEnv ok("push", o);
    Rng rng(1);
    ok.reset(rng);
    REQUIRE(ok.step(action(1, 1, 0)).obs.allFinite());
}

TEST_CASE("Tabletop: renders every task to PNG", "[box2d][tabletop]") {
    const std::filesystem::path dir = std::filesystem::temp_directory_path() / "mpirl_tabletop_render_test";
    std::filesystem::create_directories(dir);
    for (const auto& name : TabletopEnv::all_task_names()) {
        INFO(name);
        TabletopOptions o = all_factors();
        TabletopEnv env(name, o);
        Rng rng(2);
        env.reset(rng);
        const Image img = render_tabletop(env, {.pixels_per_metre = 200});
        REQUIRE(img.width() == 216);
        REQUIRE(img.height() == 176);
        // the effector's colour is on the picture at its position
        const tt::Scene& sc = env.scene();
        const double px = (tt::M(sc.effector->GetPosition().x - sc.table_center.x) + 0.54) * 200;
        const double py = (0.44 - tt::M(sc.effector->GetPosition().y - sc.table_center.y)) * 200;
        REQUIRE(img.pixel(static_cast<int>(px), static_cast<int>(py)) == Rgb{230, 120, 120});
        const auto path = dir / (name + ".png");
        write_tabletop_png(path, env, {.pixels_per_metre = 200});
        REQUIRE(std::filesystem::file_size(path) > 100);
    }
    std::filesystem::remove_all(dir);
    TabletopEnv fresh("reach");
    REQUIRE_THROWS_AS(render_tabletop(fresh), StateError);
}

TEST_CASE("Tabletop: the paper task lists name tasks of the suite, and the expert noise option",
          "[box2d][tabletop]") {
    const auto names = TabletopEnv::all_task_names();
    const std::set<std::string> have(names.begin(), names.end());
    REQUIRE(TabletopEnv::paper_target_tasks().size() == 7);
    REQUIRE(TabletopEnv::paper_pool_tasks().size() == 10);
    std::set<std::string> both;
    for (const auto& t : TabletopEnv::paper_target_tasks()) both.insert(t);
    for (const auto& t : TabletopEnv::paper_pool_tasks()) {
        REQUIRE(both.count(t) == 0);  // the pool excludes the targets
        both.insert(t);
    }
    for (const auto& t : both) REQUIRE(have.count(t) == 1);
    TabletopOptions o;
    o.tasks = TabletopEnv::paper_target_tasks();
    REQUIRE(TabletopEnv(o).num_tasks() == 7);

    REQUIRE_THROWS_AS(TabletopExpert({.action_noise = -0.1}), InvalidArgument);
    TabletopEnv env("push");
    Rng rng(3), noise(4);
    env.reset(rng);
    TabletopExpert clean, noisy({.action_noise = 0.2});
    const Vector<double> a = clean.act(env, noise);
    const Vector<double> b = noisy.act(env, noise);
    REQUIRE(a == clean.act(env));  // no noise: the rng is not used
    REQUIRE(b(2) == a(2));         // the grip command is never noised
    REQUIRE((b.head(2) - a.head(2)).norm() > 1e-6);
    REQUIRE(b.cwiseAbs().maxCoeff() <= 1.0);
    TabletopEnv fresh("push");
    REQUIRE_THROWS_AS(clean.act(fresh), StateError);
}

TEST_CASE("Tabletop: the table factor shifts objects, goals, effector start and bounds together",
          "[box2d][tabletop]") {
    for (const char* name : {"push", "door-lock", "plate-slide-side"}) {
        INFO(name);
        TabletopOptions plain;
        plain.factors = FactorConfig::none();
        TabletopOptions shifted = plain;
        shifted.factors.table_position.enabled = true;
        shifted.factors.table_position.train = {{{0.07, 0.07}, {-0.05, -0.05}}};
        TabletopEnv a(name, plain), b(name, shifted);
        Rng ra(1), rb(1);
        const Vector<double> oa = a.reset(ra), ob = b.reset(rb);
        for (Index i : {0, 3, 7}) {
            if (oa(i) == 0.0 && oa(i + 1) == 0.0) continue;  // an empty slot
            REQUIRE(ob(i) - oa(i) == Approx(0.07).margin(1e-6));
            REQUIRE(ob(i + 1) - oa(i + 1) == Approx(-0.05).margin(1e-6));
        }
        REQUIRE(tt::M(b.scene().hi.x - a.scene().hi.x) == Approx(0.07).margin(1e-6));
        REQUIRE(tt::M(b.scene().lo.y - a.scene().lo.y) == Approx(-0.05).margin(1e-6));
        // and the same actions play out the same, shifted
        TabletopExpert ea, eb;
        for (int k = 0; k < 60; ++k) {
            a.step(ea.act(a));
            b.step(eb.act(b));
        }
        REQUIRE(a.success() == b.success());
        REQUIRE(b.observation()(3) - a.observation()(3) == Approx(0.07).margin(1e-3));
    }
}

namespace {

/// Runs `steps` expert steps from a reset (a mid-episode state to copy or save).
void run_partway(TabletopEnv& env, Rng& rng, int steps) {
    TabletopExpert expert;
    env.reset(rng);
    for (int t = 0; t < steps && !env.episode_over(); ++t) env.step(expert.act(env));
}

/// Steps two environments with the same actions; true if every observation,
/// flag and state hash agrees to the end of the episode.
bool same_future(TabletopEnv& a, TabletopEnv& b) {
    TabletopExpert expert;
    while (!a.episode_over()) {
        if (b.episode_over()) return false;
        const Vector<double> act = expert.act(a);
        const StepResult<double> ra = a.step(act), rb = b.step(act);
        if (ra.obs != rb.obs || ra.success != rb.success || ra.truncated != rb.truncated ||
            a.state_hash() != b.state_hash())
            return false;
    }
    return b.episode_over() && a.episode_success() == b.episode_success();
}

std::filesystem::path temp_archive(const char* tag) {
    return std::filesystem::temp_directory_path() /
           (std::string("mpirl_tabletop_") + tag + "_" +
            std::to_string(std::chrono::steady_clock::now().time_since_epoch().count()) + ".bin");
}

}  // namespace

TEST_CASE("Tabletop: a copy replays the episode into the same state and continues identically", "[box2d][tabletop]") {
    for (const char* name : {"door-unlock", "pick-place", "button-press-wall"}) {
        INFO(name);
        TabletopOptions o = all_factors();
        o.horizon = 120;
        TabletopEnv env(name, o);
        Rng rng(5);
        run_partway(env, rng, 47);
        TabletopEnv copy(env);
        REQUIRE(copy.state_hash() == env.state_hash());
        REQUIRE(copy.observation() == env.observation());
        REQUIRE(copy.elapsed_steps() == 47);
        REQUIRE(copy.holding() == env.holding());
        REQUIRE(same_future(env, copy));

        // Copy assignment, and the next episodes draw the same factor values.
        TabletopEnv other("reach", o);
        other = env;
        Rng r1(8), r2(8);
        REQUIRE(env.reset(r1) == other.reset(r2));
        REQUIRE(env.factor_values().object_dx == other.factor_values().object_dx);
        REQUIRE(same_future(env, other));
    }
    // A copy before the first reset is a fresh environment.
    TabletopEnv fresh("reach");
    TabletopEnv c(fresh);
    CHECK_THROWS_AS(c.step(action(0, 0, 0)), StateError);
}

TEST_CASE("Tabletop: save and load mid-episode continue bit-identically", "[box2d][tabletop]") {
    TabletopOptions o = all_factors();
    o.horizon = 100;
    TabletopEnv env("door-lock", o);
    Rng rng(13);
    run_partway(env, rng, 3);
    run_partway(env, rng, 61);  // second episode: the sampling state has advanced
    const auto path = temp_archive("save");
    ArchiveWriter w;
    env.save(w, "env");
    w.save(path, "MPIRLENV", 1);

    TabletopEnv restored("door-lock", o);
    ArchiveReader r(path, "MPIRLENV", 1, 1);
    restored.load(r, "env");
    CHECK(restored.state_hash() == env.state_hash());
    CHECK(restored.elapsed_steps() == 61);
    REQUIRE(same_future(env, restored));
    Rng r1(2), r2(2);
    CHECK(env.reset(r1) == restored.reset(r2));  // the factor schedule continues the same way

    // An environment with other options refuses the checkpoint and stays as it was.
    TabletopOptions longer = o;
    longer.horizon = 200;
    TabletopEnv wrong_horizon("door-lock", longer);
    ArchiveReader r3(path, "MPIRLENV", 1, 1);
    CHECK_THROWS_WITH(wrong_horizon.load(r3, "env"), Catch::Contains("horizon"));
    TabletopEnv wrong_task("door-open", o);
    ArchiveReader r4(path, "MPIRLENV", 1, 1);
    CHECK_THROWS_WITH(wrong_task.load(r4, "env"), Catch::Contains("tasks"));
    TabletopOptions heavier = o;
    heavier.substeps = 3;  // other physics: the replay ends in another state
    TabletopEnv wrong_physics("door-lock", heavier);
    Rng r5(1);
    wrong_physics.reset(r5);
    const std::uint64_t before = wrong_physics.state_hash();
    ArchiveReader r6(path, "MPIRLENV", 1, 1);
    CHECK_THROWS_WITH(wrong_physics.load(r6, "env"), Catch::Contains("state_hash"));
    CHECK(wrong_physics.state_hash() == before);
    std::filesystem::remove(path);
}

TEST_CASE("Tabletop: a scene edited by hand cannot be copied or saved until the next reset", "[box2d][tabletop]") {
    TabletopEnv env("push");
    Rng rng(3);
    env.reset(rng);
    env.mutable_scene();
    CHECK_THROWS_AS(TabletopEnv(env), StateError);
    ArchiveWriter w;
    CHECK_THROWS_AS(env.save(w, "env"), StateError);
    env.reset(rng);
    CHECK_NOTHROW(TabletopEnv(env));
}

// ---- the physical factors, distractors, springs and the rim ----

namespace {

/// Options with every factor off but one scalar factor pinned to `value`
/// (both splits), set through `pick`.
template <class Pick>
TabletopOptions pinned(Pick pick, double value) {
    TabletopOptions o;
    o.factors = FactorConfig::none();
    RangeFactor<1>& f = pick(o.factors);
    f.enabled = true;
    f.train = {{{value, value}}};
    f.eval = f.train;
    return o;
}

/// Places the push task's puck 25 cm west of the table centre with the
/// effector just behind it, pushes it east at full speed for `push_steps`,
/// then holds the effector still for `coast_steps` while the puck slides on.
/// Returns how far the puck went (m) and how far it ended ahead of the
/// effector (centre gap minus the touching gap, m).
std::pair<double, double> push_and_coast(const TabletopOptions& o, int push_steps, int coast_steps) {
    TabletopEnv env("push", o);
    Rng rng(1);
    env.reset(rng);
    tt::Scene& sc = env.mutable_scene();
    const double touch = tt::geom::puck_r * sc.size + tt::kEffRadius;
    const b2Vec2 p0 = sc.table_center + tt::U(-0.25, 0.0);
    move_body(sc.object, p0);
    move_body(sc.effector, p0 - tt::U(touch + 0.005, 0.0));
    for (int k = 0; k < push_steps; ++k) env.step(action(1, 0, -1));
    for (int k = 0; k < coast_steps; ++k) env.step(action(0, 0, -1));
    const b2Vec2 p = sc.object->GetPosition();
    REQUIRE(tt::M(sc.object->GetLinearVelocity().Length()) < 1e-3);  // it has come to rest
    return {tt::M(p.x - p0.x), tt::M(p.x - sc.effector->GetPosition().x) - touch};
}

}  // namespace

TEST_CASE("Tabletop: the friction factor changes how far a pushed puck slides", "[box2d][tabletop]") {
    auto friction = [](FactorConfig& f) -> RangeFactor<1>& { return f.friction; };
    // the same actions: 10 steps of pushing (0.2 m), then 20 steps still
    const auto [low, low_gap] = push_and_coast(pinned(friction, 0.5), 10, 20);
    const auto [mid, mid_gap] = push_and_coast(pinned(friction, 1.0), 10, 20);
    const auto [high, high_gap] = push_and_coast(pinned(friction, 2.0), 10, 20);
    INFO("slid " << low << ", " << mid << ", " << high << " m; ahead of the effector by " << low_gap << ", "
                 << mid_gap << ", " << high_gap << " m");
    // pushed all the way by the effector in each case
    REQUIRE(high > 0.18);
    // farther at lower friction: at 0.4 m/s, v^2 / (2 mu g) is about 4, 2
    // and 1 cm for mu = 0.2, 0.4, 0.8
    REQUIRE(low > mid + 0.005);
    REQUIRE(mid > high + 0.003);
    REQUIRE(low_gap > high_gap + 0.015);
    REQUIRE(low_gap > 0.02);
}

TEST_CASE("Tabletop: the mass and size factors change the bodies' mass and fixtures", "[box2d][tabletop]") {
    auto mass = [](FactorConfig& f) -> RangeFactor<1>& { return f.mass; };
    auto size = [](FactorConfig& f) -> RangeFactor<1>& { return f.object_size; };
    const double puck_area = tt::kPi * std::pow(tt::U(tt::geom::puck_r), 2);  // Box2D units^2
    for (double m : {0.5, 2.0}) {
        INFO("mass x" << m);
        TabletopOptions o = pinned(mass, m);
        o.factors.distractors.enabled = true;
        o.factors.distractors.train = {1, 1, 0.03, 0.03, {false, true, false}};  // one 3 cm disc
        TabletopEnv env("push", o);
        Rng rng(2);
        env.reset(rng);
        const tt::Scene& sc = env.scene();
        REQUIRE(sc.object->GetMass() == Approx(m * tt::kObjDensity * puck_area).epsilon(1e-4));
        REQUIRE(sc.distractors.size() == 1);
        const double disc_area = tt::kPi * std::pow(tt::U(0.03), 2);
        REQUIRE(sc.distractors[0]->GetMass() == Approx(m * tt::kObjDensity * disc_area).epsilon(1e-4));
        // articulated parts too: the drawer weighs m times its nominal mass
        TabletopEnv drawer("drawer-open", pinned(mass, m)), nominal("drawer-open", pinned(mass, 1.0));
        drawer.reset(rng);
        nominal.reset(rng);
        REQUIRE(drawer.scene().object->GetMass() == Approx(m * nominal.scene().object->GetMass()).epsilon(1e-4));
        // and the effector is not a task object
        REQUIRE(sc.effector->GetMass() == Approx(nominal.scene().effector->GetMass()));
    }
    for (double s : {0.8, 1.25}) {
        INFO("size x" << s);
        TabletopEnv env("push", pinned(size, s));
        Rng rng(2);
        env.reset(rng);
        const b2Shape* shape = env.scene().object->GetFixtureList()->GetShape();
        REQUIRE(shape->GetType() == b2Shape::e_circle);
        REQUIRE(tt::M(shape->m_radius) == Approx(s * tt::geom::puck_r).epsilon(1e-5));
        // articulated parts: the drawer's travel scales with it
        TabletopEnv drawer("drawer-open", pinned(size, s));
        drawer.reset(rng);
        REQUIRE(tt::M(drawer.scene().travel) == Approx(s * tt::geom::drawer_travel).epsilon(1e-5));
    }
}

TEST_CASE("Tabletop: distractors collide with the effector and with task objects", "[box2d][tabletop]") {
    TabletopOptions o;
    o.factors = FactorConfig::none();
    o.factors.distractors.enabled = true;
    o.factors.distractors.train = {1, 1, 0.03, 0.03, {false, true, false}};  // one 3 cm disc
    TabletopEnv env("push", o);
    Rng rng(6);
    env.reset(rng);
    tt::Scene& sc = env.mutable_scene();
    REQUIRE(sc.distractors.size() == 1);
    b2Body* d = sc.distractors[0];
    const double r = 0.03, pr = tt::geom::puck_r;
    // effector, distractor and puck in a line along +y, 5 mm apart
    const b2Vec2 e0 = sc.table_center + tt::U(0.2, -0.25);
    const b2Vec2 d0 = e0 + tt::U(0.0, tt::kEffRadius + r + 0.005);
    const b2Vec2 p0 = d0 + tt::U(0.0, r + pr + 0.005);
    move_body(sc.effector, e0);
    move_body(d, d0);
    move_body(sc.object, p0);
    for (int k = 0; k < 15; ++k) env.step(action(0, 1, -1));  // 0.3 m north
    const double ey = tt::M(sc.effector->GetPosition().y - e0.y);
    const double dy = tt::M(d->GetPosition().y - d0.y);
    const double py = tt::M(sc.object->GetPosition().y - p0.y);
    INFO("effector " << ey << ", distractor " << dy << ", puck " << py << " m north");
    REQUIRE(ey > 0.25);
    // the effector pushed the distractor ahead of it (did not pass through it)
    REQUIRE(dy > 0.2);
    REQUIRE(tt::M(d->GetPosition().y - sc.effector->GetPosition().y) > tt::kEffRadius + r - 0.003);
    // and the distractor pushed the puck
    REQUIRE(py > 0.15);
    REQUIRE(tt::M(sc.object->GetPosition().y - d->GetPosition().y) > r + pr - 0.003);
}

TEST_CASE("Tabletop: spring-loaded parts return to rest after being pressed and released", "[box2d][tabletop]") {
    for (const char* name : {"button-press", "handle-press"}) {
        INFO(name);
        TabletopOptions o;
        o.factors = FactorConfig::none();
        TabletopEnv env(name, o);
        Rng rng(4);
        env.reset(rng);
        tt::Scene& sc = env.mutable_scene();
        REQUIRE(tt::slider_fraction(sc) == Approx(0.0).margin(1e-6));
        // the face the effector presses: the button's front, the handle's knob
        // (local frame of the assembly; the handle's body sits one bar
        // half-length below the base, its knob centred on the body)
        const double face = std::string(name) == "button-press" ? -tt::geom::button_hy
                                                                : -tt::geom::handle_bar_hy - tt::geom::handle_knob_hy;
        move_body(sc.effector, sc.fx.point(0.0, face - tt::kEffRadius - 0.005));
        int steps = 0;
        while (!env.success() && steps < 30) {
            env.step(action(0, 1, -1));
            ++steps;
        }
        REQUIRE(env.success());
        for (int k = 0; k < 5; ++k) env.step(action(0, 1, -1));  // held in
        REQUIRE(env.success());
        const double pressed = tt::slider_fraction(sc);
        REQUIRE(pressed >= tt::kOpenFraction);
        for (int k = 0; k < 5; ++k) env.step(action(0, -1, -1));  // back off 10 cm
        for (int k = 0; k < 20; ++k) env.step(action(0, 0, -1));
        INFO("pressed to " << pressed << ", then at " << tt::slider_fraction(sc));
        REQUIRE(tt::slider_fraction(sc) < 0.02);
        REQUIRE_FALSE(env.success());
    }
}

TEST_CASE("Tabletop: a puck pushed against the table rim stops at the rim", "[box2d][tabletop]") {
    const double r = tt::geom::puck_r;
    struct Push {
        double dx, dy;
    };
    for (const Push dir : {Push{1, 0}, Push{-1, 0}, Push{0, 1}, Push{0, -1}, Push{1, 1}}) {
        INFO("pushed towards (" << dir.dx << ", " << dir.dy << ")");
        TabletopOptions o;
        o.factors = FactorConfig::none();
        o.factors.table_position.enabled = true;  // a shifted table: its rim moves with it
        o.factors.table_position.train = {{{0.06, 0.06}, {-0.04, -0.04}}};
        TabletopEnv env("push", o);
        Rng rng(9);
        env.reset(rng);
        tt::Scene& sc = env.mutable_scene();
        // the puck 12 cm (per axis) from the rim it is pushed towards, the effector behind it
        const double len = std::hypot(dir.dx, dir.dy);
        const double px = dir.dx * (tt::kTableHalfX - 0.12), py = dir.dy * (tt::kTableHalfY - 0.12);
        const double back = r + tt::kEffRadius + 0.005;
        const b2Vec2 p0 = sc.table_center + tt::U(px, py);
        move_body(sc.object, p0);
        move_body(sc.effector, p0 - tt::U(back * dir.dx / len, back * dir.dy / len));
        double max_x = 0.0, max_y = 0.0;
        for (int k = 0; k < 25; ++k) {  // 0.5 m per axis: far into the rim
            env.step(action(dir.dx, dir.dy, -1));
            const b2Vec2 rel = sc.object->GetPosition() - sc.table_center;
            max_x = std::max(max_x, std::abs(tt::M(rel.x)));
            max_y = std::max(max_y, std::abs(tt::M(rel.y)));
        }
        const b2Vec2 rel = sc.object->GetPosition() - sc.table_center;
        const double x = tt::M(rel.x), y = tt::M(rel.y);
        INFO("puck at (" << x << ", " << y << ") m from the table centre; at most " << max_x << ", " << max_y);
        // never past the rim's inner face, at any step
        REQUIRE(max_x <= tt::kTableHalfX - r + 0.002);
        REQUIRE(max_y <= tt::kTableHalfY - r + 0.002);
        // and it was pushed up to the rim (it did not stop short); pushed
        // straight, it stays there (into the corner, the effector, whose
        // bounds reach the corner, squeezes it out along a rim)
        if (dir.dx != 0.0) REQUIRE(max_x > tt::kTableHalfX - r - 0.01);
        if (dir.dy != 0.0) REQUIRE(max_y > tt::kTableHalfY - r - 0.01);
        if (dir.dx == 0.0) REQUIRE(dir.dy * y > tt::kTableHalfY - r - 0.01);
        if (dir.dy == 0.0) REQUIRE(dir.dx * x > tt::kTableHalfX - r - 0.01);
    }
}

TEST_CASE("Tabletop: all_with_value_sets draws disjoint finite train and eval sets and the experts still succeed",
          "[box2d][tabletop]") {
    const int n = 6;
    const FactorConfig a = FactorConfig::all(), p = FactorConfig::all_with_value_sets(n);
    REQUIRE_THROWS_AS(FactorConfig::all_with_value_sets(0), InvalidArgument);
    // all() itself is unchanged: continuous values
    REQUIRE(a.object_pose.values == 0);
    REQUIRE(a.goal_position.values == 0);
    REQUIRE(a.table_position.values == 0);
    REQUIRE(a.arm_start.values == 0);
    REQUIRE(a.object_size.values == 0);
    REQUIRE(a.mass.values == 0);
    REQUIRE(a.friction.values == 0);
    REQUIRE(a.distractors.values == 0);
    // the preset: all()'s switches and ranges, n values of each factor per split
    auto same = [](const auto& x, const auto& y) {
        REQUIRE(x.enabled);
        REQUIRE(x.enabled == y.enabled);
        REQUIRE(x.values == static_cast<std::size_t>(n));
        for (std::size_t d = 0; d < x.train.size(); ++d) {
            REQUIRE(x.train[d].lo == y.train[d].lo);
            REQUIRE(x.train[d].hi == y.train[d].hi);
            REQUIRE(x.eval[d].lo == y.eval[d].lo);
            REQUIRE(x.eval[d].hi == y.eval[d].hi);
        }
    };
    same(p.object_pose, a.object_pose);
    same(p.goal_position, a.goal_position);
    same(p.table_position, a.table_position);
    same(p.arm_start, a.arm_start);
    same(p.object_size, a.object_size);
    same(p.mass, a.mass);
    same(p.friction, a.friction);
    REQUIRE(p.distractors.enabled);
    REQUIRE(p.distractors.values == static_cast<std::size_t>(n));
    REQUIRE(p.distractors.train.max_count == a.distractors.train.max_count);

    // the values seen over 100 resets of each split: n per factor, none shared
    constexpr int kFactors = 12;
    std::array<std::set<double>, kFactors> seen[2];
    std::set<std::uint64_t> layouts[2];
    for (int s = 0; s < 2; ++s) {
        TabletopOptions o;
        o.factors = p;
        o.split = s == 0 ? Split::Train : Split::Eval;
        TabletopEnv env("push", o);
        Rng rng(17);
        for (int k = 0; k < 100; ++k) {
            env.reset(rng);
            const FactorValues& v = env.factor_values();
            const double x[kFactors] = {v.object_dx, v.object_dy, v.object_dtheta, v.goal_dx, v.goal_dy, v.table_dx,
                                        v.table_dy, v.arm_dx, v.arm_dy, v.size_scale, v.mass_scale, v.friction_scale};
            for (int i = 0; i < kFactors; ++i) seen[s][static_cast<std::size_t>(i)].insert(x[i]);
            REQUIRE(v.distractors_on);
            layouts[s].insert(v.distractor_seed);
        }
    }
    for (std::size_t i = 0; i < kFactors; ++i) {
        INFO("factor value " << i);
        REQUIRE(seen[0][i].size() == static_cast<std::size_t>(n));
        REQUIRE(seen[1][i].size() == static_cast<std::size_t>(n));
        for (double v : seen[0][i]) REQUIRE(seen[1][i].count(v) == 0);
    }
    REQUIRE(layouts[0].size() == static_cast<std::size_t>(n));
    REQUIRE(layouts[1].size() == static_cast<std::size_t>(n));
    for (auto v : layouts[0]) REQUIRE(layouts[1].count(v) == 0);

    // the scripted experts still solve the eval split's scenes
    for (const char* name :
         {"push", "pick-place", "door-open", "plate-slide-back", "button-press-wall", "sweep-into"}) {
        INFO(name);
        TabletopOptions o;
        o.factors = p;
        o.split = Split::Eval;
        TabletopEnv env(name, o);
        CHECK(run_expert(env, 3000, 10).successes >= 9);
    }
}
