// mpirl/envs/box2d/tabletop_factors.hpp
// Factors of variation of the Box2D tabletop suite, after FactorWorld (Xie et
// al. 2023): each factor is switched on and ranged by a plain struct, with
// separate train and eval value sets and a resampling schedule.
//
// Value sets. FactorWorld trains on a finite number of values of a factor
// (its seeds and asset sets) and evaluates on others. Here each split has its
// own range and, when `values` > 0, a fixed set of that many values drawn once
// from the split's range with a stream derived from FactorConfig::value_seed
// and the split; the train and eval sets are different streams, so they share
// no value. `values` = 0 draws a fresh value from the range at each resample.
#pragma once

#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"

namespace mpirl::envs {

/// Which value sets the environment draws factor values from.
enum class Split { Train, Eval };

/// When a factor draws a new value: at every reset, every k-th reset, or
/// once (at the first reset, then kept).
struct Resample {
    enum class Kind { EveryEpisode, EveryK, Fixed };
    Kind kind = Kind::EveryEpisode;
    int every = 1;  ///< k for EveryK (>= 1)

    static Resample every_episode() { return {}; }
    static Resample every_k(int k) { return {Kind::EveryK, k}; }
    static Resample fixed() { return {Kind::Fixed, 1}; }
};

/// A closed interval [lo, hi] (lo == hi: a constant).
struct Interval {
    double lo = 0.0;
    double hi = 0.0;
};

/// A continuous factor of N dimensions: off, or drawn from the split's box.
template <std::size_t N>
struct RangeFactor {
    bool enabled = false;
    std::array<Interval, N> train{};  ///< per dimension, for Split::Train
    std::array<Interval, N> eval{};   ///< per dimension, for Split::Eval
    std::size_t values = 0;           ///< size of each split's value set; 0 = continuous
    Resample resample{};
};

/// Shapes a distractor may take.
struct DistractorShapes {
    bool box = true;
    bool circle = true;
    bool polygon = true;  ///< a regular pentagon or hexagon
};

/// Distractor objects: free bodies that collide with everything and never
/// overlap the task's objects, its effector start or the path between them at
/// reset. One value of this factor is a layout seed, from which count, shapes,
/// sizes, positions and angles are drawn.
struct DistractorFactor {
    struct Ranges {
        int min_count = 1;
        int max_count = 3;
        double min_size = 0.02;  ///< m: circle radius, box half side, polygon circumradius
        double max_size = 0.04;  ///< m
        DistractorShapes shapes{};
    };
    bool enabled = false;
    Ranges train{};
    Ranges eval{};
    std::size_t values = 0;  ///< number of layout seeds per split; 0 = a fresh layout at each resample
    Resample resample{};
    int max_tries = 400;     ///< rejection-sampling attempts per distractor before InvalidArgument
};

/// Every factor of variation of the tabletop suite. Defaults: the object and
/// goal positions vary (Meta-World's own randomisation), all other factors
/// are off; FactorConfig::all() switches every factor on with its default
/// ranges. Lengths in metres, angles in radians, the last three are
/// multipliers of the nominal value.
struct FactorConfig {
    /// Offset (dx, dy) and rotation of the task's object assembly (free
    /// objects, or the whole articulated fixture) about its nominal pose.
    RangeFactor<3> object_pose = make3(true, {{{-0.08, 0.08}, {-0.05, 0.05}, {-0.25, 0.25}}});
    /// Offset (dx, dy) of the goal of tasks with a free goal (push, pick-place,
    /// plate-slide, plate-slide-back, sweep-into).
    RangeFactor<2> goal_position = make2(true, {{{-0.08, 0.08}, {-0.05, 0.05}}});
    /// Offset (dx, dy) of the whole table: objects, goals, effector start and
    /// effector bounds move with it.
    RangeFactor<2> table_position = make2(false, {{{-0.1, 0.1}, {-0.1, 0.1}}});
    /// Offset (dx, dy) of the effector's start position.
    RangeFactor<2> arm_start = make2(false, {{{-0.12, 0.12}, {-0.05, 0.05}}});
    DistractorFactor distractors{};
    /// Scale of the task objects' sizes (and lengths of articulated parts).
    RangeFactor<1> object_size = make1(false, {0.8, 1.25});
    /// Multiplier of the task objects' and distractors' mass (density).
    RangeFactor<1> mass = make1(false, {0.5, 2.0});
    /// Multiplier of table friction and joint friction.
    RangeFactor<1> friction = make1(false, {0.5, 2.0});
    /// Seed of the fixed value sets (independent of the reset Rng).
    std::uint64_t value_seed = 0x7AB1E70F5EEDULL;

