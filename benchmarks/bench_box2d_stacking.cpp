// needs: box2d
// Speed of Box2D Block Stacking: environment steps per second under random
// and expert actions (episode resets included), the cost of a reset (a world
// rebuild), how a step scales with the Box2D substeps, and rendering.
#include <benchmark/benchmark.h>

#include <mpirl/envs/box2d/stacking.hpp>
#include <mpirl/envs/box2d/stacking_expert.hpp>

namespace {

using mpirl::Rng;
using mpirl::VectorD;
using mpirl::envs::BlockStacking;
using mpirl::envs::Box2DBlockStacking;
using mpirl::envs::Box2DStackingExpert;
using mpirl::envs::Box2DStackingOptions;

// Uniform random actions in [-1, 1]^3: the gripper wanders, bumps and
// pushes blocks. Arg: Box2D substeps per step (the default is 8).
void BM_Box2DStacking_StepRandom(benchmark::State& state) {
    Box2DStackingOptions o;
    o.substeps = static_cast<int>(state.range(0));
    Box2DBlockStacking env(o);
    Rng rng(1);
    env.reset(rng);
    VectorD a(3);
    for (auto _ : state) {
        rng.fill_uniform(a, -1.0, 1.0);
        const auto r = env.step(a);
        benchmark::DoNotOptimize(r.obs.data());
        if (r.truncated || r.terminated) env.reset(rng);
    }
    state.SetItemsProcessed(state.iterations());
    state.counters["steps/s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_Box2DStacking_StepRandom)->Arg(4)->Arg(8)->Arg(16);

// The scripted expert on the target task: grasp, carry, stack, then hover
// to the horizon (the demonstration-collection workload).
void BM_Box2DStacking_StepExpert(benchmark::State& state) {
    Box2DBlockStacking env;
    Box2DStackingExpert expert;
    Rng rng(2);
    VectorD obs = env.reset(rng);
    expert.reset(env, rng);
    for (auto _ : state) {
        const auto r = env.step(expert.act(obs, rng));
        obs = r.obs;
        if (r.truncated || r.terminated) {
            obs = env.reset(rng);
            expert.reset(env, rng);
        }
    }
    state.SetItemsProcessed(state.iterations());
    state.counters["steps/s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_Box2DStacking_StepExpert);

// A reset: layout draw plus building a fresh b2World (11 bodies, 4 joints).
void BM_Box2DStacking_Reset(benchmark::State& state) {
    Box2DBlockStacking env;
    Rng rng(3);
    for (auto _ : state) benchmark::DoNotOptimize(env.reset(rng).data());
    state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_Box2DStacking_Reset);

// A 520-pixel-wide side view (the default render size).
void BM_Box2DStacking_Render(benchmark::State& state) {
    Box2DBlockStacking env;
    Rng rng(4);
    env.reset(rng);
    for (auto _ : state) {
        const mpirl::Image img = env.render();
        benchmark::DoNotOptimize(img.data());
    }
}
BENCHMARK(BM_Box2DStacking_Render);

}  // namespace

BENCHMARK_MAIN();
