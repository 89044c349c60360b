// mpirl/envs/maze2d_render.hpp
// Maze2D analysis pictures: any scalar function of the observation evaluated
// over a grid of maze positions (reward heat maps, paper Figure 6b/c), and
// PNG renders of the maze, balls, agent, trajectories and a heat map overlay.
#pragma once

#include <Eigen/Core>

#include <cmath>
#include <filesystem>
#include <limits>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/image.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/envs/maze2d.hpp"

namespace mpirl::envs {

/// A regular grid of sample points over a maze: `resolution` x `resolution`
/// points per cell, at the centres of the sub-cells. Grid entry (a, b) is the
/// point x = -0.5 + (a + 0.5) / resolution, y = -0.5 + (b + 0.5) / resolution,
/// so a grid matrix reads like the layout text (rows down, columns across).
/// Points inside wall squares are left out.
struct MazeGrid {
    Index rows = 0;
    Index cols = 0;
    int resolution = 1;
    std::vector<Eigen::Vector2d> points;  ///< world positions of the points outside walls
    std::vector<Index> flat;              ///< their row-major grid index a * cols + b

    static MazeGrid over(const MazeLayout& layout, int resolution) {
        if (resolution < 1 || resolution > 256)
            throw InvalidArgument("MazeGrid: resolution must be in [1, 256] points per cell, got " +
                                  std::to_string(resolution));
        MazeGrid g;
        g.resolution = resolution;
        g.rows = static_cast<Index>(layout.rows()) * resolution;
        g.cols = static_cast<Index>(layout.cols()) * resolution;
        for (Index a = 0; a < g.rows; ++a)
            for (Index b = 0; b < g.cols; ++b) {
                const Eigen::Vector2d p(-0.5 + (static_cast<double>(a) + 0.5) / resolution,
                                        -0.5 + (static_cast<double>(b) + 0.5) / resolution);
                const MazeCell c{static_cast<int>(a / resolution), static_cast<int>(b / resolution)};
                if (layout.is_wall(c)) continue;
                g.points.push_back(p);
                g.flat.push_back(a * g.cols + b);
            }
        return g;
    }

    /// The observations of the ball resting (velocity zero) at every point,
    /// balls as in env: an obs_dim x points.size() batch.
    template <class S>
    Matrix<S> observations(const BasicMaze2D<S>& env) const {
        Matrix<S> obs(env.obs_dim(), static_cast<Index>(points.size()));
        for (std::size_t k = 0; k < points.size(); ++k)
            env.write_observation(Maze2DState{points[k], Eigen::Vector2d::Zero()}, obs.col(static_cast<Index>(k)));
        return obs;
    }

