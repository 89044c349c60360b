// mpirl/envs/maze2d_expert.hpp
// The Maze2D expert: D4RL's waypoint controller (d4rl/pointmaze/
// waypoint_controller.py) - shortest path on the cell grid, jittered cell
// centres as waypoints, PD control towards the next one, hold at the goal.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/envs/maze2d.hpp"

namespace mpirl::envs {

/// Waypoint controller gains and noise (defaults: D4RL's).
struct Maze2DExpertOptions {
    double p_gain = 10.0;  ///< action per cell of position error
    double d_gain = -1.0;  ///< action per (cell / s) of velocity
    /// Each intermediate waypoint is its cell centre plus U(-j/2, j/2) per
    /// axis (cells). D4RL subtracts U(0, 0.2) from the integer cell index,
    /// which with its 0.2 body offset (see maze2d.hpp) lands within
    /// [0, 0.2] of the true cell centre; we keep the 0.2 width, centred.
    /// The last waypoint (the goal cell) is never jittered.
    double waypoint_jitter = 0.2;
    /// A waypoint counts as reached within this distance (D4RL solve_thresh).
    double reach_threshold = 0.1;
    /// Std of Gaussian noise added to each action component before clipping
    /// (0: D4RL's noiseless expert).
    double action_noise = 0.0;
};

/// D4RL's waypoint expert for Maze2D.
///
/// plan() finds a shortest 4-connected cell path from the ball's cell to the
/// goal cell (breadth-first search; D4RL runs Q-iteration on the same grid,
/// which gives a shortest path too) and turns it into waypoints. act()
/// returns clip(p_gain (w - x) + d_gain v (+ noise), -1, 1) towards the
/// current waypoint w and moves on to the next one once within
/// reach_threshold (D4RL also requires the ball to have moved less than 0.1
/// since the last call, which a step of at most 0.06 always satisfies). After
/// the last waypoint it keeps steering to the goal centre, so it holds there
/// until the horizon. All randomness (jitter, noise) comes from the Rng.
class Maze2DExpert {
public:
    explicit Maze2DExpert(Maze2DExpertOptions options = {}) : opt_(options) {
        const auto finite = [](double v) { return std::isfinite(v); };
        if (!finite(opt_.p_gain) || !finite(opt_.d_gain))
            throw InvalidArgument("Maze2DExpert: p_gain and d_gain must be finite");
        if (!(finite(opt_.waypoint_jitter) && opt_.waypoint_jitter >= 0.0 && opt_.waypoint_jitter < 0.6))
            throw InvalidArgument("Maze2DExpert: waypoint_jitter must be in [0, 0.6) cells, got " +
                                  std::to_string(opt_.waypoint_jitter));
        if (!(finite(opt_.reach_threshold) && opt_.reach_threshold > 0.0))
            throw InvalidArgument("Maze2DExpert: reach_threshold must be > 0, got " +
                                  std::to_string(opt_.reach_threshold));
        if (!(finite(opt_.action_noise) && opt_.action_noise >= 0.0))
            throw InvalidArgument("Maze2DExpert: action_noise must be >= 0, got " +
                                  std::to_string(opt_.action_noise));
    }

    const Maze2DExpertOptions& options() const { return opt_; }

    /// Plans from `position` to the centre of `goal` in `layout`.
    void plan(const MazeLayout& layout, const Eigen::Vector2d& position, MazeCell goal, Rng& rng) {
        if (!position.allFinite()) throw InvalidArgument("Maze2DExpert::plan: the position is not finite");
        layout.check_free(goal, "Maze2DExpert::plan: goal");
        const MazeCell start = layout.cell_at(position);
        if (!layout.is_free(start))
            throw InvalidArgument("Maze2DExpert::plan: the ball at (" + std::to_string(position.x()) + ", " +
                                  std::to_string(position.y()) + ") is not in a free cell");
        const std::vector<MazeCell> path = layout.shortest_path(start, goal);
        waypoints_.clear();
        // path[0] is the ball's own cell: the first waypoint is the next one.
        for (std::size_t k = 1; k < path.size(); ++k) {
            Eigen::Vector2d w = MazeLayout::center(path[k]);
            if (k + 1 < path.size()) {
                w.x() += opt_.waypoint_jitter * (rng.uniform() - 0.5);
                w.y() += opt_.waypoint_jitter * (rng.uniform() - 0.5);
            }
            waypoints_.push_back(w);
        }
        if (waypoints_.empty()) waypoints_.push_back(MazeLayout::center(goal));
        goal_ = goal;
        next_ = 0;
        planned_ = true;
    }

    /// The action for a ball at (position, velocity); plan() first.
    Eigen::Vector2d act(const Eigen::Vector2d& position, const Eigen::Vector2d& velocity, Rng& rng) {
        if (!planned_) throw StateError("Maze2DExpert::act: call plan() (or act(env, rng)) first");
        const Eigen::Vector2d& w = waypoints_[next_];
        Eigen::Vector2d a = opt_.p_gain * (w - position) + opt_.d_gain * velocity;
        if (opt_.action_noise > 0.0) {
            a.x() += rng.normal(0.0, opt_.action_noise);
            a.y() += rng.normal(0.0, opt_.action_noise);
        }
        // Advance after computing the action, as D4RL does.
        if (next_ + 1 < waypoints_.size() && (position - w).norm() < opt_.reach_threshold) ++next_;
        return a.cwiseMax(-1.0).cwiseMin(1.0);
    }

    /// The action for env's current state and task. Replans at the first
    /// step of an episode (elapsed_steps() == 0) and whenever the task's goal
    /// cell differs from the planned one.
    template <class S>
    Vector<S> act(const BasicMaze2D<S>& env, Rng& rng) {
        const MazeCell goal = env.goal_cell(env.task());
        if (!planned_ || env.elapsed_steps() <= 0 || !(goal == goal_)) plan(env.layout(), env.position(), goal, rng);
        const Eigen::Vector2d a = act(env.position(), env.velocity(), rng);
        return a.cast<S>();
    }

    const std::vector<Eigen::Vector2d>& waypoints() const { return waypoints_; }
    /// Index of the waypoint currently steered to.
    std::size_t next_waypoint() const { return next_; }
    bool planned() const { return planned_; }

private:
    Maze2DExpertOptions opt_;
    std::vector<Eigen::Vector2d> waypoints_;
    MazeCell goal_{};
    std::size_t next_ = 0;
    bool planned_ = false;
};

}  // namespace mpirl::envs
