// mpirl/envs/block_stacking.hpp
// Block Stacking in the (y, z) plane: SPiRL's 2-D block stacking task (Pertsch et al., 2021,
// block_stacking_env.py) as analytic rigid-box physics with a kinematic two-finger gripper.
//
// Five coloured cubes stand on a table; task "pick X, place on Y" for every ordered pair of
// colours (20 tasks). The gripper moves kinematically, is stopped at contact, grasps only a
// block its open fingers close around, and released blocks fall onto the highest support
// below them, toppling off one they overlap by less than half their width. Every number and
// where it comes from is in docs/environments/block_stacking.md.
//
// The side-view render is defined in block_stacking_render.hpp (included at the end).
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>
#include <string>
#include <string_view>
#include <utility>

#include "mpirl/core/environment.hpp"
#include "mpirl/core/error.hpp"
#include "mpirl/core/image.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/core/types.hpp"

namespace mpirl::envs {

/// The five block colours; the value is the block's index in the state and
/// the observation. The paper's tasks use purple, blue, green, black, white.
enum class BlockColor : int { Blue = 0, Green = 1, White = 2, Purple = 3, Black = 4 };

inline constexpr int num_block_colors = 5;

/// Lower-case colour name ("blue", "green", "white", "purple", "black").
inline std::string_view block_color_name(BlockColor c) {
    constexpr std::array<std::string_view, num_block_colors> names{"blue", "green", "white", "purple", "black"};
    const int i = static_cast<int>(c);
    if (i < 0 || i >= num_block_colors) throw InvalidArgument("block_color_name: colour index " + std::to_string(i) + " outside [0, 5)");
    return names[static_cast<std::size_t>(i)];
}

/// The colour with this lower-case name; InvalidArgument for any other name.
inline BlockColor block_color_from_name(std::string_view name) {
    for (int i = 0; i < num_block_colors; ++i)
        if (block_color_name(static_cast<BlockColor>(i)) == name) return static_cast<BlockColor>(i);
    throw InvalidArgument("block_color_from_name: unknown colour '" + std::string(name) +
                          "' (expected blue, green, white, purple or black)");
}

/// Task index of "pick `pick`, place it on `place`" in BlockStacking's 20
/// tasks: pick * 4 + (place < pick ? place : place - 1). InvalidArgument if
/// the colours are equal.
constexpr Index block_stacking_task(BlockColor pick, BlockColor place) {
    const int p = static_cast<int>(pick), q = static_cast<int>(place);
    if (p == q || p < 0 || q < 0 || p >= num_block_colors || q >= num_block_colors)
        throw InvalidArgument("block_stacking_task: pick and place must be two different colours");
    return p * (num_block_colors - 1) + (q < p ? q : q - 1);
}

/// How the environment pays its true reward (evaluation and logging only).
enum class BlockStackingReward {
    Sparse,  ///< 1 on every step the success condition holds, else 0
    Staged,  ///< SPiRL's stage values without distance shaping: 0.125 gripper at the pick block's
             ///< pre-grasp pose, 0.25 pick block held and lifted, 0.75 held above the place block,
             ///< 2.0 success
};

/// Behaviour options. Lengths in metres (table surface at z = 0), times in steps.
struct BlockStackingOptions {
    Index horizon = 500;                ///< steps per episode, then truncation (the paper: 500)
    bool terminate_on_success = false;  ///< off by default: episodes run to the horizon
    BlockStackingReward reward = BlockStackingReward::Sparse;
    double max_step = 0.05;      ///< gripper displacement per step of a full (|a| = 1) action, per axis
    double control_dt = 0.1;     ///< seconds per step; only sets the unit of the observed velocity
    double finger_speed = 0.03;  ///< largest change of the finger opening per step
    bool random_gripper_start = false;  ///< start y uniform over the workspace (SPiRL: fixed at 0)
};

/// The complete physical state. `block_y[k]`, `block_z[k]` is the centre of
/// the block of colour k. Exposed for tests and scripted experts; set it
/// with BlockStacking::set_state.
struct BlockStackingState {
    double gripper_y = 0.0;   ///< palm reference point (bottom centre of the palm), m
    double gripper_z = 0.44;  ///< height of the palm's underside above the table, m
    double velocity_y = 0.0;  ///< gripper velocity over the last step, m/s
    double velocity_z = 0.0;
    double opening = 0.12;    ///< gap between the fingers' inner faces, m
    int grip_command = 1;     ///< last mapped grip command: +1 open, 0 close, -1 squeeze
    int held = -1;            ///< colour index of the held block, -1 when none
    std::array<double, num_block_colors> block_y{};
    std::array<double, num_block_colors> block_z{};
    Index t = 0;              ///< steps taken in this episode
    bool operator==(const BlockStackingState&) const = default;
};

namespace detail::stacking {

inline constexpr double eps = 1e-9;  // contact tolerance: surfaces closer than this touch

struct Box {
    double y0, y1, z0, z1;
    double lo(int axis) const { return axis == 0 ? y0 : z0; }
    double hi(int axis) const { return axis == 0 ? y1 : z1; }
};

/// Open intervals overlap by more than the contact tolerance (touching faces do not).
inline bool overlaps(double a0, double a1, double b0, double b1) { return a0 < b1 - eps && b0 < a1 - eps; }
inline bool overlaps_across(const Box& a, const Box& b, int axis) {
    return axis == 0 ? overlaps(a.z0, a.z1, b.z0, b.z1) : overlaps(a.y0, a.y1, b.y0, b.y1);
}
inline bool intersects(const Box& a, const Box& b) {
    return overlaps(a.y0, a.y1, b.y0, b.y1) && overlaps(a.z0, a.z1, b.z0, b.z1);
}

/// The part of displacement `d` along `axis` (0 = y, 1 = z) that the rigid
/// set `movers` can travel before touching an obstacle or leaving [lo, hi].
/// Exact for axis-aligned boxes, so nothing tunnels whatever the step size.
inline double sweep(std::span<const Box> movers, std::span<const Box> obstacles, int axis, double d, double lo,
                    double hi) {
    if (d == 0.0) return 0.0;
    double allowed = std::abs(d);
    for (const Box& m : movers) {
        allowed = std::min(allowed, d > 0 ? hi - m.hi(axis) : m.lo(axis) - lo);
        for (const Box& o : obstacles) {
            if (!overlaps_across(m, o, axis)) continue;
            if (d > 0 && o.lo(axis) >= m.hi(axis) - eps) allowed = std::min(allowed, o.lo(axis) - m.hi(axis));
            if (d < 0 && o.hi(axis) <= m.lo(axis) + eps) allowed = std::min(allowed, m.lo(axis) - o.hi(axis));
        }
    }
    allowed = std::max(allowed, 0.0);
    return d > 0 ? allowed : -allowed;
}

}  // namespace detail::stacking

/// SPiRL's block stacking in its own (y, z) plane. Models MultiTaskEnvironment.
///
/// Action (3): [dy, dz, grip] in [-1, 1] (clipped). The gripper moves by
/// max_step * (dy, dz), stopped at the first contact. grip uses SPiRL's
/// mapping with hysteresis: |grip| in (0.3, 0.7) keeps the previous command,
/// otherwise grip > 0.5 opens (+1), grip < -0.5 squeezes (-1), else closes (0).
/// Fingers move towards the command's opening (0.12, 0.04, 0) at finger_speed.
///
/// Observation (17), one fixed colour order (blue, green, white, purple, black):
///   [0] gripper y  [1] gripper z  [2] vy  [3] vz  [4] finger opening
///   [5] grip command (+1/0/-1)  [6] held flag (1 while a block is held)
///   [7 + 2k] block k's y  [8 + 2k] block k's z   (centres, m; k = colour index)
///
/// Task i is the ordered pair (pick, place) = (i / 4, the (i % 4)-th other
/// colour); see task_index. Success (SPiRL's task_complete): the pick block
/// sits on the place block (|dy| < 0.04 and |dz - 0.08| < 0.005), the fingers
/// are open and the palm is more than 0.2 above the pick block.
class BlockStacking {
public:
    using Scalar = double;
    using State = BlockStackingState;

