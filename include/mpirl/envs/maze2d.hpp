// mpirl/envs/maze2d.hpp
// Maze2D: D4RL's point-mass maze (Fu et al. 2020, d4rl/pointmaze/maze_model.py)
// as a fast analytic simulator with exact wall collisions, in the multi-task
// form of the MPIRL paper (four goal balls at fixed cells = four tasks).
//
// Coordinates follow D4RL's: cell (i, j) of the layout string (row i, column
// j) is centred at (x, y) = (i, j); walls are unit squares centred on wall
// cells. (D4RL's MuJoCo model places the particle body at 1.2 while walls sit
// at cell + 1, so its free cells are really centred 0.2 off the integer grid;
// its reset, goal and controller code all assume integer centres, which we
// make true.)
//
// Dynamics per step, as D4RL with MuJoCo's Euler integrator (frame_skip 1):
//   u  = clip(action, -1, 1)               (ctrlrange)
//   v  = clip(v, -max_speed, max_speed)    (D4RL clip_velocity, *before* the step)
//   v' = (m v + h gear u) / (m + h damping)   (damping implicit, as MuJoCo's Euler)
//   x' = x + h v'                          (semi-implicit: new velocity moves)
// with m = 4.18879 (a radius-0.1 sphere of density 1000), gear 100, damping 1,
// h = 0.01. The motion x -> x' is swept against the walls (continuous
// collision of a disc of radius 0.1 with the walls' edges and corners); at a
// contact the normal velocity is removed and the rest of the motion slides
// along the wall (frictionless, inelastic: D4RL's geoms use condim 1). A step
// never ends inside a wall nor crosses one, at any speed.
//
// The parts live next to this file: maze2d_layout.hpp (cells, D4RL's layout
// strings, MazeLayout), maze2d_collider.hpp (wall geometry and the swept
// collision) and maze2d_floor.hpp (the success floors of no-skill policies,
// included at the end of this file); renders and heat maps are in
// maze2d_render.hpp, the scripted expert in maze2d_expert.hpp.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <numbers>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "mpirl/core/environment.hpp"
#include "mpirl/core/error.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/envs/maze2d_collider.hpp"
#include "mpirl/envs/maze2d_layout.hpp"

namespace mpirl::envs {

// ------------------------------------------------------------------ options

/// How the (evaluation-only) true reward is paid, measured to the task's ball.
enum class Maze2DReward {
    Sparse,  ///< 1 when within success_radius, else 0 (D4RL 'sparse')
    Dense,   ///< exp(-distance) (D4RL 'dense')
    /// Sparse, plus shaping_per_cell x the step's decrease of the corridor
    /// distance to the ball (BasicMaze2D::corridor_distance; ours). Over an
    /// episode the shaping sums to shaping_per_cell x (distance at the start -
    /// distance at the end), so beyond the sparse reward it pays only for
    /// ending nearer the goal along the corridors; unlike Dense it never pays
    /// for a dead end that is near the goal through a wall.
    Geodesic,
};

/// The point mass; defaults are D4RL's MuJoCo model (SI units, lengths in
/// cells: D4RL's walls are 1 x 1).
struct PointMassParams {
    double timestep = 0.01;                                          ///< s per step (MuJoCo timestep, frame_skip 1)
    double mass = 4.0 / 3.0 * std::numbers::pi * 0.001 * 1000.0;     ///< kg: sphere r = 0.1, density 1000 (4.18879)
    double damping = 1.0;                                            ///< N s / m on each slide joint
    double gear = 100.0;                                             ///< N of force per unit of action
    double max_speed = 5.0;                                          ///< m/s per axis, clipped before each step
    double radius = 0.1;                                             ///< m; collision radius of the ball
    /// Damping treated implicitly (MuJoCo's Euler integrator) rather than
    /// explicitly (v' = v + h (gear u - damping v) / m).
    bool implicit_damping = true;
};

/// The default multi-task setup on LARGE_MAZE: one goal in each quarter of
/// the maze, each deep in a corridor, chosen among all free cells for a low
/// floor (the success of the best constant action and of a random policy;
/// docs/environments/maze2d.md lists both per task). Task 0, the bottom-left dead
/// end, is the hardest.
inline std::vector<MazeCell> default_large_maze_goals() { return {{7, 1}, {2, 8}, {3, 3}, {7, 6}}; }

/// Maze2D options; defaults are the paper's setup (LARGE_MAZE, four balls,
/// horizon 1500, D4RL's start noise).
struct Maze2DOptions {
    /// Layout text (see MazeLayout); a maze_layouts:: constant or your own.
    std::string layout = std::string(maze_layouts::large_maze);
    /// One goal ball per task, at the centre of these free cells.
    std::vector<MazeCell> goals = default_large_maze_goals();
    Index horizon = 1500;               ///< steps per episode, then truncated = true
    bool terminate_on_success = false;  ///< end the episode (terminated = true) on success
    double success_radius = 0.5;        ///< success: distance to the task's ball <= this (cells)
    Maze2DReward reward = Maze2DReward::Sparse;
    /// Geodesic: reward per cell of corridor distance gained (>= 0); 10 is
    /// what the Oracle learns best from (docs/results.md, eleventh block).
    double shaping_per_cell = 10.0;
    double start_position_noise = 0.1;  ///< start = free-cell centre + U(-a, a) per axis (cells)
    double start_velocity_noise = 0.1;  ///< start velocity ~ N(0, s^2) per axis (cells / s)
    /// Never start in the task's goal cell (D4RL starts anywhere, including
    /// there, which is an instant success 1 time in #free cells).
    bool start_outside_goal_cell = false;
    PointMassParams physics{};

