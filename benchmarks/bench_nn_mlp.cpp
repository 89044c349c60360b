// MLP 30 -> 256 -> 256 -> 4 on one thread: train step (zero_grad, forward,
// MSE, backward, Adam) at batch 64, 128 and 2048; forward alone at batch 1;
// and the machine's single-core FP32 SGEMM rate at 1024^3 measured in this
// binary, to judge the MLP's products against. benchmarks/pytorch/bench_nn_mlp.py
// runs the same cases in PyTorch; benchmarks/run_nn_vs_pytorch.sh compares them.
#include <benchmark/benchmark.h>

#include <mpirl/nn/adam.hpp>
#include <mpirl/nn/detail/gemm.hpp>
#include <mpirl/nn/detail/sgemm.hpp>
#include <mpirl/nn/loss.hpp>
#include <mpirl/nn/mlp.hpp>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <vector>

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#endif


namespace {

using mpirl::Index;

// Google Benchmark reports the mean time of an iteration. On a shared
// machine that mean carries every preemption, while the PyTorch side times
// each call and keeps the median; to compare like with like, each iteration
// is also timed alone and the median reported as the counter wall_median_us.
class IterationTimes {
public:
    explicit IterationTimes(const benchmark::State& state) { t_.reserve(static_cast<std::size_t>(state.max_iterations)); }
    void start() { t0_ = std::chrono::steady_clock::now(); }
    void stop() { t_.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0_).count()); }
    void report(benchmark::State& state) {
        if (t_.empty()) return;
        auto mid = t_.begin() + static_cast<std::ptrdiff_t>(t_.size() / 2);
        std::nth_element(t_.begin(), mid, t_.end());
        state.counters["wall_median_us"] = *mid;
    }

private:
    std::vector<double> t_;
    std::chrono::steady_clock::time_point t0_;
};
using mpirl::MatrixF;
using mpirl::nn::Activation;

constexpr Index kIn = 30, kHidden = 256, kOut = 4;

// Multiply-adds of one forward pass per sample.
constexpr double kMacsPerSample = double(kIn * kHidden + kHidden * kHidden + kHidden * kOut);

void train_step(benchmark::State& state, Activation act) {
    const Index batch = state.range(0);
    mpirl::Rng rng(1);
    mpirl::nn::Mlp<float> net(kIn, {kHidden, kHidden}, kOut, act, Activation::Identity, rng);
    mpirl::nn::Adam<float> opt(mpirl::nn::AdamOptions{.lr = 1e-4});
    MatrixF x(kIn, batch), target(kOut, batch), grad;
    rng.fill_normal(x);
    rng.fill_normal(target);
    IterationTimes times(state);
    for (auto _ : state) {
        times.start();
        net.zero_grad();
        const float loss = mpirl::nn::mse(net.forward(x), target, grad);
        net.accumulate_gradients(grad);
        opt.step(net.parameters(), net.gradients());
        benchmark::DoNotOptimize(loss);
        times.stop();
    }
    times.report(state);
    // forward 2 flops per MAC, weight gradients the same, input gradients of
    // layers 2 and 3 (layer 1's is skipped, as PyTorch skips it).
    const double flops = double(batch) * 2.0 *
                         (2.0 * kMacsPerSample + double(kHidden * kHidden + kHidden * kOut));
    state.counters["GFLOPS"] = benchmark::Counter(flops / 1e9, benchmark::Counter::kIsIterationInvariantRate);
}

void BM_MlpTrainStep(benchmark::State& state) { train_step(state, Activation::Relu); }
void BM_MlpTrainStepTanh(benchmark::State& state) { train_step(state, Activation::Tanh); }

void forward(benchmark::State& state, Activation act) {
    const Index batch = state.range(0);
    mpirl::Rng rng(1);
    mpirl::nn::Mlp<float> net(kIn, {kHidden, kHidden}, kOut, act, Activation::Identity, rng);
    MatrixF x(kIn, batch);
    rng.fill_normal(x);
    IterationTimes times(state);
    for (auto _ : state) {
        times.start();
        const MatrixF& y = net.forward(x);
        benchmark::DoNotOptimize(y.data());
        benchmark::ClobberMemory();
        times.stop();
    }
    times.report(state);
    state.counters["GFLOPS"] = benchmark::Counter(2.0 * kMacsPerSample * double(batch) / 1e9,
                                                  benchmark::Counter::kIsIterationInvariantRate);
}

void BM_MlpForward(benchmark::State& state) { forward(state, Activation::Relu); }
void BM_MlpForwardTanh(benchmark::State& state) { forward(state, Activation::Tanh); }

// C = A B with 1024 x 1024 float matrices through the same product routine
// the layers use (mpirl's SIMD kernels; OpenBLAS in an MPIRL_USE_BLAS build).
void BM_Sgemm1024(benchmark::State& state) {
    const Index n = 1024;
    MatrixF a = MatrixF::Random(n, n), b = MatrixF::Random(n, n), c(n, n);
    for (auto _ : state) {
        mpirl::nn::detail::matmul_nn<float>(a, b, c, false);
        benchmark::DoNotOptimize(c.data());
        benchmark::ClobberMemory();
    }
    state.counters["GFLOPS"] = benchmark::Counter(2.0 * double(n) * double(n) * double(n) / 1e9,
                                                  benchmark::Counter::kIsIterationInvariantRate);
}

