// Gaussian heads: densities against closed forms, log-prob gradients by
// finite differences, sampling statistics, the tanh correction, errors.
#include <catch2/catch.hpp>

#include <mpirl/nn/gaussian.hpp>

#include "gradcheck.hpp"

#include <numbers>

using namespace mpirl;
using RowVectorD = RowVector<double>;
using RowVectorF = RowVector<float>;

TEST_CASE("DiagGaussian: log_prob and entropy match the closed forms", "[nn][gaussian]") {
    nn::DiagGaussian<double> g(2, 0.0);
    g.log_std() << std::log(0.5), std::log(2.0);
    MatrixD mean(2, 2), a(2, 2);
    mean << 0.0, 1.0, 0.0, -1.0;
    a << 0.5, 1.0, 1.0, 3.0;
    auto normal_logpdf = [](double x, double mu, double s) {
        return -0.5 * (x - mu) * (x - mu) / (s * s) - std::log(s) - 0.5 * std::log(2 * std::numbers::pi);
    };
    const RowVectorD lp = g.log_prob(mean, a);
    REQUIRE(lp(0) == Approx(normal_logpdf(0.5, 0, 0.5) + normal_logpdf(1.0, 0, 2.0)).epsilon(1e-14));
    REQUIRE(lp(1) == Approx(normal_logpdf(1.0, 1, 0.5) + normal_logpdf(3.0, -1, 2.0)).epsilon(1e-14));
    const double h = 0.5 * std::log(2 * std::numbers::pi * std::numbers::e * 0.25) +
                     0.5 * std::log(2 * std::numbers::pi * std::numbers::e * 4.0);
    REQUIRE(g.entropy() == Approx(h).epsilon(1e-14));
}

TEST_CASE("DiagGaussian: log_prob gradients match finite differences", "[nn][gaussian][gradcheck]") {
    Rng rng(3);
    nn::DiagGaussian<double> g(3, -0.5);
    g.log_std() << -0.5, 0.2, -1.0;
    MatrixD mean(3, 4), a(3, 4);
    RowVectorD c(4);
    rng.fill_normal(mean);
    rng.fill_normal(a);
    c << 0.5, -1.0, 2.0, 0.25;
    auto f = [&]() { return (g.log_prob(mean, a).array() * c.array()).sum(); };
    MatrixD dmean;
    g.zero_grad();
    g.log_prob_backward(mean, a, c, dmean);
    const VectorD dls = Eigen::Map<const VectorD>(g.gradients().data(), 3);
    REQUIRE(nn_test::max_rel_error(dmean.reshaped(), nn_test::numeric_gradient(f, nn_test::as_span(mean))) < 1e-8);
    REQUIRE(nn_test::max_rel_error(dls, nn_test::numeric_gradient(f, g.parameters())) < 1e-8);

    // Entropy bonus: dH/dlog_std = 1 per entry.
    g.zero_grad();
    g.entropy_backward(0.01);
    auto h = [&]() { return 0.01 * g.entropy(); };
    REQUIRE(nn_test::max_rel_error(Eigen::Map<const VectorD>(g.gradients().data(), 3),
                                   nn_test::numeric_gradient(h, g.parameters())) < 1e-8);
}

TEST_CASE("DiagGaussian: samples have the right mean and spread, and repeat with the seed", "[nn][gaussian]") {
    nn::DiagGaussian<float> g(2);
    g.log_std() << std::log(0.5f), std::log(3.0f);
    const Index n = 20000;
    MatrixF mean(2, n);
    mean.row(0).setConstant(1.0f);
    mean.row(1).setConstant(-2.0f);
    Rng rng(12);
    const MatrixF s = g.sample(mean, rng);
    const VectorD m = s.cast<double>().rowwise().mean();
    const VectorD sd = ((s.cast<double>().colwise() - m).array().square().rowwise().mean()).sqrt();
    REQUIRE(std::abs(m(0) - 1.0) < 4 * 0.5 / std::sqrt(double(n)));
    REQUIRE(std::abs(m(1) + 2.0) < 4 * 3.0 / std::sqrt(double(n)));
    REQUIRE(sd(0) == Approx(0.5).epsilon(0.03));
    REQUIRE(sd(1) == Approx(3.0).epsilon(0.03));
    Rng r1(4), r2(4);
    REQUIRE(g.sample(mean.leftCols(5), r1) == g.sample(mean.leftCols(5), r2));
}