    // ---- geometry (metres; the table surface is z = 0, the table spans y in [-0.6, 0.6]) ----
    static constexpr int num_blocks = num_block_colors;
    static constexpr double block_half = 0.04;         ///< SPiRL block_size (half the cube's side)
    static constexpr double block_width = 2 * block_half;
    static constexpr double table_half_width = 0.6;    ///< SPiRL table_size 1.2; walls at +-0.6
    static constexpr double spawn_half_range = 0.52;   ///< block centres start in +-(0.6 - 2 * 0.04), as SPiRL
    static constexpr double min_spacing = 0.12;        ///< SPiRL: 2 * (block_size + gripper_width 0.02)
    static constexpr double start_z = 0.44;            ///< SPiRL's start height 1.24 minus the 0.8 table
    static constexpr double ceiling = 0.7;             ///< SPiRL max_height: highest palm position
    static constexpr double finger_length = 0.14;      ///< fingertips are this far below the palm
    static constexpr double finger_thickness = 0.01;
    static constexpr double palm_height = 0.02;
    static constexpr double max_opening = 0.12;        ///< fingers fit between blocks spaced min_spacing
    static constexpr double closed_opening = 0.04;     ///< grip command 0 closes to this
    static constexpr double grasp_offset = 0.11;       ///< palm to held-block centre (SPiRL demo PICK_OFFSET)
    static constexpr double grasp_tolerance = 0.03;    ///< |block z - (palm z - 0.11)| for a grasp (SPiRL: 0.08..0.14)
    static constexpr double open_threshold = 0.09;     ///< "gripper open": opening above this
    static constexpr double stack_tolerance_y = 0.04;  ///< SPiRL stacked_on: |dy| < block_size
    static constexpr double stack_tolerance_z = 0.005; ///< SPiRL stacked_on: |dz - 2 block_size| < 0.005
    static constexpr double lift_clearance = 0.2;      ///< SPiRL gripper_lifted: palm more than 0.2 above the block

