// Maze2D speed: steps per second of one environment (step returning the
// observation, and the allocation-free step_into), of a ball pressed into
// walls (every step resolves contacts), of the waypoint expert acting, and
// of a plain array of N environments stepped in a loop; plus heap
// allocations per step.
#include <benchmark/benchmark.h>

#include <mpirl/envs/maze2d.hpp>
#include <mpirl/envs/maze2d_expert.hpp>
#include <mpirl/rl/vec_env.hpp>

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <vector>

// Heap allocations are counted by wrapping glibc's malloc family (Eigen
// allocates with malloc, so counting operator new would miss them). This is
// a benchmark-only device; the library never does it.
namespace {
std::atomic<long long> g_mallocs{-1};  // stays -1 where the wrap is unavailable
}
#if defined(__GLIBC__)
extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* malloc(std::size_t size) noexcept {
    g_mallocs.fetch_add(1, std::memory_order_relaxed);
    return __libc_malloc(size);
}
void* calloc(std::size_t count, std::size_t size) noexcept {
    g_mallocs.fetch_add(1, std::memory_order_relaxed);
    return __libc_calloc(count, size);
}
void* realloc(void* ptr, std::size_t size) noexcept {
    g_mallocs.fetch_add(1, std::memory_order_relaxed);
    return __libc_realloc(ptr, size);
}
}
#endif

namespace {

using mpirl::Index;
using mpirl::Rng;
using mpirl::envs::Maze2D;

constexpr std::size_t kActions = 4096;  // power of two: cycled with a mask

// Uniform random actions drawn once, so drawing them is not measured.
std::vector<Eigen::Vector2d> action_table(std::uint64_t seed) {
    Rng rng(seed);
    std::vector<Eigen::Vector2d> out(kActions);
    for (auto& a : out) a = {rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)};
    return out;
}

void report_allocations(benchmark::State& state, long long before, long long steps) {
    if (before < 0 || steps == 0) return;
    state.counters["allocs_per_step"] =
        static_cast<double>(g_mallocs.load(std::memory_order_relaxed) - before) / static_cast<double>(steps);
}

// step(): the StepResult owns a fresh observation vector each step.
void BM_Maze2D_Step(benchmark::State& state) {
    Maze2D env;
    Rng rng(1);
    env.reset(rng);
    const auto actions = action_table(2);
    std::size_t k = 0;
    long long steps = 0;
    const long long before = g_mallocs.load();
    for (auto _ : state) {
        auto r = env.step(actions[k++ & (kActions - 1)]);
        benchmark::DoNotOptimize(r.obs.data());
        if (r.truncated || r.terminated) env.reset(rng);
        ++steps;
    }
    state.SetItemsProcessed(steps);
    report_allocations(state, before, steps);
}
BENCHMARK(BM_Maze2D_Step);

// step_into(): the observation goes into a caller-owned vector.
void step_into_loop(benchmark::State& state, Maze2D env) {
    Rng rng(1);
    env.reset(rng);
    const auto actions = action_table(2);
    Eigen::VectorXd obs(env.obs_dim());
    std::size_t k = 0;
    long long steps = 0;
    const long long before = g_mallocs.load();
    for (auto _ : state) {
        const auto r = env.step_into(actions[k++ & (kActions - 1)], obs);
        benchmark::DoNotOptimize(obs.data());
        if (r.truncated) {
            env.reset(rng);  // allocates the returned observation: once per 1500 steps
        }
        ++steps;
    }
    state.SetItemsProcessed(steps);
    report_allocations(state, before, steps);
}
void BM_Maze2D_StepInto(benchmark::State& state) { step_into_loop(state, Maze2D()); }
BENCHMARK(BM_Maze2D_StepInto);

// The same with the geodesic reward: two corridor distances per step.
void BM_Maze2D_StepIntoGeodesic(benchmark::State& state) {
    mpirl::envs::Maze2DOptions o;
    o.reward = mpirl::envs::Maze2DReward::Geodesic;
    step_into_loop(state, Maze2D(o));
}
BENCHMARK(BM_Maze2D_StepIntoGeodesic);