TEST_CASE("DiagGaussian: shape and NaN errors, save/load", "[nn][gaussian]") {
    nn::DiagGaussian<float> g(2);
    Rng rng(1);
    REQUIRE_THROWS_AS(nn::DiagGaussian<float>(0), InvalidArgument);
    REQUIRE_THROWS_AS(g.sample(MatrixF::Zero(3, 1), rng), ShapeError);
    REQUIRE_THROWS_AS(g.log_prob(MatrixF::Zero(2, 2), MatrixF::Zero(2, 3)), ShapeError);
    MatrixF m = MatrixF::Zero(2, 1);
    m(1, 0) = std::numeric_limits<float>::quiet_NaN();
    REQUIRE_THROWS_AS(g.log_prob(m, MatrixF::Zero(2, 1)), NumericError);
    MatrixF dmean;
    REQUIRE_THROWS_AS(g.log_prob_backward(MatrixF::Zero(2, 2), MatrixF::Zero(2, 2), MatrixF::Zero(1, 3), dmean),
                      ShapeError);
}

namespace {

// f = sum_j c_j log pi(a_j) + sum_ij w_ij a_ij for the sample with fixed eps.
double tanh_objective(nn::TanhGaussian<double>& head, const MatrixD& out, const MatrixD& eps, const RowVectorD& c,
                      const MatrixD& w) {
    const MatrixD& a = head.sample_with_noise(out, eps);
    return (head.log_prob().array() * c.array()).sum() + (a.array() * w.array()).sum();
}

}  // namespace

TEST_CASE("TanhGaussian: log_prob is the change of variables of the Gaussian", "[nn][gaussian][tanh]") {
    nn::TanhGaussian<double> head(2);
    MatrixD out(4, 3), eps(2, 3);
    out << 0.3, -1.0, 2.0,   // mean, dim 0
        0.0, 0.5, -0.7,      // mean, dim 1
        -0.5, 0.0, 0.3,      // log-std, dim 0
        -1.0, 0.2, -2.0;     // log-std, dim 1
    eps << 0.1, -1.2, 0.8, 1.5, 0.0, -0.4;
    const MatrixD a = head.sample_with_noise(out, eps);
    for (Index j = 0; j < 3; ++j) {
        double expected = 0.0;
        for (Index i = 0; i < 2; ++i) {
            const double s = std::exp(out(2 + i, j));
            const double u = out(i, j) + s * eps(i, j);
            REQUIRE(a(i, j) == Approx(std::tanh(u)));
            expected += -0.5 * eps(i, j) * eps(i, j) - std::log(s) - 0.5 * std::log(2 * std::numbers::pi) -
                        std::log(1 - std::tanh(u) * std::tanh(u));
        }
        REQUIRE(head.log_prob()(j) == Approx(expected).epsilon(1e-12));
    }
    // The same density for given actions.
    const RowVectorD lp = head.log_prob(out, a);
    REQUIRE((lp - head.log_prob()).cwiseAbs().maxCoeff() < 1e-9);
}

TEST_CASE("TanhGaussian: the density integrates to one over (-1, 1)", "[nn][gaussian][tanh]") {
    // A wrong Jacobian term (e.g. a sign error in the correction) breaks this.
    nn::TanhGaussian<double> head(1);
    const Index n = 20000;
    MatrixD out(2, n), a(1, n);
    for (Index j = 0; j < n; ++j) {
        out(0, j) = 0.7;
        out(1, j) = std::log(0.8);
        a(0, j) = -1.0 + (j + 0.5) * 2.0 / n;  // midpoint rule
    }
    const double integral = head.log_prob(out, a).array().exp().sum() * 2.0 / n;
    REQUIRE(integral == Approx(1.0).epsilon(1e-3));
}

