// The demo encoder's cost: a 2-layer LSTM (input 34, hidden 128) over
// 500-step sequences, forward and forward+backward with the loss on the top
// layer's last hidden state. benchmarks/pytorch/bench_nn_lstm.py times the
// same work with torch.nn.LSTM under the same benchmark names; see
// docs/benchmarks.md ("NN: LSTM") for the side-by-side table. The counter
// allocs_per_call checks that a forward (+ backward) on a batch of the size
// seen before allocates nothing.
#include <benchmark/benchmark.h>

#include <mpirl/core/rng.hpp>
#include <mpirl/core/types.hpp>
#include <mpirl/nn/lstm.hpp>

#include <atomic>
#include <cstdlib>
#include <vector>

// Heap allocations are counted by interposing glibc's malloc family (Eigen
// allocates with malloc, so counting operator new would miss them); this
// program only, never the library.
namespace {
std::atomic<long long> g_allocations{0};
bool g_counting = false;
}  // namespace
#if defined(__GLIBC__)
extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* malloc(std::size_t n) noexcept {
    g_allocations.fetch_add(1, std::memory_order_relaxed);
    return __libc_malloc(n);
}
void* calloc(std::size_t a, std::size_t b) noexcept {
    g_allocations.fetch_add(1, std::memory_order_relaxed);
    return __libc_calloc(a, b);
}
void* realloc(void* p, std::size_t n) noexcept {
    g_allocations.fetch_add(1, std::memory_order_relaxed);
    return __libc_realloc(p, n);
}
}
namespace {
const bool g_counting_init = (g_counting = true);
}  // namespace
#endif

namespace {

constexpr mpirl::Index kInput = 34, kHidden = 128, kLayers = 2, kSteps = 500;

struct Setup {
    mpirl::Rng rng{1};
    mpirl::nn::Lstm<float> lstm{kInput, kHidden, kLayers, rng};
    std::vector<mpirl::MatrixF> seqs;
    mpirl::MatrixF d_last;  // loss = sum(d_last .* h_last)

    explicit Setup(mpirl::Index batch, mpirl::Index min_length = kSteps) {
        for (mpirl::Index j = 0; j < batch; ++j) {
            // Lengths spread evenly over [min_length, kSteps].
            const mpirl::Index len =
                batch > 1 ? min_length + (kSteps - min_length) * j / (batch - 1) : kSteps;
            mpirl::MatrixF x(kInput, len);
            rng.fill_normal(x);
            seqs.push_back(x);
        }
        d_last.resize(kHidden, batch);
        rng.fill_normal(d_last);
    }
};

void set_counters(benchmark::State& state, const Setup& s, long long allocs) {
    mpirl::Index steps = 0;
    for (const auto& x : s.seqs) steps += x.cols();
    state.counters["seq_steps/s"] =
        benchmark::Counter(static_cast<double>(steps), benchmark::Counter::kIsIterationInvariantRate);
    if (g_counting)
        state.counters["allocs_per_call"] =
            benchmark::Counter(static_cast<double>(allocs), benchmark::Counter::kAvgIterations);
}

void forward_backward(Setup& s) {
    s.lstm.zero_grad();
    s.lstm.forward(s.seqs);
    s.lstm.backward(s.d_last);
    benchmark::DoNotOptimize(s.lstm.gradients().data());
}

void BM_LstmForward(benchmark::State& state) {
    Setup s(state.range(0));
    s.lstm.forward(s.seqs);  // sizes the workspaces
    const long long a0 = g_allocations.load();
    for (auto _ : state) benchmark::DoNotOptimize(s.lstm.forward(s.seqs).data());
    set_counters(state, s, g_allocations.load() - a0);
}

void BM_LstmForwardBackward(benchmark::State& state) {
    Setup s(state.range(0));
    forward_backward(s);
    const long long a0 = g_allocations.load();
    for (auto _ : state) forward_backward(s);
    set_counters(state, s, g_allocations.load() - a0);
}

// The discriminator's case: distinct demos of unequal lengths (250..500
// steps), batched together; no PyTorch counterpart.
void BM_LstmForwardBackwardRagged(benchmark::State& state) {
    Setup s(state.range(0), kSteps / 2);
    forward_backward(s);
    const long long a0 = g_allocations.load();
    for (auto _ : state) forward_backward(s);
    set_counters(state, s, g_allocations.load() - a0);
}

}  // namespace

BENCHMARK(BM_LstmForward)->ArgName("batch")->Arg(1)->Arg(16)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_LstmForwardBackward)->ArgName("batch")->Arg(1)->Arg(16)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_LstmForwardBackwardRagged)->ArgName("batch")->Arg(16)->Unit(benchmark::kMillisecond);

BENCHMARK_MAIN();