    static constexpr Index num_task_pairs = num_blocks * (num_blocks - 1);

    /// Task index of "pick `pick`, place on `place`" (InvalidArgument if equal):
    /// pick * 4 + (place < pick ? place : place - 1).
    static constexpr Index task_index(BlockColor pick, BlockColor place) { return block_stacking_task(pick, place); }
    static BlockColor task_pick(Index task) {
        check_task(task, "BlockStacking::task_pick");
        return static_cast<BlockColor>(task / (num_blocks - 1));
    }
    static BlockColor task_place(Index task) {
        check_task(task, "BlockStacking::task_place");
        const int p = static_cast<int>(task / (num_blocks - 1)), r = static_cast<int>(task % (num_blocks - 1));
        return static_cast<BlockColor>(r < p ? r : r + 1);
    }
    /// "purple_on_blue" style name of a task.
    static std::string task_name(Index task) {
        return std::string(block_color_name(task_pick(task))) + "_on_" + std::string(block_color_name(task_place(task)));
    }

    /// The paper's target task and the three tasks of its multi-task dataset.
    static constexpr Index target_task = block_stacking_task(BlockColor::Purple, BlockColor::Blue);
    static constexpr std::array<Index, 3> multi_tasks{block_stacking_task(BlockColor::Purple, BlockColor::Green),
                                                      block_stacking_task(BlockColor::Black, BlockColor::Blue),
                                                      block_stacking_task(BlockColor::Green, BlockColor::White)};

    static constexpr Index observation_size = 7 + 2 * num_blocks;

    explicit BlockStacking(BlockStackingOptions opt = {}, Index task = target_task) : opt_(opt) {
        if (opt_.horizon < 1) throw InvalidArgument("BlockStackingOptions: horizon must be >= 1");
        check_positive(opt_.max_step, "max_step");
        check_positive(opt_.control_dt, "control_dt");
        check_positive(opt_.finger_speed, "finger_speed");
        set_task(task);
        place_default_blocks();
    }

    Index obs_dim() const { return observation_size; }
    Index act_dim() const { return 3; }
    Index horizon() const { return opt_.horizon; }
    const BlockStackingOptions& options() const { return opt_; }

    Index num_tasks() const { return num_task_pairs; }
    Index task() const { return task_; }
    /// Takes effect at once for success and reward (the layout is sampled at reset).
    void set_task(Index task) {
        check_task(task, "BlockStacking::set_task");
        task_ = task;
    }