    /// Every factor on, default ranges; three distractors at most.
    static FactorConfig all() {
        FactorConfig f;
        f.object_pose.enabled = f.goal_position.enabled = f.table_position.enabled = true;
        f.arm_start.enabled = f.distractors.enabled = true;
        f.object_size.enabled = f.mass.enabled = f.friction.enabled = true;
        return f;
    }
    /// FactorWorld's protocol: every factor on with all()'s ranges, and each
    /// factor (distractor layouts included) drawn from a fixed set of `n`
    /// values per split (`values = n`), so the train split sees n values of
    /// each factor and the eval split n others: the two sets come from
    /// different streams of value_seed and share no value. The ranges of the
    /// two splits stay equal, as in all(). InvalidArgument if n < 1.
    static FactorConfig all_with_value_sets(int n) {
        if (n < 1)
            throw InvalidArgument("FactorConfig::all_with_value_sets: n must be >= 1, got " + std::to_string(n));
        FactorConfig f = all();
        const auto k = static_cast<std::size_t>(n);
        f.object_pose.values = f.goal_position.values = f.table_position.values = f.arm_start.values = k;
        f.object_size.values = f.mass.values = f.friction.values = k;
        f.distractors.values = k;
        return f;
    }
    /// Every factor off: one fixed scene per task.
    static FactorConfig none() {
        FactorConfig f;
        f.object_pose.enabled = f.goal_position.enabled = false;
        return f;
    }

private:
    static RangeFactor<1> make1(bool on, Interval r) { return {on, {r}, {r}, 0, {}}; }
    static RangeFactor<2> make2(bool on, std::array<Interval, 2> r) { return {on, r, r, 0, {}}; }
    static RangeFactor<3> make3(bool on, std::array<Interval, 3> r) { return {on, r, r, 0, {}}; }
};

/// One drawn distractor (table frame: relative to the table centre).
struct DistractorSpec {
    enum class Shape { Box, Circle, Polygon };
    Shape shape = Shape::Box;
    double size = 0.03;   ///< m
    int sides = 6;        ///< polygons only
    double x = 0.0;       ///< m
    double y = 0.0;       ///< m
    double angle = 0.0;   ///< rad
};

/// The factor values of one episode (nominal values where a factor is off).
struct FactorValues {
    double object_dx = 0.0, object_dy = 0.0, object_dtheta = 0.0;
    double goal_dx = 0.0, goal_dy = 0.0;
    double table_dx = 0.0, table_dy = 0.0;
    double arm_dx = 0.0, arm_dy = 0.0;
    double size_scale = 1.0, mass_scale = 1.0, friction_scale = 1.0;
    bool distractors_on = false;
    std::uint64_t distractor_seed = 0;  ///< layout seed (when distractors_on)
};

namespace detail::tabletop {

inline void check_interval(const Interval& r, const std::string& what, double min_lo, double max_hi) {
    if (!std::isfinite(r.lo) || !std::isfinite(r.hi))
        throw InvalidArgument("FactorConfig: " + what + " must be finite, got [" + std::to_string(r.lo) + ", " +
                              std::to_string(r.hi) + "]");
    if (r.lo > r.hi)
        throw InvalidArgument("FactorConfig: " + what + " is empty: lo " + std::to_string(r.lo) + " > hi " +
                              std::to_string(r.hi));
    if (r.lo < min_lo || r.hi > max_hi)
        throw InvalidArgument("FactorConfig: " + what + " = [" + std::to_string(r.lo) + ", " + std::to_string(r.hi) +
                              "] must lie within [" + std::to_string(min_lo) + ", " + std::to_string(max_hi) + "]");
}

inline void check_resample(const Resample& r, const std::string& what) {
    if (r.kind == Resample::Kind::EveryK && r.every < 1)
        throw InvalidArgument("FactorConfig: " + what + ".resample.every must be >= 1, got " + std::to_string(r.every));
}

// A value set is drawn and held in memory at construction: bounded so a
// mistyped size is an InvalidArgument, not a bad_alloc.
inline constexpr std::size_t kMaxFactorValues = 1'000'000;

inline void check_values(std::size_t values, const std::string& what) {
    if (values > kMaxFactorValues)
        throw InvalidArgument("FactorConfig: " + what + ".values must be <= " + std::to_string(kMaxFactorValues) +
                              ", got " + std::to_string(values));
}

template <std::size_t N>
void check_factor(const RangeFactor<N>& f, const std::string& name, const std::array<Interval, N>& limits) {
    static const char* dims[] = {"[0]", "[1]", "[2]"};
    check_values(f.values, name);
    for (std::size_t d = 0; d < N; ++d) {
        check_interval(f.train[d], name + ".train" + dims[d], limits[d].lo, limits[d].hi);
        check_interval(f.eval[d], name + ".eval" + dims[d], limits[d].lo, limits[d].hi);
    }
    check_resample(f.resample, name);
}

inline void check_distractor_ranges(const DistractorFactor::Ranges& r, const std::string& what) {
    if (r.min_count < 0 || r.max_count < r.min_count || r.max_count > 8)
        throw InvalidArgument("FactorConfig: " + what + " count range [" + std::to_string(r.min_count) + ", " +
                              std::to_string(r.max_count) + "] must satisfy 0 <= min <= max <= 8");
    check_interval({r.min_size, r.max_size}, what + " size", 0.005, 0.1);
    if (!(r.shapes.box || r.shapes.circle || r.shapes.polygon))
        throw InvalidArgument("FactorConfig: " + what + ".shapes allows no shape");
}

/// Checks every range of the config; InvalidArgument naming the bad one.
inline void validate(const FactorConfig& f) {
    constexpr double big = 1.0;  // m: a factor moving things by more than the table is a mistake
    check_factor<3>(f.object_pose, "object_pose", {{{-big, big}, {-big, big}, {-1.6, 1.6}}});
    check_factor<2>(f.goal_position, "goal_position", {{{-big, big}, {-big, big}}});
    check_factor<2>(f.table_position, "table_position", {{{-big, big}, {-big, big}}});
    check_factor<2>(f.arm_start, "arm_start", {{{-big, big}, {-big, big}}});
    check_factor<1>(f.object_size, "object_size", {{{0.5, 1.5}}});
    check_factor<1>(f.mass, "mass", {{{0.05, 20.0}}});
    check_factor<1>(f.friction, "friction", {{{0.0, 20.0}}});
    check_distractor_ranges(f.distractors.train, "distractors.train");
    check_distractor_ranges(f.distractors.eval, "distractors.eval");
    check_resample(f.distractors.resample, "distractors");
    check_values(f.distractors.values, "distractors");
    if (f.distractors.max_tries < 1)
        throw InvalidArgument("FactorConfig: distractors.max_tries must be >= 1");
}

/// A deterministic stream for one factor's value set of one split.
inline Rng value_stream(std::uint64_t seed, int factor, Split split) {
    Rng r(seed ^ (0x9E3779B97F4A7C15ULL * static_cast<std::uint64_t>(2 * factor + (split == Split::Eval ? 2 : 1))));
    return r;
}

/// Resampling state and value sets of one factor.
template <std::size_t N>
struct FactorSampler {
    std::vector<std::array<double, N>> set;  // value set of the active split (empty: continuous)
    std::array<double, N> current{};
    long long draws = 0;  // resets seen since construction

