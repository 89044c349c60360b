// Throughput of the RL layer on the PointGoal sanity environment with the
// default networks (2x256 ReLU): the PPO update alone (2048 samples, 10
// epochs, minibatch 64: the case benchmarks/pytorch/bench_ppo_update.py
// times in PyTorch), PPO's whole loop (collect + label + update) and SAC's
// whole loop (one gradient step of batch 256 per environment step), each on
// one thread and on two (policy / value nets, or the twin critics, in parallel).
#include <benchmark/benchmark.h>

#include <mpirl/core/reward_model.hpp>
#include <mpirl/envs/sanity.hpp>
#include <mpirl/rl/ppo.hpp>
#include <mpirl/rl/sac.hpp>

namespace {

using mpirl::EnvironmentReward;
using mpirl::Index;
using mpirl::Rng;
using Env = mpirl::envs::PointGoal<float>;

constexpr Index kRollout = 2048;
constexpr Index kEnvs = 8;

mpirl::rl::PpoConfig ppo_config(int threads) {
    mpirl::rl::PpoConfig c;  // default 2x256 networks, 10 epochs
    c.minibatch_size = 64;
    c.threads = threads;
    return c;
}

void BM_PpoUpdate(benchmark::State& state) {
    const int threads = static_cast<int>(state.range(0));
    Rng rng(1);
    const Env env;
    mpirl::rl::Ppo<float> ppo(env.obs_dim(), env.act_dim(), ppo_config(threads), rng);
    mpirl::rl::VecEnv<Env> vec(env, kEnvs);
    EnvironmentReward<float> reward;
    auto rollout = ppo.collect(vec, kRollout, rng);
    ppo.label(rollout, reward, rng);
    for (auto _ : state) {
        const auto st = ppo.update(rollout, rng);
        benchmark::DoNotOptimize(st.policy_loss);
    }
    state.SetItemsProcessed(state.iterations() * kRollout);  // samples of the rollout (x10 epochs)
    state.counters["updates_per_s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_PpoUpdate)->ArgName("threads")->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

// The fine-tuning preset (state-dependent log-std, tanh-squashed Gaussian,
// adaptive KL, rollout advantage normalisation) at BM_PpoUpdate's 10 epochs
// of minibatch 64, so the two compare per gradient step; terms:1 adds the BC
// term (128 demo pairs per minibatch) and the KL to the reference policy.
void BM_PpoUpdateFineTuning(benchmark::State& state) {
    Rng rng(1);
    const Env env;
    mpirl::rl::PpoConfig c = mpirl::rl::fine_tuning_ppo_config();
    c.epochs = 10;
    c.minibatch_size = 64;
    if (state.range(0) == 1) {
        c.bc_coef = 0.1;
        c.ref_kl_coef = 0.1;
    }
    mpirl::rl::Ppo<float> ppo(env.obs_dim(), env.act_dim(), c, rng);
    mpirl::rl::VecEnv<Env> vec(env, kEnvs);
    EnvironmentReward<float> reward;
    auto rollout = ppo.collect(vec, kRollout, rng);
    ppo.label(rollout, reward, rng);
    ppo.set_demonstrations(rollout.obs, rollout.env_actions);
    for (auto _ : state) {
        const auto st = ppo.update(rollout, rng);
        benchmark::DoNotOptimize(st.policy_loss);
    }
    state.SetItemsProcessed(state.iterations() * kRollout);
}
BENCHMARK(BM_PpoUpdateFineTuning)->ArgName("terms")->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_PpoCollect(benchmark::State& state) {
    Rng rng(2);
    const Env env;
    mpirl::rl::Ppo<float> ppo(env.obs_dim(), env.act_dim(), ppo_config(1), rng);
    mpirl::rl::VecEnv<Env> vec(env, kEnvs);
    mpirl::rl::Rollout<float> rollout;
    for (auto _ : state) {
        ppo.collect(vec, kRollout, rng, rollout);
        benchmark::DoNotOptimize(rollout.values.data());
    }
    state.SetItemsProcessed(state.iterations() * kRollout);
}
BENCHMARK(BM_PpoCollect)->Unit(benchmark::kMillisecond)->UseRealTime();

// Whole loop: env steps per second of collect + label + update.
void BM_PpoLoop(benchmark::State& state) {
    const int threads = static_cast<int>(state.range(0));
    Rng rng(3);
    const Env env;
    mpirl::rl::Ppo<float> ppo(env.obs_dim(), env.act_dim(), ppo_config(threads), rng);
    mpirl::rl::VecEnv<Env> vec(env, kEnvs);
    EnvironmentReward<float> reward;
    for (auto _ : state) ppo.learn(vec, {kRollout, kRollout}, reward, rng);
    state.SetItemsProcessed(state.iterations() * kRollout);
}
BENCHMARK(BM_PpoLoop)->ArgName("threads")->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

// Whole loop: env steps per second with one gradient step (batch 256) per
// env step, after a warm-up that fills the buffer.
void BM_SacLoop(benchmark::State& state) {
    const int threads = static_cast<int>(state.range(0));
    Rng rng(4);
    const Env env;
    mpirl::rl::SacConfig c;  // default 2x256 networks, batch 256, utd 1
    c.threads = threads;
    c.learning_starts = 1000;
    mpirl::rl::Sac<float> sac(env.obs_dim(), env.act_dim(), c, rng);
    mpirl::rl::VecEnv<Env> vec(env, 1);
    EnvironmentReward<float> reward;
    sac.learn(vec, c.learning_starts, reward, rng);
    constexpr Index kChunk = 64;
    for (auto _ : state) sac.learn(vec, kChunk, reward, rng);
    state.SetItemsProcessed(state.iterations() * kChunk);
    state.counters["gradient_steps"] = static_cast<double>(sac.gradient_steps());
}
BENCHMARK(BM_SacLoop)->ArgName("threads")->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