    /// New episode: blocks uniformly over all placements on the table with
    /// centres at least min_spacing apart (colours in random order), gripper
    /// open at (0, 0.44) (y uniform if random_gripper_start).
    Vector<double> reset(Rng& rng) {
        // Uniform over valid placements: sorted gaps of free length, then a
        // random colour order (exact, no rejection loop).
        constexpr double free_length = 2 * spawn_half_range - (num_blocks - 1) * min_spacing;
        std::array<double, num_blocks> u{};
        for (double& x : u) x = rng.uniform(0.0, free_length);
        std::sort(u.begin(), u.end());
        std::array<int, num_blocks> order{0, 1, 2, 3, 4};
        rng.shuffle(std::span<int>(order));
        State s;
        for (int i = 0; i < num_blocks; ++i) {
            s.block_y[static_cast<std::size_t>(order[static_cast<std::size_t>(i)])] =
                -spawn_half_range + u[static_cast<std::size_t>(i)] + i * min_spacing;
            s.block_z[static_cast<std::size_t>(i)] = block_half;
        }
        const double gripper_range = table_half_width - max_opening / 2 - finger_thickness;
        s.gripper_y = opt_.random_gripper_start ? rng.uniform(-gripper_range, gripper_range) : 0.0;
        s.gripper_z = start_z;
        s_ = s;
        started_ = true;
        done_ = false;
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
        check_action(action, 3, "BlockStacking");
        if (!started_) throw StateError("BlockStacking::step: call reset() (or set_state) before the first step");
        if (episode_over()) throw StateError("BlockStacking::step: the episode is over; call reset()");
        const double ay = std::clamp(static_cast<double>(action(0)), -1.0, 1.0);
        const double az = std::clamp(static_cast<double>(action(1)), -1.0, 1.0);
        s_.grip_command = map_grip(std::clamp(static_cast<double>(action(2)), -1.0, 1.0), s_.grip_command);
        move_fingers(target_opening(s_.grip_command));
        move_gripper(ay * opt_.max_step, az * opt_.max_step);
        settle();
        ++s_.t;

        StepResult<double> r;
        if (obs.size() != observation_size) obs.resize(observation_size);
        write_observation(s_, obs);
        r.success = success(s_);
        r.reward = reward(s_);
        r.terminated = opt_.terminate_on_success && r.success;
        r.truncated = !r.terminated && s_.t >= opt_.horizon;
        done_ = r.terminated;
        return r;
    }

    /// The episode has ended (horizon reached, or success with
    /// terminate_on_success); step throws until the next reset.
    bool episode_over() const { return done_ || s_.t >= opt_.horizon; }

    const State& state() const { return s_; }

    /// Puts the environment exactly into `s` (InvalidArgument naming the
    /// field if it is not a physical state: out of the workspace, boxes
    /// interpenetrating, a held block not between closed fingers). Blocks may
    /// float: they fall at the next step.
    void set_state(const State& s) {
        validate(s);
        s_ = s;
        started_ = true;
        done_ = false;
    }

    /// SPiRL's success test for the current task, evaluated on `s`.
    bool success(const State& s) const {
        const auto p = static_cast<std::size_t>(task_pick(task_)), q = static_cast<std::size_t>(task_place(task_));
        return stacked_on(s, p, q) && s.held < 0 && s.opening > open_threshold &&
               s.gripper_z - s.block_z[p] > lift_clearance;
    }
    bool success() const { return success(s_); }

    /// Whether block `top` rests on block `bottom` within SPiRL's tolerances.
    static bool stacked_on(const State& s, std::size_t top, std::size_t bottom) {
        return std::abs(s.block_y[top] - s.block_y[bottom]) < stack_tolerance_y &&
               std::abs(s.block_z[top] - s.block_z[bottom] - block_width) < stack_tolerance_z;
    }

    Vector<double> observation() const { return observe(s_); }

    /// The observation of a state (layout in the class comment).
    static Vector<double> observe(const State& s) {
        Vector<double> o(observation_size);
        write_observation(s, o);
        return o;
    }

    /// Writes the observation of `s` into `o` (which must hold 17 entries).
    static void write_observation(const State& s, Vector<double>& o) {
        o(0) = s.gripper_y;
        o(1) = s.gripper_z;
        o(2) = s.velocity_y;
        o(3) = s.velocity_z;
        o(4) = s.opening;
        o(5) = s.grip_command;
        o(6) = s.held >= 0 ? 1.0 : 0.0;
        for (int k = 0; k < num_blocks; ++k) {
            o(7 + 2 * k) = s.block_y[static_cast<std::size_t>(k)];
            o(8 + 2 * k) = s.block_z[static_cast<std::size_t>(k)];
        }
    }

    /// The state an observation shows (t = 0; the held block is the one
    /// centred between the fingers at grasp height). ShapeError / NumericError
    /// for a wrong-sized or non-finite observation.
    static State decode(const Vector<double>& obs) {
        check_shape(obs, observation_size, 1, "BlockStacking::decode: observation");
        check_finite(obs, "BlockStacking::decode: observation");
        State s;
        s.gripper_y = obs(0);
        s.gripper_z = obs(1);
        s.velocity_y = obs(2);
        s.velocity_z = obs(3);
        s.opening = obs(4);
        s.grip_command = obs(5) > 0.5 ? 1 : (obs(5) < -0.5 ? -1 : 0);
        for (int k = 0; k < num_blocks; ++k) {
            s.block_y[static_cast<std::size_t>(k)] = obs(7 + 2 * k);
            s.block_z[static_cast<std::size_t>(k)] = obs(8 + 2 * k);
        }
        s.held = -1;
        if (obs(6) > 0.5) {
            double best = std::numeric_limits<double>::infinity();
            for (int k = 0; k < num_blocks; ++k) {
                const auto i = static_cast<std::size_t>(k);
                const double dz = std::abs(s.block_z[i] - (s.gripper_z - grasp_offset));
                if (std::abs(s.block_y[i] - s.gripper_y) < 1e-6 && dz <= grasp_tolerance + 1e-6 && dz < best) {
                    best = dz;
                    s.held = k;
                }
            }
        }
        return s;
    }

