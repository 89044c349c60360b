// Losses: values against closed forms, gradients by finite differences,
// stability at extreme logits, errors.
#include <catch2/catch.hpp>

#include <mpirl/core/rng.hpp>
#include <mpirl/nn/loss.hpp>

#include "gradcheck.hpp"

#include <limits>

using namespace mpirl;

TEST_CASE("bce_with_logits: values match -y log s(z) - (1-y) log(1 - s(z))", "[nn][loss]") {
    MatrixD z(1, 4), y(1, 4);
    z << 0.0, 2.0, -1.5, 0.3;
    y << 1.0, 0.0, 1.0, 0.25;
    double expected = 0.0;
    for (Index j = 0; j < 4; ++j) {
        const double s = 1.0 / (1.0 + std::exp(-z(j)));
        expected += -y(j) * std::log(s) - (1 - y(j)) * std::log(1 - s);
    }
    const auto r = nn::bce_with_logits(z, y);
    REQUIRE(r.loss == Approx(expected / 4).epsilon(1e-14));
    REQUIRE(nn::bce_with_logits(z, y, nn::Reduction::Sum).loss == Approx(expected).epsilon(1e-14));
    REQUIRE(r.grad.rows() == 1);
    REQUIRE(r.grad(0) == Approx((0.5 - 1.0) / 4));
}

TEST_CASE("bce_with_logits: gradients match finite differences, with and without weights", "[nn][loss][gradcheck]") {
    Rng rng(5);
    MatrixD z(2, 5), y(2, 5), w(2, 5);
    rng.fill_normal(z);
    z *= 3.0;
    rng.fill_uniform(y, 0.0, 1.0);
    rng.fill_uniform(w, 0.1, 2.0);
    SECTION("unweighted") {
        auto f = [&]() { return nn::bce_with_logits(z, y).loss; };
        const MatrixD g = nn::bce_with_logits(z, y).grad;
        REQUIRE(nn_test::max_rel_error(g.reshaped(), nn_test::numeric_gradient(f, nn_test::as_span(z))) < 1e-8);
    }
    SECTION("weighted, summed") {
        auto f = [&]() { return nn::bce_with_logits_weighted(z, y, w, nn::Reduction::Sum).loss; };
        const MatrixD g = nn::bce_with_logits_weighted(z, y, w, nn::Reduction::Sum).grad;
        REQUIRE(nn_test::max_rel_error(g.reshaped(), nn_test::numeric_gradient(f, nn_test::as_span(z))) < 1e-8);
    }
}

TEST_CASE("bce_with_logits: extreme logits stay finite and exact in float", "[nn][loss]") {
    MatrixF z(1, 4), y(1, 4);
    z << 100.0f, -100.0f, 100.0f, -100.0f;
    y << 0.0f, 1.0f, 1.0f, 0.0f;
    const auto r = nn::bce_with_logits(z, y, nn::Reduction::Sum);
    REQUIRE(std::isfinite(r.loss));
    REQUIRE(r.loss == Approx(200.0f));  // two confident mistakes cost |z| each
    REQUIRE(r.grad(0) == Approx(1.0f));
    REQUIRE(r.grad(1) == Approx(-1.0f));
    REQUIRE(std::abs(r.grad(2)) < 1e-30f);
}

TEST_CASE("bce_with_logits: shape, target and NaN errors", "[nn][loss]") {
    MatrixF z = MatrixF::Zero(1, 3), y = MatrixF::Zero(1, 3);
    REQUIRE_THROWS_AS(nn::bce_with_logits(z, MatrixF::Zero(1, 2)), ShapeError);
    REQUIRE_THROWS_AS(nn::bce_with_logits_weighted(z, y, MatrixF::Ones(2, 3)), ShapeError);
    y(0, 1) = 1.5f;
    REQUIRE_THROWS_WITH(nn::bce_with_logits(z, y), Catch::Contains("[0, 1]"));
    y(0, 1) = 1.0f;
    z(0, 2) = std::numeric_limits<float>::quiet_NaN();
    REQUIRE_THROWS_AS(nn::bce_with_logits(z, y), NumericError);
}

TEST_CASE("mse: value, gradient by finite differences, reductions, errors", "[nn][loss][gradcheck]") {
    MatrixD p(2, 3), t(2, 3);
    p << 1.0, 2.0, 3.0, -1.0, 0.5, 0.0;
    t << 0.0, 2.0, 1.0, 1.0, 0.0, 0.0;
    const auto r = nn::mse(p, t);
    REQUIRE(r.loss == Approx((1.0 + 0.0 + 4.0 + 4.0 + 0.25 + 0.0) / 6.0));
    REQUIRE(nn::mse(p, t, nn::Reduction::Sum).loss == Approx(9.25));
    auto f = [&]() { return nn::mse(p, t).loss; };
    REQUIRE(nn_test::max_rel_error(r.grad.reshaped(), nn_test::numeric_gradient(f, nn_test::as_span(p))) < 1e-8);
    REQUIRE_THROWS_AS(nn::mse(p, MatrixD::Zero(3, 2)), ShapeError);
    p(0, 0) = std::numeric_limits<double>::infinity();
    REQUIRE_THROWS_AS(nn::mse(p, t), NumericError);
}