    /// A rows x cols matrix holding values[k] at point k and NaN in walls.
    template <class Derived>
    Matrix<double> scatter(const Eigen::DenseBase<Derived>& values) const {
        if (values.size() != static_cast<Index>(points.size()))
            throw ShapeError("MazeGrid::scatter: expected " + std::to_string(points.size()) + " values, got " +
                             std::to_string(values.size()));
        Matrix<double> out = Matrix<double>::Constant(rows, cols, std::numeric_limits<double>::quiet_NaN());
        for (std::size_t k = 0; k < points.size(); ++k) {
            const Index f = flat[k];
            out(f / cols, f % cols) = static_cast<double>(values.derived().coeff(static_cast<Index>(k)));
        }
        return out;
    }
};

/// Evaluates f(observation) -> number at every grid point of env's maze (the
/// ball at rest there, the balls fixed): a (rows * resolution) x (cols *
/// resolution) matrix, NaN inside walls. f takes a `const Vector<S>&`.
/// NumericError if f returns a non-finite value at a free point.
template <class S, class F>
Matrix<double> evaluate_grid(const BasicMaze2D<S>& env, F&& f, int resolution = 8) {
    const MazeGrid grid = MazeGrid::over(env.layout(), resolution);
    Eigen::VectorXd values(static_cast<Index>(grid.points.size()));
    Vector<S> obs(env.obs_dim());
    for (std::size_t k = 0; k < grid.points.size(); ++k) {
        env.write_observation(Maze2DState{grid.points[k], Eigen::Vector2d::Zero()}, obs);
        const double v = static_cast<double>(f(std::as_const(obs)));
        if (!std::isfinite(v))
            throw NumericError("evaluate_grid: the function returned " + std::to_string(v) + " at (" +
                               std::to_string(grid.points[k].x()) + ", " + std::to_string(grid.points[k].y()) + ")");
        values(static_cast<Index>(k)) = v;
    }
    return grid.scatter(values);
}

/// As evaluate_grid, but calls f once on the whole batch (obs_dim x n, one
/// point per column), as a network's forward pass wants; f returns n values
/// (any Eigen vector or 1 x n matrix).
template <class S, class F>
Matrix<double> evaluate_grid_batch(const BasicMaze2D<S>& env, F&& f, int resolution = 8) {
    const MazeGrid grid = MazeGrid::over(env.layout(), resolution);
    const Matrix<S> obs = grid.observations(env);
    const auto raw = f(obs);
    const Matrix<double> values = Matrix<double>(raw.template cast<double>());
    if (values.size() != static_cast<Index>(grid.points.size()))
        throw ShapeError("evaluate_grid_batch: f returned " + mpirl::detail::shape_string(values.rows(), values.cols()) +
                         " values for " + std::to_string(grid.points.size()) + " observations");
    if (!values.allFinite()) throw NumericError("evaluate_grid_batch: f returned a non-finite value");
    return grid.scatter(Eigen::Map<const Eigen::VectorXd>(values.data(), values.size()));
}

/// What render_maze2d draws, and how.
struct Maze2DRenderOptions {
    int pixels_per_cell = 48;
    bool draw_agent = true;
    bool draw_balls = true;
    /// Radius of the drawn goal balls, in cells (D4RL's target site: 0.2).
    double ball_radius = 0.2;
    /// Polylines of ball positions (e.g. demonstrations), drawn in order.
    std::vector<std::vector<Eigen::Vector2d>> trajectories;
    double trajectory_width = 2.0;  ///< pixels
    Rgb wall_color{70, 60, 55};
    Rgb floor_color{236, 232, 222};
    Rgb agent_color{20, 20, 20};
    Rgb trajectory_color{230, 60, 150};
    /// Heat map look (colour map, range, opacity); walls are drawn over it.
    HeatmapOptions heatmap{};
};

namespace detail::maze2d {

inline Rgb ball_color(std::size_t k) {
    static constexpr Rgb palette[] = {{220, 40, 40}, {40, 160, 60}, {40, 90, 220}, {245, 150, 20},
                                      {150, 60, 180}, {20, 170, 180}, {200, 180, 20}, {120, 80, 40}};
    return palette[k % (sizeof(palette) / sizeof(palette[0]))];
}

}  // namespace detail::maze2d

/// The positions (first two entries) of a column-per-step observation batch,
/// as a trajectory for Maze2DRenderOptions::trajectories.
template <class Derived>
std::vector<Eigen::Vector2d> positions_of(const Eigen::MatrixBase<Derived>& observations) {
    if (observations.rows() < 2)
        throw ShapeError("positions_of: observations need at least 2 rows (x, y), got " +
                         std::to_string(observations.rows()));
    std::vector<Eigen::Vector2d> out;
    out.reserve(static_cast<std::size_t>(observations.cols()));
    for (Index t = 0; t < observations.cols(); ++t)
        out.emplace_back(double(observations(0, t)), double(observations(1, t)));
    return out;
}

/// An image of env: floor (or `heatmap`, stretched over the whole maze, e.g.
/// from evaluate_grid), walls, trajectories, the goal balls (the task's ball
/// ringed in black) and the agent. Column j of the layout is pixel column
/// j * pixels_per_cell (world y across, world x down).
template <class S>
Image render_maze2d(const BasicMaze2D<S>& env, const Maze2DRenderOptions& opt = {},
                    const Matrix<double>* heatmap = nullptr) {
    const MazeLayout& layout = env.layout();
    const int ppc = opt.pixels_per_cell;
    if (ppc < 2 || static_cast<long long>(ppc) * std::max(layout.rows(), layout.cols()) > Image::max_side)
        throw InvalidArgument("render_maze2d: pixels_per_cell " + std::to_string(ppc) + " must be >= 2 and keep a " +
                              std::to_string(layout.rows()) + "x" + std::to_string(layout.cols()) +
                              " maze within " + std::to_string(Image::max_side) + " pixels");
    Image img(layout.cols() * ppc, layout.rows() * ppc, opt.floor_color);
    const double s = ppc;
    const auto px = [s](const Eigen::Vector2d& p) { return (p.y() + 0.5) * s; };
    const auto py = [s](const Eigen::Vector2d& p) { return (p.x() + 0.5) * s; };
    if (heatmap != nullptr) draw_heatmap(img, *heatmap, 0, 0, img.width(), img.height(), opt.heatmap);
    for (int r = 0; r < layout.rows(); ++r)
        for (int c = 0; c < layout.cols(); ++c)
            if (layout.is_wall({r, c})) img.fill_rect(c * s, r * s, (c + 1) * s, (r + 1) * s, opt.wall_color);
    for (const auto& traj : opt.trajectories) {
        for (std::size_t k = 1; k < traj.size(); ++k)
            img.line(px(traj[k - 1]), py(traj[k - 1]), px(traj[k]), py(traj[k]), opt.trajectory_color,
                     opt.trajectory_width);
        if (!traj.empty()) img.fill_circle(px(traj.front()), py(traj.front()), 0.08 * s, opt.trajectory_color);
    }
    if (opt.draw_balls) {
        const auto& balls = env.ball_positions();
        for (std::size_t k = 0; k < balls.size(); ++k) {
            const double rad = opt.ball_radius * s;
            if (static_cast<Index>(k) == env.task())
                img.draw_circle(px(balls[k]), py(balls[k]), rad + 0.06 * s, colors::black, std::max(2.0, 0.06 * s));
            img.fill_circle(px(balls[k]), py(balls[k]), rad, detail::maze2d::ball_color(k));
        }
    }
    if (opt.draw_agent) {
        const double rad = std::max(2.0, env.options().physics.radius * s);
        img.fill_circle(px(env.position()), py(env.position()), rad + 1.0, colors::white);
        img.fill_circle(px(env.position()), py(env.position()), rad, opt.agent_color);
    }
    return img;
}

/// render_maze2d written to a PNG file (atomically; IoError on failure).
template <class S>
void render_png(const std::filesystem::path& path, const BasicMaze2D<S>& env, const Maze2DRenderOptions& opt = {},
                const Matrix<double>* heatmap = nullptr) {
    write_png(path, render_maze2d(env, opt, heatmap));
}

}  // namespace mpirl::envs
