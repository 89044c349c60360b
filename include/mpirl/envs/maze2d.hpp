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
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <deque>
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

namespace mpirl::envs {

/// A cell of a maze layout: row i and column j of the layout string.
struct MazeCell {
    int row = 0;
    int col = 0;
    bool operator==(const MazeCell&) const = default;
};

inline std::string to_string(MazeCell c) {
    // Appended piecewise: "(" + std::string&& trips a GCC 12 -Wrestrict false positive.
    std::string s(1, '(');
    s += std::to_string(c.row);
    s += ", ";
    s += std::to_string(c.col);
    s += ')';
    return s;
}

/// D4RL's maze layouts ('#' wall, 'O' free, 'G' D4RL's goal cell, also free).
namespace maze_layouts {
inline constexpr std::string_view u_maze =
    "#####\n"
    "#GOO#\n"
    "###O#\n"
    "#OOO#\n"
    "#####";
inline constexpr std::string_view medium_maze =
    "########\n"
    "#OO##OO#\n"
    "#OO#OOO#\n"
    "##OOO###\n"
    "#OO#OOO#\n"
    "#O#OO#O#\n"
    "#OOO#OG#\n"
    "########";
inline constexpr std::string_view large_maze =
    "############\n"
    "#OOOO#OOOOO#\n"
    "#O##O#O#O#O#\n"
    "#OOOOOO#OOO#\n"
    "#O####O###O#\n"
    "#OO#O#OOOOO#\n"
    "##O#O#O#O###\n"
    "#OO#OOO#OGO#\n"
    "############";
}  // namespace maze_layouts

/// A validated maze: a rectangular grid of wall and free cells, closed by
/// walls on its border, every free cell reachable from every other.
///
/// Text format (D4RL's): one string row per layout row, rows separated by
/// '\n' or by '\\' (as in D4RL's source); '#' is a wall; 'O', '0', ' ' and 'G'
/// are free ('G' cells are remembered as marked goals). Leading and trailing
/// whitespace of the whole string is ignored.
class MazeLayout {
public:
    explicit MazeLayout(std::string_view text) { parse(text); }

    /// One of D4RL's layouts by name: "umaze", "medium" or "large".
    static MazeLayout named(std::string_view name) {
        if (name == "umaze" || name == "u_maze") return MazeLayout(maze_layouts::u_maze);
        if (name == "medium" || name == "medium_maze") return MazeLayout(maze_layouts::medium_maze);
        if (name == "large" || name == "large_maze") return MazeLayout(maze_layouts::large_maze);
        throw InvalidArgument("MazeLayout::named: unknown layout '" + std::string(name) +
                              "' (known: umaze, medium, large)");
    }

    int rows() const { return rows_; }
    int cols() const { return cols_; }
    bool in_bounds(MazeCell c) const { return c.row >= 0 && c.col >= 0 && c.row < rows_ && c.col < cols_; }
    /// Cells outside the grid count as walls.
    bool is_wall(MazeCell c) const { return !in_bounds(c) || wall_[index(c)] != 0; }
    bool is_free(MazeCell c) const { return !is_wall(c); }
    /// Row-major index of an in-bounds cell.
    std::size_t index(MazeCell c) const {
        return static_cast<std::size_t>(c.row) * static_cast<std::size_t>(cols_) + static_cast<std::size_t>(c.col);
    }
    /// Free cells in row-major order, 'G' cells included (D4RL starts on the same
    /// cells: its sorted empty cells, then the goal cell).
    const std::vector<MazeCell>& free_cells() const { return free_; }
    /// Cells marked 'G' in the text.
    const std::vector<MazeCell>& marked_goals() const { return marked_goals_; }

    /// World position of a cell's centre: (row, col).
    static Eigen::Vector2d center(MazeCell c) { return {static_cast<double>(c.row), static_cast<double>(c.col)}; }

    /// The cell containing world point p (nearest centre); points far outside
    /// the grid map to an out-of-bounds cell (which is_wall).
    MazeCell cell_at(const Eigen::Vector2d& p) const {
        const auto to_int = [](double v, int n) {
            if (!(v > -2.0)) return -2;  // also NaN
            if (v > n + 1.0) return n + 1;
            return static_cast<int>(std::floor(v + 0.5));
        };
        return {to_int(p.x(), rows_), to_int(p.y(), cols_)};
    }

