// The demo encoder's cost: a 2-layer LSTM (input 34, hidden 128) over
// 500-step sequences, forward and forward+backward with the loss on the top
// layer's last hidden state. benchmarks/pytorch/bench_nn_lstm.py times the
// same work with torch.nn.LSTM under the same benchmark names; see
// docs/benchmarks.md ("NN: LSTM") for the side-by-side table.
#include <benchmark/benchmark.h>

#include <mpirl/core/rng.hpp>
#include <mpirl/core/types.hpp>
#include <mpirl/nn/lstm.hpp>

#include <vector>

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

void set_counters(benchmark::State& state, const Setup& s) {
    mpirl::Index steps = 0;
    for (const auto& x : s.seqs) steps += x.cols();
    state.counters["seq_steps/s"] =
        benchmark::Counter(static_cast<double>(steps), benchmark::Counter::kIsIterationInvariantRate);
}

void BM_LstmForward(benchmark::State& state) {
    Setup s(state.range(0));
    for (auto _ : state) benchmark::DoNotOptimize(s.lstm.forward(s.seqs).data());
    set_counters(state, s);
}

void BM_LstmForwardBackward(benchmark::State& state) {
    Setup s(state.range(0));
    for (auto _ : state) {
        s.lstm.zero_grad();
        s.lstm.forward(s.seqs);
        s.lstm.backward(s.d_last);
        benchmark::DoNotOptimize(s.lstm.gradients().data());
    }
    set_counters(state, s);
}

// The discriminator's case: distinct demos of unequal lengths (250..500
// steps), batched together; no PyTorch counterpart.
void BM_LstmForwardBackwardRagged(benchmark::State& state) {
    Setup s(state.range(0), kSteps / 2);
    for (auto _ : state) {
        s.lstm.zero_grad();
        s.lstm.forward(s.seqs);
        s.lstm.backward(s.d_last);
        benchmark::DoNotOptimize(s.lstm.gradients().data());
    }
    set_counters(state, s);
}

}  // namespace

BENCHMARK(BM_LstmForward)->ArgName("batch")->Arg(1)->Arg(16)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_LstmForwardBackward)->ArgName("batch")->Arg(1)->Arg(16)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_LstmForwardBackwardRagged)->ArgName("batch")->Arg(16)->Unit(benchmark::kMillisecond);

BENCHMARK_MAIN();