    /// The same setup on another D4RL layout, with four spread-out goals:
    /// "umaze", "medium" or "large".
    static Maze2DOptions preset(std::string_view name) {
        Maze2DOptions o;
        if (name == "large" || name == "large_maze") return o;
        if (name == "medium" || name == "medium_maze") {
            o.layout = std::string(maze_layouts::medium_maze);
            o.goals = {{6, 6}, {1, 6}, {6, 1}, {1, 1}};
            return o;
        }
        if (name == "umaze" || name == "u_maze") {
            o.layout = std::string(maze_layouts::u_maze);
            o.goals = {{1, 1}, {1, 3}, {3, 3}, {3, 1}};
            return o;
        }
        throw InvalidArgument("Maze2DOptions::preset: unknown layout '" + std::string(name) +
                              "' (known: umaze, medium, large)");
    }
};

/// The full physical state of the ball.
struct Maze2DState {
    Eigen::Vector2d position = Eigen::Vector2d::Zero();
    Eigen::Vector2d velocity = Eigen::Vector2d::Zero();
    bool operator==(const Maze2DState&) const = default;
};

namespace detail::maze2d {

inline void check_positive(double v, const char* what) {
    if (!(std::isfinite(v) && v > 0.0))
        throw InvalidArgument(std::string("Maze2D: ") + what + " must be finite and > 0, got " + std::to_string(v));
}

}  // namespace detail::maze2d

// ------------------------------------------------------------------ the environment

/// D4RL's Maze2D point mass with K goal balls = K tasks (models
/// MultiTaskEnvironment).
///
/// Observation (4 + 2K numbers): [x, y, vx, vy, ball_0 x, ball_0 y, ...,
/// ball_{K-1} x, ball_{K-1} y]; action: 2 forces in [-1, 1] (clipped).
/// An episode starts in a uniformly drawn free cell with D4RL's noise, runs
/// `horizon` steps and ends with truncated = true (terminated only when
/// terminate_on_success is set). StepResult::success is per step: it says
/// whether the ball is within success_radius of the task's ball now; an
/// episode counts as a success if any step had it (the caller latches).
/// `reward` is the true reward for evaluation only.
///
/// Internally double; S is the observation/action scalar. Stepping after
/// the episode ended, or before the first reset, throws StateError.
template <class S = double>
class BasicMaze2D {
public:
    using Scalar = S;