    /// True if p lies inside (or on the boundary of) a wall square.
    bool point_in_wall(const Eigen::Vector2d& p) const {
        // On a boundary between cells, any adjacent wall counts.
        for (const double dx : {-1e-12, 1e-12})
            for (const double dy : {-1e-12, 1e-12})
                if (is_wall(cell_at(p + Eigen::Vector2d(dx, dy)))) return true;
        return false;
    }

    /// Euclidean distance from p to the nearest wall square (0 inside a wall);
    /// exact up to 1.5, and at least 1.5 when larger.
    double wall_distance(const Eigen::Vector2d& p) const {
        const MazeCell c = cell_at(p);
        double best = 1.5;
        for (int dr = -2; dr <= 2; ++dr)
            for (int dc = -2; dc <= 2; ++dc) {
                const MazeCell w{c.row + dr, c.col + dc};
                if (!is_wall(w)) continue;
                const double ex = std::max(0.0, std::abs(p.x() - w.row) - 0.5);
                const double ey = std::max(0.0, std::abs(p.y() - w.col) - 0.5);
                best = std::min(best, std::hypot(ex, ey));
            }
        return best;
    }

    /// Breadth-first distances (in cell moves, 4-connected) from `from` to
    /// every cell, row-major; -1 for walls.
    std::vector<int> distances_from(MazeCell from) const {
        check_free(from, "MazeLayout::distances_from");
        std::vector<int> dist(wall_.size(), -1);
        std::deque<MazeCell> queue{from};
        dist[index(from)] = 0;
        while (!queue.empty()) {
            const MazeCell c = queue.front();
            queue.pop_front();
            for (const MazeCell n : neighbours(c)) {
                if (is_wall(n) || dist[index(n)] >= 0) continue;
                dist[index(n)] = dist[index(c)] + 1;
                queue.push_back(n);
            }
        }
        return dist;
    }

    /// A shortest 4-connected path of cells from `from` to `to`, both
    /// included. Among equally short paths the choice is fixed (it prefers
    /// moves in the order -row, +row, -col, +col), so plans are reproducible.
    std::vector<MazeCell> shortest_path(MazeCell from, MazeCell to) const {
        check_free(from, "MazeLayout::shortest_path (from)");
        const std::vector<int> dist = distances_from(to);
        if (dist[index(from)] < 0)
            throw InvalidArgument("MazeLayout::shortest_path: " + envs::to_string(to) + " is not reachable from " +
                                  envs::to_string(from));
        std::vector<MazeCell> path{from};
        MazeCell c = from;
        while (!(c == to)) {
            for (const MazeCell n : neighbours(c))
                if (!is_wall(n) && dist[index(n)] == dist[index(c)] - 1) {
                    c = n;
                    break;
                }
            path.push_back(c);
        }
        return path;
    }

    /// The layout as text, rows separated by '\n' ('G' marks kept).
    std::string to_string() const {
        std::string s;
        for (int r = 0; r < rows_; ++r) {
            for (int c = 0; c < cols_; ++c) {
                const MazeCell cell{r, c};
                const bool goal = std::find(marked_goals_.begin(), marked_goals_.end(), cell) != marked_goals_.end();
                s += is_wall(cell) ? '#' : (goal ? 'G' : 'O');
            }
            if (r + 1 < rows_) s += '\n';
        }
        return s;
    }

    void check_free(MazeCell c, const std::string& what) const {
        if (!in_bounds(c))
            throw InvalidArgument(what + ": cell " + envs::to_string(c) + " is outside the " + std::to_string(rows_) +
                                  "x" + std::to_string(cols_) + " maze");
        if (is_wall(c)) throw InvalidArgument(what + ": cell " + envs::to_string(c) + " is a wall");
    }

private:
    static std::array<MazeCell, 4> neighbours(MazeCell c) {
        return {{{c.row - 1, c.col}, {c.row + 1, c.col}, {c.row, c.col - 1}, {c.row, c.col + 1}}};
    }