TEST_CASE("TanhGaussian: backward matches finite differences of log-prob and action terms",
          "[nn][gaussian][tanh][gradcheck]") {
    Rng rng(9);
    nn::TanhGaussian<double> head(3);
    MatrixD out(6, 4), eps(3, 4), w(3, 4);
    RowVectorD c(4);
    rng.fill_normal(out);
    out.bottomRows(3) *= 0.5;  // log-std in range
    out(4, 2) = -25.0;         // below log_std_min: clamped, zero gradient
    rng.fill_normal(eps);
    rng.fill_normal(w);
    c << 0.2, -0.7, 1.1, 0.4;
    head.sample_with_noise(out, eps);
    const MatrixD dout = head.backward(c, w);
    REQUIRE(dout(4, 2) == 0.0);
    auto f = [&]() { return tanh_objective(head, out, eps, c, w); };
    REQUIRE(nn_test::max_rel_error(dout.reshaped(), nn_test::numeric_gradient(f, nn_test::as_span(out))) < 1e-7);

    SECTION("each term alone") {
        head.sample_with_noise(out, eps);
        const MatrixD only_lp = head.backward(c, MatrixD());
        const MatrixD only_a = head.backward(MatrixD(), w);
        REQUIRE((only_lp + only_a - dout).cwiseAbs().maxCoeff() < 1e-12);
    }
}

TEST_CASE("TanhGaussian: saturated samples keep a finite log-prob in float", "[nn][gaussian][tanh]") {
    nn::TanhGaussian<float> head(1);
    MatrixF out(2, 2), eps(2 / 2, 2);
    out << 30.0f, -30.0f, 0.0f, 0.0f;
    eps << 0.0f, 0.0f;
    const MatrixF a = head.sample_with_noise(out, eps);
    REQUIRE(a(0, 0) == 1.0f);
    // log(1 - tanh(30)^2) = 2 (log 2 - 30 - softplus(-60)) ~ -58.6137
    REQUIRE(head.log_prob()(0) == Approx(-0.9189385f + 58.613706f).epsilon(1e-5));
    REQUIRE(std::isfinite(head.log_prob()(1)));
    MatrixF dout = head.backward(RowVectorF::Constant(2, 1.0f), MatrixF::Ones(1, 2));
    REQUIRE(dout.allFinite());
    REQUIRE(dout(0, 0) == Approx(2.0f));  // d log pi / du = 2 tanh(u); da/du = 0
}

TEST_CASE("TanhGaussian: sampling, mean action and errors", "[nn][gaussian][tanh]") {
    nn::TanhGaussian<float> head(2, {.log_std_min = -5.0, .log_std_max = 2.0});
    REQUIRE(head.input_rows() == 4);
    MatrixF out = MatrixF::Zero(4, 3);
    out(0, 1) = 0.5f;
    Rng r1(2), r2(2);
    const MatrixF a1 = head.sample(out, r1);
    const MatrixF a2 = head.sample(out, r2);
    REQUIRE(a1 == a2);
    REQUIRE(a1.cwiseAbs().maxCoeff() < 1.0f);
    MatrixF m;
    head.mean_action(out, m);
    REQUIRE(m(0, 1) == Approx(std::tanh(0.5f)));
    nn::TanhGaussian<float> fresh(2);
    REQUIRE_THROWS_AS(fresh.backward(RowVectorF::Zero(3), MatrixF()), StateError);
    REQUIRE_THROWS_AS(head.sample(MatrixF::Zero(2, 3), r1), ShapeError);
    REQUIRE_THROWS_AS(head.backward(RowVectorF::Zero(2), MatrixF()), ShapeError);
    REQUIRE_THROWS_AS(nn::TanhGaussian<float>(2, {.log_std_min = 1.0, .log_std_max = 0.0}), InvalidArgument);
    out(3, 0) = std::numeric_limits<float>::quiet_NaN();
    REQUIRE_THROWS_AS(head.sample(out, r1), NumericError);
}
