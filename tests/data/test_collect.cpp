// collect / record_episode: recording an expert in a multi-task environment,
// seeds that replay episodes, action noise, keeping only successes.
#include <catch2/catch.hpp>

#include <mpirl/data/collect.hpp>
#include <mpirl/data/dataset.hpp>

#include "point_env.hpp"

using namespace mpirl;
using mpirl_test::PointEnv;

namespace {

auto expert = [](const PointEnv<double>& env, const VectorD& obs, Rng& rng) {
    return mpirl_test::point_expert(env, obs, rng);
};

struct CountingExpert {
    int resets = 0;
    void reset(const PointEnv<double>&, Rng&) { ++resets; }
    VectorD operator()(const PointEnv<double>& env, const VectorD& obs, Rng& rng) const {
        return mpirl_test::point_expert(env, obs, rng);
    }
};

// An environment that never ends an episode.
struct EndlessEnv {
    using Scalar = double;
    Index obs_dim() const { return 1; }
    Index act_dim() const { return 1; }
    VectorD reset(Rng&) { return VectorD::Zero(1); }
    StepResult<double> step(const VectorD&) { return {VectorD::Zero(1), 0.0, false, false, false}; }
};

}  // namespace

static_assert(data::ExpertFor<decltype(expert), PointEnv<double>>);
static_assert(data::ExpertFor<CountingExpert, PointEnv<double>>);
static_assert(!data::ExpertFor<int, PointEnv<double>>);

TEST_CASE("collect: the expert's demos reach the task's target and run to the horizon", "[data][collect]") {
    PointEnv<double> env(40);
    env.set_task(3);
    Rng rng(10);
    const auto res = data::collect(env, expert, 12, rng);
    REQUIRE(res.demos.size() == 12);
    REQUIRE(res.episodes_run == 12);
    REQUIRE(res.success_rate() == 1.0);
    for (const auto& d : res.demos) {
        REQUIRE(d.task_id() == 3);
        REQUIRE(d.length() == 40);
        REQUIRE(d.truncations().back());
        REQUIRE(d.success());
        // Holding the goal after success, as the episode conventions ask.
        REQUIRE(std::hypot(d.observations()(0, 40) - 1.0, d.observations()(1, 40) + 1.0) < 0.1);
    }
    data::TaskDataset<double> ds(std::vector<data::Trajectory<double>>(res.demos.begin(), res.demos.end()));
    REQUIRE(ds.num_transitions() == 480);
}

TEST_CASE("collect: one seed fixes the collection and each seed replays its episode", "[data][collect]") {
    PointEnv<double> env;
    env.set_task(1);
    Rng a(77), b(77);
    data::CollectOptions opt;
    opt.action_noise = 0.3;
    const auto ra = data::collect(env, expert, 5, a, opt);
    const auto rb = data::collect(env, expert, 5, b, opt);
    for (std::size_t i = 0; i < 5; ++i) REQUIRE(ra.demos[i] == rb.demos[i]);
    REQUIRE_FALSE(ra.demos[0] == ra.demos[1]);
    const auto replay = data::record_episode(env, expert, ra.demos[3].seed(), opt);
    REQUIRE(replay == ra.demos[3]);
}

TEST_CASE("collect: action noise perturbs the executed and recorded actions within [-1, 1]", "[data][collect]") {
    PointEnv<double> env;
    Rng rng(3);
    const std::uint64_t seed = rng();
    const auto clean = data::record_episode(env, expert, seed);
    data::CollectOptions opt;
    opt.action_noise = 0.5;
    const auto noisy = data::record_episode(env, expert, seed, opt);
    REQUIRE(clean.observation(0) == noisy.observation(0));  // same start: same seed
    REQUIRE((clean.actions() - noisy.actions()).norm() > 1.0);
    REQUIRE(noisy.actions().cwiseAbs().maxCoeff() <= 1.0);
    // The recorded actions are the executed ones: replaying them reproduces
    // the observations.
    PointEnv<double> env2;
    Rng r(seed);
    env2.reset(r);
    for (Index t = 0; t < noisy.length(); ++t)
        REQUIRE(env2.step(noisy.action(t)).obs == noisy.observation(t + 1));
}

TEST_CASE("collect: successful_only drops failures and stops at max_attempts", "[data][collect]") {
    // With 15 steps the expert reaches the target only from nearby starts.
    PointEnv<double> env(15);
    Rng rng(1);
    const auto all = data::collect(env, expert, 40, rng);
    REQUIRE(all.success_rate() > 0.2);
    REQUIRE(all.success_rate() < 0.8);

    data::CollectOptions opt;
    opt.successful_only = true;
    Rng rng2(1);
    const auto kept = data::collect(env, expert, 5, rng2, opt);
    REQUIRE(kept.demos.size() == 5);
    REQUIRE(kept.episodes_run > 5);  // failures were run and dropped
    REQUIRE(kept.successes == 5);
    for (const auto& d : kept.demos) REQUIRE(d.success());

    opt.max_attempts = 4;
    Rng rng3(1);
    const auto capped = data::collect(env, expert, 10, rng3, opt);
    REQUIRE(capped.episodes_run == 4);
    REQUIRE(static_cast<Index>(capped.demos.size()) == capped.successes);
    REQUIRE(capped.demos.size() < 4);
}

TEST_CASE("collect: the expert's reset hook runs once per episode", "[data][collect]") {
    PointEnv<double> env;
    CountingExpert e;
    Rng rng(2);
    data::collect(env, e, 4, rng);
    REQUIRE(e.resets == 4);
}

TEST_CASE("collect: bad experts, options and endless episodes are errors", "[data][collect]") {
    PointEnv<double> env;
    Rng rng(1);
    auto wrong = [](const PointEnv<double>&, const VectorD&, Rng&) { return VectorD::Zero(3).eval(); };
    REQUIRE_THROWS_WITH(data::collect(env, wrong, 1, rng), Catch::Contains("returned 3") && Catch::Contains("expects 2"));
    data::CollectOptions bad;
    bad.action_noise = -1;
    REQUIRE_THROWS_AS(data::collect(env, expert, 1, rng, bad), InvalidArgument);
    REQUIRE_THROWS_AS(data::collect(env, expert, -1, rng), InvalidArgument);

    EndlessEnv endless;
    auto zero = [](const EndlessEnv&, const VectorD&, Rng&) { return VectorD::Zero(1).eval(); };
    data::CollectOptions cap;
    cap.max_steps = 50;
    REQUIRE_THROWS_WITH(data::collect(endless, zero, 1, rng, cap), Catch::Contains("50 steps"));
}

TEST_CASE("Trajectory: cast converts the scalar type and keeps the flags", "[data][trajectory]") {
    PointEnv<double> env;
    Rng rng(4);
    const auto d = data::collect(env, expert, 1, rng).demos.front();
    const data::Trajectory<float> f = d.cast<float>();
    REQUIRE(f.observations() == d.observations().cast<float>());
    REQUIRE(f.truncations() == d.truncations());
    REQUIRE(f.seed() == d.seed());
    REQUIRE(f.success() == d.success());
    REQUIRE(f.cast<double>().actions() == d.actions().cast<float>().cast<double>());
}