    explicit BasicMaze2D(Maze2DOptions options = {}) : opt_(std::move(options)), layout_(opt_.layout) {
        using detail::maze2d::check_positive;
        const PointMassParams& ph = opt_.physics;
        check_positive(ph.timestep, "physics.timestep");
        check_positive(ph.mass, "physics.mass");
        check_positive(ph.gear, "physics.gear");
        check_positive(ph.max_speed, "physics.max_speed");
        check_positive(ph.radius, "physics.radius");
        check_positive(opt_.success_radius, "success_radius");
        if (!(std::isfinite(ph.damping) && ph.damping >= 0.0))
            throw InvalidArgument("Maze2D: physics.damping must be finite and >= 0, got " + std::to_string(ph.damping));
        if (ph.radius >= 0.5)
            throw InvalidArgument("Maze2D: physics.radius must be < 0.5 (half a cell), got " +
                                  std::to_string(ph.radius));
        if (opt_.horizon < 1)
            throw InvalidArgument("Maze2D: horizon must be >= 1, got " + std::to_string(opt_.horizon));
        if (!(opt_.start_position_noise >= 0.0 && opt_.start_position_noise <= 0.5 - ph.radius))
            throw InvalidArgument("Maze2D: start_position_noise must be in [0, 0.5 - radius] = [0, " +
                                  std::to_string(0.5 - ph.radius) + "], got " +
                                  std::to_string(opt_.start_position_noise));
        if (!(std::isfinite(opt_.start_velocity_noise) && opt_.start_velocity_noise >= 0.0))
            throw InvalidArgument("Maze2D: start_velocity_noise must be finite and >= 0, got " +
                                  std::to_string(opt_.start_velocity_noise));
        if (!(std::isfinite(opt_.shaping_per_cell) && opt_.shaping_per_cell >= 0.0))
            throw InvalidArgument("Maze2D: shaping_per_cell must be finite and >= 0, got " +
                                  std::to_string(opt_.shaping_per_cell));
        if (opt_.goals.empty()) throw InvalidArgument("Maze2D: goals is empty; give one goal cell per task");
        for (std::size_t k = 0; k < opt_.goals.size(); ++k) {
            layout_.check_free(opt_.goals[k], "Maze2D: goals[" + std::to_string(k) + "]");
            for (std::size_t m = 0; m < k; ++m)
                if (opt_.goals[m] == opt_.goals[k])
                    throw InvalidArgument("Maze2D: goals[" + std::to_string(k) + "] and goals[" + std::to_string(m) +
                                          "] are the same cell " + to_string(opt_.goals[k]));
            balls_.push_back(MazeLayout::center(opt_.goals[k]));
            corridor_cells_.push_back(layout_.distances_from(opt_.goals[k]));
        }
        if (opt_.start_outside_goal_cell && layout_.free_cells().size() < 2)
            throw InvalidArgument("Maze2D: start_outside_goal_cell needs at least two free cells");
        collider_ = detail::maze2d::Collider(layout_, ph.radius);
        const double h = ph.timestep;
        if (ph.implicit_damping) {
            keep_ = ph.mass / (ph.mass + h * ph.damping);
            push_ = h * ph.gear / (ph.mass + h * ph.damping);
        } else {
            keep_ = 1.0 - h * ph.damping / ph.mass;
            push_ = h * ph.gear / ph.mass;
        }
    }

    Index obs_dim() const { return 4 + 2 * num_tasks(); }
    Index act_dim() const { return 2; }
    Index num_tasks() const { return static_cast<Index>(balls_.size()); }
    Index task() const { return task_; }
    /// Selects the goal ball. Success and reward follow the new task at once;
    /// the start distribution at the next reset.
    void set_task(Index task) {
        if (task < 0 || task >= num_tasks())
            throw InvalidArgument("Maze2D::set_task: task " + std::to_string(task) + " is out of range [0, " +
                                  std::to_string(num_tasks()) + ")");
        task_ = task;
    }

