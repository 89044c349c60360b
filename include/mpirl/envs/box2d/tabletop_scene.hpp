// mpirl/envs/box2d/tabletop_scene.hpp
// The scenes of the Box2D tabletop suite (a 2-D stand-in for FactorWorld /
// Meta-World): the table, the effector, each task's objects, their success
// tests, and the placement of distractors. Used by TabletopEnv and its experts.
//
// Length scale: the API speaks metres, Box2D runs in decimetres (kScale = 10
// Box2D units per metre), because Box2D 2.4's tolerances (linear slop 5 mm,
// polygon skin 1 cm) are made for bodies of 0.1 to 10 units, and tabletop
// objects are 3 to 20 cm. Masses are in kg, times in seconds.
#pragma once

#include <box2d/box2d.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <string>
#include <string_view>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/envs/box2d/tabletop_factors.hpp"
#include "mpirl/envs/box2d/world.hpp"

namespace mpirl::envs::detail::tabletop {

using World = mpirl::detail::World;
using FixtureParams = mpirl::detail::FixtureParams;
using BodyParams = mpirl::detail::BodyParams;

inline constexpr double kScale = 10.0;          // Box2D units per metre
inline constexpr double kGravity = 9.81;        // m/s^2, for table friction (mu m g)
inline constexpr double kTableHalfX = 0.5;      // m: the table is 1.0 m x 0.8 m
inline constexpr double kTableHalfY = 0.4;      // m
inline constexpr double kEffRadius = 0.025;     // m
inline constexpr double kEffStartY = -0.3;      // m, table frame (the arm's side is -y)
inline constexpr double kEffDensity = 15.0;     // kg per Box2D unit^2: ~3 kg, ten times a puck
inline constexpr double kObjDensity = 1.0;      // kg per Box2D unit^2
inline constexpr double kTableMu = 0.4;         // table friction coefficient of free objects
inline constexpr double kPi = std::numbers::pi;

inline float U(double metres) { return static_cast<float>(metres * kScale); }
inline b2Vec2 U(double x, double y) { return b2Vec2(U(x), U(y)); }
inline double M(float units) { return static_cast<double>(units) / kScale; }

// Collision categories. Low walls (the pick-place bin) stop objects on the
// table but not the effector nor a held object, which pass over them: the
// 2-D stand-in for lifting.
enum : std::uint16_t {
    kCatEffector = 0x0001,
    kCatObject = 0x0002,
    kCatStatic = 0x0004,
    kCatLow = 0x0008,
    kCatDistractor = 0x0010,
    kCatMarker = 0x0020,
};
inline constexpr std::uint16_t kMaskEffector = kCatObject | kCatStatic | kCatDistractor;
inline constexpr std::uint16_t kMaskObject = kCatEffector | kCatObject | kCatStatic | kCatLow | kCatDistractor;
inline constexpr std::uint16_t kMaskStatic = kCatEffector | kCatObject | kCatDistractor;
inline constexpr std::uint16_t kMaskLow = kCatObject | kCatDistractor;
inline constexpr std::uint16_t kMaskDistractor = kMaskObject;

enum class TaskId : int {
    Reach,
    Push,
    PickPlace,
    ButtonPress,
    ButtonPressWall,
    DrawerOpen,
    DrawerClose,
    DoorOpen,
    DoorLock,
    DoorUnlock,
    LeverPull,
    PlateSlide,
    PlateSlideBack,
    WindowOpen,
    WindowClose,
    FaucetOpen,
    DialTurn,
    SweepInto,
    HandlePress,
    DoorClose,
    FaucetClose,
    HandlePressSide,
    HandlePull,
    PlateSlideSide,
};

/// One task of the suite: its name and nominal layout (table frame, metres).
struct TaskSpec {
    std::string_view name;
    TaskId id;
    double ax, ay;   // nominal pose of the object assembly
    double gx, gy;   // nominal goal (tasks with a free goal)
    double angle = 0.0;  // nominal angle of the object assembly (goal, for plate-slide-side)
};

inline constexpr std::array<TaskSpec, 24> kTasks{{
    {"reach", TaskId::Reach, 0.1, 0.1, 0.0, 0.0},
    {"push", TaskId::Push, -0.08, -0.05, 0.1, 0.15},
    {"pick-place", TaskId::PickPlace, -0.12, -0.05, 0.15, 0.15},
    {"button-press", TaskId::ButtonPress, 0.0, 0.25, 0.0, 0.0},
    {"button-press-wall", TaskId::ButtonPressWall, 0.0, 0.25, 0.0, 0.0},
    {"drawer-open", TaskId::DrawerOpen, 0.0, 0.24, 0.0, 0.0},
    {"drawer-close", TaskId::DrawerClose, 0.0, 0.24, 0.0, 0.0},
    {"door-open", TaskId::DoorOpen, 0.0, 0.22, 0.0, 0.0},
    {"door-lock", TaskId::DoorLock, 0.0, 0.22, 0.0, 0.0},
    {"door-unlock", TaskId::DoorUnlock, 0.0, 0.22, 0.0, 0.0},
    {"lever-pull", TaskId::LeverPull, 0.15, 0.2, 0.0, 0.0},
    {"plate-slide", TaskId::PlateSlide, 0.0, -0.02, 0.0, 0.27},
    {"plate-slide-back", TaskId::PlateSlideBack, 0.0, 0.27, 0.0, 0.0},
    {"window-open", TaskId::WindowOpen, 0.0, 0.3, 0.0, 0.0},
    {"window-close", TaskId::WindowClose, 0.0, 0.3, 0.0, 0.0},
    {"faucet-open", TaskId::FaucetOpen, -0.15, 0.15, 0.0, 0.0},
    {"dial-turn", TaskId::DialTurn, 0.15, 0.12, 0.0, 0.0},
    {"sweep-into", TaskId::SweepInto, -0.1, -0.05, 0.15, 0.15},
    {"handle-press", TaskId::HandlePress, 0.12, 0.25, 0.0, 0.0},
    {"door-close", TaskId::DoorClose, 0.0, 0.22, 0.0, 0.0},
    {"faucet-close", TaskId::FaucetClose, -0.15, 0.15, 0.0, 0.0},
    {"handle-press-side", TaskId::HandlePressSide, 0.28, 0.05, 0.0, 0.0, -kPi / 2},
    {"handle-pull", TaskId::HandlePull, 0.12, 0.25, 0.0, 0.0},
    {"plate-slide-side", TaskId::PlateSlideSide, -0.05, 0.0, 0.33, 0.0, -kPi / 2},
}};

inline const TaskSpec& task_spec(TaskId id) {
    for (const auto& t : kTasks)
        if (t.id == id) return t;
    throw InvalidArgument("tabletop: unknown task id " + std::to_string(static_cast<int>(id)));
}

// ---- success thresholds (documented in docs/environments/tabletop.md) ----
inline constexpr double kReachTol = 0.05;        // m, effector to target
inline constexpr double kPlaceTol = 0.05;        // m, object centre to goal
inline constexpr double kOpenFraction = 0.8;     // of the travel / angular range, for open / press / turn
inline constexpr double kCloseFraction = 0.1;    // of the travel / range left, for close / unlock
inline constexpr double kDoorOpenAngle = kPi / 3.0;  // rad
inline constexpr double kHoleRadius = 0.045;     // m, sweep-into: the puck falls in within this - 1 cm

// ---- nominal geometry shared by the scenes and their experts (metres, before the size scale) ----
namespace geom {
inline constexpr double puck_r = 0.03;
inline constexpr double marker_r = 0.02;
inline constexpr double bin_half = 0.06, bin_wall = 0.008;
inline constexpr double button_hx = 0.035, button_hy = 0.015, button_travel = 0.03;
inline constexpr double wall_gap = 0.078;                   // button face to wall back (not scaled)
inline constexpr double wall_x0 = -0.14, wall_x1 = 0.055, wall_half_thick = 0.012;
inline constexpr double drawer_hx = 0.08, drawer_hy = 0.06, drawer_handle_hx = 0.03, drawer_handle_hy = 0.012;
inline constexpr double drawer_travel = 0.15;
inline constexpr double door_half_len = 0.1, door_half_thick = 0.012, door_handle_x = -0.03;
inline constexpr double door_handle_hx = 0.015, door_handle_hy = 0.012, door_max = 1.5;
inline constexpr double latch_px = 0.135, latch_py = -0.05, latch_len = 0.06, latch_half_w = 0.006;
inline constexpr double lever_len = 0.15, lever_half_w = 0.008, lever_knob = 0.012;
inline constexpr double plate_r = 0.045;
inline constexpr double cabinet_half_w = 0.1, cabinet_half_d = 0.07, cabinet_wall = 0.008;
inline constexpr double window_sash_hx = 0.1, window_sash_hy = 0.012, window_sash_cx = 0.05;
inline constexpr double window_knob_hx = 0.01, window_knob_hy = 0.03, window_travel = 0.15;
inline constexpr double faucet_len = 0.1, faucet_half_w = 0.008, faucet_base_r = 0.03;
inline constexpr double dial_r = 0.045, dial_knob_in = 0.04, dial_knob_out = 0.1, dial_knob_half_w = 0.008;
inline constexpr double handle_travel = 0.08, handle_knob_hx = 0.03, handle_knob_hy = 0.012;
inline constexpr double handle_bar_hx = 0.015, handle_bar_hy = 0.06;
}  // namespace geom

/// A rigid frame of the table plane, in Box2D units: origin and angle.
struct Frame {
    b2Vec2 o{0.0f, 0.0f};
    float angle = 0.0f;
    float c = 1.0f, s = 0.0f;