// Worst case for the collision code: the ball is driven into a wall or a
// corner on every step, so each step computes and resolves contacts.
void BM_Maze2D_StepIntoWallContact(benchmark::State& state) {
    Maze2D env;
    Rng rng(1);
    env.reset(rng);
    Eigen::VectorXd obs(env.obs_dim());
    const Eigen::Vector2d push(1.0, 1.0);
    long long steps = 0, contacts = 0;
    for (auto _ : state) {
        const auto r = env.step_into(push, obs);
        benchmark::DoNotOptimize(obs.data());
        contacts += env.last_contacts();
        if (r.truncated) env.reset(rng);
        ++steps;
    }
    state.SetItemsProcessed(steps);
    state.counters["contacts_per_step"] = static_cast<double>(contacts) / static_cast<double>(steps);
}
BENCHMARK(BM_Maze2D_StepIntoWallContact);

// The waypoint expert choosing every action (replans at each reset).
void BM_Maze2D_ExpertStep(benchmark::State& state) {
    Maze2D env;
    mpirl::envs::Maze2DExpert expert;
    Rng rng(1);
    env.reset(rng);
    Eigen::VectorXd obs(env.obs_dim());
    long long steps = 0;
    for (auto _ : state) {
        const auto r = env.step_into(expert.act(env, rng), obs);
        benchmark::DoNotOptimize(obs.data());
        if (r.truncated) {
            env.set_task((env.task() + 1) % env.num_tasks());
            env.reset(rng);
        }
        ++steps;
    }
    state.SetItemsProcessed(steps);
}
BENCHMARK(BM_Maze2D_ExpertStep);

// N environments stepped one after another, each writing its column of an
// obs_dim x N batch (what a vectorised rollout does on one thread).
void BM_Maze2D_Array(benchmark::State& state) {
    const auto n = static_cast<std::size_t>(state.range(0));
    std::vector<Maze2D> envs(n);
    Rng rng(1);
    for (auto& e : envs) e.reset(rng);
    Eigen::MatrixXd batch(envs.front().obs_dim(), static_cast<Index>(n));
    Eigen::VectorXd obs(envs.front().obs_dim());
    const auto actions = action_table(3);
    std::size_t k = 0;
    for (auto _ : state) {
        for (std::size_t i = 0; i < n; ++i) {
            const auto r = envs[i].step_into(actions[k++ & (kActions - 1)], obs);
            batch.col(static_cast<Index>(i)) = obs;
            if (r.truncated) envs[i].reset(rng);
        }
        benchmark::DoNotOptimize(batch.data());
    }
    state.SetItemsProcessed(static_cast<long long>(state.iterations()) * static_cast<long long>(n));
}
BENCHMARK(BM_Maze2D_Array)->Arg(1)->Arg(16)->Arg(64)->Arg(256);

// The library's vectorised environment: 16 Maze2D in lockstep, uniform
// random actions (drawn once), auto-reset at the horizon; with record = 1 it
// also keeps whole episodes, handed over by take_episodes() as a rollout
// collector does.
void BM_Maze2D_VecEnv16(benchmark::State& state) {
    mpirl::rl::VecEnvOptions opt;
    opt.threads = static_cast<int>(state.range(0));
    opt.record_episodes = state.range(1) != 0;
    mpirl::rl::VecEnv<Maze2D> vec(Maze2D{}, 16, opt);
    Rng rng(1);
    vec.reset(rng);
    std::vector<mpirl::MatrixD> actions(64, mpirl::MatrixD(2, 16));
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
BENCHMARK(BM_Maze2D_VecEnv16)->ArgNames({"threads", "record"})->Args({1, 0})->Args({2, 0})->Args({1, 1});

}  // namespace

BENCHMARK_MAIN();
