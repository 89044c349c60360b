// MPIRL's cost per iteration on LARGE Maze2D at the paper's sizes (rollout
// of 2000 steps over 8 environments, LSTM 2 x 128 demo encoder, D and P
// heads 2 x 256, PPO 2 x 256; 2 target demos and 3 x 200 pool demos of 1500
// steps, recorded once by the waypoint expert). Stage 1 (BC, D and P
// pretraining) runs in the setup, outside the timing.
//
// BM_MpirlIteration: one stage-2 iteration per benchmark iteration, with the
// mean seconds of each phase (collect, store, label, policy_update,
// disc_update, prox_update, relabel: the "time/<phase>" diagnostics the
// method writes) as counters, and env steps per second of the whole
// iteration. train() is called with a callback that stops it after one
// iteration; train() then evaluates the policy once (one episode), which is
// left out of the timing (manual time, from the call to the callback).
//
// BM_MpirlRun: 20 iterations (40k env steps) of the default configuration
// with the paper's evaluation (10 episodes at 0, 20k and 40k steps):
// whole-run env steps per second, evaluation included.
//
// BM_GailDiscUpdate, BM_MpirlDiscUpdate: one discriminator step, without and
// with the gradient penalty (its cost is a second forward and the double
// back-propagation through the head).
#include <benchmark/benchmark.h>

#include <mpirl/data/collect.hpp>
#include <mpirl/envs/maze2d.hpp>
#include <mpirl/envs/maze2d_expert.hpp>
#include <mpirl/irl/mpirl.hpp>

#include <array>
#include <chrono>
#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <utility>

namespace {

using mpirl::Index;
using Env = mpirl::envs::Maze2DF;
using Method = mpirl::irl::Mpirl<Env>;
using Clock = std::chrono::steady_clock;

constexpr Index kTarget = 0;
constexpr Index kTargetDemos = 2;
constexpr Index kPoolDemos = 200;
constexpr std::array<const char*, 7> kPhases = {"collect",    "store",       "label",  "policy_update",
                                                "disc_update", "prox_update", "relabel"};

const Env& large_maze() {
    static const Env env(mpirl::envs::Maze2DOptions::preset("large"));
    return env;
}

/// The demos, recorded once per process (as examples/maze2d_mpirl.cpp does).
const mpirl::data::MultiTaskDataset<float>& demos() {
    static const mpirl::data::MultiTaskDataset<float> data = [] {
        Env env = large_maze();
        mpirl::envs::Maze2DExpert expert;
        auto act = [&expert](const Env& e, const mpirl::VectorF&, mpirl::Rng& r) { return expert.act(e, r); };
        mpirl::data::MultiTaskDataset<float> d;
        for (Index t = 0; t < env.num_tasks(); ++t) {
            env.set_task(t);
            mpirl::Rng rng(101 + static_cast<std::uint64_t>(t));
            for (auto& demo : mpirl::data::collect(env, act, t == kTarget ? kTargetDemos : kPoolDemos, rng).demos)
                d.add(std::move(demo));
        }
        return d;
    }();
    return data;
}

mpirl::irl::MpirlConfig paper_config() {
    mpirl::irl::MpirlConfig cfg;  // the paper's networks, rollout 2000, 8 envs
    cfg.proximity_data.gamma = 1.0 / static_cast<double>(large_maze().options().horizon);
    return cfg;
}

/// A pretrained method whose first iteration (with the critic warm-up) has
/// run, shared by every run of BM_MpirlIteration in this process so stage 1
/// is paid once; each run continues its training.
struct IterationFixture {
    std::unique_ptr<Method> method;
    bool stop_after_iteration = true;
    Clock::time_point iteration_end;
    mpirl::irl::IterationInfo last;

