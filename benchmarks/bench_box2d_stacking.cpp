// needs: box2d
// Speed of Box2D Block Stacking: environment steps per second under random
// and expert actions (episode resets included), the cost of a reset (a world
// rebuild), how a step scales with the Box2D substeps, and rendering.
// Two other modes feed docs/environments/box2d_stacking.md: `--render_png=FILE` writes
// three frames of the expert benchmark's episode side by side, and
// `--success_rates=N` prints the expert's (clean and noisy) and no-skill
// policies' success rates over N seeded episodes per task.
#include <benchmark/benchmark.h>

#include <mpirl/envs/box2d/stacking.hpp>
#include <mpirl/envs/box2d/stacking_expert.hpp>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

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

// Grasped, carried and stacked frames of the target task's expert episode
// from seed 2 (the StepExpert scenario), side by side.
int render_figure(const std::string& path) {
    Box2DBlockStacking env;
    Box2DStackingExpert expert;
    Rng rng(2);
    VectorD obs = env.reset(rng);
    expert.reset(env, rng);
    using Stage = Box2DStackingExpert::Stage;
    const Stage wanted[3] = {Stage::Carry, Stage::CarryOver, Stage::Hover};
    // A frame 6 steps into Carry and into CarryOver, and the first of Hover.
    const int delay[3] = {6, 6, 1};
    std::vector<mpirl::Image> frames;
    int in_stage = 0;
    for (mpirl::Index t = 0; t < env.horizon() && frames.size() < 3; ++t) {
        obs = env.step(expert.act(obs, rng)).obs;
        if (expert.stage() == wanted[frames.size()] && ++in_stage >= delay[frames.size()]) {
            frames.push_back(env.render(400));
            in_stage = 0;
        }
    }
    if (frames.size() != 3) {
        std::fprintf(stderr, "render_figure: the expert episode did not reach every stage\n");
        return 1;
    }
    const int w = frames[0].width(), h = frames[0].height(), gap = 6;
    mpirl::Image fig(3 * w + 2 * gap, h, mpirl::colors::white);
    for (int k = 0; k < 3; ++k)
        for (int y = 0; y < h; ++y)
            std::memcpy(fig.data() + (static_cast<std::size_t>(y) * fig.width() + static_cast<std::size_t>(k * (w + gap))) * 3,
                        frames[static_cast<std::size_t>(k)].data() + static_cast<std::size_t>(y) * w * 3,
                        static_cast<std::size_t>(w) * 3);
    mpirl::write_png(path, fig);
    std::printf("wrote %s (%dx%d)\n", path.c_str(), fig.width(), fig.height());
    return 0;
}

enum class Actor { Expert, NoisyExpert, Random, Still };

struct Rates {
    double success = 0;     ///< fraction of episodes with a success at any step
    double at_horizon = 0;  ///< fraction still successful at the last step
    double first_step = 0;  ///< mean first-success step of the successful episodes
};

// Success over `episodes` seeded episodes of `task`, run to the horizon.
Rates success_rate(mpirl::Index task, Actor actor, int episodes) {
    Box2DStackingOptions o;
    o.random_gripper_start = actor == Actor::NoisyExpert;
    Box2DBlockStacking env(o, task);
    mpirl::envs::Box2DStackingExpertOptions eo;
    eo.noise_std = actor == Actor::NoisyExpert ? 0.1 : 0.0;
    Box2DStackingExpert expert(eo);
    int wins = 0, held = 0;
    double first_sum = 0.0;
    for (int ep = 0; ep < episodes; ++ep) {
        Rng rng(1000003ULL * static_cast<std::uint64_t>(task) + static_cast<std::uint64_t>(ep));
        VectorD obs = env.reset(rng);
        expert.reset(env, rng);
        VectorD a = VectorD::Zero(3);
        mpirl::Index first = -1;
        bool last = false;
        for (mpirl::Index t = 0; t < env.horizon(); ++t) {
            if (actor == Actor::Random) rng.fill_uniform(a, -1.0, 1.0);
            else if (actor != Actor::Still) a = expert.act(obs, rng);
            const auto r = env.step(a);
            obs = r.obs;
            if (r.success && first < 0) first = t + 1;
            last = r.success;
        }
        if (first >= 0) {
            ++wins;
            first_sum += static_cast<double>(first);
        }
        held += last;
    }
    return {static_cast<double>(wins) / episodes, static_cast<double>(held) / episodes,
            wins > 0 ? first_sum / wins : 0.0};
}

int print_success_rates(int episodes) {
    if (episodes < 1) {
        std::fprintf(stderr, "--success_rates: need a positive number of episodes\n");
        return 1;
    }
    std::printf("%-18s %8s %8s %8s %8s %8s %8s\n", "task", "expert", "at end", "1st step", "noisy", "random",
                "still");
    double sums[5] = {0, 0, 0, 0, 0};
    for (mpirl::Index t = 0; t < 20; ++t) {
        const Rates e = success_rate(t, Actor::Expert, episodes);
        const double n = success_rate(t, Actor::NoisyExpert, episodes).success;
        const double r = success_rate(t, Actor::Random, episodes).success;
        const double s = success_rate(t, Actor::Still, episodes).success;
        std::printf("%-18s %8.3f %8.3f %8.1f %8.3f %8.3f %8.3f\n", BlockStacking::task_name(t).c_str(), e.success,
                    e.at_horizon, e.first_step, n, r, s);
        std::fflush(stdout);
        sums[0] += e.success;
        sums[1] += e.at_horizon;
        sums[2] += n;
        sums[3] += r;
        sums[4] += s;
    }
    std::printf("%-18s %8.3f %8.3f %8s %8.3f %8.3f %8.3f\n", "mean", sums[0] / 20, sums[1] / 20, "", sums[2] / 20,
                sums[3] / 20, sums[4] / 20);
    return 0;
}

}  // namespace

int main(int argc, char** argv) {
    const std::string render = "--render_png=", rates = "--success_rates=";
    for (int i = 1; i < argc; ++i) {
        if (std::strncmp(argv[i], render.c_str(), render.size()) == 0) return render_figure(argv[i] + render.size());
        if (std::strncmp(argv[i], rates.c_str(), rates.size()) == 0)
            return print_success_rates(std::atoi(argv[i] + rates.size()));
    }
    benchmark::Initialize(&argc, argv);
    if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
    benchmark::RunSpecifiedBenchmarks();
    benchmark::Shutdown();
    return 0;
}
