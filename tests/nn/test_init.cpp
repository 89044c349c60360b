// Initialisers: orthogonality and gain, uniform bounds, determinism, Map
// temporaries, PyTorch's Linear default.
#include <catch2/catch.hpp>

#include <mpirl/nn/init.hpp>

#include <limits>
#include <vector>

using namespace mpirl;

TEMPLATE_TEST_CASE("init_orthogonal: tall and wide matrices are orthogonal times gain", "[nn][init]", float, double) {
    using S = TestType;
    const double tol = std::is_same_v<S, float> ? 1e-5 : 1e-12;
    Rng rng(3);
    SECTION("tall: orthonormal columns") {
        Matrix<S> w(64, 16);
        nn::init_orthogonal(w, 2.0, rng);
        const MatrixD wtw = (w.transpose() * w).template cast<double>();
        REQUIRE((wtw - 4.0 * MatrixD::Identity(16, 16)).cwiseAbs().maxCoeff() < 4 * tol * 10);
    }
    SECTION("wide: orthonormal rows") {
        Matrix<S> w(4, 30);
        nn::init_orthogonal(w, 0.01, rng);
        const MatrixD wwt = (w * w.transpose()).template cast<double>();
        REQUIRE((wwt - 1e-4 * MatrixD::Identity(4, 4)).cwiseAbs().maxCoeff() < 1e-4 * tol * 10);
    }
    SECTION("square: an orthogonal matrix") {
        Matrix<S> w(8, 8);
        nn::init_orthogonal(w, 1.0, rng);
        const MatrixD wtw = (w.transpose() * w).template cast<double>();
        REQUIRE((wtw - MatrixD::Identity(8, 8)).cwiseAbs().maxCoeff() < tol * 10);
    }
}

TEST_CASE("init_orthogonal: same seed same matrix, different seed different matrix", "[nn][init]") {
    MatrixF a(5, 7), b(5, 7), c(5, 7);
    Rng r1(42), r2(42), r3(43);
    nn::init_orthogonal(a, 1.0, r1);
    nn::init_orthogonal(b, 1.0, r2);
    nn::init_orthogonal(c, 1.0, r3);
    REQUIRE(a == b);
    REQUIRE(a != c);
}

TEST_CASE("init_orthogonal: the sign correction makes entries unbiased", "[nn][init]") {
    // Without multiplying Q's columns by sign(diag R), Householder QR gives
    // a biased first entry; with it, E[w(0,0)] = 0.
    Rng rng(5);
    double sum = 0.0;
    const int n = 2000;
    MatrixD w(3, 3);
    for (int i = 0; i < n; ++i) {
        nn::init_orthogonal(w, 1.0, rng);
        sum += w(0, 0);
    }
    // Var of w(0,0) for a Haar 3x3 orthogonal matrix is 1/3: 4 sigma of the mean.
    REQUIRE(std::abs(sum / n) < 4.0 * std::sqrt(1.0 / 3.0 / n));
}

TEST_CASE("init_orthogonal and init_uniform write through Eigen::Map temporaries", "[nn][init]") {
    std::vector<float> buf(12, 0.0f);
    Rng rng(1);
    nn::init_orthogonal(Eigen::Map<MatrixF>(buf.data(), 4, 3), 1.0, rng);
    const Eigen::Map<const MatrixF> m(buf.data(), 4, 3);
    REQUIRE((m.transpose() * m - MatrixF::Identity(3, 3)).cwiseAbs().maxCoeff() < 1e-5f);
    nn::init_uniform(Eigen::Map<VectorF>(buf.data(), 12), 0.5, rng);
    for (float x : buf) REQUIRE(std::abs(x) <= 0.5f);
    REQUIRE_THROWS_AS(nn::init_orthogonal(Eigen::Map<MatrixF>(buf.data(), 4, 3), std::nan(""), rng), InvalidArgument);
}

TEST_CASE("init_uniform: bounds, spread and errors", "[nn][init]") {
    Rng rng(9);
    MatrixD w(50, 40);
    nn::init_uniform(w, 0.3, rng);
    REQUIRE(w.maxCoeff() <= 0.3);
    REQUIRE(w.minCoeff() >= -0.3);
    REQUIRE(w.maxCoeff() > 0.29);
    REQUIRE(w.minCoeff() < -0.29);
    REQUIRE(std::abs(w.mean()) < 0.01);  // sd of the mean: 0.3/sqrt(3*2000) = 0.004
    REQUIRE_THROWS_AS(nn::init_uniform(w, -1.0, rng), InvalidArgument);
    REQUIRE_THROWS_AS(nn::init_uniform(w, std::numeric_limits<double>::infinity(), rng), InvalidArgument);
}

TEST_CASE("init_linear_default: PyTorch's 1/sqrt(fan_in) bound on weight and bias", "[nn][init]") {
    Rng rng(2);
    MatrixF w(256, 100);
    VectorF b(256);
    nn::init_linear_default(w, b, rng);
    REQUIRE(w.cwiseAbs().maxCoeff() <= 0.1f);
    REQUIRE(w.cwiseAbs().maxCoeff() > 0.099f);
    REQUIRE(b.cwiseAbs().maxCoeff() <= 0.1f);
    VectorF b_wrong(3);
    REQUIRE_THROWS_AS(nn::init_linear_default(w, b_wrong, rng), ShapeError);
}