    void parse(std::string_view text) {
        const auto is_space = [](char ch) { return ch == ' ' || ch == '\t' || ch == '\n' || ch == '\r'; };
        while (!text.empty() && is_space(text.front())) text.remove_prefix(1);
        while (!text.empty() && is_space(text.back())) text.remove_suffix(1);
        std::vector<std::string> lines(1);
        for (const char ch : text) {
            if (ch == '\n' || ch == '\\') {
                lines.emplace_back();
            } else if (ch != '\r') {
                lines.back() += ch;
            }
        }
        if (text.empty()) throw InvalidArgument("MazeLayout: the layout text is empty");
        rows_ = static_cast<int>(lines.size());
        cols_ = static_cast<int>(lines[0].size());
        for (int r = 0; r < rows_; ++r)
            if (static_cast<int>(lines[static_cast<std::size_t>(r)].size()) != cols_)
                throw InvalidArgument("MazeLayout: row " + std::to_string(r) + " has " +
                                      std::to_string(lines[static_cast<std::size_t>(r)].size()) +
                                      " characters but row 0 has " + std::to_string(cols_) +
                                      " (the layout must be rectangular)");
        if (rows_ < 3 || cols_ < 3)
            throw InvalidArgument("MazeLayout: the layout is " + std::to_string(rows_) + "x" + std::to_string(cols_) +
                                  "; it needs at least 3x3 cells (walls around a free cell)");
        wall_.assign(static_cast<std::size_t>(rows_) * static_cast<std::size_t>(cols_), 0);
        for (int r = 0; r < rows_; ++r)
            for (int c = 0; c < cols_; ++c) {
                const char ch = lines[static_cast<std::size_t>(r)][static_cast<std::size_t>(c)];
                const MazeCell cell{r, c};
                if (ch == '#') {
                    wall_[index(cell)] = 1;
                } else if (ch == 'O' || ch == '0' || ch == ' ' || ch == 'G') {
                    if (ch == 'G') marked_goals_.push_back(cell);
                } else {
                    throw InvalidArgument("MazeLayout: unknown character '" + std::string(1, ch) + "' at row " +
                                          std::to_string(r) + ", column " + std::to_string(c) +
                                          " (use '#' for walls and 'O', '0', ' ' or 'G' for free cells)");
                }
            }
        for (int r = 0; r < rows_; ++r)
            for (int c = 0; c < cols_; ++c) {
                const bool border = r == 0 || c == 0 || r == rows_ - 1 || c == cols_ - 1;
                if (border && !is_wall({r, c}))
                    throw InvalidArgument("MazeLayout: border cell at row " + std::to_string(r) + ", column " +
                                          std::to_string(c) + " is free; the maze must be closed by walls");
                if (!is_wall({r, c})) free_.push_back({r, c});
            }
        if (free_.empty()) throw InvalidArgument("MazeLayout: the layout has no free cell");
        const std::vector<int> dist = distances_from(free_.front());
        for (const MazeCell c : free_)
            if (dist[index(c)] < 0)
                throw InvalidArgument("MazeLayout: free cell at row " + std::to_string(c.row) + ", column " +
                                      std::to_string(c.col) + " is not reachable from row " +
                                      std::to_string(free_.front().row) + ", column " +
                                      std::to_string(free_.front().col));
    }

    int rows_ = 0;
    int cols_ = 0;
    std::vector<std::uint8_t> wall_;
    std::vector<MazeCell> free_;
    std::vector<MazeCell> marked_goals_;
};

// ------------------------------------------------------------------ collisions

namespace detail::maze2d {

// Per-cell flags: which faces of a wall cell border free space and which of
// its corners stick out into free space (both faces meeting there exposed).
// Only those edges and corners can be touched, so interior seams between
// neighbouring wall cells never produce spurious contacts.
enum : std::uint16_t {
    kWall = 1u << 0,
    kFaceXNeg = 1u << 1,  // face at x = row - 0.5, outward normal (-1, 0)
    kFaceXPos = 1u << 2,  // face at x = row + 0.5, normal (+1, 0)
    kFaceYNeg = 1u << 3,  // face at y = col - 0.5, normal (0, -1)
    kFaceYPos = 1u << 4,  // face at y = col + 0.5, normal (0, +1)
    kCornerNN = 1u << 5,  // corner (row - 0.5, col - 0.5)
    kCornerNP = 1u << 6,  // corner (row - 0.5, col + 0.5)
    kCornerPN = 1u << 7,  // corner (row + 0.5, col - 0.5)
    kCornerPP = 1u << 8,  // corner (row + 0.5, col + 0.5)
};

/// Sweeps a disc through a maze: time of impact against exposed wall edges
/// and convex corners, then slides along the contact.
class Collider {
public:
    Collider() = default;
    Collider(const MazeLayout& layout, double radius) : rows_(layout.rows()), cols_(layout.cols()), r_(radius) {
        flags_.assign(static_cast<std::size_t>(rows_) * static_cast<std::size_t>(cols_), 0);
        for (int i = 0; i < rows_; ++i)
            for (int j = 0; j < cols_; ++j) {
                if (!layout.is_wall({i, j})) continue;
                std::uint16_t f = kWall;
                const bool xn = layout.is_free({i - 1, j}), xp = layout.is_free({i + 1, j});
                const bool yn = layout.is_free({i, j - 1}), yp = layout.is_free({i, j + 1});
                if (xn) f |= kFaceXNeg;
                if (xp) f |= kFaceXPos;
                if (yn) f |= kFaceYNeg;
                if (yp) f |= kFaceYPos;
                if (xn && yn) f |= kCornerNN;
                if (xn && yp) f |= kCornerNP;
                if (xp && yn) f |= kCornerPN;
                if (xp && yp) f |= kCornerPP;
                flags_[static_cast<std::size_t>(i) * static_cast<std::size_t>(cols_) + static_cast<std::size_t>(j)] = f;
            }
    }

