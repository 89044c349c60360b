// mpirl/envs/box2d/tabletop_render.hpp
// Top-down PNG renders of a tabletop scene (for docs and debugging): the
// table, static geometry, task objects, goals, distractors and the effector.
#pragma once

#include <box2d/box2d.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <string>

#include "mpirl/core/error.hpp"
#include "mpirl/core/image.hpp"
#include "mpirl/envs/box2d/tabletop.hpp"
#include "mpirl/envs/box2d/tabletop_scene.hpp"

namespace mpirl::envs {

/// How a tabletop render looks. Sizes in pixels.
struct TabletopRenderOptions {
    int pixels_per_metre = 400;  ///< 1.0 m x 0.8 m table -> 400 x 320 pixels plus margins
    double margin = 0.04;        ///< m of floor drawn around the table
    bool show_keep_out = false;  ///< draw the capsules distractors keep clear of (debugging)
};

namespace detail::tabletop {

struct Painter {
    Image& img;
    double x0, y1, ppm;  // world metres of the image's left and top edges

    double px(double x) const { return (x - x0) * ppm; }
    double py(double y) const { return (y1 - y) * ppm; }

    void polygon(const b2Vec2* v, int n, const b2Transform& xf, Rgb c, double alpha = 1.0) {
        double xs[b2_maxPolygonVertices], ys[b2_maxPolygonVertices];
        double xmin = 1e300, xmax = -1e300, ymin = 1e300, ymax = -1e300;
        for (int i = 0; i < n; ++i) {
            const b2Vec2 w = b2Mul(xf, v[i]);
            xs[i] = px(M(w.x));
            ys[i] = py(M(w.y));
            xmin = std::min(xmin, xs[i]);
            xmax = std::max(xmax, xs[i]);
            ymin = std::min(ymin, ys[i]);
            ymax = std::max(ymax, ys[i]);
        }
        // the image's y axis points down, so a counter-clockwise polygon in
        // the world is clockwise in pixels: inside means every cross <= 0
        for (int y = std::max(0, static_cast<int>(ymin)); y <= std::min(img.height() - 1, static_cast<int>(ymax)); ++y)
            for (int x = std::max(0, static_cast<int>(xmin)); x <= std::min(img.width() - 1, static_cast<int>(xmax)); ++x) {
                const double qx = x + 0.5, qy = y + 0.5;
                bool inside = true;
                for (int i = 0; i < n && inside; ++i) {
                    const int j = (i + 1) % n;
                    const double cr = (xs[j] - xs[i]) * (qy - ys[i]) - (ys[j] - ys[i]) * (qx - xs[i]);
                    if (cr > 0.0) inside = false;
                }
                if (inside) img.set(x, y, c, alpha);
            }
    }