    IterationFixture() {
        mpirl::irl::MpirlConfig cfg = paper_config();
        cfg.train.total_steps = std::numeric_limits<Index>::max();  // callbacks decide when to stop
        cfg.train.eval_interval = 0;
        cfg.train.eval_episodes = 1;
        method = std::make_unique<Method>(large_maze(), demos(), kTarget, cfg, mpirl::rl::PpoConfig{}, 0);
        method->add_callback([this](const mpirl::irl::IterationInfo& it) {
            iteration_end = Clock::now();
            if (it.iteration == 0) return false;  // the step-0 evaluation after stage 1
            last = it;
            return stop_after_iteration;
        });
        method->train();  // stage 1, the step-0 evaluation, iteration 1 (critic warm-up)
    }
};

void BM_MpirlIteration(benchmark::State& state) {
    static IterationFixture fx;
    Method& m = *fx.method;
    const Index rollout = m.train_options().rollout_steps;
    std::array<double, kPhases.size()> phase_sum{};
    double iteration_sum = 0.0;
    Index iterations = 0;
    for (auto _ : state) {
        const Index before = m.iteration();
        const auto t0 = Clock::now();
        m.train();  // one iteration, then one evaluation episode (not timed)
        if (m.iteration() != before + 1) {
            state.SkipWithError("train() did not run exactly one iteration");
            break;
        }
        const double seconds = std::chrono::duration<double>(fx.iteration_end - t0).count();
        state.SetIterationTime(seconds);
        iteration_sum += seconds;
        ++iterations;
        for (std::size_t k = 0; k < kPhases.size(); ++k) {
            const auto it = fx.last.diagnostics.find(std::string("time/") + kPhases[k]);
            if (it != fx.last.diagnostics.end()) phase_sum[k] += it->second;
        }
    }
    if (iterations == 0) return;
    const double n = static_cast<double>(iterations);
    for (std::size_t k = 0; k < kPhases.size(); ++k) state.counters[std::string(kPhases[k]) + "_s"] = phase_sum[k] / n;
    double phases = 0.0;
    for (double s : phase_sum) phases += s;
    state.counters["phases_s"] = phases / n;
    state.counters["iteration_s"] = iteration_sum / n;
    state.counters["env_steps_per_s"] = static_cast<double>(rollout) * n / iteration_sum;
    state.counters["policy_states"] = static_cast<double>(m.proximity_data().num_policy_states());
}
BENCHMARK(BM_MpirlIteration)->Unit(benchmark::kMillisecond)->UseManualTime();

/// One discriminator step of GAIL's D(s, a) (2 x 256 tanh, 128 target-demo
/// pairs against 128 pool pairs), without (arg 0) and with a gradient
/// penalty of that weight.
void BM_GailDiscUpdate(benchmark::State& state) {
    mpirl::Rng rng(3);
    mpirl::reward::DiscriminatorOptions o;
    o.grad_penalty = static_cast<double>(state.range(0));
    mpirl::reward::Discriminator<float> d(large_maze().obs_dim(), large_maze().act_dim(), o, rng);
    const auto pos = demos().task(kTarget).sample_pairs(128, rng);
    const auto neg = demos().task(1).sample_pairs(128, rng);
    d.fit_input_scaler(neg.obs, neg.act);
    for (auto _ : state) benchmark::DoNotOptimize(d.update(pos.obs, pos.act, neg.obs, neg.act, &rng).loss);
}
BENCHMARK(BM_GailDiscUpdate)->Arg(0)->Arg(10)->Unit(benchmark::kMillisecond);

/// One update of MPIRL's D(tau, s, a) as MPIRL draws it (update_from: per
/// task a demo through the LSTM, 64 positives and 64 negatives, half of them
/// policy pairs), without (arg 0) and with a gradient penalty.
void BM_MpirlDiscUpdate(benchmark::State& state) {
    mpirl::Rng rng(3);
    mpirl::reward::MultiTaskDiscriminatorOptions o;
    o.grad_penalty = static_cast<double>(state.range(0));
    mpirl::reward::MultiTaskDiscriminator<float> d(large_maze().obs_dim(), large_maze().act_dim(), o, rng);
    const auto policy = demos().task(2).sample_pairs(2000, rng);
    for (auto _ : state)
        benchmark::DoNotOptimize(d.update_from(demos(), &policy.obs, &policy.act, rng).loss);
}
BENCHMARK(BM_MpirlDiscUpdate)->Arg(0)->Arg(10)->Unit(benchmark::kMillisecond);

void BM_MpirlRun(benchmark::State& state) {
    constexpr Index kIterations = 20;
    demos();  // recorded outside the timing
    for (auto _ : state) {
        mpirl::irl::MpirlConfig cfg = paper_config();
        cfg.train.total_steps = kIterations * cfg.train.rollout_steps;
        cfg.train.eval_interval = 20'000;
        cfg.train.eval_episodes = 10;
        Method m(large_maze(), demos(), kTarget, cfg, mpirl::rl::PpoConfig{}, 0);
        Clock::time_point first_callback;
        Index evaluations = 0;
        m.add_callback([&](const mpirl::irl::IterationInfo& it) {
            if (it.iteration == 0) first_callback = Clock::now();  // after stage 1 and the step-0 evaluation
            if (it.evaluation) ++evaluations;
            return false;
        });
        const auto t0 = Clock::now();
        const mpirl::irl::EvalPoint last = m.train();
        const auto t1 = Clock::now();
        // One more evaluation of 10 episodes alone (it leaves the training
        // state untouched; its cost does not depend on the policy, since
        // episodes always run to the horizon).
        mpirl::Rng er(1);
        const auto e0 = Clock::now();
        benchmark::DoNotOptimize(m.evaluate(er, cfg.train.eval_episodes).success_rate);
        const double eval = std::chrono::duration<double>(Clock::now() - e0).count();
        const double whole = std::chrono::duration<double>(t1 - t0).count();
        const double stage2 = std::chrono::duration<double>(t1 - first_callback).count();
        state.SetIterationTime(stage2);
        state.counters["stage1_s"] = whole - stage2 - eval;
        state.counters["eval_s"] = eval;            // one evaluation (10 episodes of 1500 steps)
        state.counters["evaluations"] = static_cast<double>(evaluations);
        state.counters["stage2_s"] = stage2;        // 20 iterations and the evaluations at 20k and 40k
        state.counters["env_steps_per_s"] = static_cast<double>(m.env_steps()) / stage2;
        state.counters["env_steps_per_s_with_stage1"] = static_cast<double>(m.env_steps()) / whole;
        state.counters["final_success"] = last.success_rate;
    }
}
BENCHMARK(BM_MpirlRun)->Unit(benchmark::kSecond)->UseManualTime()->Iterations(1);

}  // namespace

BENCHMARK_MAIN();
