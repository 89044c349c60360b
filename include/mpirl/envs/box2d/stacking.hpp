// mpirl/envs/box2d/stacking.hpp
// Block Stacking simulated with Box2D: a side view with gravity, a two-finger
// gripper and 5 coloured blocks, with the tasks, colours, layouts, grip
// mapping and success test of the analytic BlockStacking (SPiRL, Pertsch et
// al. 2021; MPIRL appendix B.2), whose header provides them.
//
// Length scale. The task is specified in metres with blocks of half-size
// 0.04. Box2D 2.4 is built for objects of 0.1 to 10 m: its linear slop
// (0.005 m) and polygon skin (0.01 m) would be an eighth of such a block and
// break the success test's 5 mm height tolerance. So the world is simulated
// `length_scale` (default 10) times larger, with gravity and forces scaled by
// the same factor, so motion in task metres and seconds is unchanged (free
// fall, toppling and dt * sqrt(g / L) are scale invariant). Every shape is
// also shrunk by the skin so that collision surfaces sit at the nominal
// sizes: a block resting on another has dz = 0.08 to within 0.5 mm. The API
// speaks task metres, kilograms and Newtons only.
//
// Copies and checkpoints. A b2World cannot be copied, but it is deterministic:
// the same bodies built in the same order and stepped with the same inputs
// give bit-identical states. So the environment keeps the configuration its
// episode started from and the actions taken since, and a copy (or a load)
// rebuilds that world and replays them (about 20 us per elapsed step). This
// makes Box2DBlockStacking copyable (rl::VecEnv and the IRL methods keep one
// copy per vectorised environment) and checkpointable mid-episode.
//
// The side-view render and PNG output are defined in stacking_render.hpp
// (included at the end).
#pragma once

#include <box2d/b2_distance.h>
#include <box2d/box2d.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "mpirl/core/environment.hpp"
#include "mpirl/core/error.hpp"
#include "mpirl/core/image.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/envs/block_stacking.hpp"
#include "mpirl/envs/box2d/world.hpp"

namespace mpirl::envs {

/// Settings of Box2DBlockStacking. Lengths in metres, times in seconds,
/// masses in kg and forces in N, all at task scale (conversion to Box2D
/// units is internal).
struct Box2DStackingOptions {
    // ---- episode (as BlockStackingOptions) ----
    Index horizon = 500;                ///< steps per episode, then truncation (the paper: 500)
    bool terminate_on_success = false;  ///< off by default: episodes run to the horizon
    BlockStackingReward reward = BlockStackingReward::Sparse;
    bool random_gripper_start = false;  ///< start y uniform over the workspace (SPiRL: fixed at 0)

    // ---- control ----
    double max_step = 0.05;     ///< palm target displacement per step at |action| = 1, per axis (m)
    double control_dt = 0.1;    ///< simulated seconds per step
    int substeps = 8;           ///< Box2D steps per environment step (dt = control_dt / substeps)
    int velocity_iterations = 8;
    int position_iterations = 3;
    double finger_speed = 0.3;  ///< largest rate of change of the finger opening (m/s)