    Frame() = default;
    Frame(b2Vec2 origin, float a) : o(origin), angle(a), c(std::cos(a)), s(std::sin(a)) {}
    /// World point (units) of the local point (x, y) metres.
    b2Vec2 point(double x, double y) const {
        const float X = U(x), Y = U(y);
        return b2Vec2(o.x + c * X - s * Y, o.y + s * X + c * Y);
    }
    /// World direction (unit length if (x, y) is) of a local direction.
    b2Vec2 dir(double x, double y) const {
        const auto X = static_cast<float>(x), Y = static_cast<float>(y);
        return b2Vec2(c * X - s * Y, s * X + c * Y);
    }
};

/// A capsule the distractors must keep clear of (Box2D units).
struct KeepOut {
    b2Vec2 a, b;
    float radius;
};

/// Everything in one episode's world, with the handles the env, success tests
/// and experts need. Owned by value; Box2D pointers point into `world`.
struct Scene {
    World world;
    TaskId task = TaskId::Reach;
    Frame fx;                   // the object assembly's frame
    Frame gx;                   // the goal's frame (its angle: the cabinet of plate-slide-side)
    double size = 1.0;          // object size scale
    double mass = 1.0;          // density multiplier
    double friction = 1.0;      // friction multiplier
    b2Vec2 table_center{0, 0};  // units
    b2Vec2 lo{0, 0}, hi{0, 0};  // effector-centre bounds, units
    b2Vec2 eff_start{0, 0};     // units

    b2Body* effector = nullptr;
    std::array<b2Body*, 2> slot{nullptr, nullptr};       // bodies reported in the observation
    std::array<b2Body*, 3> graspable{nullptr, nullptr, nullptr};
    b2Body* held = nullptr;
    b2Joint* grasp = nullptr;

    b2Body* object = nullptr;     // the main moving part or free object
    b2Body* aux = nullptr;        // a second moving part (the latch)
    b2PrismaticJoint* slider = nullptr;
    b2RevoluteJoint* hinge = nullptr;
    b2RevoluteJoint* latch = nullptr;
    float travel = 0.0f;          // slider travel, units
    float range = 0.0f;           // hinge range, rad
    float hinge_sign = 1.0f;      // progress = sign * joint angle
    float spring_rate = 0.0f;     // 1/s: slider motor speed = -rate * translation
    b2Vec2 goal{0, 0};            // units (free-goal tasks, reach)
    bool captured = false;        // sweep-into: the puck fell into the hole

