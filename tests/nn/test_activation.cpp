// Activations: values, derivatives by finite differences, names.
#include <catch2/catch.hpp>

#include <mpirl/nn/activation.hpp>

#include "gradcheck.hpp"

using namespace mpirl;
using nn::Activation;

TEST_CASE("Activations: forward values, with and without bias", "[nn][activation]") {
    MatrixD y(2, 2);
    y << -1.0, 0.5, 2.0, -3.0;
    VectorD b(2);
    b << 0.25, -0.5;
    MatrixD t = y;
    nn::bias_activation_inplace(t, b, Activation::Tanh);
    CHECK(t(0, 0) == Approx(std::tanh(-0.75)));
    CHECK(t(1, 1) == Approx(std::tanh(-3.5)));
    MatrixD r = y;
    nn::bias_activation_inplace(r, b, Activation::Relu);
    CHECK(r(0, 0) == 0.0);
    CHECK(r(0, 1) == 0.75);
    CHECK(r(1, 0) == 1.5);
    MatrixD i = y;
    nn::bias_activation_inplace(i, b, Activation::Identity);
    CHECK(i(1, 1) == -3.5);
    MatrixF f = y.cast<float>();
    nn::activation_inplace(f, Activation::Tanh);
    CHECK(f(1, 0) == Approx(std::tanh(2.0)).epsilon(1e-6));
}

TEST_CASE("Activations: derivatives from cached outputs match finite differences", "[nn][activation]") {
    for (Activation act : {Activation::Identity, Activation::Tanh, Activation::Relu}) {
        INFO(nn::activation_name(act));
        MatrixD z(3, 4);
        // Keep ReLU inputs away from its kink at 0.
        z << -2.1, -0.7, 0.3, 1.9, 0.8, -1.3, 2.5, -0.2, 0.05, 1.1, -0.9, 0.6;
        MatrixD upstream(3, 4);
        upstream << 0.3, -1.2, 0.7, 2.0, -0.5, 0.9, 1.4, -0.8, 0.1, -0.3, 0.6, 1.1;
        auto loss = [&]() {
            MatrixD y = z;
            nn::activation_inplace(y, act);
            return (y.array() * upstream.array()).sum();
        };
        const VectorD numeric = nn_test::numeric_gradient(loss, nn_test::as_span(z));
        MatrixD y = z;
        nn::activation_inplace(y, act);
        MatrixD d = upstream;
        nn::activation_backward_inplace(d, y, act);
        REQUIRE(nn_test::max_rel_error(d.reshaped(), numeric) < 1e-8);
    }
}

TEST_CASE("Activations: names round trip and unknown names are rejected", "[nn][activation]") {
    for (Activation act : {Activation::Identity, Activation::Tanh, Activation::Relu})
        REQUIRE(nn::activation_from_name(nn::activation_name(act)) == act);
    REQUIRE_THROWS_WITH(nn::activation_from_name("sigmoid"), Catch::Contains("sigmoid"));
}