    // ---- physics ----
    double length_scale = 10.0;    ///< Box2D metres per task metre (see the header comment)
    double gravity = 9.8;          ///< m/s^2, downwards
    double block_mass = 0.1;       ///< kg per block
    double finger_mass = 0.05;     ///< kg per finger
    double palm_mass = 0.2;        ///< kg
    double block_friction = 0.8;   ///< Box2D friction coefficient of blocks, table and walls
    double finger_friction = 1.5;  ///< mixed with block_friction as sqrt(a * b) = 1.1
    double grip_force = 5.0;       ///< N each finger squeezes with at most (a block needs m g / (2 mu) = 0.45)
    double arm_force = 40.0;       ///< N the arm drives the palm with at most
    double arm_correction = 0.5;   ///< Box2D motor-joint position correction per substep, in (0, 1]
};

/// The scene in task metres. Gripper fields as in BlockStackingState (the
/// palm's underside centre; fingers hang 0.14 below it); blocks also carry
/// their angle, since Box2D blocks can tilt and topple.
struct Box2DStackingState {
    double gripper_y = 0.0;
    double gripper_z = BlockStacking::start_z;
    double velocity_y = 0.0;  ///< palm velocity, m/s
    double velocity_z = 0.0;
    double opening = BlockStacking::max_opening;  ///< gap between the fingers' inner faces
    int grip_command = 1;                         ///< last mapped grip command: +1 open, 0 close, -1 squeeze
    int held = -1;  ///< colour index of the block both fingers touch while closed, -1 when none
    std::array<double, num_block_colors> block_y{};
    std::array<double, num_block_colors> block_z{};
    std::array<double, num_block_colors> block_angle{};  ///< radians, counter-clockwise
    Index t = 0;                                          ///< steps taken in this episode
};

namespace detail::box2d_stacking {

/// True if a fixture of `a` and one of `b` overlap by more than `tolerance`
/// (Box2D metres) beyond their skins: shapes that merely touch, as resting
/// ones do, pass.
inline bool interpenetrate(const b2Body* a, const b2Body* b, float tolerance) {
    for (const b2Fixture* fa = a->GetFixtureList(); fa != nullptr; fa = fa->GetNext())
        for (const b2Fixture* fb = b->GetFixtureList(); fb != nullptr; fb = fb->GetNext()) {
            b2DistanceInput in;
            in.proxyA.Set(fa->GetShape(), 0);
            in.proxyB.Set(fb->GetShape(), 0);
            in.transformA = a->GetTransform();
            in.transformB = b->GetTransform();
            in.useRadii = false;  // distance between the cores
            b2SimplexCache cache;
            cache.count = 0;
            b2DistanceOutput out;
            b2Distance(&out, &cache, &in);
            const float skins = fa->GetShape()->m_radius + fb->GetShape()->m_radius;
            if (out.distance < skins - tolerance) return true;
        }
    return false;
}

}  // namespace detail::box2d_stacking

/// Block Stacking in Box2D; models mpirl::MultiTaskEnvironment.
///
/// Scene (side view; y to the right, z up, table top at z = 0, walls at
/// y = +-0.6): the analytic env's 5 blocks and layouts, now dynamic bodies.
/// The gripper is a palm (a dynamic body driven toward a commanded target by
/// a force-limited Box2D motor joint: velocity control that yields at
/// contact) with two fingers on prismatic joints, coupled by a gear joint to
/// move symmetrically, whose motors squeeze with at most grip_force. Blocks
/// are held by finger friction only: no weld.
///
/// Action (3, clipped to [-1, 1]): (dy, dz, grip). The palm target is the
/// palm's position plus max_step * (dy, dz), clamped to the workspace; it is
/// reached over the step's substeps. grip: BlockStacking::map_grip (SPiRL's
/// mapping with hysteresis; +1 opens to 0.12, 0 closes to 0.04, -1 squeezes
/// to 0); the fingers move toward that opening at finger_speed.
///
/// Observation (22): entries 0..16 as BlockStacking's (gripper y, z, vy, vz,
/// finger opening, grip command, held flag, then y, z of each block in colour
/// order blue, green, white, purple, black), then the 5 block angles (rad).
///
/// Tasks and success: BlockStacking's (task_index, task_pick, task_place;
/// stacked_on within |dy| < 0.04, |dz - 0.08| < 0.005, no block held, fingers
/// open wider than 0.09, palm more than 0.2 above the pick block).
///
/// Determinism: reset builds a fresh Box2D world, so one seed and one action
/// sequence give bit-identical observations on one build. reset draws the
/// layout exactly as BlockStacking::reset does, so one seed gives both
/// environments the same layout. A copy, and load, rebuild the episode's
/// world and replay its actions (see the file comment): the copy is in the
/// same state, bit for bit, and continues identically.
class Box2DBlockStacking {
public:
    using Scalar = double;
    using Options = Box2DStackingOptions;
    using State = Box2DStackingState;
    using Analytic = BlockStacking;

    static constexpr int num_blocks = BlockStacking::num_blocks;
    static constexpr Index observation_size = BlockStacking::observation_size + num_blocks;
    static constexpr Index action_size = 3;

    // Gripper geometry, metres (as BlockStacking's, plus the palm's width).
    static constexpr double finger_length = BlockStacking::finger_length;
    static constexpr double finger_thickness = BlockStacking::finger_thickness;
    static constexpr double palm_height = BlockStacking::palm_height;
    static constexpr double palm_half_width = BlockStacking::max_opening / 2 + BlockStacking::finger_thickness;
    // Workspace of the palm reference point: the gripper stays between the
    // walls, under the ceiling, and its fingertips above the table.
    static constexpr double wall_y = BlockStacking::table_half_width;
    static constexpr double palm_y_limit = wall_y - palm_half_width;
    static constexpr double palm_z_min = finger_length;
    static constexpr double palm_z_max = BlockStacking::ceiling;

