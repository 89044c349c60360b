// The SIMD float products: every kernel family against a double reference
// for all transposes, edge sizes and accumulation; the AVX-512 and AVX2
// kernels bit-identical to a sequential fma loop (the documented order).
#include <catch2/catch.hpp>

#include <mpirl/core/rng.hpp>
#include <mpirl/nn/detail/gemm.hpp>
#include <mpirl/nn/detail/sgemm.hpp>

#include <cmath>
#include <vector>

using namespace mpirl;
namespace d = mpirl::nn::detail;

namespace {

struct Case {
    Index m, n, k;
};

// op(A)(i,p), op(B)(p,j) of the argument block, in double.
double op_a(const d::SgemmArgs& g, Index i, Index p) { return g.ta ? g.a[p + i * g.lda] : g.a[i + p * g.lda]; }
double op_b(const d::SgemmArgs& g, Index p, Index j) { return g.tb ? g.b[j + p * g.ldb] : g.b[p + j * g.ldb]; }

std::vector<float> random_buffer(Index size, Rng& rng) {
    std::vector<float> v(static_cast<std::size_t>(size));
    for (auto& x : v) x = static_cast<float>(rng.uniform(-1.0, 1.0));
    return v;
}

}  // namespace

TEST_CASE("sgemm: every kernel family matches a double reference", "[nn][sgemm]") {
#ifdef MPIRL_NN_SGEMM_KERNELS
    REQUIRE(d::sgemm_is_large({false, false, 300, 500, 700, nullptr, 300, nullptr, 700, nullptr, 300, false}));
#endif
    const std::vector<Case> cases{{1, 1, 1},   {4, 1, 256},  {256, 1, 30},  {37, 3, 19},   {32, 12, 128},
                                  {33, 13, 129}, {256, 128, 256}, {4, 128, 256}, {256, 256, 128}, {70, 600, 5},
                                  {5, 7, 0},   {17, 700, 300}, {7, 50, 33}, {8, 70, 129}, {3, 5, 260},
                                  {300, 500, 700}};  // the last takes the large-problem blocking
    std::vector<d::SimdLevel> isas{d::SimdLevel::Baseline};
    if (d::sgemm_level() != d::SimdLevel::Baseline) isas.push_back(d::SimdLevel::Avx2);
    if (d::sgemm_level() == d::SimdLevel::Avx512) isas.push_back(d::SimdLevel::Avx512);
    Rng rng(1);
    for (const auto isa : isas)
        for (const Case& cs : cases)
            for (int t = 0; t < 4; ++t)
                for (bool acc : {false, true}) {
                    const bool ta = t & 1, tb = t & 2;
                    INFO(d::simd_level_name(isa) << " m=" << cs.m << " n=" << cs.n << " k=" << cs.k << " ta=" << ta
                                                << " tb=" << tb << " acc=" << acc);
                    // Leading dimensions larger than needed, to test strides.
                    const Index lda = (ta ? cs.k : cs.m) + 3, ldb = (tb ? cs.n : cs.k) + 2, ldc = cs.m + 1;
                    const auto a = random_buffer(lda * (ta ? cs.m : cs.k) + 1, rng);
                    const auto b = random_buffer(ldb * (tb ? cs.k : cs.n) + 1, rng);
                    auto c = random_buffer(ldc * cs.n + 1, rng);
                    const auto c0 = c;
                    d::SgemmArgs g{ta, tb, cs.m, cs.n, cs.k, a.data(), lda, b.data(), ldb, c.data(), ldc, acc};
                    d::sgemm(g, isa);
                    double worst = 0.0;
                    for (Index j = 0; j < cs.n; ++j)
                        for (Index i = 0; i < cs.m; ++i) {
                            double ref = acc ? c0[std::size_t(i + j * ldc)] : 0.0;
                            for (Index p = 0; p < cs.k; ++p) ref += op_a(g, i, p) * op_b(g, p, j);
                            worst = std::max(worst, std::abs(ref - c[std::size_t(i + j * ldc)]));
                        }
                    REQUIRE(worst < 1e-5 * std::sqrt(double(cs.k) + 1.0) * 4);
                    // Padding between columns is never written.
                    for (Index j = 0; j < cs.n; ++j) REQUIRE(c[std::size_t(cs.m + j * ldc)] == c0[std::size_t(cs.m + j * ldc)]);
                }
}