    double radius() const { return r_; }

    /// Moves the disc centre p by d, stopping at walls and sliding along
    /// them; removes the into-wall component of v at each contact. Returns
    /// the number of contacts.
    int move(Eigen::Vector2d& p, Eigen::Vector2d& v, Eigen::Vector2d d) const {
        int contacts = 0;
        for (int iter = 0; iter < kMaxIterations; ++iter) {
            if (d.x() == 0.0 && d.y() == 0.0) break;
            double t = 0;
            Eigen::Vector2d n;
            if (!first_hit(p, d, t, n)) {
                p += d;
                return contacts;
            }
            ++contacts;
            // Stop at the contact, a hair outside, so rounding can never
            // leave the centre inside the wall's r-neighbourhood.
            p += t * d + kSkin * n;
            d *= (1.0 - t);
            const double dn = d.dot(n);
            if (dn < 0.0) d -= dn * n;
            const double vn = v.dot(n);
            if (vn < 0.0) v -= vn * n;
        }
        return contacts;  // motion left after many contacts in one step is dropped
    }

    /// Earliest time t in [0, 1] at which the disc at p + t d touches a
    /// wall, with the outward contact normal n. False if the path is clear.
    bool first_hit(const Eigen::Vector2d& p, const Eigen::Vector2d& d, double& t_hit, Eigen::Vector2d& n_hit) const {
        const double pad = r_ + 1e-6;
        const int i0 = std::max(0, cell_floor(std::min(p.x(), p.x() + d.x()) - pad));
        const int i1 = std::min(rows_ - 1, cell_floor(std::max(p.x(), p.x() + d.x()) + pad));
        const int j0 = std::max(0, cell_floor(std::min(p.y(), p.y() + d.y()) - pad));
        const int j1 = std::min(cols_ - 1, cell_floor(std::max(p.y(), p.y() + d.y()) + pad));
        double best = std::numeric_limits<double>::infinity();
        const double dd = d.squaredNorm();
        // A direction counts as "into" a surface only above this rate, so a
        // motion left tangent by the previous contact is not stopped again.
        const double grazing = 1e-12 * std::sqrt(dd);
        for (int i = i0; i <= i1; ++i) {
            const std::uint16_t* row = &flags_[static_cast<std::size_t>(i) * static_cast<std::size_t>(cols_)];
            for (int j = j0; j <= j1; ++j) {
                const std::uint16_t f = row[j];
                if (f == 0) continue;
                const double ci = i, cj = j;
                // Faces: the centre's path against the edge pushed out by r.
                if ((f & kFaceXNeg) && d.x() > grazing)
                    face(ci - 0.5 - r_ - p.x(), d.x(), p.y(), d.y(), cj, {-1.0, 0.0}, best, n_hit);
                if ((f & kFaceXPos) && d.x() < -grazing)
                    face(p.x() - (ci + 0.5 + r_), -d.x(), p.y(), d.y(), cj, {1.0, 0.0}, best, n_hit);
                if ((f & kFaceYNeg) && d.y() > grazing)
                    face(cj - 0.5 - r_ - p.y(), d.y(), p.x(), d.x(), ci, {0.0, -1.0}, best, n_hit);
                if ((f & kFaceYPos) && d.y() < -grazing)
                    face(p.y() - (cj + 0.5 + r_), -d.y(), p.x(), d.x(), ci, {0.0, 1.0}, best, n_hit);
                // Corners: the path against a circle of radius r.
                if (f & kCornerNN) corner(p, d, dd, grazing, ci - 0.5, cj - 0.5, -1, -1, best, n_hit);
                if (f & kCornerNP) corner(p, d, dd, grazing, ci - 0.5, cj + 0.5, -1, 1, best, n_hit);
                if (f & kCornerPN) corner(p, d, dd, grazing, ci + 0.5, cj - 0.5, 1, -1, best, n_hit);
                if (f & kCornerPP) corner(p, d, dd, grazing, ci + 0.5, cj + 0.5, 1, 1, best, n_hit);
            }
        }
        if (!(best <= 1.0)) return false;
        t_hit = best;
        return true;
    }

private:
    static constexpr int kMaxIterations = 8;
    static constexpr double kSkin = 1e-9;       // stand-off after a contact, world units
    static constexpr double kTolerance = 1e-9;  // penetration treated as touching