    void init(const RangeFactor<N>& f, int id, Split split, std::uint64_t seed) {
        set.clear();
        draws = 0;
        const auto& box = split == Split::Train ? f.train : f.eval;
        if (f.values > 0) {
            Rng r = value_stream(seed, id, split);
            set.resize(f.values);
            for (auto& v : set)
                for (std::size_t d = 0; d < N; ++d) v[d] = r.uniform(box[d].lo, box[d].hi);
        }
        for (std::size_t d = 0; d < N; ++d) current[d] = 0.5 * (box[d].lo + box[d].hi);
    }

    static bool due(const Resample& r, long long draws) {
        switch (r.kind) {
            case Resample::Kind::EveryEpisode: return true;
            case Resample::Kind::EveryK: return draws % r.every == 0;
            case Resample::Kind::Fixed: return draws == 0;
        }
        return true;
    }

    /// Draws at a reset (if due) and returns the episode's value.
    const std::array<double, N>& next(const RangeFactor<N>& f, Split split, Rng& rng) {
        if (due(f.resample, draws)) {
            if (!set.empty()) {
                current = set[static_cast<std::size_t>(rng.index(static_cast<Eigen::Index>(set.size())))];
            } else {
                const auto& box = split == Split::Train ? f.train : f.eval;
                for (std::size_t d = 0; d < N; ++d)
                    current[d] = box[d].lo == box[d].hi ? box[d].lo : rng.uniform(box[d].lo, box[d].hi);
            }
        }
        ++draws;
        return current;
    }

