// mpirl/core/image.hpp
// A small RGB raster for figures and environment renders: primitives, colour
// maps, scalar-field heat maps and atomic PNG output (via stb_image_write).
//
// Coordinates are in pixels, x to the right and y downwards, origin at the
// top-left corner; pixel (x, y) covers [x, x+1) x [y, y+1), so its centre is
// (x + 0.5, y + 0.5). A primitive paints exactly the pixels whose centre lies
// inside it; anything outside the image is clipped, never an error.
//
// stb_image_write is compiled into each translation unit with static linkage
// (STB_IMAGE_WRITE_STATIC), so any number of TUs may include this header. If
// a TU includes <stb/stb_image_write.h> itself *before* this header, its
// declarations are used instead (the program must then provide the
// implementation once, as stb asks); a TU must not define
// STB_IMAGE_WRITE_IMPLEMENTATION for stb_image_write.h after including this.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/file.hpp"
#include "mpirl/core/types.hpp"

#ifndef INCLUDE_STB_IMAGE_WRITE_H
#define STB_IMAGE_WRITE_STATIC
#define STB_IMAGE_WRITE_IMPLEMENTATION
#include <stb/stb_image_write.h>
#undef STB_IMAGE_WRITE_IMPLEMENTATION
#undef STB_IMAGE_WRITE_STATIC
#endif

namespace mpirl {

/// One 8-bit sRGB colour.
struct Rgb {
    std::uint8_t r = 0;
    std::uint8_t g = 0;
    std::uint8_t b = 0;
    bool operator==(const Rgb&) const = default;
};

namespace colors {
inline constexpr Rgb white{255, 255, 255};
inline constexpr Rgb black{0, 0, 0};
inline constexpr Rgb gray{128, 128, 128};
inline constexpr Rgb dark_gray{64, 64, 64};
inline constexpr Rgb light_gray{200, 200, 200};
inline constexpr Rgb red{220, 40, 40};
inline constexpr Rgb green{40, 170, 70};
inline constexpr Rgb blue{40, 90, 220};
inline constexpr Rgb orange{245, 140, 30};
inline constexpr Rgb purple{140, 60, 170};
inline constexpr Rgb yellow{240, 210, 40};
}  // namespace colors

/// A width x height RGB image, rows stored top to bottom, 3 bytes a pixel.
class Image {
public:
    /// Largest accepted side, in pixels: keeps width * height * 3 far below
    /// the int range stb_image_write computes in.
    static constexpr int max_side = 16384;

    Image(int width, int height, Rgb background = colors::white) : width_(width), height_(height) {
        if (width < 1 || height < 1 || width > max_side || height > max_side)
            throw InvalidArgument("Image: size must be between 1x1 and " + std::to_string(max_side) + "x" +
                                  std::to_string(max_side) + " pixels, got " + std::to_string(width) + "x" +
                                  std::to_string(height));
        data_.resize(static_cast<std::size_t>(width) * static_cast<std::size_t>(height) * 3);
        fill(background);
    }

    int width() const { return width_; }
    int height() const { return height_; }
    /// Row-major RGB bytes, top row first (the layout PNG writers expect).
    const std::uint8_t* data() const { return data_.data(); }
    std::uint8_t* data() { return data_.data(); }

    bool contains(int x, int y) const { return x >= 0 && y >= 0 && x < width_ && y < height_; }

    /// The colour at (x, y); InvalidArgument outside the image (reading out
    /// of bounds is a caller bug, unlike drawing past the edge).
    Rgb pixel(int x, int y) const {
        if (!contains(x, y))
            throw InvalidArgument("Image::pixel: (" + std::to_string(x) + ", " + std::to_string(y) +
                                  ") is outside the " + std::to_string(width_) + "x" + std::to_string(height_) +
                                  " image");
        const std::uint8_t* p = &data_[offset(x, y)];
        return {p[0], p[1], p[2]};
    }

    /// Paints (x, y) with `c` blended over the current colour with opacity
    /// alpha in [0, 1]; silently ignored outside the image.
    void set(int x, int y, Rgb c, double alpha = 1.0) {
        if (!contains(x, y)) return;
        std::uint8_t* p = &data_[offset(x, y)];
        if (alpha >= 1.0) {
            p[0] = c.r;
            p[1] = c.g;
            p[2] = c.b;
            return;
        }
        if (!(alpha > 0.0)) return;  // also drops NaN
        p[0] = mix(p[0], c.r, alpha);
        p[1] = mix(p[1], c.g, alpha);
        p[2] = mix(p[2], c.b, alpha);
    }

    void fill(Rgb c) {
        for (std::size_t i = 0; i < data_.size(); i += 3) {
            data_[i] = c.r;
            data_[i + 1] = c.g;
            data_[i + 2] = c.b;
        }
    }

