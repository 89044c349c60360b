// mpirl/envs/maze2d_collider.hpp
// Maze2D's wall geometry and collisions: the exposed faces and convex corners
// of a layout's wall cells, and the continuous (swept) collision of the ball,
// a disc, against them, with frictionless sliding along a contact. See
// maze2d.hpp for where a step uses it.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

#include "mpirl/envs/maze2d_layout.hpp"

namespace mpirl::envs {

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

}  // namespace detail::maze2d

}  // namespace mpirl::envs