    /// SPiRL's grip mapping: a value in the dead band 0.3 < |a| < 0.7 keeps
    /// the previous command; otherwise a > 0.5 -> +1, a < -0.5 -> -1, else 0.
    static int map_grip(double a, int previous) {
        if (std::abs(a) > 0.3 && std::abs(a) < 0.7) return previous;
        return a > 0.5 ? 1 : (a < -0.5 ? -1 : 0);
    }
    /// Finger opening a grip command drives towards.
    static double target_opening(int command) {
        return command > 0 ? max_opening : (command == 0 ? closed_opening : 0.0);
    }

    /// The boxes of the gripper in state `s`: palm, left finger, right finger.
    static std::array<detail::stacking::Box, 3> gripper_boxes(const State& s) {
        const double half_palm = max_opening / 2 + finger_thickness;
        const double w = s.opening / 2;
        const double z0 = s.gripper_z - finger_length;
        return {detail::stacking::Box{s.gripper_y - half_palm, s.gripper_y + half_palm, s.gripper_z,
                                      s.gripper_z + palm_height},
                detail::stacking::Box{s.gripper_y - w - finger_thickness, s.gripper_y - w, z0, s.gripper_z},
                detail::stacking::Box{s.gripper_y + w, s.gripper_y + w + finger_thickness, z0, s.gripper_z}};
    }
    static detail::stacking::Box block_box(const State& s, std::size_t k) {
        return {s.block_y[k] - block_half, s.block_y[k] + block_half, s.block_z[k] - block_half,
                s.block_z[k] + block_half};
    }

    /// Side view of `s`: table, walls, blocks in their colours, palm and
    /// fingers. `width` pixels across the 1.3 m wide scene.
    /// (The rendering code is in block_stacking_render.hpp.)
    static Image render(const State& s, int width = 520);
    Image render(int width = 520) const;

    /// Display colour of a block (SPiRL's palette where it has the colour).
    static Rgb block_rgb(BlockColor c);

    /// Episode state (physical state, task, flags) for checkpoints.
    void save(ArchiveWriter& w, std::string_view prefix) const {
        const std::string b(prefix);
        w.write_f64(b + ".gripper_y", s_.gripper_y);
        w.write_f64(b + ".gripper_z", s_.gripper_z);
        w.write_f64(b + ".velocity_y", s_.velocity_y);
        w.write_f64(b + ".velocity_z", s_.velocity_z);
        w.write_f64(b + ".opening", s_.opening);
        w.write_i64(b + ".grip_command", s_.grip_command);
        w.write_i64(b + ".held", s_.held);
        w.write_span(b + ".block_y", s_.block_y.data(), s_.block_y.size());
        w.write_span(b + ".block_z", s_.block_z.data(), s_.block_z.size());
        w.write_i64(b + ".t", s_.t);
        w.write_i64(b + ".task", task_);
        w.write_bool(b + ".started", started_);
        w.write_bool(b + ".done", done_);
    }
    void load(ArchiveReader& r, std::string_view prefix) {
        const std::string b(prefix);
        State s;
        s.gripper_y = r.read_f64(b + ".gripper_y");
        s.gripper_z = r.read_f64(b + ".gripper_z");
        s.velocity_y = r.read_f64(b + ".velocity_y");
        s.velocity_z = r.read_f64(b + ".velocity_z");
        s.opening = r.read_f64(b + ".opening");
        s.grip_command = static_cast<int>(r.read_i64(b + ".grip_command"));
        s.held = static_cast<int>(r.read_i64(b + ".held"));
        r.read_span(b + ".block_y", s.block_y.data(), s.block_y.size());
        r.read_span(b + ".block_z", s.block_z.data(), s.block_z.size());
        s.t = static_cast<Index>(r.read_i64(b + ".t"));
        const auto task = r.read_i64(b + ".task");
        if (task < 0 || task >= num_task_pairs) r.fail(b + ".task", "is outside [0, 20)");
        const bool started = r.read_bool(b + ".started");
        const bool done = r.read_bool(b + ".done");
        try {
            validate(s, true);
        } catch (const InvalidArgument& e) {
            r.fail(b, std::string("is not a valid Block Stacking state: ") + e.what());
        }
        s_ = s;
        task_ = static_cast<Index>(task);
        started_ = started;
        done_ = done;
    }

private:
    using Box = detail::stacking::Box;

