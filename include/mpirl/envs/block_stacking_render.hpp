// mpirl/envs/block_stacking_render.hpp
// BlockStacking's pictures: the side-view render of a state (table, walls,
// blocks in their colours, palm and fingers) and the blocks' display colours.
// These are members of BlockStacking (declared in block_stacking.hpp, which
// includes this file), defined here out of the class.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>

#include "mpirl/core/error.hpp"
#include "mpirl/core/image.hpp"
#include "mpirl/envs/block_stacking.hpp"

namespace mpirl::envs {

inline Image BlockStacking::render(const State& s, int width) {
    if (width < 40 || width > 4000) throw InvalidArgument("BlockStacking::render: width must lie in [40, 4000] pixels");
    constexpr double y_lo = -0.65, y_hi = 0.65, z_lo = -0.06, z_hi = 0.78;
    const double scale = width / (y_hi - y_lo);
    const int height = static_cast<int>(std::lround((z_hi - z_lo) * scale));
    Image img(width, height, Rgb{236, 240, 246});
    const auto px = [&](double y) { return (y - y_lo) * scale; };
    const auto py = [&](double z) { return (z_hi - z) * scale; };
    const auto box = [&](const detail::stacking::Box& b, Rgb fill, Rgb edge) {
        img.fill_rect(px(b.y0), py(b.z1), px(b.y1), py(b.z0), edge);
        const double inset = std::max(1.0, scale * 0.003);
        img.fill_rect(px(b.y0) + inset, py(b.z1) + inset, px(b.y1) - inset, py(b.z0) - inset, fill);
    };
    img.fill_rect(px(-table_half_width), py(0.0), px(table_half_width), py(z_lo), Rgb{150, 112, 80});
    for (double y : {-table_half_width, table_half_width})
        img.line(px(y), py(0.0), px(y), py(ceiling), Rgb{170, 170, 180}, 2.0);
    img.line(px(-table_half_width), py(ceiling), px(table_half_width), py(ceiling), Rgb{200, 200, 210}, 1.0);
    for (std::size_t k = 0; k < static_cast<std::size_t>(num_blocks); ++k)
        box(block_box(s, k), block_rgb(static_cast<BlockColor>(k)), Rgb{40, 40, 40});
    for (const auto& b : gripper_boxes(s)) box(b, Rgb{95, 100, 110}, Rgb{30, 30, 35});
    return img;
}
inline Image BlockStacking::render(int width) const { return render(s_, width); }

inline Rgb BlockStacking::block_rgb(BlockColor c) {
    switch (c) {
        case BlockColor::Blue: return {66, 133, 244};
        case BlockColor::Green: return {15, 157, 88};
        case BlockColor::White: return {255, 255, 255};
        case BlockColor::Purple: return {140, 60, 170};
        case BlockColor::Black: return {25, 25, 25};
    }
    return {0, 0, 0};
}

}  // namespace mpirl::envs
