// Learning that must succeed: an Mlp trained with Adam on MSE fits a smooth
// 2-D function; and training is bit-for-bit repeatable from one seed.
#include <catch2/catch.hpp>

#include <mpirl/nn/adam.hpp>
#include <mpirl/nn/clip.hpp>
#include <mpirl/nn/loss.hpp>
#include <mpirl/nn/mlp.hpp>

#include <cstdint>
#include <cstring>

using namespace mpirl;
using nn::Activation;

namespace {

// f(x, y) = sin(2x) cos(1.5y) + 0.5 x y on [-1, 1]^2; variance about 0.34.
MatrixF target_of(const MatrixF& x) {
    MatrixF y(1, x.cols());
    for (Index j = 0; j < x.cols(); ++j)
        y(0, j) = std::sin(2.0f * x(0, j)) * std::cos(1.5f * x(1, j)) + 0.5f * x(0, j) * x(1, j);
    return y;
}

struct FitResult {
    nn::Mlp<float> net;
    float last_train_loss = 0;
};

FitResult fit(std::uint64_t seed, int steps, Activation act) {
    Rng rng(seed);
    nn::Mlp<float> net(2, {64, 64}, 1, act, Activation::Identity, rng);
    nn::Adam<float> opt(nn::AdamOptions{.lr = 3e-3});
    MatrixF x(2, 128), grad;
    float loss = 0;
    for (int s = 0; s < steps; ++s) {
        rng.fill_uniform(x, -1.0, 1.0);
        const MatrixF y = target_of(x);
        net.zero_grad();
        loss = nn::mse(net.forward(x), y, grad);
        net.accumulate_gradients(grad);
        nn::clip_grad_norm(net.gradients(), 10.0f);
        opt.step(net.parameters(), net.gradients());
    }
    return {std::move(net), loss};
}

float test_mse(nn::Mlp<float>& net) {
    MatrixF grid(2, 41 * 41);
    for (int i = 0; i < 41; ++i)
        for (int j = 0; j < 41; ++j) {
            grid(0, i * 41 + j) = -1.0f + 0.05f * static_cast<float>(i);
            grid(1, i * 41 + j) = -1.0f + 0.05f * static_cast<float>(j);
        }
    MatrixF g;
    return nn::mse(net.forward(grid), target_of(grid), g);
}

std::uint64_t hash_parameters(std::span<const float> p) {
    std::uint64_t h = 0xcbf29ce484222325ULL;
    for (float v : p) {
        std::uint32_t bits;
        std::memcpy(&bits, &v, 4);
        for (int b = 0; b < 4; ++b) {
            h ^= (bits >> (8 * b)) & 0xFFu;
            h *= 0x100000001b3ULL;
        }
    }
    return h;
}

}  // namespace

TEST_CASE("Mlp + Adam fit sin(2x)cos(1.5y) + xy/2 on [-1,1]^2 to a test MSE below 5e-4", "[nn][mlp][learning]") {
    // On the 41x41 test grid the function's variance is 0.34 and the best
    // affine fit leaves an MSE of 0.096: the bar asks for a ~200x better fit.
    for (Activation act : {Activation::Tanh, Activation::Relu}) {
        INFO(nn::activation_name(act));
        FitResult r = fit(1, 2000, act);
        const float m = test_mse(r.net);
        UNSCOPED_INFO("test MSE " << m << ", last train loss " << r.last_train_loss);
        REQUIRE(m < 5e-4f);
    }
}

TEST_CASE("Determinism: same seed, bit-identical parameters after training", "[nn][mlp][determinism]") {
    FitResult a = fit(7, 200, Activation::Tanh);
    FitResult b = fit(7, 200, Activation::Tanh);
    FitResult c = fit(8, 200, Activation::Tanh);
    REQUIRE(hash_parameters(a.net.parameters()) == hash_parameters(b.net.parameters()));
    REQUIRE(std::memcmp(a.net.parameters().data(), b.net.parameters().data(), a.net.parameters().size_bytes()) == 0);
    REQUIRE(hash_parameters(a.net.parameters()) != hash_parameters(c.net.parameters()));
}