    static void check_task(Index task, const char* where) {
        if (task < 0 || task >= num_task_pairs)
            throw InvalidArgument(std::string(where) + ": task " + std::to_string(task) + " outside [0, " +
                                  std::to_string(num_task_pairs) + ")");
    }
    static void check_positive(double v, const char* what) {
        if (!(std::isfinite(v) && v > 0.0))
            throw InvalidArgument(std::string("BlockStackingOptions: ") + what + " must be finite and > 0, got " +
                                  std::to_string(v));
    }

    void place_default_blocks() {
        for (int k = 0; k < num_blocks; ++k) {
            s_.block_y[static_cast<std::size_t>(k)] = -0.48 + 0.24 * k;
            s_.block_z[static_cast<std::size_t>(k)] = block_half;
        }
    }

    // `finished`: also accept t == horizon (a checkpoint taken at the episode's end).
    void validate(const State& s, bool finished = false) const {
        const auto bad = [](const std::string& what) {
            throw InvalidArgument("BlockStacking::set_state: " + what);
        };
        const auto finite = [&](double v, const char* name) {
            if (!std::isfinite(v)) bad(std::string(name) + " is not finite");
        };
        finite(s.gripper_y, "gripper_y");
        finite(s.gripper_z, "gripper_z");
        finite(s.velocity_y, "velocity_y");
        finite(s.velocity_z, "velocity_z");
        finite(s.opening, "opening");
        for (int k = 0; k < num_blocks; ++k) {
            finite(s.block_y[static_cast<std::size_t>(k)], "block_y");
            finite(s.block_z[static_cast<std::size_t>(k)], "block_z");
        }
        if (s.t < 0 || s.t > opt_.horizon || (s.t == opt_.horizon && !finished))
            bad("t = " + std::to_string(s.t) + " outside [0, horizon)");
        if (s.grip_command < -1 || s.grip_command > 1) bad("grip_command must be -1, 0 or 1");
        if (s.held < -1 || s.held >= num_blocks) bad("held must be -1 or a colour index in [0, 5)");
        if (s.opening < -detail::stacking::eps || s.opening > max_opening + detail::stacking::eps)
            bad("opening " + std::to_string(s.opening) + " outside [0, 0.12]");
        if (s.gripper_z > ceiling + detail::stacking::eps) bad("gripper_z above the ceiling 0.7");
        if (s.held >= 0) {
            const auto h = static_cast<std::size_t>(s.held);
            if (std::abs(s.opening - block_width) > 1e-6) bad("a held block needs the opening equal to its width 0.08");
            if (std::abs(s.block_y[h] - s.gripper_y) > 1e-6) bad("the held block must be centred between the fingers");
            if (std::abs(s.block_z[h] - (s.gripper_z - grasp_offset)) > grasp_tolerance + 1e-6)
                bad("the held block must be within 0.03 of the grasp height (palm z - 0.11)");
        }
        const auto g = gripper_boxes(s);
        for (const Box& b : g)
            if (b.y0 < -table_half_width - detail::stacking::eps || b.y1 > table_half_width + detail::stacking::eps ||
                b.z0 < -detail::stacking::eps)
                bad("the gripper leaves the workspace (walls at y = +-0.6, table at z = 0)");
        for (std::size_t k = 0; k < static_cast<std::size_t>(num_blocks); ++k) {
            const Box bk = block_box(s, k);
            const std::string name = "block " + std::string(block_color_name(static_cast<BlockColor>(k)));
            if (bk.y0 < -table_half_width - detail::stacking::eps || bk.y1 > table_half_width + detail::stacking::eps ||
                bk.z0 < -detail::stacking::eps)
                bad(name + " leaves the workspace");
            for (std::size_t j = 0; j < k; ++j)
                if (detail::stacking::intersects(bk, block_box(s, j)))
                    bad(name + " interpenetrates block " + std::string(block_color_name(static_cast<BlockColor>(j))));
            for (const Box& b : g)
                if (detail::stacking::intersects(bk, b)) bad(name + " interpenetrates the gripper");
        }
    }

    // Writes the boxes of every block but `skip` (-1: none) to the front of `out`; returns how many.
    int collect_blocks(std::span<Box> out, int skip) const {
        int n = 0;
        for (int k = 0; k < num_blocks; ++k)
            if (k != skip) out[static_cast<std::size_t>(n++)] = block_box(s_, static_cast<std::size_t>(k));
        return n;
    }