    void fixture(const b2Fixture* f, Rgb c, double alpha = 1.0) {
        const b2Transform& xf = f->GetBody()->GetTransform();
        if (f->GetType() == b2Shape::e_circle) {
            const auto* s = static_cast<const b2CircleShape*>(f->GetShape());
            const b2Vec2 w = b2Mul(xf, s->m_p);
            img.fill_circle(px(M(w.x)), py(M(w.y)), M(s->m_radius) * ppm, c, alpha);
        } else if (f->GetType() == b2Shape::e_polygon) {
            const auto* s = static_cast<const b2PolygonShape*>(f->GetShape());
            polygon(s->m_vertices, s->m_count, xf, c, alpha);
        }
    }
};

inline Rgb object_color(const Scene& sc, const b2Body* b) {
    if (b == sc.aux) return colors::orange;
    if (b == sc.slot[0] || b == sc.object) return colors::blue;
    return Rgb{90, 140, 230};
}

}  // namespace detail::tabletop

/// Renders the environment's current scene (after a reset).
inline Image render_tabletop(const TabletopEnv& env, const TabletopRenderOptions& opt = {}) {
    namespace tt = detail::tabletop;
    if (env.elapsed_steps() < 0) throw StateError("render_tabletop: reset the environment first");
    if (opt.pixels_per_metre < 50 || opt.pixels_per_metre > 4000)
        throw InvalidArgument("render_tabletop: pixels_per_metre must be in [50, 4000], got " +
                              std::to_string(opt.pixels_per_metre));
    if (!(opt.margin >= 0.0 && opt.margin <= 0.5)) throw InvalidArgument("render_tabletop: margin must be in [0, 0.5] m");
    const tt::Scene& sc = env.scene();
    const double cx = tt::M(sc.table_center.x), cy = tt::M(sc.table_center.y);
    const double ppm = opt.pixels_per_metre;
    const int w = static_cast<int>(std::lround((2 * tt::kTableHalfX + 2 * opt.margin) * ppm));
    const int h = static_cast<int>(std::lround((2 * tt::kTableHalfY + 2 * opt.margin) * ppm));
    Image img(w, h, Rgb{150, 150, 150});
    tt::Painter p{img, cx - tt::kTableHalfX - opt.margin, cy + tt::kTableHalfY + opt.margin, ppm};
    img.fill_rect(p.px(cx - tt::kTableHalfX), p.py(cy + tt::kTableHalfY), p.px(cx + tt::kTableHalfX),
                  p.py(cy - tt::kTableHalfY), Rgb{236, 222, 192});

    // goals and markers first (under everything), then the rest by kind
    for (const b2Body* b = sc.world->GetBodyList(); b != nullptr; b = b->GetNext())
        for (const b2Fixture* f = b->GetFixtureList(); f != nullptr; f = f->GetNext()) {
            if (!f->IsSensor()) continue;
            const auto* s = static_cast<const b2CircleShape*>(f->GetShape());
            const b2Vec2 c = b->GetPosition();
            if (sc.task == tt::TaskId::SweepInto)
                img.fill_circle(p.px(tt::M(c.x)), p.py(tt::M(c.y)), tt::M(s->m_radius) * ppm, colors::dark_gray);
            else
                img.draw_circle(p.px(tt::M(c.x)), p.py(tt::M(c.y)), tt::M(s->m_radius) * ppm, colors::green, 3.0);
        }
    for (const b2Body* b = sc.world->GetBodyList(); b != nullptr; b = b->GetNext()) {
        if (b == sc.effector) continue;
        for (const b2Fixture* f = b->GetFixtureList(); f != nullptr; f = f->GetNext()) {
            if (f->IsSensor()) continue;
            const std::uint16_t cat = f->GetFilterData().categoryBits;
            Rgb c = colors::dark_gray;
            if (cat == tt::kCatLow) c = Rgb{150, 110, 70};
            else if (cat == tt::kCatDistractor) c = colors::purple;
            else if (cat == tt::kCatObject) c = tt::object_color(sc, b);
            p.fixture(f, c, b->IsEnabled() ? 1.0 : 0.5);
        }
    }
    if (opt.show_keep_out)
        for (const auto& k : sc.keep_out)
            img.line(p.px(tt::M(k.a.x)), p.py(tt::M(k.a.y)), p.px(tt::M(k.b.x)), p.py(tt::M(k.b.y)), colors::yellow,
                     2.0 * tt::M(k.radius) * ppm, 0.25);
    const b2Vec2 e = sc.effector->GetPosition();
    const double r = tt::kEffRadius * ppm;
    img.fill_circle(p.px(tt::M(e.x)), p.py(tt::M(e.y)), r, env.holding() ? colors::red : Rgb{230, 120, 120});
    img.draw_circle(p.px(tt::M(e.x)), p.py(tt::M(e.y)), r, colors::black, 1.0 + 2.0 * env.grip());
    return img;
}

/// Writes render_tabletop(env) as a PNG file (atomically; IoError naming the path).
inline void write_tabletop_png(const std::filesystem::path& path, const TabletopEnv& env,
                               const TabletopRenderOptions& opt = {}) {
    write_png(path, render_tabletop(env, opt));
}

}  // namespace mpirl::envs
