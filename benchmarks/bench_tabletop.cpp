// needs: box2d
// Speed of the Box2D tabletop suite: environment steps per second per task
// with every factor of variation on and exactly three distractors (random
// actions and the scripted expert; episode resets included), the cost of a
// reset (a world rebuild), and heap allocations per step (the returned
// observation should be the only one; step_into has none).
#include <benchmark/benchmark.h>

#include <mpirl/envs/box2d/tabletop.hpp>
#include <mpirl/envs/box2d/tabletop_expert.hpp>

#include <atomic>
#include <cstdlib>
#include <string>
#include <vector>

// Allocation counting (glibc): malloc is interposed for this program only.
// Box2D and Eigen both allocate through malloc.
namespace {
std::atomic<long long> g_mallocs{-1};
}
#if defined(__GLIBC__)
extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* malloc(std::size_t n) noexcept {
    if (g_mallocs.load(std::memory_order_relaxed) >= 0) g_mallocs.fetch_add(1, std::memory_order_relaxed);
    return __libc_malloc(n);
}
void* calloc(std::size_t n, std::size_t s) noexcept {
    if (g_mallocs.load(std::memory_order_relaxed) >= 0) g_mallocs.fetch_add(1, std::memory_order_relaxed);
    return __libc_calloc(n, s);
}
void* realloc(void* p, std::size_t n) noexcept {
    if (g_mallocs.load(std::memory_order_relaxed) >= 0) g_mallocs.fetch_add(1, std::memory_order_relaxed);
    return __libc_realloc(p, n);
}
}
#endif

namespace {

using mpirl::Rng;
using mpirl::Vector;
using mpirl::envs::FactorConfig;
using mpirl::envs::TabletopEnv;
using mpirl::envs::TabletopExpert;
using mpirl::envs::TabletopOptions;

/// The benchmark scenario: all factors on, three distractors every episode.
TabletopOptions scenario() {
    TabletopOptions o;
    o.factors = FactorConfig::all();
    o.factors.distractors.train.min_count = o.factors.distractors.train.max_count = 3;
    return o;
}

std::vector<Vector<double>> random_actions(std::size_t n) {
    Rng rng(123);
    std::vector<Vector<double>> a(n, Vector<double>(3));
    for (auto& v : a)
        for (int i = 0; i < 3; ++i) v(i) = rng.uniform(-1.0, 1.0);
    return a;
}

void count_mallocs_start() {
#if defined(__GLIBC__)
    g_mallocs.store(0);
#endif
}
long long count_mallocs_stop() { return g_mallocs.exchange(-1); }

void step_random(benchmark::State& state, const std::string& task, bool into) {
    TabletopEnv env(task, scenario());
    const auto actions = random_actions(1024);
    Rng rng(1);
    env.reset(rng);
    Vector<double> obs(env.obs_dim());
    std::size_t k = 0;
    long long steps = 0, resets = 0;
    count_mallocs_start();
    for (auto _ : state) {
        const auto& a = actions[k++ & 1023];
        const auto r = into ? env.step_into(a, obs) : env.step(a);
        benchmark::DoNotOptimize(r.reward);
        ++steps;
        if (r.truncated || r.terminated) {
            const long long so_far = g_mallocs.exchange(-1);  // a reset rebuilds the world: not counted
            env.reset(rng);
            g_mallocs.store(so_far);
            ++resets;
        }
    }
    const long long mallocs = count_mallocs_stop();
    state.SetItemsProcessed(steps);
    if (mallocs >= 0) state.counters["mallocs/step"] = static_cast<double>(mallocs) / static_cast<double>(steps);
    state.counters["resets"] = static_cast<double>(resets);
}

void step_expert(benchmark::State& state, const std::string& task) {
    TabletopEnv env(task, scenario());
    TabletopExpert expert;
    Rng rng(1);
    env.reset(rng);
    long long steps = 0, successes = 0, episodes = 0;
    for (auto _ : state) {
        const auto r = env.step(expert.act(env));
        ++steps;
        if (r.truncated || r.terminated) {
            successes += env.episode_success();
            ++episodes;
            env.reset(rng);
        }
    }
    state.SetItemsProcessed(steps);
    if (episodes > 0) state.counters["expert_success"] = static_cast<double>(successes) / static_cast<double>(episodes);
}

void reset_only(benchmark::State& state, const std::string& task) {
    TabletopEnv env(task, scenario());
    Rng rng(1);
    for (auto _ : state) benchmark::DoNotOptimize(env.reset(rng).data());
    state.SetItemsProcessed(state.iterations());
}

}  // namespace

int main(int argc, char** argv) {
    for (const auto& task : TabletopEnv::all_task_names()) {
        benchmark::RegisterBenchmark(("step_random/" + task).c_str(), step_random, task, false);
        benchmark::RegisterBenchmark(("step_into_random/" + task).c_str(), step_random, task, true);
        benchmark::RegisterBenchmark(("step_expert/" + task).c_str(), step_expert, task);
        benchmark::RegisterBenchmark(("reset/" + task).c_str(), reset_only, task);
    }
    benchmark::Initialize(&argc, argv);
    if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
    benchmark::RunSpecifiedBenchmarks();
    benchmark::Shutdown();
    return 0;
}
