// Adam: steps against values computed by hand / with torch.optim.Adam(W),
// option validation, shape and NaN errors, checkpoint round trip.
#include <catch2/catch.hpp>

#include <mpirl/nn/adam.hpp>

#include <array>
#include <filesystem>
#include <limits>
#include <vector>

using namespace mpirl;
using mpirl::nn::Adam;
using mpirl::nn::AdamOptions;

namespace {

// Gradients fed at steps 1..3 to the parameters (1, -0.5, 2).
const std::array<std::array<double, 3>, 3> kGrads{{{0.5, -2.0, 0.0}, {-1.0, 0.25, 3.0}, {0.1, 0.1, -0.1}}};

template <class S>
void run_three_steps(Adam<S>& adam, const std::array<std::array<double, 3>, 3>& expected, double tol) {
    std::vector<S> p{S(1), S(-0.5), S(2)};
    for (std::size_t t = 0; t < 3; ++t) {
        std::vector<S> g(kGrads[t].begin(), kGrads[t].end());
        adam.step(p, g);
        for (std::size_t i = 0; i < 3; ++i) CHECK(double(p[i]) == Approx(expected[t][i]).epsilon(tol).margin(tol));
    }
    REQUIRE(adam.steps() == 3);
}

}  // namespace

TEST_CASE("Adam: the first step moves each parameter by lr * sign(g)", "[nn][adam]") {
    // Step 1: m = (1-b1) g, v = (1-b2) g^2; the bias corrections turn them
    // into g and g^2, so the step is lr * g / (|g| + eps).
    Adam<double> adam(AdamOptions{.lr = 0.1});
    std::vector<double> p{1.0, -0.5, 2.0};
    std::vector<double> g{0.5, -2.0, 0.0};
    adam.step(p, g);
    CHECK(p[0] == Approx(1.0 - 0.1 * 0.5 / (0.5 + 1e-8)).epsilon(1e-15));
    CHECK(p[1] == Approx(-0.5 + 0.1 * 2.0 / (2.0 + 1e-8)).epsilon(1e-15));
    CHECK(p[2] == 2.0);
    CHECK(adam.first_moment()(0) == Approx(0.05));
    CHECK(adam.second_moment()(1) == Approx(0.004));
}

TEMPLATE_TEST_CASE("Adam: three steps match torch.optim.Adam", "[nn][adam]", float, double) {
    const double tol = std::is_same_v<TestType, float> ? 1e-6 : 1e-14;
    SECTION("plain") {
        Adam<TestType> adam(AdamOptions{.lr = 0.1});
        run_three_steps(adam,
                        {{{0.90000000199999997, -0.40000000050000001, 2.0},
                          {0.93661035424056538, -0.34274654332895554, 1.9255863179940036},
                          {0.9591032095158738, -0.30171257875259339, 1.8702255485451389}}},
                        tol);
    }
    SECTION("L2 weight decay") {
        Adam<TestType> adam(AdamOptions{.lr = 0.1, .weight_decay = 0.5});
        run_three_steps(adam,
                        {{{0.90000000099999999, -0.40000000044444445, 1.900000001},
                          {0.87717037748517368, -0.33466478656383825, 1.8114230211562217},
                          {0.83393042153392294, -0.28227084443953204, 1.7318564691186491}}},
                        tol);
    }
    SECTION("decoupled weight decay (AdamW)") {
        Adam<TestType> adam(AdamOptions{.lr = 0.1, .weight_decay = 0.5, .decoupled_weight_decay = true});
        run_three_steps(adam,
                        {{{0.85000000199999992, -0.37500000049999999, 1.8999999999999999},
                          {0.84411035414056534, -0.29899654330395553, 1.7305863179940035},
                          {0.82439769170884547, -0.24301275156239563, 1.5886962326454386}}},
                        tol);
    }
    SECTION("other betas and eps") {
        Adam<TestType> adam(AdamOptions{.lr = 0.01, .beta1 = 0.5, .beta2 = 0.9, .eps = 1e-3});
        run_three_steps(adam,
                        {{{0.99001996007984028, -0.49000499750124937, 2.0},
                          {0.99623921311476027, -0.48640630037785965, 1.9908148544484092},
                          {0.99868800558980342, -0.48498489342657969, 1.9861930323065122}}},
                        tol);
    }
}

