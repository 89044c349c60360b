// mpirl/envs/box2d/stacking_render.hpp
// Box2DBlockStacking's pictures: the side view of the simulated scene (table,
// walls, blocks in BlockStacking's colours rotated as simulated, palm and
// fingers) and its PNG output. render and save_png are members of
// Box2DBlockStacking (declared in stacking.hpp, which includes this file),
// defined here out of the class.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <filesystem>
#include <string>

#include "mpirl/core/error.hpp"
#include "mpirl/core/image.hpp"
#include "mpirl/envs/block_stacking.hpp"
#include "mpirl/envs/box2d/stacking.hpp"

namespace mpirl::envs {

namespace detail::box2d_stacking {

/// Fills a rectangle of half extents (hx, hy) pixels centred at (cx, cy),
/// rotated by `angle` radians (clockwise on screen, where y points down),
/// with an outline of `border` pixels.
inline void fill_box(Image& img, double cx, double cy, double hx, double hy, double angle, Rgb fill, Rgb outline,
                     double border) {
    const double c = std::cos(angle), s = std::sin(angle);
    const double ex = std::abs(c) * hx + std::abs(s) * hy, ey = std::abs(s) * hx + std::abs(c) * hy;
    const int xa = std::max(0, static_cast<int>(std::floor(cx - ex)));
    const int xb = std::min(img.width(), static_cast<int>(std::ceil(cx + ex)) + 1);
    const int ya = std::max(0, static_cast<int>(std::floor(cy - ey)));
    const int yb = std::min(img.height(), static_cast<int>(std::ceil(cy + ey)) + 1);
    border = std::min({border, 0.5 * hx, 0.5 * hy});
    for (int y = ya; y < yb; ++y)
        for (int x = xa; x < xb; ++x) {
            const double dx = x + 0.5 - cx, dy = y + 0.5 - cy;
            const double lx = std::abs(c * dx + s * dy), ly = std::abs(-s * dx + c * dy);
            if (lx > hx || ly > hy) continue;
            img.set(x, y, (lx > hx - border || ly > hy - border) ? outline : fill);
        }
}

}  // namespace detail::box2d_stacking

inline Image Box2DBlockStacking::render(int width) const {
    if (width < 40 || width > 4000)
        throw InvalidArgument("Box2DBlockStacking::render: width must lie in [40, 4000] pixels, got " +
                              std::to_string(width));
    const State s = state();
    constexpr double y_lo = -0.65, y_hi = 0.65, z_lo = -0.06, z_hi = 0.78;
    const double scale = width / (y_hi - y_lo);
    Image img(width, static_cast<int>(std::lround((z_hi - z_lo) * scale)), Rgb{236, 240, 246});
    const auto px = [&](double y) { return (y - y_lo) * scale; };
    const auto pz = [&](double z) { return (z_hi - z) * scale; };
    const double border = std::max(1.0, scale * 0.003);
    img.fill_rect(px(-wall_y), pz(0.0), px(wall_y), pz(z_lo), Rgb{150, 112, 80});
    for (double y : {-wall_y, wall_y})
        img.line(px(y), pz(0.0), px(y), pz(BlockStacking::ceiling), Rgb{170, 170, 180}, 2.0);
    for (std::size_t b = 0; b < static_cast<std::size_t>(num_blocks); ++b)
        detail::box2d_stacking::fill_box(img, px(s.block_y[b]), pz(s.block_z[b]), BlockStacking::block_half * scale,
                                         BlockStacking::block_half * scale, -s.block_angle[b],
                                         BlockStacking::block_rgb(static_cast<BlockColor>(b)), Rgb{40, 40, 40},
                                         border);
    const Rgb metal{95, 100, 110}, edge{30, 30, 35};
    detail::box2d_stacking::fill_box(img, px(s.gripper_y), pz(s.gripper_z + palm_height / 2),
                                     palm_half_width * scale, palm_height / 2 * scale, 0.0, metal, edge, border);
    const double off = 0.5 * (s.opening + finger_thickness);
    for (double side : {-1.0, 1.0})
        detail::box2d_stacking::fill_box(img, px(s.gripper_y + side * off), pz(s.gripper_z - finger_length / 2),
                                         finger_thickness / 2 * scale, finger_length / 2 * scale, 0.0, metal,
                                         edge, border);
    return img;
}

inline void Box2DBlockStacking::save_png(const std::filesystem::path& path, int width) const {
    write_png(path, render(width));
}

}  // namespace mpirl::envs
