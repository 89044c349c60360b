// Mlp: layout, forward against a hand-built stack of layers, gradients by
// finite differences (including the 256-column slicing), accumulation,
// copies, soft updates, initialisers and errors.
#include <catch2/catch.hpp>

#include <mpirl/nn/mlp.hpp>

#include "gradcheck.hpp"

using namespace mpirl;
using nn::Activation;
using nn::Mlp;

TEST_CASE("Mlp: widths, activations and the flat parameter layout", "[nn][mlp]") {
    Rng rng(1);
    Mlp<float> net(30, {256, 256}, 4, Activation::Relu, Activation::Identity, rng);
    REQUIRE(net.in_dim() == 30);
    REQUIRE(net.out_dim() == 4);
    REQUIRE(net.num_layers() == 3);
    REQUIRE(net.activation(1) == Activation::Relu);
    REQUIRE(net.activation(2) == Activation::Identity);
    REQUIRE(net.parameter_count() == 30 * 256 + 256 + 256 * 256 + 256 + 256 * 4 + 4);
    REQUIRE(net.parameters().size() == net.gradients().size());
    // Layer views alias the flat buffer in [W0, b0, W1, b1, ...] order.
    REQUIRE(net.weight(0).data() == net.parameters().data());
    REQUIRE(net.bias(0).data() == net.parameters().data() + 30 * 256);
    REQUIRE(net.weight(1).data() == net.parameters().data() + 30 * 256 + 256);
    REQUIRE(net.weight(2).rows() == 4);
    REQUIRE(net.weight(2).cols() == 256);
    // PyTorch default init: U(+-1/sqrt(fan_in)).
    REQUIRE(net.weight(1).cwiseAbs().maxCoeff() <= 1.0f / 16.0f);
    REQUIRE(net.weight(1).cwiseAbs().maxCoeff() > 0.99f / 16.0f);
    REQUIRE_THROWS_AS(net.weight(3), InvalidArgument);
}

TEST_CASE("Mlp: construction errors name the problem", "[nn][mlp]") {
    Rng rng(1);
    REQUIRE_THROWS_WITH(Mlp<float>({3}, {}, rng), Catch::Contains("two widths"));
    REQUIRE_THROWS_WITH(Mlp<float>({3, 4, 2}, {Activation::Tanh}, rng), Catch::Contains("2 layers but 1 activations"));
    REQUIRE_THROWS_WITH(Mlp<float>({3, 0, 2}, {Activation::Tanh, Activation::Tanh}, rng), Catch::Contains("width 1"));
    Mlp<float> empty;
    REQUIRE_THROWS_AS(empty.forward(MatrixF::Zero(1, 1)), StateError);
}

TEST_CASE("Mlp: forward equals the layers applied one by one", "[nn][mlp]") {
    Rng rng(4);
    Mlp<double> net({5, 7, 6, 2}, {Activation::Tanh, Activation::Relu, Activation::Identity}, rng);
    MatrixD x(5, 3);
    rng.fill_normal(x);
    MatrixD h = x;
    for (Index l = 0; l < 3; ++l) {
        MatrixD z = (net.weight(l) * h).colwise() + VectorD(net.bias(l));
        if (net.activation(l) == Activation::Tanh) z = z.array().tanh().matrix();
        if (net.activation(l) == Activation::Relu) z = z.cwiseMax(0.0);
        h = z;
    }
    REQUIRE((net.forward(x) - h).cwiseAbs().maxCoeff() < 1e-14);
    REQUIRE(net.output().data() == net.forward(x).data());
}

TEST_CASE("Mlp: gradients match finite differences", "[nn][mlp][gradcheck]") {
    // Batch 300 exercises the 256-column slicing of the products.
    for (Index batch : {1, 4, 300}) {
        for (Activation hidden : {Activation::Tanh, Activation::Relu}) {
            INFO("batch " << batch << " hidden " << nn::activation_name(hidden));
            Rng rng(11);
            Mlp<double> net({3, 8, 6, 2}, {hidden, Activation::Tanh, Activation::Identity}, rng);
            MatrixD x(3, batch), r(2, batch);
            rng.fill_normal(x);
            rng.fill_normal(r);
            auto loss = [&]() { return (net.forward(x).array() * r.array()).sum(); };

            net.forward(x);
            net.zero_grad();
            const MatrixD dx = net.backward(r);
            const VectorD gp = Eigen::Map<const VectorD>(net.gradients().data(), net.gradients().size());

            REQUIRE(nn_test::max_rel_error(dx.reshaped(), nn_test::numeric_gradient(loss, nn_test::as_span(x))) < 1e-6);
            if (batch <= 4 || hidden == Activation::Tanh)  // the 300-column ReLU case adds nothing but run time
                REQUIRE(nn_test::max_rel_error(gp, nn_test::numeric_gradient(loss, net.parameters())) < 1e-6);
        }
    }
}

