// Linear: forward against the formula, gradients by finite differences,
// errors.
#include <catch2/catch.hpp>

#include <mpirl/nn/linear.hpp>

#include "gradcheck.hpp"

using namespace mpirl;
using nn::Activation;

TEST_CASE("Linear: forward computes act(W x + b)", "[nn][linear]") {
    Rng rng(1);
    nn::Linear<double> lin(3, 2, rng, Activation::Tanh);
    MatrixD x(3, 4);
    rng.fill_normal(x);
    const MatrixD y = lin.forward(x);
    const MatrixD expected = ((lin.weight() * x).colwise() + VectorD(lin.bias())).array().tanh().matrix();
    REQUIRE((y - expected).cwiseAbs().maxCoeff() < 1e-14);
    REQUIRE(lin.weight().cwiseAbs().maxCoeff() <= 1.0 / std::sqrt(3.0));
}

TEST_CASE("Linear: gradients match finite differences", "[nn][linear][gradcheck]") {
    for (Activation act : {Activation::Identity, Activation::Tanh, Activation::Relu}) {
        for (Index batch : {1, 5}) {
            INFO(nn::activation_name(act) << " batch " << batch);
            Rng rng(7);
            nn::Linear<double> lin(4, 3, rng, act);
            MatrixD x(4, batch), r(3, batch);
            rng.fill_normal(x);
            rng.fill_normal(r);
            auto loss = [&]() { return (lin.forward(x).array() * r.array()).sum(); };

            lin.forward(x);
            lin.zero_grad();
            const MatrixD dx = lin.backward(r);
            const VectorD gp = Eigen::Map<const VectorD>(lin.gradients().data(), lin.gradients().size());

            REQUIRE(nn_test::max_rel_error(dx.reshaped(), nn_test::numeric_gradient(loss, nn_test::as_span(x))) < 1e-7);
            REQUIRE(nn_test::max_rel_error(gp, nn_test::numeric_gradient(loss, lin.parameters())) < 1e-7);
        }
    }
}

TEST_CASE("Linear: bad sizes, bad input and backward before forward are errors", "[nn][linear]") {
    Rng rng(2);
    REQUIRE_THROWS_AS(nn::Linear<float>(0, 3, rng), InvalidArgument);
    nn::Linear<float> lin(3, 2, rng);
    REQUIRE_THROWS_AS(lin.backward(MatrixF::Zero(2, 1)), StateError);
    REQUIRE_THROWS_WITH(lin.forward(MatrixF::Zero(4, 1)), Catch::Contains("expected shape 3x1"));
    MatrixF x = MatrixF::Zero(3, 2);
    x(1, 1) = std::numeric_limits<float>::quiet_NaN();
    REQUIRE_THROWS_AS(lin.forward(x), NumericError);
    lin.forward(MatrixF::Zero(3, 2));
    REQUIRE_THROWS_AS(lin.backward(MatrixF::Zero(2, 3)), ShapeError);
}
