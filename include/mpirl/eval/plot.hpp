// mpirl/eval/plot.hpp
// Self-contained SVG figures for results: line plots with std bands (the
// paper's success curves, Figure 4) and grouped bar charts (Figures 5, 6a).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/file.hpp"

namespace mpirl::eval {

struct PlotSeries {
    std::string name;
    std::vector<double> x, y;
    std::vector<double> band;  // optional: +- band around y (e.g. std over seeds), same length as y
    bool dashed = false;       // e.g. a converged baseline drawn as a flat line
    std::string color;         // empty: taken from the palette
};

struct LinePlot {
    std::string title, x_label, y_label;
    std::vector<PlotSeries> series;
    double y_min = std::numeric_limits<double>::quiet_NaN();  // NaN: from the data
    double y_max = std::numeric_limits<double>::quiet_NaN();
    int width = 640, height = 420;
};

struct BarGroup {
    std::string label;          // e.g. a method or a setting
    std::vector<double> values; // one per bar series
    std::vector<double> errors; // optional +- error bars
};

struct BarChart {
    std::string title, y_label;
    std::vector<std::string> series_names;  // legend, one per value in each group
    std::vector<BarGroup> groups;
    double y_min = 0.0;
    double y_max = std::numeric_limits<double>::quiet_NaN();
    int width = 640, height = 420;
};

namespace detail {

inline const char* palette(std::size_t i) {
    static const char* colors[] = {"#1f5fbf", "#d9541e", "#2e9e44", "#8e44ad", "#c0392b",
                                   "#16a2a8", "#7f7f7f", "#b8860b", "#e377c2", "#17becf"};
    return colors[i % (sizeof colors / sizeof colors[0])];
}

inline std::string xml_escape(const std::string& s) {
    std::string o;
    for (char c : s) {
        switch (c) {
            case '<': o += "&lt;"; break;
            case '>': o += "&gt;"; break;
            case '&': o += "&amp;"; break;
            case '"': o += "&quot;"; break;
            default: o += c;
        }
    }
    return o;
}

/// About `target` round tick values covering [lo, hi].
inline std::vector<double> nice_ticks(double lo, double hi, int target = 5) {
    if (!(hi > lo)) hi = lo + 1.0;
    const double raw = (hi - lo) / target;
    const double mag = std::pow(10.0, std::floor(std::log10(raw)));
    double step = mag;
    for (double m : {1.0, 2.0, 2.5, 5.0, 10.0})
        if (raw <= m * mag) { step = m * mag; break; }
    std::vector<double> t;
    for (double v = std::ceil(lo / step) * step; v <= hi + 1e-9 * step; v += step) t.push_back(std::abs(v) < 1e-12 * step ? 0.0 : v);
    return t;
}

inline std::string tick_label(double v) {
    char buf[32];
    const double a = std::abs(v);
    if (a >= 1e6) std::snprintf(buf, sizeof buf, "%gM", v / 1e6);
    else if (a >= 1e4) std::snprintf(buf, sizeof buf, "%gk", v / 1e3);
    else std::snprintf(buf, sizeof buf, "%g", v);
    return buf;
}

inline void write_text_file(const std::filesystem::path& path, const std::string& text) {
    write_file_atomic(path, text);
}

struct Frame {
    double left = 64, right = 16, top = 36, bottom = 48;
    double w, h, x0, x1, y0, y1;
    double px(double x) const { return left + (x - x0) / (x1 - x0) * w; }
    double py(double y) const { return top + h - (y - y0) / (y1 - y0) * h; }
};

inline void axes(std::ostringstream& s, const Frame& f, const std::vector<double>& xt, const std::vector<double>& yt,
                 const std::string& title, const std::string& xl, const std::string& yl, int width, int height,
                 bool x_ticks) {
    s << "<rect x='" << f.left << "' y='" << f.top << "' width='" << f.w << "' height='" << f.h
      << "' fill='none' stroke='#444'/>\n";
    for (double v : yt) {
        const double y = f.py(v);
        s << "<line x1='" << f.left << "' y1='" << y << "' x2='" << f.left + f.w << "' y2='" << y
          << "' stroke='#e4e4e4'/>\n<text x='" << f.left - 6 << "' y='" << y + 4
          << "' text-anchor='end' font-size='11'>" << tick_label(v) << "</text>\n";
    }
    if (x_ticks)
        for (double v : xt) {
            const double x = f.px(v);
            s << "<line x1='" << x << "' y1='" << f.top + f.h << "' x2='" << x << "' y2='" << f.top + f.h + 4
              << "' stroke='#444'/>\n<text x='" << x << "' y='" << f.top + f.h + 17
              << "' text-anchor='middle' font-size='11'>" << tick_label(v) << "</text>\n";
        }
    s << "<text x='" << width / 2.0 << "' y='22' text-anchor='middle' font-size='15' font-weight='bold'>"
      << xml_escape(title) << "</text>\n";
    s << "<text x='" << f.left + f.w / 2 << "' y='" << height - 10 << "' text-anchor='middle' font-size='12'>"
      << xml_escape(xl) << "</text>\n";
    s << "<text transform='translate(16," << f.top + f.h / 2 << ") rotate(-90)' text-anchor='middle' font-size='12'>"
      << xml_escape(yl) << "</text>\n";
}

}  // namespace detail

/// The SVG text of a line plot.
inline std::string to_svg(const LinePlot& p) {
    double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
    for (const auto& s : p.series) {
        if (s.x.size() != s.y.size())
            throw ShapeError("LinePlot: series '" + s.name + "' has " + std::to_string(s.x.size()) + " x and " +
                             std::to_string(s.y.size()) + " y values");
        if (!s.band.empty() && s.band.size() != s.y.size())
            throw ShapeError("LinePlot: series '" + s.name + "' band length differs from its y values");
        for (std::size_t i = 0; i < s.x.size(); ++i) {
            if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i]))
                throw NumericError("LinePlot: series '" + s.name + "' holds a non-finite value");
            const double b = s.band.empty() ? 0.0 : s.band[i];
            x0 = std::min(x0, s.x[i]);
            x1 = std::max(x1, s.x[i]);
            y0 = std::min(y0, s.y[i] - b);
            y1 = std::max(y1, s.y[i] + b);
        }
    }
    if (!std::isfinite(x0)) { x0 = 0; x1 = 1; y0 = 0; y1 = 1; }
    if (x1 <= x0) x1 = x0 + 1;
    if (!std::isnan(p.y_min)) y0 = p.y_min;
    if (!std::isnan(p.y_max)) y1 = p.y_max;
    if (y1 <= y0) y1 = y0 + 1;
    detail::Frame f;
    f.right = 150;  // legend
    f.w = p.width - f.left - f.right;
    f.h = p.height - f.top - f.bottom;
    f.x0 = x0; f.x1 = x1; f.y0 = y0; f.y1 = y1;
    std::ostringstream s;
    s << "<svg xmlns='http://www.w3.org/2000/svg' width='" << p.width << "' height='" << p.height
      << "' viewBox='0 0 " << p.width << " " << p.height << "' font-family='sans-serif'>\n"
      << "<rect width='100%' height='100%' fill='white'/>\n";
    detail::axes(s, f, detail::nice_ticks(x0, x1), detail::nice_ticks(y0, y1), p.title, p.x_label, p.y_label, p.width,
                 p.height, true);
    for (std::size_t k = 0; k < p.series.size(); ++k) {
        const auto& se = p.series[k];
        const std::string color = se.color.empty() ? detail::palette(k) : se.color;
        if (!se.band.empty() && !se.x.empty()) {
            s << "<polygon fill='" << color << "' fill-opacity='0.18' stroke='none' points='";
            for (std::size_t i = 0; i < se.x.size(); ++i)
                s << f.px(se.x[i]) << "," << f.py(std::clamp(se.y[i] + se.band[i], y0, y1)) << " ";
            for (std::size_t i = se.x.size(); i-- > 0;)
                s << f.px(se.x[i]) << "," << f.py(std::clamp(se.y[i] - se.band[i], y0, y1)) << " ";
            s << "'/>\n";
        }
        s << "<polyline fill='none' stroke='" << color << "' stroke-width='2'" << (se.dashed ? " stroke-dasharray='6,4'" : "")
          << " points='";
        for (std::size_t i = 0; i < se.x.size(); ++i) s << f.px(se.x[i]) << "," << f.py(std::clamp(se.y[i], y0, y1)) << " ";
        s << "'/>\n";
        const double ly = f.top + 14 + 18.0 * static_cast<double>(k);
        const double lx = f.left + f.w + 12;
        s << "<line x1='" << lx << "' y1='" << ly << "' x2='" << lx + 22 << "' y2='" << ly << "' stroke='" << color
          << "' stroke-width='2'" << (se.dashed ? " stroke-dasharray='6,4'" : "") << "/>\n<text x='" << lx + 28
          << "' y='" << ly + 4 << "' font-size='12'>" << detail::xml_escape(se.name) << "</text>\n";
    }
    s << "</svg>\n";
    return s.str();
}