    std::vector<KeepOut> keep_out;
    std::vector<b2Body*> distractors;
    std::vector<DistractorSpec> distractor_specs;

    Scene() = default;
    Scene(Scene&&) noexcept = default;
    Scene& operator=(Scene&&) noexcept = default;
    Scene(const Scene&) = delete;
    Scene& operator=(const Scene&) = delete;

    void add_graspable(b2Body* b) {
        for (auto& g : graspable)
            if (g == nullptr) {
                g = b;
                return;
            }
    }
};

// ---- construction helpers ----

inline FixtureParams object_fixture(const Scene& sc, double density = kObjDensity, double friction = 0.5) {
    FixtureParams f;
    f.density = static_cast<float>(density * sc.mass);
    f.friction = static_cast<float>(friction);
    f.category = kCatObject;
    f.mask = kMaskObject;
    return f;
}
inline FixtureParams static_fixture() {
    FixtureParams f;
    f.density = 0.0f;
    f.friction = 0.3f;
    f.category = kCatStatic;
    f.mask = kMaskStatic;
    return f;
}
inline FixtureParams low_fixture() {
    FixtureParams f = static_fixture();
    f.category = kCatLow;
    f.mask = kMaskLow;
    return f;
}
inline FixtureParams marker_fixture() {
    FixtureParams f;
    f.density = 0.0f;
    f.sensor = true;
    f.category = kCatMarker;
    f.mask = 0;
    return f;
}

/// Table friction of a free body: Coulomb friction mu m g against sliding and
/// a matching torque (radius of gyration times the force) against spinning.
inline void add_table_friction(Scene& sc, b2Body* b, double mu) {
    const double m = b->GetMass();
    const double force = mu * sc.friction * m * kGravity * kScale;
    const double gyration = std::sqrt(b->GetInertia() / std::max(m, 1e-9));
    sc.world.add_table_friction(b, static_cast<float>(force), static_cast<float>(force * gyration));
}

/// Joint friction of an articulated part: its motor held at speed 0 with a
/// force (or torque) limit of mu m g (times the lever arm for hinges).
inline void set_slider_friction(Scene& sc, b2PrismaticJoint* j, double mu) {
    const double m = j->GetBodyB()->GetMass();
    j->SetMaxMotorForce(static_cast<float>(mu * sc.friction * m * kGravity * kScale));
    j->SetMotorSpeed(0.0f);
    j->EnableMotor(true);
}
inline void set_hinge_friction(Scene& sc, b2RevoluteJoint* j, double mu, double arm_m) {
    const double m = j->GetBodyB()->GetMass();
    j->SetMaxMotorTorque(static_cast<float>(mu * sc.friction * m * kGravity * kScale * U(arm_m)));
    j->SetMotorSpeed(0.0f);
    j->EnableMotor(true);
}

inline b2Body* add_static_box(Scene& sc, b2Vec2 center, double hx, double hy, float angle,
                              const FixtureParams& f = static_fixture()) {
    b2Body* ground = sc.world.ground();
    World::add_box(ground, U(hx), U(hy), f, center, angle);
    return ground;
}
inline b2Body* add_marker(Scene& sc, b2Vec2 at, double radius, float angle = 0.0f) {
    b2Body* m = sc.world.add_body(b2_staticBody, at, BodyParams{.angle = angle});
    World::add_circle(m, U(radius), marker_fixture());
    return m;
}
/// A free dynamic disc on the table.
inline b2Body* add_puck(Scene& sc, b2Vec2 at, double radius, double mu = kTableMu) {
    b2Body* b = sc.world.add_body(b2_dynamicBody, at);
    World::add_circle(b, U(radius), object_fixture(sc));
    add_table_friction(sc, b, mu);
    return b;
}

inline void keep(Scene& sc, b2Vec2 a, b2Vec2 b, double radius_m) { sc.keep_out.push_back({a, b, U(radius_m)}); }

// ---- the tasks' scenes ----

inline void build_reach(Scene& sc) {
    sc.goal = sc.fx.point(0, 0);
    sc.object = add_marker(sc, sc.goal, geom::marker_r);
    sc.slot = {sc.object, nullptr};
    keep(sc, sc.eff_start, sc.goal, 0.07);
}

inline void build_free_object(Scene& sc, bool graspable, b2Vec2 goal, double goal_marker_r) {
    sc.object = add_puck(sc, sc.fx.point(0, 0), geom::puck_r * sc.size);
    if (graspable) sc.add_graspable(sc.object);
    sc.goal = goal;
    b2Body* marker = add_marker(sc, goal, goal_marker_r);
    sc.slot = {sc.object, marker};
    keep(sc, sc.eff_start, sc.object->GetPosition(), 0.07);
    keep(sc, sc.object->GetPosition(), goal, 0.09);
}

inline void build_pick_place(Scene& sc, b2Vec2 goal) {
    sc.object = add_puck(sc, sc.fx.point(0, 0), geom::puck_r * sc.size);
    sc.add_graspable(sc.object);
    sc.goal = goal;
    b2Body* bin = sc.world.add_body(b2_staticBody, goal);
    const float h = U(geom::bin_half + geom::bin_wall), w = U(geom::bin_wall);
    World::add_box(bin, h, w, low_fixture(), b2Vec2(0, h));
    World::add_box(bin, h, w, low_fixture(), b2Vec2(0, -h));
    World::add_box(bin, w, h, low_fixture(), b2Vec2(h, 0));
    World::add_box(bin, w, h, low_fixture(), b2Vec2(-h, 0));
    sc.slot = {sc.object, bin};
    keep(sc, sc.eff_start, sc.object->GetPosition(), 0.07);
    keep(sc, sc.object->GetPosition(), goal, 0.1);
}

/// A spring-loaded slider pressed along local +y: the button, and the handle
/// of handle-press.
inline void build_button(Scene& sc, bool wall) {
    const double s = sc.size;
    const double hx = geom::button_hx * s, hy = geom::button_hy * s, travel = geom::button_travel * s;
    b2Body* b = sc.world.add_body(b2_dynamicBody, sc.fx.point(0, 0), BodyParams{.angle = sc.fx.angle});
    World::add_box(b, U(hx), U(hy), object_fixture(sc));
    sc.slider = sc.world.add_prismatic(sc.world.ground(), b, b->GetPosition(), sc.fx.dir(0, 1), 0.0f, U(travel));
    sc.travel = U(travel);
    sc.spring_rate = 8.0f;
    sc.slider->SetMaxMotorForce(static_cast<float>(20.0 * sc.friction));
    sc.slider->EnableMotor(true);
    // housing: back plate and side walls (on the ground body, so the jointed
    // button slides inside them without contact)
    const double back = hy + travel + 0.01 + 0.008;
    add_static_box(sc, sc.fx.point(0, back), hx + 0.02, 0.008, sc.fx.angle);
    for (double side : {-1.0, 1.0})
        add_static_box(sc, sc.fx.point(side * (hx + 0.012), 0.5 * (back - hy)), 0.008, 0.5 * (back + hy),
                       sc.fx.angle);
    sc.object = b;
    sc.slot = {b, nullptr};
    keep(sc, sc.fx.point(0, 0), sc.fx.point(0, 0), 0.1);
    if (!wall) {
        keep(sc, sc.eff_start, sc.fx.point(0, -hy - 0.06), 0.07);
        return;
    }
    const double yw = -hy - geom::wall_gap - geom::wall_half_thick;
    add_static_box(sc, sc.fx.point(0.5 * (geom::wall_x0 + geom::wall_x1), yw), 0.5 * (geom::wall_x1 - geom::wall_x0),
                   geom::wall_half_thick, sc.fx.angle);
    const b2Vec2 w0 = sc.fx.point(0.125, yw - 0.05), w1 = sc.fx.point(0.125, -hy - 0.042);
    keep(sc, sc.eff_start, w0, 0.07);
    keep(sc, w0, w1, 0.07);
    keep(sc, w1, sc.fx.point(0, -hy - 0.042), 0.07);
}

inline void build_drawer(Scene& sc, bool start_open) {
    const double s = sc.size;
    const double hx = geom::drawer_hx * s, hy = geom::drawer_hy * s;
    const double khx = geom::drawer_handle_hx * s, khy = geom::drawer_handle_hy * s;
    const double travel = geom::drawer_travel * s;
    // the body's origin is the handle: the observation reports the handle pose
    const double handle_y = -hy - khy;
    b2Body* d = sc.world.add_body(b2_dynamicBody, sc.fx.point(0, handle_y), BodyParams{.angle = sc.fx.angle});
    World::add_box(d, U(khx), U(khy), object_fixture(sc, 0.5));
    World::add_box(d, U(hx), U(hy), object_fixture(sc, 0.5), b2Vec2(0, U(-handle_y)));
    sc.slider = sc.world.add_prismatic(sc.world.ground(), d, d->GetPosition(), sc.fx.dir(0, -1), 0.0f, U(travel));
    sc.travel = U(travel);
    set_slider_friction(sc, sc.slider, 0.3);
    add_static_box(sc, sc.fx.point(0, hy + 0.012), hx + 0.02, 0.01, sc.fx.angle);
    for (double side : {-1.0, 1.0}) add_static_box(sc, sc.fx.point(side * (hx + 0.012), 0.005), 0.008, hy + 0.005, sc.fx.angle);
    if (start_open) {
        const b2Vec2 p = d->GetPosition() + U(travel) * sc.fx.dir(0, -1);
        d->SetTransform(p, d->GetAngle());
    }
    sc.object = d;
    sc.add_graspable(d);
    sc.slot = {d, nullptr};
    keep(sc, sc.fx.point(0, 0), sc.fx.point(0, -travel - 0.12), 0.12 * s + 0.04);
    keep(sc, sc.eff_start, sc.fx.point(0, handle_y - travel - 0.08), 0.07);
}

/// The door (hinged at its left end, opening clockwise towards the arm) and,
/// for door-lock / door-unlock, the latch that blocks it when locked.
inline void build_door(Scene& sc, bool with_latch, bool locked, double open_angle = 0.0) {
    const double s = sc.size;
    const double half = geom::door_half_len * s, th = geom::door_half_thick * s;
    const double kx = geom::door_handle_x * s, khx = geom::door_handle_hx * s, khy = geom::door_handle_hy * s;
    const double ky = -th - khy;
    b2Body* door = sc.world.add_body(b2_dynamicBody, sc.fx.point(kx, ky), BodyParams{.angle = sc.fx.angle});
    World::add_box(door, U(khx), U(khy), object_fixture(sc, 0.5));
    World::add_box(door, U(half), U(th), object_fixture(sc, 0.5), b2Vec2(U(-kx), U(-ky)));
    sc.hinge = sc.world.add_revolute(sc.world.ground(), door, sc.fx.point(-half, 0), static_cast<float>(-geom::door_max), 0.0f);
    sc.hinge_sign = -1.0f;
    sc.range = static_cast<float>(geom::door_max);
    set_hinge_friction(sc, sc.hinge, 0.3, half);
    // the wall the door sits in, and the hinge post
    add_static_box(sc, sc.fx.point(0, th + 0.012), half + 0.04, 0.01, sc.fx.angle);
    b2Body* ground = sc.world.ground();
    FixtureParams post = static_fixture();
    World::add_circle(ground, U(0.012), post, sc.fx.point(-half - 0.012, 0.0));
    if (open_angle > 0.0) {  // door-close: swung open towards the arm
        const b2Vec2 c = sc.fx.point(-half, 0);
        const b2Rot r(static_cast<float>(-open_angle));
        door->SetTransform(c + b2Mul(r, door->GetPosition() - c), door->GetAngle() - static_cast<float>(open_angle));
        keep(sc, sc.eff_start, sc.fx.point(-half - 0.06, -0.19), 0.07);
    }
    sc.object = door;
    sc.add_graspable(door);
    sc.slot = {door, nullptr};
    keep(sc, sc.fx.point(-half, 0), sc.fx.point(-half, 0), 2.0 * half + 0.08);
    keep(sc, sc.eff_start, sc.fx.point(kx, ky - 0.08), 0.07);
    if (!with_latch) return;
    const double px = geom::latch_px * s, py = geom::latch_py * s, len = geom::latch_len * s;
    const double w = geom::latch_half_w * s;
    const b2Vec2 pivot = sc.fx.point(px, py);
    b2Body* latch = sc.world.add_body(b2_dynamicBody, sc.fx.point(px, py - len), BodyParams{.angle = sc.fx.angle});
    World::add_box(latch, U(w), U(0.5 * len), object_fixture(sc, 0.5), b2Vec2(0, U(0.5 * len)));
    sc.latch = sc.world.add_revolute(sc.world.ground(), latch, pivot, static_cast<float>(-kPi / 2), 0.0f);
    set_hinge_friction(sc, sc.latch, 0.5, len);
    World::add_circle(ground, U(0.008), post, pivot);
    if (locked) {
        // rotate the latch about its pivot by -90 degrees: it then lies in
        // front of the door's free end
        const b2Vec2 tip = pivot + U(len) * sc.fx.dir(-1, 0);
        latch->SetTransform(tip, sc.fx.angle - static_cast<float>(kPi / 2));
    }
    sc.aux = latch;
    sc.add_graspable(latch);
    sc.slot = {latch, door};
    keep(sc, pivot, pivot, len + 0.12);
}

inline void build_lever(Scene& sc) {
    const double s = sc.size;
    const double len = geom::lever_len * s, w = geom::lever_half_w * s;
    const b2Vec2 pivot = sc.fx.point(0, 0);
    b2Body* lever = sc.world.add_body(b2_dynamicBody, sc.fx.point(-len, 0), BodyParams{.angle = sc.fx.angle});
    World::add_box(lever, U(0.5 * len), U(w), object_fixture(sc, 0.5), b2Vec2(U(0.5 * len), 0));
    World::add_circle(lever, U(geom::lever_knob * s), object_fixture(sc, 0.5));
    sc.hinge = sc.world.add_revolute(sc.world.ground(), lever, pivot, 0.0f, static_cast<float>(kPi / 2));
    sc.range = static_cast<float>(kPi / 2);
    set_hinge_friction(sc, sc.hinge, 0.4, len);
    World::add_circle(sc.world.ground(), U(0.02 * s), static_fixture(), pivot);
    sc.object = lever;
    sc.add_graspable(lever);
    sc.slot = {lever, nullptr};
    keep(sc, pivot, pivot, len + 0.12);
    keep(sc, sc.eff_start, sc.fx.point(-len - 0.07, 0), 0.07);
}

inline void build_faucet(Scene& sc, bool start_open = false) {
    const double s = sc.size;
    const double len = geom::faucet_len * s, w = geom::faucet_half_w * s;
    const b2Vec2 pivot = sc.fx.point(0, 0);
    b2Body* h = sc.world.add_body(b2_dynamicBody, sc.fx.point(len, 0), BodyParams{.angle = sc.fx.angle});
    World::add_box(h, U(0.5 * len), U(w), object_fixture(sc, 0.5), b2Vec2(U(-0.5 * len), 0));
    sc.hinge = sc.world.add_revolute(sc.world.ground(), h, pivot, 0.0f, static_cast<float>(kPi / 2));
    sc.range = static_cast<float>(kPi / 2);
    set_hinge_friction(sc, sc.hinge, 0.4, len);
    World::add_circle(sc.world.ground(), U(geom::faucet_base_r * s), static_fixture(), pivot);
    if (start_open) {
        h->SetTransform(sc.fx.point(0, len), sc.fx.angle + static_cast<float>(kPi / 2));
        keep(sc, sc.eff_start, sc.fx.point(-0.1, 0.08), 0.07);
    }
    sc.object = h;
    sc.add_graspable(h);
    sc.slot = {h, nullptr};
    keep(sc, pivot, pivot, len + 0.1);
    keep(sc, sc.eff_start, sc.fx.point(len, -0.08), 0.07);
}

inline void build_dial(Scene& sc) {
    const double s = sc.size;
    const b2Vec2 c = sc.fx.point(0, 0);
    b2Body* d = sc.world.add_body(b2_dynamicBody, c, BodyParams{.angle = sc.fx.angle});
    World::add_circle(d, U(geom::dial_r * s), object_fixture(sc, 0.5));
    const double kin = geom::dial_knob_in * s, kout = geom::dial_knob_out * s;
    World::add_box(d, U(geom::dial_knob_half_w * s), U(0.5 * (kout - kin)), object_fixture(sc, 0.5),
                   b2Vec2(0, -U(0.5 * (kin + kout))));
    sc.hinge = sc.world.add_revolute(sc.world.ground(), d, c, 0.0f, 0.0f);
    sc.range = static_cast<float>(kPi / 2);
    set_hinge_friction(sc, sc.hinge, 0.4, kout);
    sc.object = d;
    sc.add_graspable(d);
    sc.slot = {d, nullptr};
    keep(sc, c, c, kout + 0.1);
    keep(sc, sc.eff_start, sc.fx.point(-0.1, -0.1), 0.07);
}

/// The cabinet of plate-slide: a slot open towards the arm (local -y).
inline b2Body* add_cabinet(Scene& sc, b2Vec2 at, float angle) {
    b2Body* cab = sc.world.add_body(b2_staticBody, at, BodyParams{.angle = angle});
    const float hw = U(geom::cabinet_half_w), hd = U(geom::cabinet_half_d), w = U(geom::cabinet_wall);
    World::add_box(cab, w, hd, static_fixture(), b2Vec2(hw + w, 0));
    World::add_box(cab, w, hd, static_fixture(), b2Vec2(-hw - w, 0));
    World::add_box(cab, hw + 2 * w, w, static_fixture(), b2Vec2(0, hd + w));
    return cab;
}

inline void build_plate_slide(Scene& sc, b2Vec2 goal) {
    sc.object = add_puck(sc, sc.fx.point(0, 0), geom::plate_r * sc.size);
    sc.add_graspable(sc.object);
    b2Body* cab = add_cabinet(sc, goal, sc.gx.angle);
    sc.goal = goal;
    sc.slot = {sc.object, cab};
    keep(sc, sc.eff_start, sc.object->GetPosition(), 0.08);
    keep(sc, sc.object->GetPosition(), goal, 0.13);
    keep(sc, goal, goal, 0.14);
}

inline void build_plate_slide_back(Scene& sc, b2Vec2 goal) {
    add_cabinet(sc, sc.fx.point(0, 0), sc.fx.angle);
    sc.object = add_puck(sc, sc.fx.point(0, 0), geom::plate_r * sc.size);
    sc.add_graspable(sc.object);
    sc.goal = goal;
    b2Body* marker = add_marker(sc, goal, geom::marker_r);
    sc.slot = {sc.object, marker};
    keep(sc, sc.fx.point(0, 0), sc.fx.point(0, 0), 0.14);
    keep(sc, sc.fx.point(0, -0.16), goal, 0.1);
    keep(sc, sc.eff_start, sc.fx.point(0, -0.16), 0.07);
}

inline void build_window(Scene& sc, bool start_open) {
    const double s = sc.size;
    const double hx = geom::window_sash_hx * s, hy = geom::window_sash_hy * s, cx = geom::window_sash_cx * s;
    const double khx = geom::window_knob_hx * s, khy = geom::window_knob_hy;
    const double travel = geom::window_travel * s;
    const double kx = cx + hx - khx, ky = -hy - khy;
    b2Body* sash = sc.world.add_body(b2_dynamicBody, sc.fx.point(kx, ky), BodyParams{.angle = sc.fx.angle});
    World::add_box(sash, U(khx), U(khy), object_fixture(sc, 0.5));
    World::add_box(sash, U(hx), U(hy), object_fixture(sc, 0.5), b2Vec2(U(cx - kx), U(-ky)));
    sc.slider = sc.world.add_prismatic(sc.world.ground(), sash, sash->GetPosition(), sc.fx.dir(-1, 0), 0.0f, U(travel));
    sc.travel = U(travel);
    set_slider_friction(sc, sc.slider, 0.3);
    add_static_box(sc, sc.fx.point(0, hy + 0.01), 0.22 * s + 0.03, 0.008, sc.fx.angle);  // the frame's rail
    if (start_open) sash->SetTransform(sash->GetPosition() + U(travel) * sc.fx.dir(-1, 0), sash->GetAngle());
    sc.object = sash;
    sc.add_graspable(sash);
    sc.slot = {sash, nullptr};
    keep(sc, sc.fx.point(-0.05, -0.04), sc.fx.point(0.2, -0.04), 0.1);
    keep(sc, sc.eff_start, sc.fx.point(start_open ? -0.05 : 0.2, -0.1), 0.07);
}

/// The handle of handle-press (spring-loaded, pressed along local +y) or of
/// handle-pull (pressed in at the start, no spring: pulled out along -y).
inline void build_handle(Scene& sc, bool pull = false) {
    const double s = sc.size;
    const double travel = geom::handle_travel * s;
    const double khx = geom::handle_knob_hx * s, khy = geom::handle_knob_hy * s;
    const double bhx = geom::handle_bar_hx * s, bhy = geom::handle_bar_hy * s;
    b2Body* h = sc.world.add_body(b2_dynamicBody, sc.fx.point(0, -bhy), BodyParams{.angle = sc.fx.angle});
    World::add_box(h, U(khx), U(khy), object_fixture(sc, 0.5));
    World::add_box(h, U(bhx), U(bhy), object_fixture(sc, 0.5), b2Vec2(0, U(bhy)));
    sc.slider = sc.world.add_prismatic(sc.world.ground(), h, h->GetPosition(), sc.fx.dir(0, 1), 0.0f, U(travel));
    sc.travel = U(travel);
    if (pull) {
        set_slider_friction(sc, sc.slider, 0.3);
        h->SetTransform(h->GetPosition() + U(travel) * sc.fx.dir(0, 1), h->GetAngle());
        sc.add_graspable(h);
    } else {
        sc.spring_rate = 6.0f;
        sc.slider->SetMaxMotorForce(static_cast<float>(25.0 * sc.friction));
        sc.slider->EnableMotor(true);
    }
    // the base the handle slides into
    add_static_box(sc, sc.fx.point(0, 0.095 * s + 0.01), 0.045 * s, 0.06 * s, sc.fx.angle);
    sc.object = h;
    sc.slot = {h, nullptr};
    keep(sc, sc.fx.point(0, 0), sc.fx.point(0, -0.15), 0.1);
    keep(sc, sc.eff_start, sc.fx.point(0, -0.15), 0.07);
}

// ---- success and progress ----

inline double slider_fraction(const Scene& sc) {
    return sc.travel > 0.0f ? static_cast<double>(sc.slider->GetJointTranslation() / sc.travel) : 0.0;
}
inline double hinge_progress(const Scene& sc) {  // rad, in the opening direction
    return static_cast<double>(sc.hinge_sign * sc.hinge->GetJointAngle());
}
inline double latch_fraction(const Scene& sc) {  // 0 unlocked, 1 locked
    return static_cast<double>(-sc.latch->GetJointAngle()) / (kPi / 2);
}
inline double distance_m(b2Vec2 a, b2Vec2 b) { return M((a - b).Length()); }

/// The task's success condition in the current state.
inline bool success(const Scene& sc) {
    switch (sc.task) {
        case TaskId::Reach: return distance_m(sc.effector->GetPosition(), sc.goal) < kReachTol;
        case TaskId::Push:
        case TaskId::PickPlace:
        case TaskId::PlateSlide:
        case TaskId::PlateSlideSide:
        case TaskId::PlateSlideBack: return distance_m(sc.object->GetPosition(), sc.goal) < kPlaceTol;
        case TaskId::SweepInto: return sc.captured;
        case TaskId::ButtonPress:
        case TaskId::ButtonPressWall:
        case TaskId::DrawerOpen:
        case TaskId::WindowOpen:
        case TaskId::HandlePress:
        case TaskId::HandlePressSide: return slider_fraction(sc) >= kOpenFraction;
        case TaskId::DrawerClose:
        case TaskId::WindowClose:
        case TaskId::HandlePull: return slider_fraction(sc) <= kCloseFraction;
        case TaskId::DoorClose:
        case TaskId::FaucetClose: return hinge_progress(sc) <= kCloseFraction * sc.range;
        case TaskId::DoorOpen: return hinge_progress(sc) >= kDoorOpenAngle;
        case TaskId::DoorLock: return latch_fraction(sc) >= kOpenFraction;
        case TaskId::DoorUnlock: return latch_fraction(sc) <= kCloseFraction;
        case TaskId::LeverPull:
        case TaskId::FaucetOpen:
        case TaskId::DialTurn: return hinge_progress(sc) >= kOpenFraction * sc.range;
    }
    return false;
}

/// Task progress in [0, 1] (1 at success), the dense true reward.
inline double progress(const Scene& sc, double start_distance) {
    auto clamp01 = [](double x) { return std::clamp(x, 0.0, 1.0); };
    if (success(sc)) return 1.0;
    switch (sc.task) {
        case TaskId::Reach:
            return clamp01(1.0 - distance_m(sc.effector->GetPosition(), sc.goal) / std::max(start_distance, 1e-6));
        case TaskId::Push:
        case TaskId::PickPlace:
        case TaskId::PlateSlide:
        case TaskId::PlateSlideSide:
        case TaskId::PlateSlideBack:
        case TaskId::SweepInto:
            return clamp01(1.0 - distance_m(sc.object->GetPosition(), sc.goal) / std::max(start_distance, 1e-6));
        case TaskId::ButtonPress:
        case TaskId::ButtonPressWall:
        case TaskId::DrawerOpen:
        case TaskId::WindowOpen:
        case TaskId::HandlePress:
        case TaskId::HandlePressSide: return clamp01(slider_fraction(sc) / kOpenFraction);
        case TaskId::DrawerClose:
        case TaskId::WindowClose:
        case TaskId::HandlePull: return clamp01((1.0 - slider_fraction(sc)) / (1.0 - kCloseFraction));
        case TaskId::DoorClose:
        case TaskId::FaucetClose:
            return clamp01((1.0 - hinge_progress(sc) / sc.range) / (1.0 - kCloseFraction));
        case TaskId::DoorOpen: return clamp01(hinge_progress(sc) / kDoorOpenAngle);
        case TaskId::DoorLock: return clamp01(latch_fraction(sc) / kOpenFraction);
        case TaskId::DoorUnlock: return clamp01((1.0 - latch_fraction(sc)) / (1.0 - kCloseFraction));
        case TaskId::LeverPull:
        case TaskId::FaucetOpen:
        case TaskId::DialTurn: return clamp01(hinge_progress(sc) / (kOpenFraction * sc.range));
    }
    return 0.0;
}

// ---- distractors ----

inline double segment_distance(b2Vec2 p, b2Vec2 a, b2Vec2 b) {
    const b2Vec2 ab = b - a;
    const float len2 = ab.LengthSquared();
    float t = len2 > 0.0f ? b2Dot(p - a, ab) / len2 : 0.0f;
    t = std::clamp(t, 0.0f, 1.0f);
    return static_cast<double>((p - (a + t * ab)).Length());
}

/// Draws a distractor layout from `seed` (count, shapes, sizes, poses) that
/// keeps clear of the scene's keep-out capsules, the task bodies and each
/// other; InvalidArgument if `max_tries` draws cannot place one of them.
inline void place_distractors(Scene& sc, const DistractorFactor::Ranges& r, std::uint64_t seed, int max_tries) {
    Rng lr(seed);
    const int n = static_cast<int>(lr.integer(r.min_count, r.max_count));
    std::vector<DistractorSpec::Shape> shapes;
    if (r.shapes.box) shapes.push_back(DistractorSpec::Shape::Box);
    if (r.shapes.circle) shapes.push_back(DistractorSpec::Shape::Circle);
    if (r.shapes.polygon) shapes.push_back(DistractorSpec::Shape::Polygon);
    for (int k = 0; k < n; ++k) {
        DistractorSpec d;
        d.shape = shapes[static_cast<std::size_t>(lr.index(static_cast<Index>(shapes.size())))];
        d.size = r.min_size == r.max_size ? r.min_size : lr.uniform(r.min_size, r.max_size);
        d.sides = 5 + static_cast<int>(lr.below(2));
        const double bound = d.shape == DistractorSpec::Shape::Box ? d.size * std::sqrt(2.0) : d.size;
        bool placed = false;
        for (int attempt = 0; attempt < max_tries && !placed; ++attempt) {
            const double mx = kTableHalfX - bound - 0.01, my = kTableHalfY - bound - 0.01;
            d.x = lr.uniform(-mx, mx);
            d.y = lr.uniform(-my, my);
            d.angle = lr.uniform(-kPi, kPi);
            const b2Vec2 p = sc.table_center + U(d.x, d.y);
            bool ok = true;
            for (const auto& ko : sc.keep_out)
                if (segment_distance(p, ko.a, ko.b) < ko.radius + U(bound)) {
                    ok = false;
                    break;
                }
            if (!ok) continue;
            for (std::size_t j = 0; j < sc.distractors.size() && ok; ++j) {
                const DistractorSpec& o = sc.distractor_specs[j];
                const double ob = o.shape == DistractorSpec::Shape::Box ? o.size * std::sqrt(2.0) : o.size;
                if ((p - sc.distractors[j]->GetPosition()).Length() < U(bound + ob + 0.01)) ok = false;
            }
            if (!ok) continue;
            b2Body* body = sc.world.add_body(b2_dynamicBody, p, BodyParams{.angle = static_cast<float>(d.angle)});
            FixtureParams f;
            f.density = static_cast<float>(kObjDensity * sc.mass);
            f.friction = 0.5f;
            f.category = kCatDistractor;
            f.mask = kMaskDistractor;
            switch (d.shape) {
                case DistractorSpec::Shape::Box: World::add_box(body, U(d.size), U(d.size), f); break;
                case DistractorSpec::Shape::Circle: World::add_circle(body, U(d.size), f); break;
                case DistractorSpec::Shape::Polygon: World::add_regular_polygon(body, d.sides, U(d.size), f); break;
            }
            // the geometric test catches overlaps with static geometry and
            // task parts the keep-out capsules do not cover
            for (b2Body* b = sc.world->GetBodyList(); b != nullptr && ok; b = b->GetNext())
                if (b != body && World::overlapping(body, b)) ok = false;
            if (!ok) {
                sc.world.destroy_body(body);
                continue;
            }
            add_table_friction(sc, body, kTableMu);
            sc.distractors.push_back(body);
            sc.distractor_specs.push_back(d);
            placed = true;
        }
        if (!placed)
            throw InvalidArgument("TabletopEnv: could not place distractor " + std::to_string(k + 1) + " of " +
                                  std::to_string(n) + " (size " + std::to_string(d.size) + " m) clear of the task in " +
                                  std::to_string(max_tries) + " tries; reduce distractors count or size");
    }
}

// ---- the whole scene ----

inline Scene build_scene(TaskId task, const FactorValues& fv, const DistractorFactor::Ranges& dr, int max_tries) {
    Scene sc;
    sc.task = task;
    sc.size = fv.size_scale;
    sc.mass = fv.mass_scale;
    sc.friction = fv.friction_scale;
    const TaskSpec& spec = task_spec(task);
    sc.table_center = U(fv.table_dx, fv.table_dy);
    const float margin = U(kEffRadius + 0.005);
    sc.lo = sc.table_center + b2Vec2(-U(kTableHalfX) + margin, -U(kTableHalfY) + margin);
    sc.hi = sc.table_center + b2Vec2(U(kTableHalfX) - margin, U(kTableHalfY) - margin);
    const bool goal_angle = spec.id == TaskId::PlateSlideSide;  // the angle belongs to the goal's cabinet
    sc.fx = Frame(sc.table_center + U(spec.ax + fv.object_dx, spec.ay + fv.object_dy),
                  static_cast<float>(fv.object_dtheta + (goal_angle ? 0.0 : spec.angle)));
    const b2Vec2 goal = sc.table_center + U(spec.gx + fv.goal_dx, spec.gy + fv.goal_dy);
    sc.gx = Frame(goal, static_cast<float>(goal_angle ? spec.angle : 0.0));

    // table rim: everything stays on the table
    const double rim = 0.02;
    add_static_box(sc, sc.table_center + U(0, kTableHalfY + rim), kTableHalfX + 2 * rim, rim, 0.0f);
    add_static_box(sc, sc.table_center + U(0, -kTableHalfY - rim), kTableHalfX + 2 * rim, rim, 0.0f);
    add_static_box(sc, sc.table_center + U(kTableHalfX + rim, 0), rim, kTableHalfY, 0.0f);
    add_static_box(sc, sc.table_center + U(-kTableHalfX - rim, 0), rim, kTableHalfY, 0.0f);

    sc.eff_start = sc.table_center + U(fv.arm_dx, kEffStartY + fv.arm_dy);
    sc.eff_start.x = std::clamp(sc.eff_start.x, sc.lo.x, sc.hi.x);
    sc.eff_start.y = std::clamp(sc.eff_start.y, sc.lo.y, sc.hi.y);

    switch (task) {
        case TaskId::Reach: build_reach(sc); break;
        case TaskId::Push: build_free_object(sc, true, goal, geom::marker_r); break;
        case TaskId::PickPlace: build_pick_place(sc, goal); break;
        case TaskId::ButtonPress: build_button(sc, false); break;
        case TaskId::ButtonPressWall: build_button(sc, true); break;
        case TaskId::DrawerOpen: build_drawer(sc, false); break;
        case TaskId::DrawerClose: build_drawer(sc, true); break;
        case TaskId::DoorOpen: build_door(sc, false, false); break;
        case TaskId::DoorLock: build_door(sc, true, false); break;
        case TaskId::DoorUnlock: build_door(sc, true, true); break;
        case TaskId::LeverPull: build_lever(sc); break;
        case TaskId::PlateSlide: build_plate_slide(sc, goal); break;
        case TaskId::PlateSlideBack: build_plate_slide_back(sc, goal); break;
        case TaskId::WindowOpen: build_window(sc, false); break;
        case TaskId::WindowClose: build_window(sc, true); break;
        case TaskId::FaucetOpen: build_faucet(sc); break;
        case TaskId::DialTurn: build_dial(sc); break;
        case TaskId::SweepInto: build_free_object(sc, false, goal, kHoleRadius); break;
        case TaskId::HandlePress:
        case TaskId::HandlePressSide: build_handle(sc); break;
        case TaskId::DoorClose: build_door(sc, false, false, 1.2); break;
        case TaskId::FaucetClose: build_faucet(sc, true); break;
        case TaskId::HandlePull: build_handle(sc, true); break;
        case TaskId::PlateSlideSide: build_plate_slide(sc, goal); break;
    }

    // the effector last, after the task bodies, in the body list order the
    // replay hash relies on
    b2Body* eff = sc.world.add_body(b2_dynamicBody, sc.eff_start, BodyParams{.fixed_rotation = true});
    FixtureParams ef;
    ef.density = static_cast<float>(kEffDensity);
    ef.friction = 0.05f;  // a smooth pusher: objects move along the contact normal
    ef.category = kCatEffector;
    ef.mask = kMaskEffector;
    World::add_circle(eff, U(kEffRadius), ef);
    sc.effector = eff;
    for (b2Body* b = sc.world->GetBodyList(); b != nullptr; b = b->GetNext())
        if (b != eff && World::colliding_overlap(eff, b))
            throw InvalidArgument("TabletopEnv: the effector start overlaps the '" + std::string(spec.name) +
                                  "' scene; reduce the arm_start or object_pose ranges");

    if (fv.distractors_on) place_distractors(sc, dr, fv.distractor_seed, max_tries);
    return sc;
}

}  // namespace mpirl::envs::detail::tabletop
