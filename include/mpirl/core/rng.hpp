// mpirl/core/rng.hpp
// The one source of randomness in mpirl: an explicit, seedable generator
// (xoshiro256**) whose whole state can be saved and restored. Every function
// that draws random numbers takes an Rng& so that one seed fixes a run.
#pragma once

#include <Eigen/Core>

#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <span>
#include <utility>

#include "mpirl/core/error.hpp"

namespace mpirl {

class Rng {
public:
    using result_type = std::uint64_t;

    /// The complete generator state: four words of xoshiro256** plus the
    /// cached second normal deviate of the polar method.
    struct State {
        std::array<std::uint64_t, 4> s{};
        double cached_normal = 0.0;
        bool has_cached_normal = false;
        bool operator==(const State&) const = default;
    };

    explicit Rng(std::uint64_t seed = 0) { this->seed(seed); }

    /// Re-seeds; the four state words are derived with splitmix64 so that
    /// nearby seeds give unrelated streams.
    void seed(std::uint64_t seed) {
        std::uint64_t x = seed;
        for (auto& w : state_.s) w = splitmix64(x);
        state_.has_cached_normal = false;
        state_.cached_normal = 0.0;
    }

    static constexpr result_type min() { return 0; }
    static constexpr result_type max() { return std::numeric_limits<result_type>::max(); }

    /// Next raw 64-bit word.
    result_type operator()() { return next(); }

    /// Uniform double in [0, 1) with 53 random bits.
    double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }

    /// Uniform double in [lo, hi).
    double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }

    /// Uniform integer in [0, n), unbiased (Lemire's method). n must be > 0.
    std::uint64_t below(std::uint64_t n) {
        if (n == 0) throw InvalidArgument("Rng::below: n must be positive");
        std::uint64_t x = next();
        __uint128_t m = static_cast<__uint128_t>(x) * n;
        auto low = static_cast<std::uint64_t>(m);
        if (low < n) {
            const std::uint64_t threshold = (0 - n) % n;
            while (low < threshold) {
                x = next();
                m = static_cast<__uint128_t>(x) * n;
                low = static_cast<std::uint64_t>(m);
            }
        }
        return static_cast<std::uint64_t>(m >> 64);
    }

    /// Uniform index in [0, n).
    Eigen::Index index(Eigen::Index n) {
        if (n <= 0) throw InvalidArgument("Rng::index: n must be positive");
        return static_cast<Eigen::Index>(below(static_cast<std::uint64_t>(n)));
    }

    /// Uniform integer in [lo, hi] inclusive.
    std::int64_t integer(std::int64_t lo, std::int64_t hi) {
        if (hi < lo) throw InvalidArgument("Rng::integer: hi < lo");
        return lo + static_cast<std::int64_t>(below(static_cast<std::uint64_t>(hi - lo) + 1));
    }

    bool bernoulli(double p) { return uniform() < p; }

    /// Standard normal deviate (Marsaglia's polar method; the second deviate
    /// of each pair is cached in the state).
    double normal() {
        if (state_.has_cached_normal) {
            state_.has_cached_normal = false;
            return state_.cached_normal;
        }
        double u, v, s;
        do {
            u = 2.0 * uniform() - 1.0;
            v = 2.0 * uniform() - 1.0;
            s = u * u + v * v;
        } while (s >= 1.0 || s == 0.0);
        const double f = std::sqrt(-2.0 * std::log(s) / s);
        state_.cached_normal = v * f;
        state_.has_cached_normal = true;
        return u * f;
    }

    double normal(double mean, double stddev) { return mean + stddev * normal(); }

    /// Fills an Eigen object with independent N(0, 1) deviates.
    template <class Derived>
    void fill_normal(Eigen::DenseBase<Derived>& m) {
        using S = typename Derived::Scalar;
        for (Eigen::Index j = 0; j < m.cols(); ++j)
            for (Eigen::Index i = 0; i < m.rows(); ++i) m(i, j) = static_cast<S>(normal());
    }
    template <class Derived>
    void fill_normal(Eigen::DenseBase<Derived>&& m) { fill_normal(m); }

    /// Fills an Eigen object with independent U(lo, hi) deviates.
    template <class Derived>
    void fill_uniform(Eigen::DenseBase<Derived>& m, double lo, double hi) {
        using S = typename Derived::Scalar;
        for (Eigen::Index j = 0; j < m.cols(); ++j)
            for (Eigen::Index i = 0; i < m.rows(); ++i) m(i, j) = static_cast<S>(uniform(lo, hi));
    }
    template <class Derived>
    void fill_uniform(Eigen::DenseBase<Derived>&& m, double lo, double hi) { fill_uniform(m, lo, hi); }

    /// Fisher-Yates shuffle (portable: unlike std::shuffle, the result does
    /// not depend on the standard library).
    template <class T>
    void shuffle(std::span<T> items) {
        for (std::size_t i = items.size(); i > 1; --i) {
            const std::size_t j = static_cast<std::size_t>(below(i));
            std::swap(items[i - 1], items[j]);
        }
    }

    /// A generator for an independent stream, derived from this one (which
    /// advances). Used to give each of N parallel environments its own Rng.
    Rng split() {
        Rng child(0);
        std::uint64_t x = next() ^ 0x9E3779B97F4A7C15ULL;
        for (auto& w : child.state_.s) w = splitmix64(x);
        return child;
    }

    const State& state() const { return state_; }
    void set_state(const State& s) {
        if (s.s[0] == 0 && s.s[1] == 0 && s.s[2] == 0 && s.s[3] == 0)
            throw InvalidArgument("Rng::set_state: the all-zero state is invalid for xoshiro256**");
        state_ = s;
    }

    bool operator==(const Rng& o) const { return state_ == o.state_; }

private:
    static std::uint64_t rotl(std::uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

    static std::uint64_t splitmix64(std::uint64_t& x) {
        std::uint64_t z = (x += 0x9E3779B97F4A7C15ULL);
        z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
        z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
        return z ^ (z >> 31);
    }

    std::uint64_t next() {
        auto& s = state_.s;
        const std::uint64_t result = rotl(s[1] * 5, 7) * 9;
        const std::uint64_t t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = rotl(s[3], 45);
        return result;
    }

    State state_;
};

}  // namespace mpirl
