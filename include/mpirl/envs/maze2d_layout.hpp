// mpirl/envs/maze2d_layout.hpp
// Maze2D's layouts: maze cells, D4RL's layout strings (u_maze, medium_maze,
// large_maze) and MazeLayout, the parsed and validated grid of wall and free
// cells (text parsing, cell geometry, wall distance, shortest paths).
// Coordinates as in maze2d.hpp: cell (i, j) is centred at (x, y) = (i, j).
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <string>
#include <string_view>
#include <vector>

#include "mpirl/core/error.hpp"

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

    /// The four cells next to c (north, south, west, east), walls and
    /// out-of-bounds cells included.
    static std::array<MazeCell, 4> neighbours(MazeCell c) {
        return {{{c.row - 1, c.col}, {c.row + 1, c.col}, {c.row, c.col - 1}, {c.row, c.col + 1}}};
    }

private:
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

}  // namespace mpirl::envs
