// The input-gradient penalty: its value against an input gradient by finite
// differences, its parameter and input gradients (double back-propagation)
// against finite differences of the penalty, in double, for every
// activation; sub-blocks of rows; interpolates; errors.
#include <catch2/catch.hpp>

#include <mpirl/nn/gradient_penalty.hpp>

#include "gradcheck.hpp"

using namespace mpirl;
using nn::Activation;
using nn::GradientPenaltyOptions;
using nn::Mlp;

namespace {

/// The penalty computed from scratch: input gradients by central
/// differences of the network's output.
double penalty_by_differences(Mlp<double>& net, const MatrixD& x, const GradientPenaltyOptions& o) {
    const Index rows = o.row_count < 0 ? x.rows() - o.row_begin : o.row_count;
    double pen = 0;
    for (Index i = 0; i < x.cols(); ++i) {
        double sq = 0;
        for (Index r = o.row_begin; r < o.row_begin + rows; ++r) {
            MatrixD xp = x.col(i), xm = x.col(i);
            xp(r) += 1e-6;
            xm(r) -= 1e-6;
            const double gr = (net.forward(xp)(0, 0) - net.forward(xm)(0, 0)) / 2e-6;
            sq += gr * gr;
        }
        pen += (std::sqrt(sq) - o.target) * (std::sqrt(sq) - o.target);
    }
    return o.coef * pen / double(x.cols());
}

}  // namespace

TEST_CASE("Gradient penalty: value, parameter and input gradients match finite differences", "[nn][gradcheck]") {
    for (Activation act : {Activation::Tanh, Activation::Relu, Activation::Identity})
        for (double target : {1.0, 0.0})
            for (Index begin : {Index(0), Index(2)}) {
                CAPTURE(nn::activation_name(act), target, begin);
                Rng rng(7);
                Mlp<double> net(5, {6, 4}, 1, act, Activation::Identity, rng);
                MatrixD x(5, 3);
                rng.fill_uniform(x, -1.5, 1.5);
                GradientPenaltyOptions o{.coef = 3.0, .target = target, .row_begin = begin, .row_count = begin ? 2 : -1};
                net.zero_grad();
                MatrixD dx;
                const double pen = nn::input_gradient_penalty(net, x, o, &dx);
                REQUIRE(pen > 0);
                CHECK(pen == Approx(penalty_by_differences(net, x, o)).epsilon(1e-5));
                const VectorD analytic = Eigen::Map<const VectorD>(net.gradients().data(), net.parameter_count());
                Mlp<double> probe = net;
                auto f = [&] {
                    probe.zero_grad();
                    return nn::input_gradient_penalty(probe, x, o);
                };
                const VectorD numeric = nn_test::numeric_gradient(f, probe.parameters());
                // ReLU's kinks are measure-zero; the inputs here sit away from them.
                CHECK(nn_test::max_rel_error(analytic, numeric) < 1e-5);
                MatrixD xs = x;
                auto fx = [&] {
                    Mlp<double> q = net;
                    return nn::input_gradient_penalty(q, xs, o);
                };
                const VectorD numeric_dx = nn_test::numeric_gradient(fx, nn_test::as_span(xs));
                CHECK(nn_test::max_rel_error(Eigen::Map<const VectorD>(dx.data(), dx.size()), numeric_dx) < 1e-5);
            }
}

TEST_CASE("Gradient penalty: it adds to the gradients, and zero coefficient is no penalty", "[nn]") {
    Rng rng(3);
    Mlp<double> net(4, {8}, 1, Activation::Tanh, Activation::Identity, rng);
    MatrixD x(4, 5);
    rng.fill_uniform(x, -1, 1);
    net.zero_grad();
    nn::input_gradient_penalty(net, x, {.coef = 2.0});
    const VectorD once = Eigen::Map<const VectorD>(net.gradients().data(), net.parameter_count());
    nn::input_gradient_penalty(net, x, {.coef = 2.0});
    CHECK(Eigen::Map<const VectorD>(net.gradients().data(), net.parameter_count()).isApprox(2 * once));
    net.zero_grad();
    CHECK(nn::input_gradient_penalty(net, x, {.coef = 0.0}) == 0.0);
    CHECK(Eigen::Map<const VectorD>(net.gradients().data(), net.parameter_count()).isZero());
}

TEST_CASE("Gradient penalty: descending it moves the input gradients' norm to the target", "[nn]") {
    Rng rng(11);
    Mlp<double> net(3, {16, 16}, 1, Activation::Tanh, Activation::Identity, rng);
    MatrixD x(3, 64);
    rng.fill_uniform(x, -2, 2);
    const double before = nn::input_gradient_penalty(net, x, {.coef = 1.0});
    for (int step = 0; step < 300; ++step) {
        net.zero_grad();
        nn::input_gradient_penalty(net, x, {.coef = 1.0});
        for (std::size_t k = 0; k < net.parameters().size(); ++k) net.parameters()[k] -= 0.05 * net.gradients()[k];
    }
    const double after = nn::input_gradient_penalty(net, x, {.coef = 1.0});
    CHECK(after < 0.05 * before);
}

TEST_CASE("Gradient penalty: interpolates lie between their two inputs, from the given stream", "[nn]") {
    Rng a(5), b(5), c(6);
    MatrixD xa = MatrixD::Zero(2, 50), xb = MatrixD::Ones(2, 50);
    const MatrixD mid = nn::random_interpolates(xa, xb, a);
    CHECK(mid.minCoeff() >= 0.0);
    CHECK(mid.maxCoeff() <= 1.0);
    CHECK((mid.row(0) - mid.row(1)).isZero());  // one eps per column
    CHECK(mid.row(0).mean() == Approx(0.5).margin(0.15));
    CHECK(nn::random_interpolates(xa, xb, b) == mid);
    CHECK(nn::random_interpolates(xa, xb, c) != mid);
    CHECK_THROWS_AS(nn::random_interpolates(xa, MatrixD(MatrixD::Ones(2, 49)), a), ShapeError);
}

TEST_CASE("Gradient penalty: bad networks, options and inputs are named", "[nn]") {
    Rng rng(1);
    Mlp<double> two(3, {4}, 2, Activation::Tanh, Activation::Identity, rng);
    Mlp<double> net(3, {4}, 1, Activation::Tanh, Activation::Identity, rng);
    const MatrixD x = MatrixD::Ones(3, 2);
    CHECK_THROWS_WITH(nn::input_gradient_penalty(two, x, {}), Catch::Contains("one output, it has 2"));
    CHECK_THROWS_WITH(nn::input_gradient_penalty(net, x, {.coef = -1}), Catch::Contains("coef must be finite and >= 0"));
    CHECK_THROWS_WITH(nn::input_gradient_penalty(net, x, {.target = -0.5}), Catch::Contains("target"));
    CHECK_THROWS_WITH(nn::input_gradient_penalty(net, x, {.row_begin = 2, .row_count = 2}),
                      Catch::Contains("rows [2, 4) do not lie in the input's 3 rows"));
    CHECK_THROWS_AS(nn::input_gradient_penalty(net, MatrixD(MatrixD::Ones(4, 2)), {}), ShapeError);
    CHECK_THROWS_WITH(nn::input_gradient_penalty(net, MatrixD(3, 0), {}), Catch::Contains("empty batch"));
    MatrixD bad = x;
    bad(1, 1) = std::nan("");
    CHECK_THROWS_AS(nn::input_gradient_penalty(net, bad, {}), NumericError);
}
