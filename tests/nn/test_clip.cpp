// Global gradient-norm clipping: PyTorch's semantics and error cases.
#include <catch2/catch.hpp>

#include <mpirl/nn/clip.hpp>

#include <cmath>
#include <limits>
#include <vector>

using namespace mpirl;

TEMPLATE_TEST_CASE("clip_grad_norm: scales to max_norm and returns the old norm", "[nn][clip]", float, double) {
    using S = TestType;
    std::vector<S> g{S(3), S(0), S(-4)};  // norm 5
    REQUIRE(nn::global_grad_norm(std::span<const S>(g)) == Approx(5.0));
    REQUIRE(nn::global_grad_norm(std::span<S>(g)) == Approx(5.0));
    const S before = nn::clip_grad_norm(std::span<S>(g), 1.0);
    REQUIRE(before == Approx(5.0));
    REQUIRE(double(g[0]) == Approx(3.0 / (5.0 + 1e-6)));
    REQUIRE(double(g[2]) == Approx(-4.0 / (5.0 + 1e-6)));
    REQUIRE(nn::global_grad_norm(std::span<const S>(g)) == Approx(1.0).epsilon(1e-5));
}

TEST_CASE("clip_grad_norm: below the threshold nothing changes", "[nn][clip]") {
    std::vector<float> g{0.3f, -0.4f};
    const std::vector<float> before = g;
    REQUIRE(nn::clip_grad_norm(std::span<float>(g), 1.0f) == Approx(0.5));
    REQUIRE(g == before);
    std::vector<float> empty;
    REQUIRE(nn::clip_grad_norm(std::span<float>(empty), 1.0f) == 0.0f);
}

TEST_CASE("clip_grad_norm: several buffers share one norm and one factor", "[nn][clip]") {
    std::vector<double> a{3.0}, b{0.0, 4.0};
    REQUIRE(nn::global_grad_norm({std::span<double>(a), std::span<double>(b)}) == Approx(5.0));
    REQUIRE(nn::clip_grad_norm({std::span<double>(a), std::span<double>(b)}, 2.5) == Approx(5.0));
    REQUIRE(a[0] == Approx(1.5).epsilon(1e-6));
    REQUIRE(b[1] == Approx(2.0).epsilon(1e-6));
}

TEST_CASE("clip_grad_norm: float gradients whose squares overflow still get the right norm", "[nn][clip]") {
    std::vector<float> g{3e20f, 4e20f};
    REQUIRE(std::isinf(3e20f * 3e20f));
    REQUIRE(double(nn::global_grad_norm(std::span<const float>(g))) == Approx(5e20).epsilon(1e-6));
    nn::clip_grad_norm(std::span<float>(g), 10.0f);
    REQUIRE(double(g[1]) == Approx(8.0).epsilon(1e-5));
}

TEST_CASE("clip_grad_norm: bad max_norm and non-finite gradients are errors", "[nn][clip]") {
    std::vector<float> g{1.0f, 2.0f};
    REQUIRE_THROWS_AS(nn::clip_grad_norm(std::span<float>(g), 0.0f), InvalidArgument);
    REQUIRE_THROWS_AS(nn::clip_grad_norm(std::span<float>(g), -1.0f), InvalidArgument);
    REQUIRE_THROWS_AS(nn::clip_grad_norm(std::span<float>(g), std::numeric_limits<float>::infinity()),
                      InvalidArgument);
    g[1] = std::numeric_limits<float>::quiet_NaN();
    REQUIRE_THROWS_WITH(nn::clip_grad_norm(std::span<float>(g), 1.0f), Catch::Contains("non-finite"));
    REQUIRE(g[0] == 1.0f);
    REQUIRE(std::isnan(nn::global_grad_norm(std::span<const float>(g))));
}