    /// Fills the pixels whose centre lies in [x0, x1) x [y0, y1) (corners in
    /// either order).
    void fill_rect(double x0, double y0, double x1, double y1, Rgb c, double alpha = 1.0) {
        if (x1 < x0) std::swap(x0, x1);
        if (y1 < y0) std::swap(y0, y1);
        // Pixel x is inside when x0 <= x + 0.5 < x1.
        const int xa = clamp_index(std::ceil(x0 - 0.5), width_);
        const int xb = clamp_index(std::ceil(x1 - 0.5), width_);
        const int ya = clamp_index(std::ceil(y0 - 0.5), height_);
        const int yb = clamp_index(std::ceil(y1 - 0.5), height_);
        for (int y = ya; y < yb; ++y)
            for (int x = xa; x < xb; ++x) set(x, y, c, alpha);
    }

    /// Fills the pixels whose centre lies within `radius` of (cx, cy).
    void fill_circle(double cx, double cy, double radius, Rgb c, double alpha = 1.0) {
        if (!(radius > 0.0)) return;
        const int xa = clamp_index(std::floor(cx - radius - 0.5), width_);
        const int xb = clamp_index(std::ceil(cx + radius + 0.5), width_);
        const int ya = clamp_index(std::floor(cy - radius - 0.5), height_);
        const int yb = clamp_index(std::ceil(cy + radius + 0.5), height_);
        const double r2 = radius * radius;
        for (int y = ya; y < yb; ++y)
            for (int x = xa; x < xb; ++x) {
                const double dx = x + 0.5 - cx, dy = y + 0.5 - cy;
                if (dx * dx + dy * dy <= r2) set(x, y, c, alpha);
            }
    }

    /// A ring: the pixels whose centre lies between radius - width/2 and
    /// radius + width/2 of (cx, cy).
    void draw_circle(double cx, double cy, double radius, Rgb c, double width = 1.0, double alpha = 1.0) {
        const double ro = radius + 0.5 * width, ri = std::max(0.0, radius - 0.5 * width);
        const int xa = clamp_index(std::floor(cx - ro - 0.5), width_);
        const int xb = clamp_index(std::ceil(cx + ro + 0.5), width_);
        const int ya = clamp_index(std::floor(cy - ro - 0.5), height_);
        const int yb = clamp_index(std::ceil(cy + ro + 0.5), height_);
        for (int y = ya; y < yb; ++y)
            for (int x = xa; x < xb; ++x) {
                const double dx = x + 0.5 - cx, dy = y + 0.5 - cy;
                const double d2 = dx * dx + dy * dy;
                if (d2 <= ro * ro && d2 >= ri * ri) set(x, y, c, alpha);
            }
    }

    /// A segment of the given width with round caps: the pixels whose centre
    /// lies within width/2 of the segment. Width 1 gives an 8-connected line
    /// (every column or row it spans gets a pixel).
    void line(double x0, double y0, double x1, double y1, Rgb c, double width = 1.0, double alpha = 1.0) {
        const double h = 0.5 * std::max(width, 0.0);
        if (!(h > 0.0) || !std::isfinite(x0 + y0 + x1 + y1)) return;
        const int xa = clamp_index(std::floor(std::min(x0, x1) - h - 0.5), width_);
        const int xb = clamp_index(std::ceil(std::max(x0, x1) + h + 0.5), width_);
        const int ya = clamp_index(std::floor(std::min(y0, y1) - h - 0.5), height_);
        const int yb = clamp_index(std::ceil(std::max(y0, y1) + h + 0.5), height_);
        const double dx = x1 - x0, dy = y1 - y0, len2 = dx * dx + dy * dy;
        for (int y = ya; y < yb; ++y)
            for (int x = xa; x < xb; ++x) {
                const double px = x + 0.5 - x0, py = y + 0.5 - y0;
                const double t = len2 > 0.0 ? std::clamp((px * dx + py * dy) / len2, 0.0, 1.0) : 0.0;
                const double ex = px - t * dx, ey = py - t * dy;
                if (ex * ex + ey * ey <= h * h) set(x, y, c, alpha);
            }
    }