    explicit Box2DBlockStacking(Options options = {}, Index task = BlockStacking::target_task) : opt_(options) {
        validate(opt_);
        set_task(task);
        actions_.reserve(static_cast<std::size_t>(std::min<Index>(opt_.horizon, 100'000)) * action_size);
    }

    /// A copy in the same state: rebuilds the episode's world and replays its
    /// actions (about 20 us per elapsed step).
    Box2DBlockStacking(const Box2DBlockStacking& other) : opt_(other.opt_), task_(other.task_) {
        actions_.reserve(other.actions_.capacity());
        if (other.built()) replay(other.start_, other.actions_, other.done_);
    }
    Box2DBlockStacking& operator=(const Box2DBlockStacking& other) {
        if (this != &other) {
            Box2DBlockStacking copy(other);
            *this = std::move(copy);
        }
        return *this;
    }
    Box2DBlockStacking(Box2DBlockStacking&&) noexcept = default;
    Box2DBlockStacking& operator=(Box2DBlockStacking&&) noexcept = default;
    ~Box2DBlockStacking() = default;

    Index obs_dim() const { return observation_size; }
    Index act_dim() const { return action_size; }
    Index horizon() const { return opt_.horizon; }
    const Options& options() const { return opt_; }
    Index num_tasks() const { return BlockStacking::num_task_pairs; }
    Index task() const { return task_; }

    /// Takes effect at once for success and reward (the layout is sampled at
    /// reset), as in BlockStacking.
    void set_task(Index task) {
        if (task < 0 || task >= BlockStacking::num_task_pairs)
            throw InvalidArgument("Box2DBlockStacking::set_task: task " + std::to_string(task) + " outside [0, " +
                                  std::to_string(BlockStacking::num_task_pairs) + ")");
        task_ = task;
    }

    /// New episode: BlockStacking's layout distribution (same draws from
    /// `rng`), gripper open at rest, in a freshly built world.
    Vector<double> reset(Rng& rng) {
        BlockStackingOptions ao;
        ao.random_gripper_start = opt_.random_gripper_start;
        BlockStacking layout(ao, task_);
        layout.reset(rng);
        const BlockStackingState& a = layout.state();
        State s;
        s.gripper_y = std::clamp(a.gripper_y, -palm_y_limit, palm_y_limit);
        s.gripper_z = a.gripper_z;
        s.block_y = a.block_y;
        s.block_z = a.block_z;
        build(s);
        return observation();
    }

    /// Rebuilds the world in configuration `s` (bodies at rest unless the
    /// gripper velocity is set; t, grip command as given; `held` is ignored:
    /// contacts decide it); for tests and figures. InvalidArgument if a body
    /// leaves the workspace, bodies interpenetrate or the opening is out of
    /// range (the environment then needs a reset); NumericError for NaN/inf.
    Vector<double> reset_to(const State& s) {
        check_state(s);
        check_time(s);
        build(s);
        // Interpenetrating bodies would be flung apart by the solver; allow
        // 1 mm, the scale of resting contacts and rounding in given states.
        const auto tol = static_cast<float>(0.001 * opt_.length_scale);
        const auto deep = [tol](const b2Body* a, const b2Body* b) {
            return detail::box2d_stacking::interpenetrate(a, b, tol);
        };
        const auto clash = [&]() -> std::string {
            const std::array<const b2Body*, 3> gripper{palm_, left_, right_};
            for (std::size_t b = 0; b < static_cast<std::size_t>(num_blocks); ++b) {
                const std::string name = "block " + std::string(block_color_name(static_cast<BlockColor>(b)));
                for (std::size_t c = 0; c < b; ++c)
                    if (deep(blocks_[b], blocks_[c]))
                        return name + " interpenetrates block " +
                               std::string(block_color_name(static_cast<BlockColor>(c)));
                for (const b2Body* part : gripper)
                    if (deep(blocks_[b], part)) return name + " interpenetrates the gripper";
            }
            return {};
        }();
        if (!clash.empty()) {
            world_.reset();
            throw InvalidArgument("Box2DBlockStacking::reset_to: " + clash);
        }
        return observation();
    }

    StepResult<double> step(const Vector<double>& action) {
        Vector<double> obs(observation_size);
        StepResult<double> r = step_into(action, obs);
        r.obs = std::move(obs);
        return r;
    }

    /// As step, but writes the observation into `obs` (resized only if its
    /// size is wrong) and leaves the returned StepResult::obs empty: no heap
    /// allocation per step.
    template <class Derived>
    StepResult<double> step_into(const Eigen::MatrixBase<Derived>& action, Vector<double>& obs) {
        check_action(action, action_size, "Box2DBlockStacking");
        if (!built()) throw StateError("Box2DBlockStacking::step: call reset() (or reset_to) before the first step");
        if (episode_over()) throw StateError("Box2DBlockStacking::step: the episode is over; call reset()");
        simulate(static_cast<double>(action(0)), static_cast<double>(action(1)), static_cast<double>(action(2)));

        StepResult<double> r;
        const State s = state();
        if (obs.size() != observation_size) obs.resize(observation_size);
        write_observation(s, obs);
        if (!obs.allFinite())
            throw NumericError("Box2DBlockStacking::step: the simulation produced a non-finite state at step " +
                               std::to_string(t_));
        r.success = success_test(s, task_);
        r.reward = reward_of(s, r.success);
        r.terminated = opt_.terminate_on_success && r.success;
        r.truncated = !r.terminated && t_ >= opt_.horizon;
        done_ = r.terminated;
        return r;
    }

    /// The episode has ended (horizon reached, or success with
    /// terminate_on_success); step throws until the next reset.
    bool episode_over() const { return done_ || t_ >= opt_.horizon; }

    /// The current scene.
    State state() const {
        if (!built()) throw StateError("Box2DBlockStacking::state: call reset() first");
        const double k = opt_.length_scale;
        State s;
        s.gripper_y = palm_->GetPosition().x / k;
        s.gripper_z = palm_->GetPosition().y / k;
        s.velocity_y = palm_->GetLinearVelocity().x / k;
        s.velocity_z = palm_->GetLinearVelocity().y / k;
        s.opening = (right_->GetPosition().x - left_->GetPosition().x) / k - finger_thickness;
        s.grip_command = grip_command_;
        s.held = held_block();
        for (std::size_t b = 0; b < static_cast<std::size_t>(num_blocks); ++b) {
            s.block_y[b] = blocks_[b]->GetPosition().x / k;
            s.block_z[b] = blocks_[b]->GetPosition().y / k;
            s.block_angle[b] = blocks_[b]->GetAngle();
        }
        s.t = t_;
        return s;
    }

    Vector<double> observation() const { return observation_of(state()); }

    /// The observation of a scene (layout in the class comment).
    static Vector<double> observation_of(const State& s) {
        Vector<double> o(observation_size);
        write_observation(s, o);
        return o;
    }

    /// Writes the observation of `s` into `o` (which must hold 22 entries).
    static void write_observation(const State& s, Vector<double>& o) {
        check_shape(o, observation_size, 1, "Box2DBlockStacking::write_observation");
        o(0) = s.gripper_y;
        o(1) = s.gripper_z;
        o(2) = s.velocity_y;
        o(3) = s.velocity_z;
        o(4) = s.opening;
        o(5) = s.grip_command;
        o(6) = s.held >= 0 ? 1.0 : 0.0;
        for (int b = 0; b < num_blocks; ++b) {
            const auto i = static_cast<std::size_t>(b);
            o(7 + 2 * b) = s.block_y[i];
            o(8 + 2 * b) = s.block_z[i];
            o(BlockStacking::observation_size + b) = s.block_angle[i];
        }
    }

    /// BlockStacking's success test of `task` on scene `s`.
    static bool success_test(const State& s, Index task) {
        const auto p = static_cast<std::size_t>(BlockStacking::task_pick(task));
        const auto q = static_cast<std::size_t>(BlockStacking::task_place(task));
        BlockStackingState a;
        a.block_y = s.block_y;
        a.block_z = s.block_z;
        return BlockStacking::stacked_on(a, p, q) && s.held < 0 && s.opening > BlockStacking::open_threshold &&
               s.gripper_z - s.block_z[p] > BlockStacking::lift_clearance;
    }

    /// The success test of the current task on the current scene.
    bool success() const { return success_test(state(), task_); }

    /// A hash of the full Box2D state (positions, angles and velocities of
    /// every body): equal for two runs exactly when they are bit-identical.
    std::uint64_t state_hash() const {
        if (!built()) throw StateError("Box2DBlockStacking::state_hash: call reset() first");
        return world_->state_hash();
    }

    /// The episode under `prefix` for checkpoints: the task, the
    /// configuration the episode's world was built from (by reset or
    /// reset_to), the actions since, whether it ended, and a hash of the
    /// physical state that load checks after replaying. The options are not
    /// saved: load into an environment built with the same
    /// Box2DStackingOptions (a mismatch is caught by the horizon and
    /// state-hash checks).
    void save(ArchiveWriter& w, std::string_view prefix) const {
        const std::string b(prefix);
        w.write_i64(b + ".horizon", opt_.horizon);
        w.write_i64(b + ".task", task_);
        w.write_bool(b + ".started", built());
        if (!built()) return;
        const State& s = start_;
        const double gripper[] = {s.gripper_y, s.gripper_z, s.velocity_y, s.velocity_z, s.opening};
        w.write_span(b + ".start.gripper", gripper, std::size(gripper));
        w.write_i64(b + ".start.grip_command", s.grip_command);
        w.write_span(b + ".start.block_y", s.block_y.data(), s.block_y.size());
        w.write_span(b + ".start.block_z", s.block_z.data(), s.block_z.size());
        w.write_span(b + ".start.block_angle", s.block_angle.data(), s.block_angle.size());
        w.write_i64(b + ".start.t", s.t);
        w.write_i64(b + ".t", t_);
        w.write_span(b + ".actions", actions_.data(), actions_.size());
        w.write_bool(b + ".done", done_);
        w.write_u64(b + ".state_hash", state_hash());
    }

    /// Restores what save wrote: rebuilds the world and replays the actions
    /// (FormatError naming the field on a mismatch; the environment is
    /// unchanged when load throws).
    void load(ArchiveReader& r, std::string_view prefix) {
        const std::string b(prefix);
        if (r.read_i64(b + ".horizon") != opt_.horizon) r.fail(b + ".horizon", "differs from this environment's");
        const auto task = r.read_i64(b + ".task");
        if (task < 0 || task >= BlockStacking::num_task_pairs) r.fail(b + ".task", "is outside [0, 20)");
        Box2DBlockStacking next(opt_, static_cast<Index>(task));
        if (r.read_bool(b + ".started")) {
            State s;
            double gripper[5];
            r.read_span(b + ".start.gripper", gripper, std::size(gripper));
            s.gripper_y = gripper[0];
            s.gripper_z = gripper[1];
            s.velocity_y = gripper[2];
            s.velocity_z = gripper[3];
            s.opening = gripper[4];
            const auto grip = r.read_i64(b + ".start.grip_command");
            if (grip < -1 || grip > 1) r.fail(b + ".start.grip_command", "must be -1, 0 or 1");
            s.grip_command = static_cast<int>(grip);
            r.read_span(b + ".start.block_y", s.block_y.data(), s.block_y.size());
            r.read_span(b + ".start.block_z", s.block_z.data(), s.block_z.size());
            r.read_span(b + ".start.block_angle", s.block_angle.data(), s.block_angle.size());
            const auto t0 = r.read_i64(b + ".start.t");
            if (t0 < 0 || t0 >= opt_.horizon) r.fail(b + ".start.t", "is outside [0, horizon)");
            s.t = static_cast<Index>(t0);
            const auto t = r.read_i64(b + ".t");
            if (t < t0 || t > opt_.horizon) r.fail(b + ".t", "is outside [start.t, horizon]");
            std::vector<double> actions(static_cast<std::size_t>(t - t0) * action_size);
            r.read_span(b + ".actions", actions.data(), actions.size());
            for (double a : actions)
                if (!std::isfinite(a)) r.fail(b + ".actions", "holds a non-finite value");
            const bool done = r.read_bool(b + ".done");
            const auto hash = r.read_u64(b + ".state_hash");
            try {
                check_state(s);
                next.replay(s, actions, done);
            } catch (const Error& e) {
                r.fail(b + ".start", std::string("does not replay in this environment: ") + e.what());
            }
            if (next.state_hash() != hash)
                r.fail(b + ".state_hash", "does not match the replayed episode (other options or another build?)");
        }
        *this = std::move(next);
    }

    /// Side view of the scene: table, walls, blocks in BlockStacking's
    /// colours (rotated as simulated), palm and fingers; `width` pixels
    /// across the 1.3 m wide scene (the analytic render's framing).
    /// (The rendering code is in stacking_render.hpp.)
    Image render(int width = 520) const;

    /// Renders the scene and writes it as a PNG (IoError if not writable).
    void save_png(const std::filesystem::path& path, int width = 520) const;

private:
    // False before the first reset, after a rejected reset_to, and in a
    // moved-from environment (whose World is then empty).
    bool built() const { return world_ && world_->valid(); }

    // Box2D masses follow from density times the core area (the skin does
    // not count), so choose densities that give the masses asked for.
    static double density_for(double mass, double hx, double hy, double k) {
        const double skin = b2_polygonRadius;
        return mass / ((2.0 * hx * k - 2.0 * skin) * (2.0 * hy * k - 2.0 * skin));
    }

    static void validate(const Options& o) {
        const auto need = [](bool ok, const std::string& msg) {
            if (!ok) throw InvalidArgument("Box2DStackingOptions: " + msg);
        };
        const auto number = [](double v) {
            char buf[32];
            std::snprintf(buf, sizeof buf, "%g", v);
            return std::string(buf);
        };
        // Every option here reaches Box2D as a float: finite and positive as
        // a float (see finite_as_float), not only as a double.
        const auto positive = [&](double v, const char* name) {
            need(mpirl::detail::positive_as_float(v),
                 std::string(name) + " must be finite and > 0 as a float (in [1.2e-38, 3.4e38]), got " + number(v));
        };
        const auto finite = [&](double v, const char* name) {
            need(mpirl::detail::finite_as_float(v), std::string(name) + " must be finite as a float, got " + number(v));
        };
        need(o.horizon >= 1, "horizon must be >= 1, got " + std::to_string(o.horizon));
        positive(o.max_step, "max_step");
        positive(o.control_dt, "control_dt");
        need(o.substeps >= 1 && o.substeps <= 1000, "substeps must be in [1, 1000], got " + std::to_string(o.substeps));
        need(o.velocity_iterations >= 1 && o.position_iterations >= 1, "solver iterations must be >= 1");
        positive(o.finger_speed, "finger_speed");
        // Below 3 the 5 mm half-thickness of a finger is thinner than Box2D's
        // 1 cm polygon skin.
        need(o.length_scale >= 3.0 && o.length_scale <= 100.0,
             "length_scale must be in [3, 100], got " + std::to_string(o.length_scale));
        need(std::isfinite(o.gravity) && o.gravity >= 0.0, "gravity must be finite and >= 0");
        positive(o.block_mass, "block_mass");
        positive(o.finger_mass, "finger_mass");
        positive(o.palm_mass, "palm_mass");
        need(std::isfinite(o.block_friction) && o.block_friction >= 0.0, "block_friction must be finite and >= 0");
        need(std::isfinite(o.finger_friction) && o.finger_friction >= 0.0, "finger_friction must be finite and >= 0");
        positive(o.grip_force, "grip_force");
        positive(o.arm_force, "arm_force");
        need(o.arm_correction > 0.0 && o.arm_correction <= 1.0, "arm_correction must be in (0, 1]");
        // The values build() and simulate() hand to Box2D, in its units.
        const double k = o.length_scale;
        positive(o.control_dt / o.substeps, "control_dt / substeps");
        finite(o.gravity * k, "gravity (in Box2D units)");
        positive(0.5 * o.finger_speed * k, "finger_speed (in Box2D units)");
        positive(o.grip_force * k, "grip_force (in Box2D units)");
        positive(o.arm_force * k, "arm_force (in Box2D units)");
        finite(o.block_friction, "block_friction");
        finite(o.finger_friction, "finger_friction");
        positive(density_for(o.block_mass, BlockStacking::block_half, BlockStacking::block_half, k), "block_mass (as a density)");
        positive(density_for(o.palm_mass, palm_half_width, palm_height / 2, k), "palm_mass (as a density)");
        positive(density_for(o.finger_mass, finger_thickness / 2, finger_length / 2, k), "finger_mass (as a density)");
    }

    static void check_state(const State& s) {
        const auto finite = [](double v, const char* name) {
            if (!std::isfinite(v)) throw NumericError(std::string("Box2DBlockStacking::reset_to: ") + name + " is not finite");
        };
        finite(s.gripper_y, "gripper_y");
        finite(s.gripper_z, "gripper_z");
        finite(s.velocity_y, "velocity_y");
        finite(s.velocity_z, "velocity_z");
        finite(s.opening, "opening");
        for (std::size_t b = 0; b < static_cast<std::size_t>(num_blocks); ++b) {
            finite(s.block_y[b], "block_y");
            finite(s.block_z[b], "block_z");
            finite(s.block_angle[b], "block_angle");
        }
        const auto bad = [](const std::string& what) { throw InvalidArgument("Box2DBlockStacking::reset_to: " + what); };
        if (s.opening < 0.0 || s.opening > BlockStacking::max_opening)
            bad("opening " + std::to_string(s.opening) + " outside [0, 0.12]");
        // 2 mm of slack: a simulated gripper pressed on the table or a wall
        // sits a little past the limits its target is clamped to.
        if (std::abs(s.gripper_y) > palm_y_limit + 0.002 || s.gripper_z < palm_z_min - 0.002 ||
            s.gripper_z > palm_z_max + 0.002)
            bad("gripper (" + std::to_string(s.gripper_y) + ", " + std::to_string(s.gripper_z) +
                ") outside the workspace |y| <= 0.53, 0.14 <= z <= 0.7");
        if (s.grip_command < -1 || s.grip_command > 1) bad("grip_command must be -1, 0 or 1");
        for (std::size_t b = 0; b < static_cast<std::size_t>(num_blocks); ++b)
            if (std::abs(s.block_y[b]) > wall_y - BlockStacking::block_half + 1e-9 ||
                s.block_z[b] < BlockStacking::block_half - 0.001)  // resting blocks sink by the slop
                bad("block " + std::string(block_color_name(static_cast<BlockColor>(b))) +
                    " outside the table (centre within |y| <= 0.56, z >= 0.039)");
    }

    void check_time(const State& s) const {
        if (s.t < 0 || s.t >= opt_.horizon)
            throw InvalidArgument("Box2DBlockStacking::reset_to: t = " + std::to_string(s.t) + " outside [0, horizon)");
    }

    // The block both fingers touch while the gripper is closed on it.
    int held_block() const {
        if (grip_command_ > 0) return -1;
        for (std::size_t b = 0; b < static_cast<std::size_t>(num_blocks); ++b)
            if (mpirl::detail::World::touching(left_, blocks_[b]) && mpirl::detail::World::touching(right_, blocks_[b]))
                return static_cast<int>(b);
        return -1;
    }

    double reward_of(const State& s, bool success) const {
        if (opt_.reward == BlockStackingReward::Sparse) return success ? 1.0 : 0.0;
        // BlockStacking's staged values, on the simulated scene.
        const auto p = static_cast<std::size_t>(BlockStacking::task_pick(task_));
        const auto q = static_cast<std::size_t>(BlockStacking::task_place(task_));
        constexpr double half = BlockStacking::block_half;
        if (success) return 2.0;
        const bool held = s.held == static_cast<int>(p);
        if (held && std::abs(s.block_y[p] - s.block_y[q]) < half &&
            s.block_z[p] - s.block_z[q] > BlockStacking::block_width - BlockStacking::stack_tolerance_z)
            return 0.75;
        if (held && s.block_z[p] > half + (std::sqrt(3.0) - 1.0) * half) return 0.25;
        const double above = s.gripper_z - s.block_z[p];
        if (std::abs(s.gripper_y - s.block_y[p]) < BlockStacking::block_width && above > 0.16 && above < 0.22)
            return 0.125;
        return 0.0;
    }

    // One control step of the physics from a checked action (recorded for
    // copies and checkpoints).
    void simulate(double a0, double a1, double a2) {
        actions_.push_back(a0);
        actions_.push_back(a1);
        actions_.push_back(a2);
        const double k = opt_.length_scale;
        const double ay = std::clamp(a0, -1.0, 1.0);
        const double az = std::clamp(a1, -1.0, 1.0);
        grip_command_ = BlockStacking::map_grip(std::clamp(a2, -1.0, 1.0), grip_command_);
        const double half_target = 0.5 * BlockStacking::target_opening(grip_command_) * k;

        const b2Vec2 start = palm_->GetPosition();
        const double ty = std::clamp(start.x / k + ay * opt_.max_step, -palm_y_limit, palm_y_limit) * k;
        const double tz = std::clamp(start.y / k + az * opt_.max_step, palm_z_min, palm_z_max) * k;
        const double h = opt_.control_dt / opt_.substeps;
        const double finger_vmax = 0.5 * opt_.finger_speed * k;
        for (int j = 1; j <= opt_.substeps; ++j) {
            // Moving the target across the substeps gives the palm a steady
            // velocity instead of a jump at every control step.
            const double f = static_cast<double>(j) / opt_.substeps;
            arm_->SetLinearOffset(b2Vec2(static_cast<float>(start.x + f * (ty - start.x)),
                                         static_cast<float>(start.y + f * (tz - start.y))));
            for (b2PrismaticJoint* joint : {left_joint_, right_joint_}) {
                const double err = half_target - joint->GetJointTranslation();
                joint->SetMotorSpeed(static_cast<float>(std::clamp(err / (2.0 * h), -finger_vmax, finger_vmax)));
            }
            world_->step(static_cast<float>(h), opt_.velocity_iterations, opt_.position_iterations);
        }
        ++t_;
    }

    // Rebuilds the world from `start` and replays `actions`; the episode ends
    // as `done` says (a success that ended it under another task setting
    // would not be recomputed the same way).
    void replay(const State& start, const std::vector<double>& actions, bool done) {
        build(start);
        for (std::size_t k = 0; k + action_size <= actions.size(); k += action_size)
            simulate(actions[k], actions[k + 1], actions[k + 2]);
        done_ = done;
    }

    void build(const State& s) {
        const double k = opt_.length_scale;
        const auto m = [k](double x) { return static_cast<float>(x * k); };
        const float skin = b2_polygonRadius;
        world_.emplace(b2Vec2(0.0f, static_cast<float>(-opt_.gravity * k)));
        mpirl::detail::World& w = *world_;
        start_ = s;
        actions_.clear();
        t_ = s.t;
        done_ = false;
        grip_command_ = s.grip_command;

        const auto density = [&](double mass, double hx, double hy) {
            return static_cast<float>(density_for(mass, hx, hy, k));
        };
        const auto box = [&](b2Body* body, double hx, double hy, const mpirl::detail::FixtureParams& f, double cy = 0.0) {
            mpirl::detail::World::add_box(body, m(hx) - skin, m(hy) - skin, f, b2Vec2(0.0f, m(cy)));
        };
        const auto static_box = [&](double y0, double y1, double z0, double z1, const mpirl::detail::FixtureParams& f) {
            mpirl::detail::World::add_box(w.ground(), m(0.5 * (y1 - y0)) - skin, m(0.5 * (z1 - z0)) - skin, f,
                                   b2Vec2(m(0.5 * (y0 + y1)), m(0.5 * (z0 + z1))));
        };

        constexpr std::uint16_t scene_bits = 0x0001, gripper_bits = 0x0002;
        mpirl::detail::FixtureParams scenery;
        scenery.friction = static_cast<float>(opt_.block_friction);
        scenery.category = scene_bits;
        static_box(-wall_y - 0.05, wall_y + 0.05, -0.1, 0.0, scenery);  // table
        static_box(-wall_y - 0.05, -wall_y, 0.0, BlockStacking::ceiling + 0.2, scenery);
        static_box(wall_y, wall_y + 0.05, 0.0, BlockStacking::ceiling + 0.2, scenery);

        mpirl::detail::FixtureParams block = scenery;
        constexpr double half = BlockStacking::block_half;
        block.density = density(opt_.block_mass, half, half);
        for (std::size_t b = 0; b < static_cast<std::size_t>(num_blocks); ++b) {
            blocks_[b] = w.add_body(b2_dynamicBody, b2Vec2(m(s.block_y[b]), m(s.block_z[b])),
                                    mpirl::detail::BodyParams{.angle = static_cast<float>(s.block_angle[b])});
            box(blocks_[b], half, half, block);
        }

        // The gripper's parts never collide with each other, and the arm
        // carries their weight (gravity scale 0) as a position-controlled
        // robot arm would; sleeping would freeze them between commands.
        mpirl::detail::FixtureParams part;
        part.friction = static_cast<float>(opt_.finger_friction);
        part.category = gripper_bits;
        part.mask = static_cast<std::uint16_t>(~gripper_bits);
        palm_ = w.add_body(b2_dynamicBody, b2Vec2(m(s.gripper_y), m(s.gripper_z)),
                           mpirl::detail::BodyParams{.fixed_rotation = true});
        part.density = density(opt_.palm_mass, palm_half_width, palm_height / 2);
        box(palm_, palm_half_width, palm_height / 2, part, palm_height / 2);
        palm_->SetGravityScale(0.0f);
        palm_->SetSleepingAllowed(false);
        palm_->SetLinearVelocity(b2Vec2(m(s.velocity_y), m(s.velocity_z)));

        part.density = density(opt_.finger_mass, finger_thickness / 2, finger_length / 2);
        const float fz = m(s.gripper_z - finger_length / 2);
        const float travel = m(BlockStacking::max_opening / 2);
        b2Body** fingers[2] = {&left_, &right_};
        b2PrismaticJoint** joints[2] = {&left_joint_, &right_joint_};
        for (int side = 0; side < 2; ++side) {
            const double sign = side == 0 ? -1.0 : 1.0;
            // Joint translation 0 is the closed pose (inner faces touching);
            // positive opens, on both sides.
            b2Body* finger = w.add_body(b2_dynamicBody, b2Vec2(m(s.gripper_y + sign * finger_thickness / 2), fz));
            box(finger, finger_thickness / 2, finger_length / 2, part);
            finger->SetGravityScale(0.0f);
            finger->SetSleepingAllowed(false);
            b2PrismaticJoint* joint = w.add_prismatic(palm_, finger, finger->GetPosition(),
                                                      b2Vec2(static_cast<float>(sign), 0.0f), 0.0f, travel);
            joint->EnableMotor(true);
            joint->SetMaxMotorForce(static_cast<float>(opt_.grip_force * k));
            joint->SetMotorSpeed(0.0f);
            finger->SetTransform(b2Vec2(m(s.gripper_y + sign * (s.opening + finger_thickness) / 2), fz), 0.0f);
            finger->SetLinearVelocity(palm_->GetLinearVelocity());
            *fingers[side] = finger;
            *joints[side] = joint;
        }
        // A parallel gripper's fingers move symmetrically: without this
        // coupling two force-saturated finger motors let a grasped block
        // drift sideways between them.
        b2GearJointDef gear;
        gear.bodyA = left_;
        gear.bodyB = right_;
        gear.joint1 = left_joint_;
        gear.joint2 = right_joint_;
        gear.ratio = -1.0f;
        w->CreateJoint(&gear);

        b2MotorJointDef arm;
        arm.Initialize(w.ground(), palm_);
        arm.maxForce = static_cast<float>(opt_.arm_force * k);
        arm.maxTorque = 0.0f;
        arm.correctionFactor = static_cast<float>(opt_.arm_correction);
        arm.collideConnected = true;  // the palm still rests on the table and walls
        arm_ = static_cast<b2MotorJoint*>(w->CreateJoint(&arm));
    }

    Options opt_;
    Index task_ = BlockStacking::target_task;
    Index t_ = 0;
    bool done_ = false;
    int grip_command_ = 1;
    std::optional<mpirl::detail::World> world_;
    State start_{};                 // the configuration this episode's world was built from
    std::vector<double> actions_;   // the actions since, action_size per step
    std::array<b2Body*, num_block_colors> blocks_{};
    b2Body* palm_ = nullptr;
    b2Body* left_ = nullptr;
    b2Body* right_ = nullptr;
    b2PrismaticJoint* left_joint_ = nullptr;
    b2PrismaticJoint* right_joint_ = nullptr;
    b2MotorJoint* arm_ = nullptr;
};

static_assert(MultiTaskEnvironment<Box2DBlockStacking>, "Box2DBlockStacking must model mpirl::MultiTaskEnvironment");

}  // namespace mpirl::envs

// The rendering members' definitions: included here so that every includer
// of this header can call them.
#include "mpirl/envs/box2d/stacking_render.hpp"