TEST_CASE("Adam: set_lr changes the next step only", "[nn][adam]") {
    Adam<double> adam(AdamOptions{.lr = 0.1});
    std::vector<double> p{0.0}, g{1.0};
    adam.step(p, g);
    REQUIRE(p[0] == Approx(-0.1 / (1.0 + 1e-8)).epsilon(1e-14));
    adam.set_lr(0.01);
    REQUIRE(adam.lr() == 0.01);
    adam.step(p, g);  // constant gradient: m_hat = v_hat = 1, step = lr / (1 + eps)
    REQUIRE(p[0] == Approx(-0.11 / (1.0 + 1e-8)).epsilon(1e-14));
    REQUIRE_THROWS_AS(adam.set_lr(-1.0), InvalidArgument);
    REQUIRE(adam.lr() == 0.01);
}

TEST_CASE("Adam: invalid options, sizes and gradients are errors", "[nn][adam]") {
    REQUIRE_THROWS_WITH(Adam<float>(AdamOptions{.lr = 0.0}), Catch::Contains("lr"));
    REQUIRE_THROWS_WITH(Adam<float>(AdamOptions{.beta1 = 1.0}), Catch::Contains("beta1"));
    REQUIRE_THROWS_WITH(Adam<float>(AdamOptions{.beta2 = -0.1}), Catch::Contains("beta2"));
    REQUIRE_THROWS_WITH(Adam<float>(AdamOptions{.eps = -1.0}), Catch::Contains("eps"));
    REQUIRE_THROWS_WITH(Adam<float>(AdamOptions{.weight_decay = std::numeric_limits<double>::quiet_NaN()}),
                        Catch::Contains("weight_decay"));

    Adam<float> adam;
    std::vector<float> p(4, 1.0f), g3(3, 1.0f), g4(4, 1.0f), p5(5, 1.0f), g5(5, 1.0f);
    REQUIRE_THROWS_AS(adam.step(p, g3), ShapeError);
    adam.step(p, g4);
    REQUIRE_THROWS_WITH(adam.step(p5, g5), Catch::Contains("sized for 4"));

    const std::vector<float> before = p;
    const VectorF m_before = adam.first_moment();
    g4[2] = std::numeric_limits<float>::quiet_NaN();
    REQUIRE_THROWS_AS(adam.step(p, g4), NumericError);
    REQUIRE(p == before);
    REQUIRE(adam.first_moment() == m_before);
    REQUIRE(adam.steps() == 1);
}

