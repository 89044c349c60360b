// Block Stacking speed: environment steps per second for one environment
// (random actions through step and the allocation-free step_into, and the
// scripted expert acting), a plain array of 16
// environments, and rl::VecEnv over 16 (one and two threads); plus heap
// allocations per step (the returned observation should be the only one).
// The single-environment loop also resets every 500 steps (one allocation).
#include <benchmark/benchmark.h>

#include <mpirl/envs/block_stacking.hpp>
#include <mpirl/envs/block_stacking_expert.hpp>
#include <mpirl/rl/vec_env.hpp>

#include <atomic>
#include <cstdlib>
#include <vector>

// Counting malloc (glibc only): this program interposes malloc, calloc and
// realloc to count heap allocations per step. Eigen allocates with malloc,
// not operator new, so counting operator new alone would miss them. Never
// done in the library itself.
namespace {
std::atomic<long long> g_allocations{-1};  // -1: counting unavailable on this C library
}
#if defined(__GLIBC__)
extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void __libc_free(void*);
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
void free(void* p) noexcept { __libc_free(p); }
}
#endif

namespace {

using mpirl::Index;
using mpirl::Rng;
using mpirl::envs::BlockStacking;
using mpirl::envs::BlockStackingExpert;

// A fixed table of uniform random actions, cycled, so action generation
// stays out of the measurement.
std::vector<mpirl::VectorD> random_actions(std::size_t n, std::uint64_t seed) {
    Rng rng(seed);
    std::vector<mpirl::VectorD> out(n, mpirl::VectorD(3));
    for (auto& a : out)
        for (Index i = 0; i < 3; ++i) a(i) = rng.uniform(-1.0, 1.0);
    return out;
}

void BM_BlockStacking_Step(benchmark::State& state) {
    BlockStacking env;
    Rng rng(1);
    env.reset(rng);
    const auto actions = random_actions(4096, 2);
    std::size_t k = 0;
    long long steps = 0;
    const long long alloc0 = g_allocations.load();
    for (auto _ : state) {
        auto r = env.step(actions[k++ & 4095]);
        benchmark::DoNotOptimize(r.obs.data());
        if (r.truncated || r.terminated) env.reset(rng);
        ++steps;
    }
    state.SetItemsProcessed(steps);
    if (alloc0 >= 0)
        state.counters["allocs_per_step"] =
            benchmark::Counter(static_cast<double>(g_allocations.load() - alloc0) / static_cast<double>(steps));
}
BENCHMARK(BM_BlockStacking_Step);

void BM_BlockStacking_StepInto(benchmark::State& state) {
    BlockStacking env;
    Rng rng(1);
    env.reset(rng);
    const auto actions = random_actions(4096, 2);
    mpirl::VectorD obs(env.obs_dim());
    std::size_t k = 0;
    long long steps = 0;
    const long long alloc0 = g_allocations.load();
    for (auto _ : state) {
        auto r = env.step_into(actions[k++ & 4095], obs);
        benchmark::DoNotOptimize(obs.data());
        if (r.truncated || r.terminated) env.reset(rng);
        ++steps;
    }
    state.SetItemsProcessed(steps);
    if (alloc0 >= 0)
        state.counters["allocs_per_step"] =
            benchmark::Counter(static_cast<double>(g_allocations.load() - alloc0) / static_cast<double>(steps));
}
BENCHMARK(BM_BlockStacking_StepInto);

void BM_BlockStacking_ExpertStep(benchmark::State& state) {
    BlockStacking env;
    BlockStackingExpert expert;
    Rng rng(1);
    env.reset(rng);
    expert.reset(env, rng);
    long long steps = 0;
    for (auto _ : state) {
        auto r = env.step(expert.act(env, rng));
        benchmark::DoNotOptimize(r.obs.data());
        if (r.truncated || r.terminated) {
            env.reset(rng);
            expert.reset(env, rng);
        }
        ++steps;
    }
    state.SetItemsProcessed(steps);
}
BENCHMARK(BM_BlockStacking_ExpertStep);

void BM_BlockStacking_Array16(benchmark::State& state) {
    std::vector<BlockStacking> envs(16);
    Rng rng(1);
    for (auto& e : envs) e.reset(rng);
    const auto actions = random_actions(4096, 3);
    std::size_t k = 0;
    for (auto _ : state) {
        for (auto& e : envs) {
            auto r = e.step(actions[k++ & 4095]);
            benchmark::DoNotOptimize(r.obs.data());
            if (r.truncated || r.terminated) e.reset(rng);
        }
    }
    state.SetItemsProcessed(static_cast<long long>(state.iterations()) * 16);
}
BENCHMARK(BM_BlockStacking_Array16);

void BM_BlockStacking_VecEnv16(benchmark::State& state) {
    mpirl::rl::VecEnvOptions opt;
    opt.threads = static_cast<int>(state.range(0));
    opt.record_episodes = state.range(1) != 0;
    mpirl::rl::VecEnv<BlockStacking> vec(BlockStacking{}, 16, opt);
    Rng rng(1);
    vec.reset(rng);
    std::vector<mpirl::MatrixD> actions(64, mpirl::MatrixD(3, 16));
    for (auto& a : actions) rng.fill_uniform(a, -1.0, 1.0);
    std::size_t k = 0;
    for (auto _ : state) {
        const auto& r = vec.step(actions[k++ & 63]);
        benchmark::DoNotOptimize(r.obs.data());
        if (opt.record_episodes) {
            auto eps = vec.take_episodes();
            benchmark::DoNotOptimize(eps.data());
        }
    }
    state.SetItemsProcessed(static_cast<long long>(state.iterations()) * 16);
}
BENCHMARK(BM_BlockStacking_VecEnv16)->ArgNames({"threads", "record"})->Args({1, 0})->Args({2, 0})->Args({1, 1});

void BM_BlockStacking_Reset(benchmark::State& state) {
    BlockStacking env;
    Rng rng(1);
    for (auto _ : state) {
        auto obs = env.reset(rng);
        benchmark::DoNotOptimize(obs.data());
    }
    state.SetItemsProcessed(static_cast<long long>(state.iterations()));
}
BENCHMARK(BM_BlockStacking_Reset);

}  // namespace

BENCHMARK_MAIN();