    static int cell_floor(double v) {
        // Cell k spans [k - 0.5, k + 0.5); clamp before converting so huge
        // values cannot overflow.
        const double c = std::floor(std::clamp(v, -4.0, 1e9) + 0.5);
        return static_cast<int>(c);
    }

    // gap: distance along the normal from the centre to the pushed-out edge
    // (positive outside); rate: approach speed (> 0); (q, dq): the centre's
    // coordinate along the edge and its change; the edge spans [c-0.5, c+0.5].
    static void face(double gap, double rate, double q, double dq, double c, Eigen::Vector2d n, double& best,
                     Eigen::Vector2d& n_best) {
        if (gap < -kTolerance) return;  // centre already beyond this edge's line: not approaching it
        const double t = std::max(0.0, gap / rate);
        if (t > 1.0 || t >= best) return;
        const double along = q + t * dq;
        if (along < c - 0.5 || along > c + 0.5) return;
        best = t;
        n_best = n;
    }

    // Corner at (qx, qy) whose free quadrant lies towards (sx, sy).
    void corner(const Eigen::Vector2d& p, const Eigen::Vector2d& d, double dd, double grazing, double qx, double qy,
                int sx, int sy, double& best, Eigen::Vector2d& n_best) const {
        const double fx = p.x() - qx, fy = p.y() - qy;
        const double b = fx * d.x() + fy * d.y();
        if (b >= -grazing * r_) return;  // moving away or tangent
        const double c = fx * fx + fy * fy - r_ * r_;
        double t = 0.0;
        if (c > 0.0) {
            const double disc = b * b - dd * c;
            if (disc <= 0.0) return;
            t = (-b - std::sqrt(disc)) / dd;
            if (t > 1.0 || t >= best) return;
        } else if (c < -2.0 * r_ * kTolerance - kTolerance * kTolerance || 0.0 >= best) {
            return;  // deep inside: only reachable through an edge, which reports first
        }
        const double ox = fx + t * d.x(), oy = fy + t * d.y();
        // The circle only bounds the walls in the corner's free quadrant; the
        // rest of it lies behind an edge that is hit first.
        if (ox * sx < 0.0 || oy * sy < 0.0) return;
        const double len = std::hypot(ox, oy);
        if (!(len > 0.0)) return;
        best = t;
        n_best = {ox / len, oy / len};
    }