// The products of one batch-128 train step alone, as the layers issue them:
// forward W X (256x128x256), weight gradient dZ X^T (256x256x128), input
// gradient W^T dZ (256x128x256).
void BM_LayerProduct(benchmark::State& state) {
    const int kind = static_cast<int>(state.range(0));
    const Index m = 256, n = kind == 1 ? 256 : 128, k = kind == 1 ? 128 : 256;
    MatrixF a = MatrixF::Random(kind == 2 ? k : m, kind == 2 ? m : k);
    MatrixF b = MatrixF::Random(kind == 1 ? n : k, kind == 1 ? k : n);
    MatrixF c = MatrixF::Zero(m, n);
    for (auto _ : state) {
        if (kind == 0) mpirl::nn::detail::matmul_nn<float>(a, b, c, false);
        if (kind == 1) mpirl::nn::detail::matmul_nt<float>(a, b, c, true);
        if (kind == 2) mpirl::nn::detail::matmul_tn<float>(a, b, c, false);
        benchmark::DoNotOptimize(c.data());
        benchmark::ClobberMemory();
    }
    state.SetLabel(kind == 0 ? "W X" : kind == 1 ? "dZ X^T (accumulate)" : "W^T dZ");
    state.counters["GFLOPS"] = benchmark::Counter(2.0 * double(m * n * k) / 1e9,
                                                  benchmark::Counter::kIsIterationInvariantRate);
}

// The same product by Eigen's own kernel, which the default -O3 build
// compiles for baseline x86-64 (SSE2); OpenBLAS in an MPIRL_USE_BLAS build.
void BM_SgemmEigen1024(benchmark::State& state) {
    const Index n = 1024;
    MatrixF a = MatrixF::Random(n, n), b = MatrixF::Random(n, n), c(n, n);
    for (auto _ : state) {
        c.noalias() = a * b;
        benchmark::DoNotOptimize(c.data());
        benchmark::ClobberMemory();
    }
    state.counters["GFLOPS"] = benchmark::Counter(2.0 * double(n) * double(n) * double(n) / 1e9,
                                                  benchmark::Counter::kIsIterationInvariantRate);
}

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
// The core's peak FP32 rate: 24 independent chains of 512-bit fmas (two
// fmas per cycle need 8+ in flight), nothing else. The roof every product
// above is measured against.
__attribute__((target("avx512f,fma"))) float fma_peak_avx512(std::int64_t iters, float seed) {
    __m512 acc[24];
    for (int i = 0; i < 24; ++i) acc[i] = _mm512_set1_ps(seed + 0.001f * static_cast<float>(i));
    const __m512 a = _mm512_set1_ps(0.999f), b = _mm512_set1_ps(1e-4f);
    for (std::int64_t it = 0; it < iters; ++it) {
#pragma GCC unroll 24
        for (int i = 0; i < 24; ++i) acc[i] = _mm512_fmadd_ps(acc[i], a, b);
    }
    __m512 sum = acc[0];
    for (int i = 1; i < 24; ++i) sum = _mm512_add_ps(sum, acc[i]);
    alignas(64) float out[16];
    _mm512_store_ps(out, sum);
    return out[0];
}

void BM_FmaPeakAvx512(benchmark::State& state) {
    if (!__builtin_cpu_supports("avx512f")) {
        state.SkipWithError("no AVX-512 on this CPU");
        return;
    }
    const std::int64_t iters = 1 << 20;
    float seed = 0.5f;
    for (auto _ : state) {
        benchmark::DoNotOptimize(seed);  // else the pure call is hoisted out of the loop
        benchmark::DoNotOptimize(fma_peak_avx512(iters, seed));
    }
    state.counters["GFLOPS"] = benchmark::Counter(double(iters) * 24 * 16 * 2 / 1e9,
                                                  benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_FmaPeakAvx512)->Unit(benchmark::kMillisecond);
#endif

}  // namespace

BENCHMARK(BM_SgemmEigen1024)->Unit(benchmark::kMillisecond)->MinTime(1.0);
BENCHMARK(BM_Sgemm1024)->Unit(benchmark::kMillisecond)->MinTime(1.0);
BENCHMARK(BM_LayerProduct)->ArgName("kind")->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_MlpTrainStep)->ArgName("batch")->Arg(64)->Arg(128)->Arg(2048)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_MlpTrainStepTanh)->ArgName("batch")->Arg(64)->Arg(128)->Arg(2048)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_MlpForward)->ArgName("batch")->Arg(1)->Arg(128)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_MlpForwardTanh)->ArgName("batch")->Arg(1)->Arg(128)->Unit(benchmark::kMicrosecond);

int main(int argc, char** argv) {
    benchmark::AddCustomContext("mpirl_sgemm_kernels",
                                mpirl::nn::detail::simd_level_name(mpirl::nn::detail::sgemm_level()));
#ifdef EIGEN_USE_BLAS
    benchmark::AddCustomContext("mpirl_products", "Eigen with EIGEN_USE_BLAS");
#else
    benchmark::AddCustomContext("mpirl_products", "mpirl sgemm");
#endif
    benchmark::Initialize(&argc, argv);
    if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
    benchmark::RunSpecifiedBenchmarks();
    benchmark::Shutdown();
    return 0;
}