    /// Starts an episode: a free cell drawn uniformly (row-major order), the
    /// position jittered by U(-a, a), the velocity drawn from N(0, s^2).
    Vector<S> reset(Rng& rng) {
        const auto& cells = layout_.free_cells();
        MazeCell start;
        do {
            start = cells[static_cast<std::size_t>(rng.index(static_cast<Index>(cells.size())))];
        } while (opt_.start_outside_goal_cell && start == goal_cell(task_));
        const double a = opt_.start_position_noise, s = opt_.start_velocity_noise;
        state_.position = MazeLayout::center(start);
        state_.position.x() += rng.uniform(-a, a);
        state_.position.y() += rng.uniform(-a, a);
        state_.velocity.x() = rng.normal(0.0, s);
        state_.velocity.y() = rng.normal(0.0, s);
        t_ = 0;
        done_ = false;
        return observation();
    }

    /// One step; see the header comment for the dynamics.
    template <class Derived>
    StepResult<S> step(const Eigen::MatrixBase<Derived>& action) {
        StepResult<S> r;
        r.obs.resize(obs_dim());
        advance(action, r);
        write_observation(state_, r.obs);
        return r;
    }

    /// As step, but writes the observation into `obs` (resized only if its
    /// size is wrong) and leaves the returned StepResult::obs empty: no
    /// allocation per step.
    template <class Derived>
    StepResult<S> step_into(const Eigen::MatrixBase<Derived>& action, Vector<S>& obs) {
        StepResult<S> r;
        advance(action, r);
        if (obs.size() != obs_dim()) obs.resize(obs_dim());
        write_observation(state_, obs);
        return r;
    }

    // ---- state access for experts, tests and analysis ----

    const Maze2DState& state() const { return state_; }
    const Eigen::Vector2d& position() const { return state_.position; }
    const Eigen::Vector2d& velocity() const { return state_.velocity; }

    /// Puts the ball exactly at `s`. The episode clock is unchanged (before
    /// the first reset, an episode starts here at step 0). InvalidArgument
    /// if s is not finite or the ball would overlap a wall.
    void set_state(const Maze2DState& s) {
        if (!s.position.allFinite() || !s.velocity.allFinite())
            throw InvalidArgument("Maze2D::set_state: position and velocity must be finite");
        const double gap = layout_.wall_distance(s.position);
        if (gap < opt_.physics.radius - 1e-9)
            throw InvalidArgument("Maze2D::set_state: a ball of radius " + std::to_string(opt_.physics.radius) +
                                  " at (" + std::to_string(s.position.x()) + ", " + std::to_string(s.position.y()) +
                                  ") overlaps a wall (distance " + std::to_string(gap) + ")");
        state_ = s;
        if (t_ < 0) {
            t_ = 0;
            done_ = false;
        }
    }
    void set_state(const Eigen::Vector2d& position, const Eigen::Vector2d& velocity) {
        set_state(Maze2DState{position, velocity});
    }

    /// The episode state (ball, task, clock) under `prefix`, so a run can be
    /// checkpointed mid-episode; the layout and options are not saved. load
    /// throws FormatError naming the field for a task, clock or ball
    /// position that this maze cannot have (a checkpoint of another setup).
    void save(ArchiveWriter& w, std::string_view prefix) const {
        const std::string b(prefix);
        const Eigen::Vector4d st(state_.position.x(), state_.position.y(), state_.velocity.x(), state_.velocity.y());
        w.write_array(b + ".state", Matrix<double>(st));
        w.write_i64(b + ".task", task_);
        w.write_i64(b + ".t", t_);
        w.write_bool(b + ".done", done_);
        w.write_i64(b + ".contacts", contacts_);
    }
    void load(ArchiveReader& r, std::string_view prefix) {
        const std::string b(prefix);
        const Matrix<double> st = r.read_array<double>(b + ".state", 4, 1);
        if (!st.allFinite()) r.fail(b + ".state", "is not finite");
        const auto task = r.read_i64(b + ".task");
        if (task < 0 || task >= num_tasks()) r.fail(b + ".task", "is outside this maze's task range");
        const auto t = r.read_i64(b + ".t");
        if (t < -1 || t > opt_.horizon) r.fail(b + ".t", "is outside [-1, horizon]");
        const bool done = r.read_bool(b + ".done");
        const auto contacts = r.read_i64(b + ".contacts");
        if (contacts < 0) r.fail(b + ".contacts", "is negative");
        const Eigen::Vector2d pos(st(0), st(1));
        // Before the first reset (t = -1) the ball has no place yet.
        if (t >= 0 && layout_.wall_distance(pos) < opt_.physics.radius - 1e-9)
            r.fail(b + ".state", "puts the ball at (" + std::to_string(pos.x()) + ", " + std::to_string(pos.y()) +
                                     ") into a wall of this maze (a checkpoint of another layout?)");
        state_.position = Eigen::Vector2d(st(0), st(1));
        state_.velocity = Eigen::Vector2d(st(2), st(3));
        task_ = static_cast<Index>(task);
        t_ = static_cast<Index>(t);
        done_ = done;
        contacts_ = static_cast<int>(contacts);
    }