    void move_fingers(double target) {
        using detail::stacking::eps;
        const double w = s_.opening;
        if (s_.held >= 0) {
            if (target <= w + eps) return;  // the held block stops closing fingers
            s_.held = -1;                   // fingers part: the block is free and falls in settle()
        }
        if (target < w - eps) {
            close_fingers(std::max(target, w - opt_.finger_speed));
        } else if (target > w + eps) {
            const double delta = (std::min(target, w + opt_.finger_speed) - w) / 2;
            const auto g = gripper_boxes(s_);
            std::array<Box, num_blocks> obstacles{};
            const int n = collect_blocks(obstacles, -1);
            const std::span<const Box> obs(obstacles.data(), static_cast<std::size_t>(n));
            const double left = -detail::stacking::sweep(std::span<const Box>(&g[1], 1), obs, 0, -delta,
                                                         -table_half_width, table_half_width);
            const double right = detail::stacking::sweep(std::span<const Box>(&g[2], 1), obs, 0, delta,
                                                         -table_half_width, table_half_width);
            s_.opening = w + 2 * std::min(left, right);
        }
    }

    // Closing fingers push blocks between them to the centre (as far as
    // nothing blocks that) and stop at the first they squeeze; a squeezed,
    // centred block within the vertical tolerance of the grasp height is held.
    void close_fingers(double desired) {
        using detail::stacking::eps;
        const double w = s_.opening;
        const double fz0 = s_.gripper_z - finger_length, fz1 = s_.gripper_z;
        std::array<int, num_blocks> cand{};
        int nc = 0;
        double final_w = desired;
        for (int k = 0; k < num_blocks; ++k) {
            const Box b = block_box(s_, static_cast<std::size_t>(k));
            if (!detail::stacking::overlaps(b.z0, b.z1, fz0, fz1)) continue;
            if (b.y0 < s_.gripper_y - w / 2 - eps || b.y1 > s_.gripper_y + w / 2 + eps) continue;
            const double e = s_.block_y[static_cast<std::size_t>(k)] - s_.gripper_y;
            if (desired / 2 >= block_half + std::abs(e)) continue;  // the fingers stop short of it
            std::array<Box, num_blocks> others{};
            const int n = collect_blocks(others, k);
            const double need = std::abs(e) - std::max(desired / 2 - block_half, 0.0);
            const double moved = std::abs(detail::stacking::sweep(
                std::span<const Box>(&b, 1), std::span<const Box>(others.data(), static_cast<std::size_t>(n)), 0,
                e > 0 ? -need : need, -table_half_width, table_half_width));
            cand[static_cast<std::size_t>(nc++)] = k;
            final_w = std::max(final_w, 2 * (block_half + std::abs(e) - moved));
        }
        int grasped = -1;
        double best = std::numeric_limits<double>::infinity();
        for (int i = 0; i < nc; ++i) {
            const auto k = static_cast<std::size_t>(cand[static_cast<std::size_t>(i)]);
            const double e = s_.block_y[k] - s_.gripper_y;
            const double allowed_offset = std::max(final_w / 2 - block_half, 0.0);
            if (std::abs(e) > allowed_offset) s_.block_y[k] = s_.gripper_y + (e > 0 ? allowed_offset : -allowed_offset);
            const double dz = std::abs(s_.block_z[k] - (s_.gripper_z - grasp_offset));
            if (final_w <= block_width + eps && dz <= grasp_tolerance && dz < best) {
                best = dz;
                grasped = static_cast<int>(k);
            }
        }
        s_.opening = final_w;
        if (grasped >= 0) {
            s_.held = grasped;
            s_.opening = block_width;
            s_.block_y[static_cast<std::size_t>(grasped)] = s_.gripper_y;
        }
    }

    void move_gripper(double dy, double dz) {
        dz = std::min(dz, ceiling - s_.gripper_z);
        std::array<Box, num_blocks> obstacles{};
        const int n = collect_blocks(obstacles, s_.held);
        const std::span<const Box> obs(obstacles.data(), static_cast<std::size_t>(n));
        const double y_before = s_.gripper_y, z_before = s_.gripper_z;
        for (int axis = 0; axis < 2; ++axis) {
            std::array<Box, 4> movers{};
            const auto g = gripper_boxes(s_);
            std::copy(g.begin(), g.end(), movers.begin());
            std::size_t nm = 3;
            if (s_.held >= 0) movers[nm++] = block_box(s_, static_cast<std::size_t>(s_.held));
            const double d = axis == 0 ? dy : dz;
            const double lo = axis == 0 ? -table_half_width : 0.0;
            const double hi = axis == 0 ? table_half_width : std::numeric_limits<double>::infinity();
            const double moved = detail::stacking::sweep(std::span<const Box>(movers.data(), nm), obs, axis, d, lo, hi);
            if (axis == 0) {
                s_.gripper_y += moved;
                if (s_.held >= 0) s_.block_y[static_cast<std::size_t>(s_.held)] = s_.gripper_y;
            } else {
                s_.gripper_z += moved;
                if (s_.held >= 0) s_.block_z[static_cast<std::size_t>(s_.held)] += moved;
            }
        }
        s_.velocity_y = (s_.gripper_y - y_before) / opt_.control_dt;
        s_.velocity_z = (s_.gripper_z - z_before) / opt_.control_dt;
    }