TEST_CASE("sgemm: SIMD kernels accumulate in the documented fma order", "[nn][sgemm]") {
    if (d::sgemm_level() == d::SimdLevel::Baseline) {
        WARN("no AVX2+FMA on this CPU: only the Eigen path exists");
        return;
    }
    Rng rng(2);
    for (const Case& cs : std::vector<Case>{{256, 128, 256}, {33, 2, 300}, {64, 17, 129}, {5, 2, 31}, {4, 40, 200}, {8, 97, 300}, {200, 700, 400}})
        for (int t = 0; t < 4; ++t) {
            const bool ta = t & 1, tb = t & 2;
            const Index lda = ta ? cs.k : cs.m, ldb = tb ? cs.n : cs.k;
            const auto a = random_buffer(lda * (ta ? cs.m : cs.k), rng);
            const auto b = random_buffer(ldb * (tb ? cs.k : cs.n), rng);
            std::vector<float> c2(std::size_t(cs.m * cs.n)), c512 = c2, ref = c2;
            d::SgemmArgs g{ta, tb, cs.m, cs.n, cs.k, a.data(), lda, b.data(), ldb, c2.data(), cs.m, false};
            d::sgemm(g, d::SimdLevel::Avx2);
            for (Index j = 0; j < cs.n; ++j)
                for (Index i = 0; i < cs.m; ++i) {
                    float s = 0.0f;
                    for (Index p = 0; p < cs.k; ++p)
                        s = std::fma(static_cast<float>(op_a(g, i, p)), static_cast<float>(op_b(g, p, j)), s);
                    ref[std::size_t(i + j * cs.m)] = s;
                }
            if (cs.m <= 8 && cs.n < 4 && !ta) {
                // gemv_small: four interleaved partial sums over p.
                for (Index j = 0; j < cs.n; ++j)
                    for (Index i = 0; i < cs.m; ++i) {
                        float s[4] = {0.0f, 0.0f, 0.0f, 0.0f};
                        const Index k4 = cs.k - cs.k % 4;
                        for (Index p = 0; p < cs.k; ++p) {
                            const int r = p < k4 ? int(p % 4) : 0;
                            s[r] = std::fma(static_cast<float>(op_a(g, i, p)), static_cast<float>(op_b(g, p, j)), s[r]);
                        }
                        ref[std::size_t(i + j * cs.m)] = (s[0] + s[1]) + (s[2] + s[3]);
                    }
            }
            REQUIRE(c2 == ref);
            if (d::sgemm_level() == d::SimdLevel::Avx512) {
                g.c = c512.data();
                d::sgemm(g, d::SimdLevel::Avx512);
                REQUIRE(c512 == ref);
            }
        }
}

TEST_CASE("matmul_*: the float and double layer products agree", "[nn][sgemm]") {
    Rng rng(3);
    MatrixD a(40, 300), b(300, 20), bt(20, 300), at(300, 40);
    rng.fill_normal(a);
    rng.fill_normal(b);
    bt = b.transpose();
    at = a.transpose();
    MatrixD cd(40, 20);
    MatrixF cf(40, 20);
    d::matmul_nn<double>(a, b, cd, false);
    d::matmul_nn<float>(a.cast<float>(), b.cast<float>(), cf, false);
    REQUIRE((cd - cf.cast<double>()).cwiseAbs().maxCoeff() < 1e-4);
    d::matmul_nt<double>(a, bt, cd, false);
    d::matmul_nt<float>(a.cast<float>(), bt.cast<float>(), cf, false);
    REQUIRE((cd - cf.cast<double>()).cwiseAbs().maxCoeff() < 1e-4);
    d::matmul_tn<double>(at, b, cd, false);
    d::matmul_tn<float>(at.cast<float>(), b.cast<float>(), cf, false);
    REQUIRE((cd - cf.cast<double>()).cwiseAbs().maxCoeff() < 1e-4);
    REQUIRE((cd - a * b).cwiseAbs().maxCoeff() < 1e-10);
}