    /// An open polyline through the points (xs[k], ys[k]).
    void polyline(const std::vector<double>& xs, const std::vector<double>& ys, Rgb c, double width = 1.0,
                  double alpha = 1.0) {
        if (xs.size() != ys.size())
            throw InvalidArgument("Image::polyline: " + std::to_string(xs.size()) + " x coordinates but " +
                                  std::to_string(ys.size()) + " y coordinates");
        for (std::size_t k = 1; k < xs.size(); ++k) line(xs[k - 1], ys[k - 1], xs[k], ys[k], c, width, alpha);
    }

private:
    std::size_t offset(int x, int y) const {
        return (static_cast<std::size_t>(y) * static_cast<std::size_t>(width_) + static_cast<std::size_t>(x)) * 3;
    }
    static std::uint8_t mix(std::uint8_t under, std::uint8_t over, double alpha) {
        return static_cast<std::uint8_t>(std::lround(under + alpha * (double(over) - double(under))));
    }
    // Clamps a (possibly huge or NaN) pixel bound into [0, n].
    static int clamp_index(double v, int n) {
        if (!(v > 0.0)) return 0;
        if (v >= n) return n;
        return static_cast<int>(v);
    }

    int width_;
    int height_;
    std::vector<std::uint8_t> data_;
};

// ---------------------------------------------------------------- colour maps

/// The colour maps heat maps can use.
enum class Colormap {
    Viridis,  ///< dark purple -> blue -> green -> yellow; monotone in lightness
    Gray,     ///< black -> white
    Diverging ///< blue -> near white -> red, for signed fields centred on 0
};

namespace detail {

// Piecewise-linear interpolation between equally spaced anchor colours.
template <std::size_t N>
Rgb interpolate_anchors(const std::array<Rgb, N>& anchors, double t) {
    static_assert(N >= 2, "a colour map needs at least two anchors");
    if (!(t > 0.0)) t = 0.0;  // NaN maps to the low end; callers handle NaN first
    if (t > 1.0) t = 1.0;
    const double u = t * static_cast<double>(N - 1);
    const std::size_t k = std::min(static_cast<std::size_t>(u), N - 2);
    const double f = u - static_cast<double>(k);
    const auto lerp = [f](std::uint8_t a, std::uint8_t b) {
        return static_cast<std::uint8_t>(std::lround(a + f * (double(b) - double(a))));
    };
    return {lerp(anchors[k].r, anchors[k + 1].r), lerp(anchors[k].g, anchors[k + 1].g),
            lerp(anchors[k].b, anchors[k + 1].b)};
}

}  // namespace detail

/// Maps t in [0, 1] (clamped) to a colour. Viridis-like: five anchors picked
/// by eye along a path of rising lightness from purple to yellow, so that the
/// map reads correctly in grey scale and for common colour blindness.
inline Rgb colormap(double t, Colormap map = Colormap::Viridis) {
    switch (map) {
        case Colormap::Gray: {
            const double u = std::clamp(std::isnan(t) ? 0.0 : t, 0.0, 1.0);
            const auto v = static_cast<std::uint8_t>(std::lround(255.0 * u));
            return {v, v, v};
        }
        case Colormap::Diverging: {
            static constexpr std::array<Rgb, 5> anchors{
                {{50, 80, 180}, {140, 170, 225}, {240, 240, 240}, {230, 150, 120}, {180, 30, 40}}};
            return detail::interpolate_anchors(anchors, t);
        }
        case Colormap::Viridis:
        default: {
            static constexpr std::array<Rgb, 5> anchors{
                {{68, 1, 84}, {59, 82, 139}, {33, 145, 140}, {94, 201, 98}, {253, 231, 37}}};
            return detail::interpolate_anchors(anchors, t);
        }
    }
}

// ------------------------------------------------------------------ heat maps

/// How a scalar field becomes colours.
struct HeatmapOptions {
    Colormap map = Colormap::Viridis;
    /// Value mapped to the low / high end of the colour map. When lo >= hi
    /// (the default, both NaN) the range is taken from the finite values of
    /// the field; a constant field is drawn with the map's middle colour.
    double lo = std::numeric_limits<double>::quiet_NaN();
    double hi = std::numeric_limits<double>::quiet_NaN();
    /// Colour for NaN / infinite entries (e.g. cells masked out as walls).
    Rgb nan_color = colors::light_gray;
    /// Opacity of the heat map over what is already drawn, in [0, 1].
    double alpha = 1.0;
};

/// The [lo, hi] range a heat map of `field` with `opt` uses: the explicit
/// range if valid, else min/max over the finite entries (NaN, NaN if none).
inline std::array<double, 2> heatmap_range(const Matrix<double>& field, const HeatmapOptions& opt = {}) {
    if (opt.lo < opt.hi) return {opt.lo, opt.hi};
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (Index j = 0; j < field.cols(); ++j)
        for (Index i = 0; i < field.rows(); ++i) {
            const double v = field(i, j);
            if (std::isfinite(v)) {
                lo = std::min(lo, v);
                hi = std::max(hi, v);
            }
        }
    if (lo > hi) return {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::quiet_NaN()};
    return {lo, hi};
}

/// Draws `field` into the rectangle [x0, x1) x [y0, y1) of `img`: entry
/// (r, c) fills the r-th of field.rows() horizontal bands from the top and
/// the c-th of field.cols() vertical bands from the left (the matrix as it is
/// printed). Returns the value range used, for a colour bar or a legend.
inline std::array<double, 2> draw_heatmap(Image& img, const Matrix<double>& field, double x0, double y0, double x1,
                                          double y1, const HeatmapOptions& opt = {}) {
    if (field.rows() < 1 || field.cols() < 1)
        throw InvalidArgument("draw_heatmap: the field is empty (" +
                              detail::shape_string(field.rows(), field.cols()) + ")");
    const auto range = heatmap_range(field, opt);
    const double span = range[1] - range[0];
    const double cw = (x1 - x0) / static_cast<double>(field.cols());
    const double ch = (y1 - y0) / static_cast<double>(field.rows());
    for (Index r = 0; r < field.rows(); ++r)
        for (Index c = 0; c < field.cols(); ++c) {
            const double v = field(r, c);
            Rgb col = opt.nan_color;
            if (std::isfinite(v)) col = colormap(span > 0.0 ? (v - range[0]) / span : 0.5, opt.map);
            img.fill_rect(x0 + static_cast<double>(c) * cw, y0 + static_cast<double>(r) * ch,
                          x0 + static_cast<double>(c + 1) * cw, y0 + static_cast<double>(r + 1) * ch, col, opt.alpha);
        }
    return range;
}

/// A new image showing `field` with `pixels_per_entry` x `pixels_per_entry`
/// pixels per matrix entry.
inline Image heatmap_image(const Matrix<double>& field, int pixels_per_entry = 8, const HeatmapOptions& opt = {}) {
    if (pixels_per_entry < 1)
        throw InvalidArgument("heatmap_image: pixels_per_entry must be >= 1, got " +
                              std::to_string(pixels_per_entry));
    if (field.rows() < 1 || field.cols() < 1)
        throw InvalidArgument("heatmap_image: the field is empty (" +
                              detail::shape_string(field.rows(), field.cols()) + ")");
    const long long w = static_cast<long long>(field.cols()) * pixels_per_entry;
    const long long h = static_cast<long long>(field.rows()) * pixels_per_entry;
    if (w > Image::max_side || h > Image::max_side)
        throw InvalidArgument("heatmap_image: a " + detail::shape_string(field.rows(), field.cols()) + " field at " +
                              std::to_string(pixels_per_entry) + " pixels per entry exceeds the maximum image side " +
                              std::to_string(Image::max_side));
    Image img(static_cast<int>(w), static_cast<int>(h));
    draw_heatmap(img, field, 0, 0, static_cast<double>(w), static_cast<double>(h), opt);
    return img;
}

/// A vertical colour bar (high values at the top) in [x0, x1) x [y0, y1).
inline void draw_colorbar(Image& img, double x0, double y0, double x1, double y1, Colormap map = Colormap::Viridis) {
    const int ya = static_cast<int>(std::floor(std::min(y0, y1))), yb = static_cast<int>(std::ceil(std::max(y0, y1)));
    const double span = std::max(1.0, double(yb - ya - 1));
    for (int y = ya; y < yb; ++y) img.fill_rect(x0, y, x1, y + 1, colormap(1.0 - (y - ya) / span, map));
}

// ------------------------------------------------------------------ PNG output

namespace detail {

inline void png_append(void* context, void* data, int size) {
    auto* out = static_cast<std::vector<unsigned char>*>(context);
    const auto* bytes = static_cast<const unsigned char*>(data);
    out->insert(out->end(), bytes, bytes + size);
}

}  // namespace detail

/// The PNG encoding of `img` (8-bit RGB), in memory.
inline std::vector<unsigned char> encode_png(const Image& img) {
    std::vector<unsigned char> bytes;
    const int ok = stbi_write_png_to_func(&detail::png_append, &bytes, img.width(), img.height(), 3, img.data(),
                                          img.width() * 3);
    if (ok == 0 || bytes.empty())
        throw IoError("encode_png: stb_image_write failed to encode a " + std::to_string(img.width()) + "x" +
                      std::to_string(img.height()) + " image");
    return bytes;
}

/// Writes `img` as a PNG file with write_file_atomic (temporary, fsync,
/// rename), so readers never see a half-written image; IoError naming the
/// path and the system's reason if the folder does not exist, is not
/// writable or the disk is full.
inline void write_png(const std::filesystem::path& path, const Image& img) {
    const std::vector<unsigned char> bytes = encode_png(img);
    write_file_atomic(path, bytes.data(), bytes.size(), "write_png");
}

}  // namespace mpirl