    // Gravity, resolved instantly: every free block drops onto the highest
    // support under its footprint (blocks, gripper, table); one whose centre
    // lies outside the span of its supports (overlap below half its width)
    // slides off that edge until its footprint clears it, then drops again.
    void settle() {
        using detail::stacking::eps;
        const auto g = gripper_boxes(s_);
        for (int iter = 0; iter < 8 * num_blocks; ++iter) {
            bool moved = false;
            std::array<int, num_blocks> order{0, 1, 2, 3, 4};
            std::sort(order.begin(), order.end(), [&](int a, int b) {
                const double za = s_.block_z[static_cast<std::size_t>(a)], zb = s_.block_z[static_cast<std::size_t>(b)];
                return za < zb || (za == zb && a < b);
            });
            for (int k : order) {
                if (k == s_.held) continue;
                const auto ki = static_cast<std::size_t>(k);
                std::array<Box, num_blocks + 3> obstacles{};
                int n = collect_blocks(obstacles, k);
                for (const Box& b : g) obstacles[static_cast<std::size_t>(n++)] = b;
                const std::span<const Box> obs(obstacles.data(), static_cast<std::size_t>(n));
                Box me = block_box(s_, ki);
                const double fall = detail::stacking::sweep(std::span<const Box>(&me, 1), obs, 1,
                                                            -std::numeric_limits<double>::infinity(), 0.0, 0.0);
                if (fall < -eps) {
                    s_.block_z[ki] += fall;
                    me = block_box(s_, ki);
                    moved = true;
                }
                if (me.z0 <= eps) continue;  // on the table
                double lo = std::numeric_limits<double>::infinity(), hi = -lo;
                for (const Box& o : obs)
                    if (std::abs(o.z1 - me.z0) <= eps && detail::stacking::overlaps(o.y0, o.y1, me.y0, me.y1)) {
                        lo = std::min(lo, o.y0);
                        hi = std::max(hi, o.y1);
                    }
                const double c = s_.block_y[ki];
                if (!(lo <= hi)) continue;  // unreachable: a block that did not fall rests on something
                if (c >= lo - eps && c <= hi + eps) continue;
                const double target = c > hi ? hi + block_half : lo - block_half;
                const double slide = detail::stacking::sweep(std::span<const Box>(&me, 1), obs, 0, target - c,
                                                             -table_half_width, table_half_width);
                if (std::abs(slide) > eps) {
                    s_.block_y[ki] += slide;
                    moved = true;
                }
            }
            if (!moved) break;
        }
    }

    double reward(const State& s) const {
        if (opt_.reward == BlockStackingReward::Sparse) return success(s) ? 1.0 : 0.0;
        const auto p = static_cast<std::size_t>(task_pick(task_)), q = static_cast<std::size_t>(task_place(task_));
        if (success(s)) return 2.0;
        const bool held = s.held == static_cast<int>(p);
        if (held && std::abs(s.block_y[p] - s.block_y[q]) < block_half &&
            s.block_z[p] - s.block_z[q] > block_width - stack_tolerance_z)
            return 0.75;
        // SPiRL's "lifted": the block is more than (sqrt(3) - 1) * size above its resting height.
        if (held && s.block_z[p] > block_half + (std::sqrt(3.0) - 1.0) * block_half) return 0.25;
        const double above = s.gripper_z - s.block_z[p];
        if (std::abs(s.gripper_y - s.block_y[p]) < block_width && above > 0.16 && above < 0.22) return 0.125;
        return 0.0;
    }

    BlockStackingOptions opt_;
    Index task_ = target_task;
    State s_;
    bool started_ = false;
    bool done_ = false;
};

static_assert(MultiTaskEnvironment<BlockStacking>, "BlockStacking must model mpirl::MultiTaskEnvironment");

}  // namespace mpirl::envs

// The rendering members' definitions: included here so that every includer
// of this header can call them.
#include "mpirl/envs/block_stacking_render.hpp"
