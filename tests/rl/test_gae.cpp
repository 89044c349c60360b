// GAE(lambda) against a hand-computed example with a termination and a
// truncation, and against Monte Carlo returns at lambda = 1.
#include <catch2/catch.hpp>

#include <mpirl/core/rng.hpp>
#include <mpirl/rl/gae.hpp>

#include <cmath>
#include <limits>

using namespace mpirl;

TEST_CASE("GAE: hand-computed example with one termination and one truncation", "[rl][gae]") {
    // Two environments, three steps, stored step-major (entry t*2 + e).
    // gamma = 0.9, lambda = 0.8, so gamma*lambda = 0.72.
    // env 0: r = 1, 2, 3; V = 0.5, 1.0, 1.5; terminated at t = 1; V(s_T) = 2.
    //   t=2: delta = 3 + 0.9*2 - 1.5 = 3.3                 A = 3.3
    //   t=1: terminal, delta = 2 - 1 = 1                    A = 1 (sum cut)
    //   t=0: delta = 1 + 0.9*1.0 - 0.5 = 1.4                A = 1.4 + 0.72*1 = 2.12
    // env 1: r = 0, -1, 0.5; V = 0.2, 0.4, 0.6; truncated at t = 0 with
    // V(final obs) = 3; V(s_T) = 1.
    //   t=2: delta = 0.5 + 0.9*1 - 0.6 = 0.8                A = 0.8
    //   t=1: delta = -1 + 0.9*0.6 - 0.4 = -0.86             A = -0.86 + 0.72*0.8 = -0.284
    //   t=0: truncated, bootstrap: delta = 0 + 0.9*3 - 0.2  A = 2.5 (sum cut)
    VectorD rewards(6), values(6), boot(6), last(2);
    rewards << 1, 0, 2, -1, 3, 0.5;
    values << 0.5, 0.2, 1.0, 0.4, 1.5, 0.6;
    boot << 0, 3.0, 0, 0, 0, 0;
    last << 2.0, 1.0;
    const std::vector<std::uint8_t> term = {0, 0, 1, 0, 0, 0};
    const std::vector<std::uint8_t> trunc = {0, 1, 0, 0, 0, 0};
    const auto g = rl::compute_gae<double>(rewards, values, boot, last, term, trunc, 2, 0.9, 0.8);
    const double expected[6] = {2.12, 2.5, 1.0, -0.284, 3.3, 0.8};
    for (int i = 0; i < 6; ++i) {
        REQUIRE(g.advantages(i) == Approx(expected[i]).margin(1e-12));
        REQUIRE(g.returns(i) == Approx(expected[i] + values(i)).margin(1e-12));
    }

    // Treating the truncation as a termination (the classic bug) would give
    // A = -0.2 there: the bootstrap is what makes the difference.
    const std::vector<std::uint8_t> term_bug = {0, 1, 1, 0, 0, 0};
    const auto bug = rl::compute_gae<double>(rewards, values, boot, last, term_bug, trunc, 2, 0.9, 0.8);
    REQUIRE(bug.advantages(1) == Approx(-0.2));
}

TEST_CASE("GAE: lambda = 1 gives Monte Carlo returns bootstrapped at the end", "[rl][gae]") {
    const Index T = 7;
    Rng rng(4);
    VectorF r(T), v(T), boot = VectorF::Zero(T), last(1);
    rng.fill_normal(r);
    rng.fill_normal(v);
    last << 0.7f;
    const std::vector<std::uint8_t> none(T, 0);
    const double gamma = 0.95;
    const auto g = rl::compute_gae<float>(r, v, boot, last, none, none, 1, gamma, 1.0);
    for (Index t = 0; t < T; ++t) {
        double ret = std::pow(gamma, static_cast<double>(T - t)) * 0.7;
        for (Index k = t; k < T; ++k) ret += std::pow(gamma, static_cast<double>(k - t)) * r(k);
        REQUIRE(g.returns(t) == Approx(ret).epsilon(1e-5));
    }
    // lambda = 0: one-step TD errors.
    const auto td = rl::compute_gae<float>(r, v, boot, last, none, none, 1, gamma, 0.0);
    REQUIRE(td.advantages(2) == Approx(r(2) + gamma * v(3) - v(2)).epsilon(1e-5));
}

TEST_CASE("GAE: inconsistent inputs are rejected", "[rl][gae]") {
    VectorF r = VectorF::Zero(6), v = VectorF::Zero(6), last = VectorF::Zero(2);
    const std::vector<std::uint8_t> f(6, 0);
    REQUIRE_THROWS_AS(rl::compute_gae<float>(r, v, v, last, f, f, 4, 0.9, 0.9), ShapeError);
    REQUIRE_THROWS_AS(rl::compute_gae<float>(r, VectorF::Zero(5), v, last, f, f, 2, 0.9, 0.9), ShapeError);
    REQUIRE_THROWS_AS(rl::compute_gae<float>(r, v, v, last, f, f, 2, 1.5, 0.9), InvalidArgument);
    r(3) = std::numeric_limits<float>::quiet_NaN();
    REQUIRE_THROWS_AS(rl::compute_gae<float>(r, v, v, last, f, f, 2, 0.9, 0.9), NumericError);
}
