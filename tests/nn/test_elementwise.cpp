// Element-wise float kernels: the vector tanh against std::tanh, every
// kernel family against a double reference, and the AVX-512 and AVX2
// versions bit-identical.
#include <catch2/catch.hpp>

#include <mpirl/core/rng.hpp>
#include <mpirl/nn/detail/elementwise.hpp>

#include <cmath>
#include <limits>
#include <vector>

using namespace mpirl;
namespace d = mpirl::nn::detail;

namespace {

std::vector<d::SimdLevel> levels() {
    std::vector<d::SimdLevel> v{d::SimdLevel::Baseline};
    if (d::cpu_simd_level() != d::SimdLevel::Baseline) v.push_back(d::SimdLevel::Avx2);
    if (d::cpu_simd_level() == d::SimdLevel::Avx512) v.push_back(d::SimdLevel::Avx512);
    return v;
}

}  // namespace

TEST_CASE("Vector tanh: within a few ulp of std::tanh everywhere, odd, saturating", "[nn][elementwise]") {
    std::vector<float> x;
    for (int i = -4000; i <= 4000; ++i) x.push_back(static_cast<float>(i) * 0.005f);  // [-20, 20]
    for (float t : {1e-30f, 1e-10f, 1e-5f, 3e-3f, 0.17f, 0.3465f, 0.3466f, 8.99f, 9.0f, 9.01f, 50.0f, 1e30f})
        for (float s : {1.0f, -1.0f}) x.push_back(s * t);
    x.push_back(0.0f);
    for (const auto level : levels()) {
        INFO(d::simd_level_name(level));
        std::vector<float> y = x;
        const std::vector<float> zero(x.size(), 0.0f);
        // One column of all the values, bias zero.
        d::ew_bias_act(y.data(), Index(y.size()), 1, Index(y.size()), zero.data(), d::EwAct::Tanh, level);
        double worst = 0.0;
        for (std::size_t i = 0; i < x.size(); ++i) {
            const double ref = std::tanh(double(x[i]));
            const double err = std::abs(double(y[i]) - ref) / std::max(std::abs(ref), 1e-38);
            worst = std::max(worst, err);
            REQUIRE(std::abs(y[i]) <= 1.0f);
            REQUIRE(std::signbit(y[i]) == std::signbit(x[i]));
        }
        UNSCOPED_INFO("max relative error " << worst);
        // float ulp is 6e-8 relative; Eigen's tanh is held to a similar bar.
        REQUIRE(worst < 5e-7);
    }
}

TEST_CASE("Element-wise kernels match a double reference and agree across kernel families", "[nn][elementwise]") {
    Rng rng(3);
    const Index rows = 37, cols = 5, ld = 40;  // a ragged row count, padded columns
    std::vector<float> y0(static_cast<std::size_t>(ld * cols)), b(static_cast<std::size_t>(rows)),
        dy(static_cast<std::size_t>(ld * cols));
    for (auto& v : y0) v = float(rng.normal(0.0, 2.0));
    for (auto& v : b) v = float(rng.normal());
    for (auto& v : dy) v = float(rng.normal());
    for (const auto act : {d::EwAct::Identity, d::EwAct::Tanh, d::EwAct::Relu}) {
        std::vector<std::vector<float>> fwd, bwd, sums;
        for (const auto level : levels()) {
            INFO(d::simd_level_name(level) << " act " << int(act));
            std::vector<float> y = y0;
            d::ew_bias_act(y.data(), rows, cols, ld, b.data(), act, level);
            std::vector<float> g = dy;
            d::ew_act_backward(g.data(), ld, y.data(), ld, rows, cols, act, level);
            std::vector<float> s(std::size_t(rows), 1.0f);
            d::ew_col_sum_add(g.data(), rows, cols, ld, s.data(), level);
            for (Index j = 0; j < cols; ++j) {
                for (Index i = 0; i < rows; ++i) {
                    const std::size_t k = std::size_t(i + j * ld);
                    const double z = double(y0[k]) + double(b[std::size_t(i)]);
                    const double a = act == d::EwAct::Tanh ? std::tanh(z) : act == d::EwAct::Relu ? std::max(z, 0.0) : z;
                    REQUIRE(y[k] == Approx(a).epsilon(1e-6).margin(1e-6));
                    const double da = act == d::EwAct::Tanh   ? 1.0 - double(y[k]) * double(y[k])
                                      : act == d::EwAct::Relu ? (y[k] > 0.0f ? 1.0 : 0.0)
                                                              : 1.0;
                    REQUIRE(g[k] == Approx(double(dy[k]) * da).epsilon(1e-6).margin(1e-6));
                }
                // Padding rows between columns are left alone.
                for (Index i = rows; i < ld; ++i) REQUIRE(y[std::size_t(i + j * ld)] == y0[std::size_t(i + j * ld)]);
            }
            for (Index i = 0; i < rows; ++i) {
                double ref = 1.0;
                for (Index j = 0; j < cols; ++j) ref += g[std::size_t(i + j * ld)];
                REQUIRE(s[std::size_t(i)] == Approx(ref).epsilon(1e-6).margin(1e-6));
            }
            fwd.push_back(y);
            bwd.push_back(g);
            sums.push_back(s);
        }
        // AVX2 and AVX-512 (entries 1 and 2 when present) round identically.
        if (fwd.size() == 3) {
            REQUIRE(fwd[1] == fwd[2]);
            REQUIRE(bwd[1] == bwd[2]);
            REQUIRE(sums[1] == sums[2]);
        }
    }
}