    /// The observation of the current state.
    Vector<S> observation() const { return observation(state_); }
    /// The observation any state would give (balls as in this env).
    Vector<S> observation(const Maze2DState& s) const {
        Vector<S> o(obs_dim());
        write_observation(s, o);
        return o;
    }
    /// Writes the observation of `s` into o (which must have obs_dim entries).
    template <class Derived>
    void write_observation(const Maze2DState& s, Eigen::MatrixBase<Derived>& o) const {
        o(0) = static_cast<S>(s.position.x());
        o(1) = static_cast<S>(s.position.y());
        o(2) = static_cast<S>(s.velocity.x());
        o(3) = static_cast<S>(s.velocity.y());
        for (std::size_t k = 0; k < balls_.size(); ++k) {
            o(4 + 2 * static_cast<Index>(k)) = static_cast<S>(balls_[k].x());
            o(5 + 2 * static_cast<Index>(k)) = static_cast<S>(balls_[k].y());
        }
    }
    template <class Derived>
    void write_observation(const Maze2DState& s, Eigen::MatrixBase<Derived>&& o) const {
        write_observation(s, o);
    }

    /// The state an observation encodes (its first four entries).
    template <class Derived>
    static Maze2DState state_of(const Eigen::MatrixBase<Derived>& obs) {
        if (obs.size() < 4) throw ShapeError("Maze2D::state_of: an observation has at least 4 entries, got " +
                                             std::to_string(obs.size()));
        return {{double(obs(0)), double(obs(1))}, {double(obs(2)), double(obs(3))}};
    }

    /// Distance from the ball at s to the goal ball of `task`.
    double goal_distance(const Maze2DState& s, Index task) const {
        check_task(task, "goal_distance");
        return (s.position - balls_[static_cast<std::size_t>(task)]).norm();
    }
    /// Distance from the ball at s to the goal ball of `task` along the
    /// corridors, in cells: in the goal cell the straight distance to the
    /// ball; elsewhere, over the neighbours one cell move nearer the goal
    /// (breadth-first), the least of that neighbour's cell moves to the goal
    /// plus the straight distance to its centre. Exact at cell centres; it
    /// jumps (by up to 0.86) at a cell boundary where the path turns.
    double corridor_distance(const Maze2DState& s, Index task) const {
        check_task(task, "corridor_distance");
        const std::vector<int>& d = corridor_cells_[static_cast<std::size_t>(task)];
        const MazeCell c = layout_.cell_at(s.position);
        if (layout_.is_wall(c))
            throw InvalidArgument("Maze2D::corridor_distance: the ball at " + to_string(c) + " is not in a free cell");
        const int dc = d[layout_.index(c)];
        if (dc == 0) return goal_distance(s, task);
        double best = std::numeric_limits<double>::infinity();
        for (const MazeCell n : MazeLayout::neighbours(c))
            if (layout_.is_free(n) && d[layout_.index(n)] == dc - 1)
                best = std::min(best, (dc - 1) + (s.position - MazeLayout::center(n)).norm());
        return best;
    }
    /// The success condition for the current task at s (per state, no latch).
    bool success(const Maze2DState& s) const { return success(s, task_); }
    bool success(const Maze2DState& s, Index task) const { return goal_distance(s, task) <= opt_.success_radius; }
    bool success() const { return success(state_); }
    /// The true reward at s for the current task (evaluation only); for
    /// Geodesic its per-state (sparse) part.
    double true_reward(const Maze2DState& s) const {
        const double dist = goal_distance(s, task_);
        if (opt_.reward == Maze2DReward::Dense) return std::exp(-dist);
        return dist <= opt_.success_radius ? 1.0 : 0.0;
    }
    /// The true reward of a step from `from` to `to` for the current task:
    /// true_reward(to), plus for Geodesic the shaping of the step.
    double true_reward(const Maze2DState& from, const Maze2DState& to) const {
        double r = true_reward(to);
        if (opt_.reward == Maze2DReward::Geodesic)
            r += opt_.shaping_per_cell * (corridor_distance(from, task_) - corridor_distance(to, task_));
        return r;
    }