/// The SVG text of a grouped bar chart.
inline std::string to_svg(const BarChart& c) {
    const std::size_t nb = c.series_names.empty() ? 1 : c.series_names.size();
    double y1 = c.y_max;
    double data_max = c.y_min;
    for (const auto& g : c.groups) {
        if (g.values.size() != nb)
            throw ShapeError("BarChart: group '" + g.label + "' has " + std::to_string(g.values.size()) +
                             " values for " + std::to_string(nb) + " series");
        if (!g.errors.empty() && g.errors.size() != g.values.size())
            throw ShapeError("BarChart: group '" + g.label + "' error count differs from its values");
        for (std::size_t i = 0; i < g.values.size(); ++i) {
            if (!std::isfinite(g.values[i])) throw NumericError("BarChart: group '" + g.label + "' holds a non-finite value");
            data_max = std::max(data_max, g.values[i] + (g.errors.empty() ? 0.0 : g.errors[i]));
        }
    }
    if (std::isnan(y1)) y1 = data_max > c.y_min ? data_max * 1.05 : c.y_min + 1.0;
    detail::Frame f;
    f.right = c.series_names.size() > 1 ? 150 : 16;
    f.w = c.width - f.left - f.right;
    f.h = c.height - f.top - f.bottom;
    f.x0 = 0; f.x1 = 1; f.y0 = c.y_min; f.y1 = y1;
    std::ostringstream s;
    s << "<svg xmlns='http://www.w3.org/2000/svg' width='" << c.width << "' height='" << c.height
      << "' viewBox='0 0 " << c.width << " " << c.height << "' font-family='sans-serif'>\n"
      << "<rect width='100%' height='100%' fill='white'/>\n";
    detail::axes(s, f, {}, detail::nice_ticks(c.y_min, y1), c.title, "", c.y_label, c.width, c.height, false);
    const double gw = f.w / std::max<std::size_t>(1, c.groups.size());
    const double bw = gw * 0.8 / static_cast<double>(nb);
    for (std::size_t gi = 0; gi < c.groups.size(); ++gi) {
        const auto& g = c.groups[gi];
        const double gx = f.left + gw * static_cast<double>(gi) + gw * 0.1;
        for (std::size_t b = 0; b < nb; ++b) {
            const double v = std::clamp(g.values[b], c.y_min, y1);
            const double x = gx + bw * static_cast<double>(b);
            s << "<rect x='" << x << "' y='" << f.py(v) << "' width='" << bw * 0.92 << "' height='" << f.py(c.y_min) - f.py(v)
              << "' fill='" << detail::palette(b) << "'/>\n";
            if (!g.errors.empty()) {
                const double cx = x + bw * 0.46;
                s << "<line x1='" << cx << "' y1='" << f.py(std::clamp(g.values[b] - g.errors[b], c.y_min, y1)) << "' x2='" << cx
                  << "' y2='" << f.py(std::clamp(g.values[b] + g.errors[b], c.y_min, y1)) << "' stroke='#222'/>\n";
            }
        }
        s << "<text x='" << gx + gw * 0.4 << "' y='" << f.top + f.h + 17 << "' text-anchor='middle' font-size='11'>"
          << detail::xml_escape(g.label) << "</text>\n";
    }
    if (c.series_names.size() > 1)
        for (std::size_t b = 0; b < nb; ++b) {
            const double ly = f.top + 14 + 18.0 * static_cast<double>(b);
            const double lx = f.left + f.w + 12;
            s << "<rect x='" << lx << "' y='" << ly - 8 << "' width='14' height='12' fill='" << detail::palette(b)
              << "'/>\n<text x='" << lx + 20 << "' y='" << ly + 3 << "' font-size='12'>"
              << detail::xml_escape(c.series_names[b]) << "</text>\n";
        }
    s << "</svg>\n";
    return s.str();
}

/// Writes a figure as SVG (atomically).
template <class Figure>
void write_svg(const std::filesystem::path& path, const Figure& figure) {
    detail::write_text_file(path, to_svg(figure));
}

}  // namespace mpirl::eval
