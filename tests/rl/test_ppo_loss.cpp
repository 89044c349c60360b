// The PPO loss pieces against hand-computed values.
#include <catch2/catch.hpp>

#include <mpirl/rl/ppo_loss.hpp>

#include <cmath>

using namespace mpirl;

TEST_CASE("PPO surrogate: hand-computed loss, gradient, KL and clip fraction", "[rl][ppo]") {
    // clip 0.2; four samples:
    //   r = 1.1, A =  2: inside the clip range      term -2.2, d/dlogp = -A r / 4 = -0.55
    //   r = 1.5, A =  1: clipped branch is larger   term -1.2, gradient 0
    //   r = 0.5, A = -1: clipped branch is larger   term  0.8, gradient 0
    //   r = 0.5, A =  1: unclipped is larger        term -0.5, d/dlogp = -0.5 / 4 = -0.125
    // (the pessimistic bound keeps the gradient where the ratio moved the wrong way)
    VectorD old_lp(4), adv(4);
    old_lp << -1.0, -2.0, 0.5, 0.0;
    adv << 2, 1, -1, 1;
    RowVector<double> new_lp(4);
    new_lp << -1.0 + std::log(1.1), -2.0 + std::log(1.5), 0.5 + std::log(0.5), std::log(0.5);
    const auto s = rl::ppo_surrogate<double>(new_lp, old_lp, adv, 0.2);
    REQUIRE(s.loss == Approx((-2.2 - 1.2 + 0.8 - 0.5) / 4));
    REQUIRE(s.coeff(0) == Approx(-0.55));
    REQUIRE(s.coeff(1) == 0.0);
    REQUIRE(s.coeff(2) == 0.0);
    REQUIRE(s.coeff(3) == Approx(-0.125));
    REQUIRE(s.clip_fraction == Approx(0.75));
    const double kl = ((0.1 - std::log(1.1)) + (0.5 - std::log(1.5)) + 2 * (-0.5 - std::log(0.5))) / 4;
    REQUIRE(s.approx_kl == Approx(kl));

    // At r = 1 everywhere the surrogate is -mean(A) and KL is 0.
    const auto at_one = rl::ppo_surrogate<double>(old_lp.transpose(), old_lp, adv, 0.2);
    REQUIRE(at_one.loss == Approx(-0.75));
    REQUIRE(at_one.approx_kl == Approx(0.0).margin(1e-15));
    REQUIRE(at_one.clip_fraction == 0.0);
    REQUIRE_THROWS_AS(rl::ppo_surrogate<double>(RowVector<double>::Zero(3), old_lp, adv, 0.2), ShapeError);
}

TEST_CASE("PPO value loss: hand-computed, with and without value clipping", "[rl][ppo]") {
    // V = 1, 2, 1.6; V_old = 1.5 each; R = 0, 3, 3; vf_coef 0.5.
    MatrixD v(1, 3);
    v << 1.0, 2.0, 1.6;
    VectorD old_v = VectorD::Constant(3, 1.5), ret(3);
    ret << 0.0, 3.0, 3.0;
    // Unclipped: errors 1, -1, -1.4 -> loss (1 + 1 + 1.96) / 3; d = 0.5 * 2 e / 3.
    const auto plain = rl::ppo_value_loss<double>(v, old_v, ret, 0.0, 0.5);
    REQUIRE(plain.loss == Approx(3.96 / 3));
    REQUIRE(plain.d_value(0, 0) == Approx(1.0 / 3));
    REQUIRE(plain.d_value(0, 2) == Approx(-1.4 / 3));
    // Clip 0.2: Vc = 1.3, 1.7, 1.6. Squared errors of Vc: 1.69, 1.69, 1.96. The
    // first two take the clipped branch, which is flat (clip active): gradient 0.
    const auto clipped = rl::ppo_value_loss<double>(v, old_v, ret, 0.2, 0.5);
    REQUIRE(clipped.loss == Approx((1.69 + 1.69 + 1.96) / 3));
    REQUIRE(clipped.d_value(0, 0) == 0.0);
    REQUIRE(clipped.d_value(0, 1) == 0.0);
    REQUIRE(clipped.d_value(0, 2) == Approx(-1.4 / 3));
}

TEST_CASE("Advantage normalisation and explained variance", "[rl][ppo]") {
    VectorF a(3);
    a << 1, 2, 3;  // mean 2, unbiased std 1
    rl::normalize_advantages(a);
    REQUIRE(a(0) == Approx(-1.0).epsilon(1e-6));
    REQUIRE(a(1) == Approx(0.0).margin(1e-7));
    REQUIRE(a(2) == Approx(1.0).epsilon(1e-6));
    VectorF one = VectorF::Constant(1, 5.f);
    rl::normalize_advantages(one);
    REQUIRE(one(0) == 5.f);

    VectorD r(4), v(4);
    r << 1, 2, 3, 4;
    REQUIRE(rl::explained_variance<double>(r, r) == Approx(1.0));
    REQUIRE(rl::explained_variance<double>(VectorD::Constant(4, 7.0), r) == Approx(0.0).margin(1e-12));
    v << 4, 3, 2, 1;  // anti-correlated: Var(r - v) = 5, Var(r) = 1.25
    REQUIRE(rl::explained_variance<double>(v, r) == Approx(1.0 - 5.0 / 1.25));
    REQUIRE(std::isnan(rl::explained_variance<double>(v, VectorD::Ones(4))));
}