TEST_CASE("Adam: save/load resumes bit-identically", "[nn][adam][serialize]") {
    const auto dir = std::filesystem::temp_directory_path() / "mpirl_test_nn";
    std::filesystem::create_directories(dir);
    const auto path = dir / "adam.bin";

    Adam<float> a(AdamOptions{.lr = 0.05, .beta1 = 0.8, .weight_decay = 0.01, .decoupled_weight_decay = true});
    std::vector<float> p{1.0f, 2.0f, -3.0f}, g{0.3f, -0.2f, 0.1f};
    a.step(p, g);
    a.step(p, g);
    ArchiveWriter w;
    a.save(w, "opt");
    w.save(path, "MPIRLOPT", 1);

    Adam<float> b;
    ArchiveReader r(path, "MPIRLOPT", 1, 1);
    b.load(r, "opt");
    r.expect_end();
    REQUIRE(b.steps() == 2);
    REQUIRE(b.options().beta1 == 0.8);
    REQUIRE(b.options().decoupled_weight_decay);
    std::vector<float> p2 = p;
    a.step(p, g);
    b.step(p2, g);
    REQUIRE(p == p2);

    SECTION("a double archive does not load into a float optimiser") {
        Adam<double> d;
        std::vector<double> pd{1.0}, gd{1.0};
        d.step(pd, gd);
        ArchiveWriter wd;
        d.save(wd, "opt");
        wd.save(path, "MPIRLOPT", 1);
        ArchiveReader rd(path, "MPIRLOPT", 1, 1);
        Adam<float> f;
        REQUIRE_THROWS_AS(f.load(rd, "opt"), FormatError);
        REQUIRE(f.steps() == 0);
    }
    SECTION("moments of different lengths are rejected") {
        ArchiveWriter wb;
        wb.write_f64("opt.adam.lr", 1e-3);
        wb.write_f64("opt.adam.beta1", 0.9);
        wb.write_f64("opt.adam.beta2", 0.999);
        wb.write_f64("opt.adam.eps", 1e-8);
        wb.write_f64("opt.adam.weight_decay", 0.0);
        wb.write_bool("opt.adam.decoupled_weight_decay", false);
        wb.write_i64("opt.adam.steps", 3);
        const std::vector<float> m{1, 2, 3}, v{1, 2};
        wb.write_span("opt.adam.m", m.data(), m.size());
        wb.write_span("opt.adam.v", v.data(), v.size());
        wb.save(path, "MPIRLOPT", 1);
        ArchiveReader rb(path, "MPIRLOPT", 1, 1);
        Adam<float> f;
        REQUIRE_THROWS_WITH(f.load(rb, "opt"), Catch::Contains("opt.adam.v"));
    }
}

TEST_CASE("Adam: the SIMD updates round exactly like the scalar reference", "[nn][adam]") {
    const Index n = 1003;  // not a multiple of the vector widths
    Rng rng(6);
    std::vector<float> p(n), g(n), m(n), v(n);
    for (Index i = 0; i < n; ++i) {
        p[std::size_t(i)] = float(rng.normal());
        g[std::size_t(i)] = float(rng.normal());
        m[std::size_t(i)] = float(0.1 * rng.normal());
        v[std::size_t(i)] = float(rng.uniform(0.0, 0.01));
    }
    for (float l2 : {0.0f, 0.01f}) {
        const nn::detail::AdamStepCoeffs<float> k{0.9f, 0.1f, 0.999f, 0.001f, 3e-3f, 1.2f, 1e-8f, l2};
        auto run = [&](auto&& update) {
            std::vector<float> pp = p, mm = m, vv = v;
            update(pp.data(), g.data(), mm.data(), vv.data(), n, k);
            pp.insert(pp.end(), mm.begin(), mm.end());
            pp.insert(pp.end(), vv.begin(), vv.end());
            return pp;
        };
        const auto ref = run([](auto... a) { nn::detail::adam_update_reference<float>(a...); });
        // The Eigen fallback rounds differently (no fma, fast sqrt): equal up to
    // float rounding of terms of size ~1.
        const auto eig = run([](auto... a) { nn::detail::adam_update_eigen(a...); });
        for (std::size_t i = 0; i < ref.size(); ++i) REQUIRE(eig[i] == Approx(ref[i]).epsilon(1e-5).margin(1e-6));
#ifdef MPIRL_NN_SIMD_DISPATCH
        if (nn::detail::cpu_simd_level() != nn::detail::SimdLevel::Baseline)
            REQUIRE(run([](auto... a) { nn::detail::adam_update_avx2(a...); }) == ref);
        if (nn::detail::cpu_simd_level() == nn::detail::SimdLevel::Avx512)
            REQUIRE(run([](auto... a) { nn::detail::adam_update_avx512(a...); }) == ref);
        if (nn::detail::cpu_simd_level() != nn::detail::SimdLevel::Baseline)
            REQUIRE(run([](auto... a) { nn::detail::adam_update<float>(a...); }) == ref);
#endif
    }
}
