// Rng: determinism, saved state, ranges and moments.
#include <catch2/catch.hpp>

#include <mpirl/core/rng.hpp>

#include <cmath>
#include <vector>

using mpirl::Rng;

TEST_CASE("Rng: same seed gives the same stream, different seeds differ", "[core][rng]") {
    Rng a(42), b(42), c(43);
    bool differs = false;
    for (int i = 0; i < 1000; ++i) {
        const auto x = a();
        REQUIRE(x == b());
        differs = differs || (x != c());
    }
    REQUIRE(differs);
}

TEST_CASE("Rng: restoring a saved state resumes the stream exactly", "[core][rng]") {
    Rng a(7);
    a.normal();  // leaves a cached deviate in the state
    const Rng::State saved = a.state();
    std::vector<double> first;
    for (int i = 0; i < 101; ++i) first.push_back(a.normal() + a.uniform());
    Rng b(999);
    b.set_state(saved);
    for (int i = 0; i < 101; ++i) REQUIRE(b.normal() + b.uniform() == first[static_cast<std::size_t>(i)]);
    Rng::State zero;
    REQUIRE_THROWS_AS(b.set_state(zero), mpirl::InvalidArgument);
}

TEST_CASE("Rng: uniform, below and normal have the right ranges and moments", "[core][rng]") {
    Rng rng(1);
    const int n = 200000;
    double sum = 0, sq = 0, usum = 0;
    std::vector<int> counts(7, 0);
    for (int i = 0; i < n; ++i) {
        const double z = rng.normal();
        sum += z;
        sq += z * z;
        const double u = rng.uniform();
        REQUIRE(u >= 0.0);
        REQUIRE(u < 1.0);
        usum += u;
        const auto k = rng.below(7);
        REQUIRE(k < 7);
        ++counts[k];
    }
    CHECK(std::abs(sum / n) < 0.01);
    CHECK(std::abs(sq / n - 1.0) < 0.01);
    CHECK(std::abs(usum / n - 0.5) < 0.005);
    for (int c : counts) CHECK(std::abs(c / double(n) - 1.0 / 7) < 0.005);
    REQUIRE_THROWS_AS(rng.below(0), mpirl::InvalidArgument);
    REQUIRE_THROWS_AS(rng.integer(3, 2), mpirl::InvalidArgument);
}

TEST_CASE("Rng: split streams are independent of each other and reproducible", "[core][rng]") {
    Rng a(5), b(5);
    Rng a1 = a.split(), a2 = a.split();
    Rng b1 = b.split();
    REQUIRE(a1() == b1());
    REQUIRE(a1() != a2());
}

TEST_CASE("Rng: shuffle is a permutation and deterministic", "[core][rng]") {
    std::vector<int> v(50), w(50);
    for (int i = 0; i < 50; ++i) v[static_cast<std::size_t>(i)] = w[static_cast<std::size_t>(i)] = i;
    Rng a(3), b(3);
    a.shuffle(std::span<int>(v));
    b.shuffle(std::span<int>(w));
    REQUIRE(v == w);
    std::vector<int> sorted = v;
    std::sort(sorted.begin(), sorted.end());
    for (int i = 0; i < 50; ++i) REQUIRE(sorted[static_cast<std::size_t>(i)] == i);
    REQUIRE(v != sorted);
}