    const MazeLayout& layout() const { return layout_; }
    const Maze2DOptions& options() const { return opt_; }
    /// Ball k sits at the centre of goals[k].
    const std::vector<Eigen::Vector2d>& ball_positions() const { return balls_; }
    MazeCell goal_cell(Index task) const {
        check_task(task, "goal_cell");
        return opt_.goals[static_cast<std::size_t>(task)];
    }
    const Eigen::Vector2d& goal_position() const { return balls_[static_cast<std::size_t>(task_)]; }
    Index horizon() const { return opt_.horizon; }
    /// Steps taken in this episode (-1 before the first reset).
    Index elapsed_steps() const { return t_; }
    bool episode_over() const { return done_; }
    /// Contacts with walls in the last step (0 in free flight).
    int last_contacts() const { return contacts_; }

private:
    template <class Derived>
    void advance(const Eigen::MatrixBase<Derived>& action, StepResult<S>& r) {
        check_action(action, 2, "Maze2D");
        if (t_ < 0) throw StateError("Maze2D::step: call reset() before the first step");
        if (done_) throw StateError("Maze2D::step: the episode is over; call reset()");
        const double ux = std::clamp(static_cast<double>(action(0)), -1.0, 1.0);
        const double uy = std::clamp(static_cast<double>(action(1)), -1.0, 1.0);
        const double vmax = opt_.physics.max_speed;
        const Maze2DState before = state_;
        Eigen::Vector2d& v = state_.velocity;
        v.x() = keep_ * std::clamp(v.x(), -vmax, vmax) + push_ * ux;
        v.y() = keep_ * std::clamp(v.y(), -vmax, vmax) + push_ * uy;
        contacts_ = collider_.move(state_.position, v, opt_.physics.timestep * v);
        ++t_;
        r.success = success(state_);
        r.reward = static_cast<S>(true_reward(before, state_));
        r.terminated = opt_.terminate_on_success && r.success;
        r.truncated = !r.terminated && t_ >= opt_.horizon;
        done_ = r.terminated || r.truncated;
    }

    void check_task(Index task, const char* what) const {
        if (task < 0 || task >= num_tasks())
            throw InvalidArgument(std::string("Maze2D::") + what + ": task " + std::to_string(task) +
                                  " is out of range [0, " + std::to_string(num_tasks()) + ")");
    }

    Maze2DOptions opt_;
    MazeLayout layout_;
    std::vector<Eigen::Vector2d> balls_;
    std::vector<std::vector<int>> corridor_cells_;  // per task: cell moves from each cell to the goal cell (-1: wall)
    detail::maze2d::Collider collider_;
    double keep_ = 1.0;  // velocity factor of one step
    double push_ = 0.0;  // velocity per unit action of one step
    Maze2DState state_{};
    Index task_ = 0;
    Index t_ = -1;
    bool done_ = false;
    int contacts_ = 0;
};

using Maze2D = BasicMaze2D<double>;
using Maze2DF = BasicMaze2D<float>;

static_assert(MultiTaskEnvironment<Maze2D>, "Maze2D must model mpirl::MultiTaskEnvironment");
static_assert(MultiTaskEnvironment<Maze2DF>, "Maze2DF must model mpirl::MultiTaskEnvironment");

}  // namespace mpirl::envs

// The success floors use the environment above; included here so that every
// includer of this header still gets them.
#include "mpirl/envs/maze2d_floor.hpp"