    int rows_ = 0;
    int cols_ = 0;
    double r_ = 0.1;
    std::vector<std::uint16_t> flags_;
};

inline void check_positive(double v, const char* what) {
    if (!(std::isfinite(v) && v > 0.0))
        throw InvalidArgument(std::string("Maze2D: ") + what + " must be finite and > 0, got " + std::to_string(v));
}

}  // namespace detail::maze2d

// ------------------------------------------------------------------ options

/// How the (evaluation-only) true reward is paid, measured to the task's ball.
enum class Maze2DReward {
    Sparse,  ///< 1 when within success_radius, else 0 (D4RL 'sparse')
    Dense,   ///< exp(-distance) (D4RL 'dense')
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
/// docs/environments.md lists both per task). Task 0, the bottom-left dead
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
        if (opt_.goals.empty()) throw InvalidArgument("Maze2D: goals is empty; give one goal cell per task");
        for (std::size_t k = 0; k < opt_.goals.size(); ++k) {
            layout_.check_free(opt_.goals[k], "Maze2D: goals[" + std::to_string(k) + "]");
            for (std::size_t m = 0; m < k; ++m)
                if (opt_.goals[m] == opt_.goals[k])
                    throw InvalidArgument("Maze2D: goals[" + std::to_string(k) + "] and goals[" + std::to_string(m) +
                                          "] are the same cell " + to_string(opt_.goals[k]));
            balls_.push_back(MazeLayout::center(opt_.goals[k]));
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
    /// The success condition for the current task at s (per state, no latch).
    bool success(const Maze2DState& s) const { return success(s, task_); }
    bool success(const Maze2DState& s, Index task) const { return goal_distance(s, task) <= opt_.success_radius; }
    bool success() const { return success(state_); }
    /// The true reward at s for the current task (evaluation only).
    double true_reward(const Maze2DState& s) const {
        const double dist = goal_distance(s, task_);
        if (opt_.reward == Maze2DReward::Dense) return std::exp(-dist);
        return dist <= opt_.success_radius ? 1.0 : 0.0;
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
        Eigen::Vector2d& v = state_.velocity;
        v.x() = keep_ * std::clamp(v.x(), -vmax, vmax) + push_ * ux;
        v.y() = keep_ * std::clamp(v.y(), -vmax, vmax) + push_ * uy;
        contacts_ = collider_.move(state_.position, v, opt_.physics.timestep * v);
        ++t_;
        r.success = success(state_);
        r.reward = static_cast<S>(true_reward(state_));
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

// ------------------------------------------------------------------ floors

/// Success floors of a Maze2D setup: what no-skill policies achieve, per task.
struct Maze2DFloor {
    std::vector<double> best_constant_success;         ///< best over the constant actions tried
    std::vector<Eigen::Vector2d> best_constant_action;  ///< the action that achieved it
    std::vector<double> random_success;                 ///< uniform random action each step
};

struct Maze2DFloorOptions {
    Index episodes = 100;  ///< episodes per task and per policy
    /// Constant actions tried: this many directions, evenly spaced in angle,
    /// each scaled out to the boundary of [-1, 1]^2 (full force).
    int directions = 16;
};

/// Measures the floors any learned policy must beat: for each task, the
/// success rate (latched over the episode) of the best constant action and
/// of a policy drawing each action uniformly from [-1, 1]^2. Every constant
/// action is scored on the same start states (drawn once per task).
inline Maze2DFloor maze2d_floor(const Maze2DOptions& options, Rng& rng, const Maze2DFloorOptions& fo = {}) {
    if (fo.episodes < 1) throw InvalidArgument("maze2d_floor: episodes must be >= 1");
    if (fo.directions < 1) throw InvalidArgument("maze2d_floor: directions must be >= 1");
    Maze2DOptions eval = options;
    eval.terminate_on_success = true;  // success latches, so the rest of the episode cannot change the score
    Maze2D env(eval);
    Maze2DFloor out;
    Eigen::Vector2d a;
    Vector<double> obs(env.obs_dim());
    for (Index task = 0; task < env.num_tasks(); ++task) {
        env.set_task(task);
        std::vector<Maze2DState> starts;
        for (Index e = 0; e < fo.episodes; ++e) {
            env.reset(rng);
            starts.push_back(env.state());
        }
        double best = -1.0;
        Eigen::Vector2d best_action = Eigen::Vector2d::Zero();
        for (int k = 0; k < fo.directions; ++k) {
            const double phi = 2.0 * std::numbers::pi * k / fo.directions;
            a = {std::cos(phi), std::sin(phi)};
            a /= a.cwiseAbs().maxCoeff();
            Index wins = 0;
            for (const Maze2DState& s0 : starts) {
                env.reset(rng);  // restarts the step count; the state is replaced next
                env.set_state(s0);
                bool win = false;  // as evaluation code, judge the steps' success flags only
                while (!win && !env.episode_over()) win = env.step_into(a, obs).success;
                wins += win ? 1 : 0;
            }
            const double rate = static_cast<double>(wins) / static_cast<double>(fo.episodes);
            if (rate > best) {
                best = rate;
                best_action = a;
            }
        }
        out.best_constant_success.push_back(best);
        out.best_constant_action.push_back(best_action);
        Index wins = 0;
        for (const Maze2DState& s0 : starts) {
            env.reset(rng);
            env.set_state(s0);
            bool win = false;
            while (!win && !env.episode_over()) {
                a = {rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)};
                win = env.step_into(a, obs).success;
            }
            wins += win ? 1 : 0;
        }
        out.random_success.push_back(static_cast<double>(wins) / static_cast<double>(fo.episodes));
    }
    return out;
}

}  // namespace mpirl::envs