    /// The resampling state (the value sets follow from the configuration).
    void save(ArchiveWriter& w, const std::string& b) const {
        w.write_span(b + ".current", current.data(), N);
        w.write_i64(b + ".draws", draws);
    }
    void load(ArchiveReader& r, const std::string& b) {
        std::array<double, N> c{};
        r.read_span(b + ".current", c.data(), N);
        for (double v : c)
            if (!std::isfinite(v)) r.fail(b + ".current", "holds a non-finite value");
        const auto d = r.read_i64(b + ".draws");
        if (d < 0) r.fail(b + ".draws", "is negative");
        current = c;
        draws = d;
    }
};

/// Draws FactorValues at each reset, in a fixed order so one Rng seed gives
/// one sequence of episodes.
class FactorSampling {
public:
    FactorSampling() = default;
    FactorSampling(const FactorConfig& cfg, Split split) : cfg_(cfg), split_(split) {
        validate(cfg_);
        object_.init(cfg_.object_pose, 0, split, cfg_.value_seed);
        goal_.init(cfg_.goal_position, 1, split, cfg_.value_seed);
        table_.init(cfg_.table_position, 2, split, cfg_.value_seed);
        arm_.init(cfg_.arm_start, 3, split, cfg_.value_seed);
        size_.init(cfg_.object_size, 4, split, cfg_.value_seed);
        mass_.init(cfg_.mass, 5, split, cfg_.value_seed);
        friction_.init(cfg_.friction, 6, split, cfg_.value_seed);
        layouts_.clear();
        layout_draws_ = 0;
        if (cfg_.distractors.values > 0) {
            Rng r = value_stream(cfg_.value_seed, 7, split);
            layouts_.resize(cfg_.distractors.values);
            for (auto& s : layouts_) s = r();
        }
    }

    FactorValues next(Rng& rng) {
        FactorValues v;
        if (cfg_.object_pose.enabled) {
            const auto& o = object_.next(cfg_.object_pose, split_, rng);
            v.object_dx = o[0];
            v.object_dy = o[1];
            v.object_dtheta = o[2];
        }
        if (cfg_.goal_position.enabled) {
            const auto& g = goal_.next(cfg_.goal_position, split_, rng);
            v.goal_dx = g[0];
            v.goal_dy = g[1];
        }
        if (cfg_.table_position.enabled) {
            const auto& t = table_.next(cfg_.table_position, split_, rng);
            v.table_dx = t[0];
            v.table_dy = t[1];
        }
        if (cfg_.arm_start.enabled) {
            const auto& a = arm_.next(cfg_.arm_start, split_, rng);
            v.arm_dx = a[0];
            v.arm_dy = a[1];
        }
        if (cfg_.object_size.enabled) v.size_scale = size_.next(cfg_.object_size, split_, rng)[0];
        if (cfg_.mass.enabled) v.mass_scale = mass_.next(cfg_.mass, split_, rng)[0];
        if (cfg_.friction.enabled) v.friction_scale = friction_.next(cfg_.friction, split_, rng)[0];
        if (cfg_.distractors.enabled) {
            if (FactorSampler<1>::due(cfg_.distractors.resample, layout_draws_)) {
                layout_seed_ = layouts_.empty()
                                   ? rng()
                                   : layouts_[static_cast<std::size_t>(rng.index(static_cast<Eigen::Index>(layouts_.size())))];
            }
            ++layout_draws_;
            v.distractors_on = true;
            v.distractor_seed = layout_seed_;
        }
        return v;
    }

    const FactorConfig& config() const { return cfg_; }
    Split split() const { return split_; }

    /// The resampling state of every factor under `prefix` (the configuration
    /// and value sets are not saved: load into a sampling built from the same
    /// FactorConfig and split). load changes nothing when it throws.
    void save(ArchiveWriter& w, std::string_view prefix) const {
        const std::string b(prefix);
        object_.save(w, b + ".object");
        goal_.save(w, b + ".goal");
        table_.save(w, b + ".table");
        arm_.save(w, b + ".arm");
        size_.save(w, b + ".size");
        mass_.save(w, b + ".mass");
        friction_.save(w, b + ".friction");
        w.write_u64(b + ".layout_seed", layout_seed_);
        w.write_i64(b + ".layout_draws", layout_draws_);
    }
    void load(ArchiveReader& r, std::string_view prefix) {
        const std::string b(prefix);
        FactorSampling next = *this;
        next.object_.load(r, b + ".object");
        next.goal_.load(r, b + ".goal");
        next.table_.load(r, b + ".table");
        next.arm_.load(r, b + ".arm");
        next.size_.load(r, b + ".size");
        next.mass_.load(r, b + ".mass");
        next.friction_.load(r, b + ".friction");
        next.layout_seed_ = r.read_u64(b + ".layout_seed");
        next.layout_draws_ = r.read_i64(b + ".layout_draws");
        if (next.layout_draws_ < 0) r.fail(b + ".layout_draws", "is negative");
        *this = std::move(next);
    }
    const DistractorFactor::Ranges& distractor_ranges() const {
        return split_ == Split::Train ? cfg_.distractors.train : cfg_.distractors.eval;
    }

private:
    FactorConfig cfg_{};
    Split split_ = Split::Train;
    FactorSampler<3> object_;
    FactorSampler<2> goal_, table_, arm_;
    FactorSampler<1> size_, mass_, friction_;
    std::vector<std::uint64_t> layouts_;
    std::uint64_t layout_seed_ = 0;
    long long layout_draws_ = 0;
};

}  // namespace detail::tabletop
}  // namespace mpirl::envs