TEST_CASE("Mlp: backward accumulates, accumulate_gradients matches backward", "[nn][mlp]") {
    Rng rng(3);
    Mlp<double> net(4, {16}, 3, Activation::Tanh, Activation::Identity, rng);
    MatrixD x(4, 6), r(3, 6);
    rng.fill_normal(x);
    rng.fill_normal(r);
    net.forward(x);
    net.backward(r);
    const VectorD once = Eigen::Map<const VectorD>(net.gradients().data(), net.gradients().size());
    net.forward(x);
    net.backward(r);
    const VectorD twice = Eigen::Map<const VectorD>(net.gradients().data(), net.gradients().size());
    REQUIRE((twice - 2.0 * once).cwiseAbs().maxCoeff() < 1e-12);

    net.zero_grad();
    REQUIRE(Eigen::Map<const VectorD>(net.gradients().data(), net.gradients().size()).isZero());
    net.forward(x);
    net.accumulate_gradients(r);
    const VectorD acc = Eigen::Map<const VectorD>(net.gradients().data(), net.gradients().size());
    REQUIRE((acc - once).cwiseAbs().maxCoeff() < 1e-12);
}

TEST_CASE("Mlp: input and state errors", "[nn][mlp]") {
    Rng rng(3);
    Mlp<float> net(4, {8}, 2, Activation::Tanh, Activation::Identity, rng);
    REQUIRE_THROWS_AS(net.backward(MatrixF::Zero(2, 1)), StateError);
    REQUIRE_THROWS_WITH(net.forward(MatrixF::Zero(3, 2)), Catch::Contains("Mlp::forward input"));
    MatrixF x = MatrixF::Zero(4, 2);
    net.forward(x);
    REQUIRE_THROWS_WITH(net.backward(MatrixF::Zero(2, 3)), Catch::Contains("expected shape 2x2"));
    MatrixF dy = MatrixF::Zero(2, 2);
    dy(0, 1) = std::numeric_limits<float>::infinity();
    REQUIRE_THROWS_AS(net.backward(dy), NumericError);
    x(3, 0) = std::numeric_limits<float>::quiet_NaN();
    REQUIRE_THROWS_AS(net.forward(x), NumericError);
}

TEST_CASE("Mlp: copies own their buffers, copy_parameters_from and soft_update", "[nn][mlp]") {
    Rng rng(8);
    Mlp<float> a(3, {5}, 2, Activation::Relu, Activation::Identity, rng);
    Mlp<float> b = a;
    REQUIRE(b.parameters().data() != a.parameters().data());
    REQUIRE(std::equal(a.parameters().begin(), a.parameters().end(), b.parameters().begin()));
    b.weight(0)(0, 0) += 1.0f;
    REQUIRE(a.weight(0)(0, 0) != b.weight(0)(0, 0));

    Mlp<float> c(3, {5}, 2, Activation::Relu, Activation::Identity, rng);
    const std::vector<float> pa(a.parameters().begin(), a.parameters().end());
    const std::vector<float> pc(c.parameters().begin(), c.parameters().end());
    nn::soft_update(c, a, 0.25);
    for (std::size_t i = 0; i < pa.size(); ++i) REQUIRE(c.parameters()[i] == Approx(0.75f * pc[i] + 0.25f * pa[i]));
    nn::soft_update(c, a, 1.0);
    REQUIRE(std::equal(a.parameters().begin(), a.parameters().end(), c.parameters().begin()));
    REQUIRE_THROWS_AS(nn::soft_update(c, a, 1.5), InvalidArgument);

    c.weight(1).setZero();
    c.copy_parameters_from(a);
    REQUIRE(std::equal(a.parameters().begin(), a.parameters().end(), c.parameters().begin()));
    Mlp<float> other(3, {6}, 2, Activation::Relu, Activation::Identity, rng);
    REQUIRE_THROWS_AS(c.copy_parameters_from(other), InvalidArgument);
    REQUIRE_THROWS_AS(nn::soft_update(c, other, 0.5), InvalidArgument);
    Mlp<float> other_act(3, {5}, 2, Activation::Tanh, Activation::Identity, rng);
    REQUIRE_THROWS_AS(c.copy_parameters_from(other_act), InvalidArgument);
}

TEST_CASE("Mlp: orthogonal init with per-layer gains and zero biases", "[nn][mlp][init]") {
    Rng rng(5);
    Mlp<double> net(10, {32, 32}, 3, Activation::Tanh, Activation::Identity, rng);
    net.init_orthogonal({std::sqrt(2.0), std::sqrt(2.0), 0.01}, rng);
    const MatrixD w0 = net.weight(0);  // 32 x 10: orthogonal columns
    REQUIRE((w0.transpose() * w0 - 2.0 * MatrixD::Identity(10, 10)).cwiseAbs().maxCoeff() < 1e-12);
    const MatrixD w2 = net.weight(2);  // 3 x 32: orthogonal rows
    REQUIRE((w2 * w2.transpose() - 1e-4 * MatrixD::Identity(3, 3)).cwiseAbs().maxCoeff() < 1e-15);
    for (Index l = 0; l < 3; ++l) REQUIRE(net.bias(l).isZero());
    net.init_orthogonal(1.0, 1.0, rng);
    const MatrixD w1 = net.weight(1);
    REQUIRE((w1.transpose() * w1 - MatrixD::Identity(32, 32)).cwiseAbs().maxCoeff() < 1e-12);
    REQUIRE_THROWS_AS(net.init_orthogonal({1.0, 1.0}, rng), InvalidArgument);
}
