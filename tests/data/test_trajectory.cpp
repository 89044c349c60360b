// Trajectory: recording with begin/push, construction from arrays, validation.
#include <catch2/catch.hpp>

#include <mpirl/data/trajectory.hpp>

#include <limits>

#include "point_env.hpp"

using namespace mpirl;
using mpirl_test::PointEnv;

TEMPLATE_TEST_CASE("Trajectory: recording an episode keeps every step in order", "[data][trajectory]", float, double) {
    using S = TestType;
    PointEnv<S> env(100);
    env.set_task(2);
    Rng rng(5);
    data::Trajectory<S> tr;
    tr.set_task_id(env.task());
    tr.set_seed(5);
    const Vector<S> o0 = env.reset(rng);
    tr.begin(o0);
    std::vector<Vector<S>> obs{o0}, acts;
    std::vector<S> rewards;
    while (!tr.ended()) {
        Vector<S> a(2);
        rng.fill_uniform(a, -1, 1);
        const auto r = env.step(a);
        tr.push(a, r);
        obs.push_back(r.obs);
        acts.push_back(a);
        rewards.push_back(r.reward);
    }
    // 100 steps crosses the initial capacity, so growth preserved the data.
    REQUIRE(tr.length() == 100);
    REQUIRE(tr.obs_dim() == 4);
    REQUIRE(tr.act_dim() == 2);
    REQUIRE(tr.observations().cols() == 101);
    REQUIRE(tr.actions().cols() == 100);
    REQUIRE(tr.rewards().size() == 100);
    for (Index t = 0; t <= 100; ++t) REQUIRE(tr.observation(t) == obs[static_cast<std::size_t>(t)]);
    for (Index t = 0; t < 100; ++t) {
        REQUIRE(tr.action(t) == acts[static_cast<std::size_t>(t)]);
        REQUIRE(tr.rewards()(t) == rewards[static_cast<std::size_t>(t)]);
        REQUIRE_FALSE(tr.terminations()[static_cast<std::size_t>(t)]);
        REQUIRE(tr.truncations()[static_cast<std::size_t>(t)] == (t == 99));
    }
    REQUIRE(tr.task_id() == 2);
    REQUIRE(tr.seed() == 5);
    tr.validate();

    const data::Trajectory<S> copy = tr;
    tr.shrink_to_fit();
    REQUIRE(tr == copy);
}

TEST_CASE("Trajectory: success latches once the condition held at any step", "[data][trajectory]") {
    data::Trajectory<float> tr;
    tr.begin(VectorF::Zero(2));
    StepResult<float> r;
    r.obs = VectorF::Zero(2);
    r.success = true;
    tr.push(VectorF::Zero(1), r);
    r.success = false;
    tr.push(VectorF::Zero(1), r);
    REQUIRE(tr.success());
    REQUIRE(tr.first_success() == 0);
    r.success = true;
    tr.push(VectorF::Zero(1), r);
    REQUIRE(tr.first_success() == 0);  // the first one is kept
    REQUIRE(tr.cast<double>().first_success() == 0);
    tr.begin(VectorF::Zero(2));
    REQUIRE_FALSE(tr.success());
    REQUIRE(tr.first_success() == -1);
    REQUIRE(tr.length() == 0);
    r.success = false;
    for (int t = 0; t < 3; ++t) tr.push(VectorF::Zero(1), r);
    r.success = true;
    tr.push(VectorF::Zero(1), r);
    REQUIRE(tr.first_success() == 3);
    data::Trajectory<float> copy = tr;
    copy.set_first_success(1);
    REQUIRE_FALSE(copy == tr);
    REQUIRE_THROWS_WITH(copy.set_first_success(4), Catch::Contains("outside [-1, 4)"));
    REQUIRE_THROWS_AS(copy.set_first_success(-2), InvalidArgument);
    copy.set_first_success(-1);
    REQUIRE(copy.first_success() == -1);
}

TEST_CASE("Trajectory: push rejects bad steps with a clear error", "[data][trajectory]") {
    data::Trajectory<float> tr;
    StepResult<float> r;
    r.obs = VectorF::Zero(3);
    REQUIRE_THROWS_AS(tr.push(VectorF::Zero(2), r), StateError);

    tr.begin(VectorF::Zero(3));
    tr.push(VectorF::Zero(2), r);
    REQUIRE_THROWS_WITH(tr.push(VectorF::Zero(3), r), Catch::Contains("action must be 2x1"));
    StepResult<float> bad_obs = r;
    bad_obs.obs = VectorF::Zero(4);
    REQUIRE_THROWS_WITH(tr.push(VectorF::Zero(2), bad_obs), Catch::Contains("observation has 4 entries, expected 3"));
    StepResult<float> nan_obs = r;
    nan_obs.obs(1) = std::numeric_limits<float>::quiet_NaN();
    REQUIRE_THROWS_AS(tr.push(VectorF::Zero(2), nan_obs), NumericError);
    VectorF nan_act = VectorF::Zero(2);
    nan_act(0) = std::numeric_limits<float>::infinity();
    REQUIRE_THROWS_WITH(tr.push(nan_act, r), Catch::Contains("step 1") && Catch::Contains("action"));
    StepResult<float> nan_rew = r;
    nan_rew.reward = std::numeric_limits<float>::quiet_NaN();
    REQUIRE_THROWS_AS(tr.push(VectorF::Zero(2), nan_rew), NumericError);
    // Failed pushes leave the record untouched.
    REQUIRE(tr.length() == 1);

    StepResult<float> last = r;
    last.terminated = true;
    tr.push(VectorF::Zero(2), last);
    REQUIRE(tr.ended());
    REQUIRE_THROWS_WITH(tr.push(VectorF::Zero(2), r), Catch::Contains("episode ended"));

    REQUIRE_THROWS_AS(tr.begin(VectorF()), ShapeError);
    VectorF nan0 = VectorF::Zero(3);
    nan0(2) = std::numeric_limits<float>::quiet_NaN();
    REQUIRE_THROWS_AS(tr.begin(nan0), NumericError);
}

TEST_CASE("Trajectory: construction from arrays checks T+1 vs T", "[data][trajectory]") {
    const MatrixF obs = MatrixF::Ones(3, 5);
    const MatrixF act = MatrixF::Ones(2, 4);
    const VectorF rew = VectorF::Ones(4);
    const std::vector<bool> flags(4, false);
    const data::Trajectory<float> ok(obs, act, rew, flags, flags, true, 1, 99);
    REQUIRE(ok.length() == 4);
    REQUIRE(ok.success());
    REQUIRE(ok.task_id() == 1);
    REQUIRE(ok.seed() == 99);

    REQUIRE_THROWS_WITH(data::Trajectory<float>(obs, MatrixF::Ones(2, 5), rew, flags, flags),
                        Catch::Contains("actions") && Catch::Contains("expected shape 2x4"));
    REQUIRE_THROWS_WITH(data::Trajectory<float>(obs, act, VectorF::Ones(5), flags, flags), Catch::Contains("rewards"));
    REQUIRE_THROWS_WITH(data::Trajectory<float>(obs, act, rew, std::vector<bool>(3), flags),
                        Catch::Contains("terminations has 3 entries, expected 4"));
    REQUIRE_THROWS_WITH(data::Trajectory<float>(obs, act, rew, flags, std::vector<bool>(5)),
                        Catch::Contains("truncations has 5 entries"));
    REQUIRE_THROWS_AS(data::Trajectory<float>(MatrixF(3, 0), MatrixF(2, 0), VectorF(0), {}, {}), ShapeError);
    REQUIRE_THROWS_AS(data::Trajectory<float>(obs, act, rew, flags, flags, false, -1), InvalidArgument);
}

TEST_CASE("Trajectory: validate names the episode and the field", "[data][trajectory]") {
    MatrixF obs = MatrixF::Ones(3, 5);
    obs(1, 2) = std::numeric_limits<float>::quiet_NaN();
    const data::Trajectory<float> bad_obs(obs, MatrixF::Ones(2, 4), VectorF::Ones(4), std::vector<bool>(4),
                                    std::vector<bool>(4));
    REQUIRE_THROWS_AS(bad_obs.validate("demo 7"), NumericError);
    REQUIRE_THROWS_WITH(bad_obs.validate("demo 7"), Catch::Contains("demo 7") && Catch::Contains("observations"));

    VectorF rew = VectorF::Ones(4);
    rew(3) = std::numeric_limits<float>::infinity();
    const data::Trajectory<float> bad_rew(MatrixF::Ones(3, 5), MatrixF::Ones(2, 4), rew, std::vector<bool>(4),
                                    std::vector<bool>(4));
    REQUIRE_THROWS_WITH(bad_rew.validate("demo 2"), Catch::Contains("demo 2") && Catch::Contains("rewards"));

    REQUIRE_THROWS_WITH(data::Trajectory<float>().validate("demo 0"), Catch::Contains("demo 0") && Catch::Contains("empty"));
}

TEST_CASE("Trajectory: accessors check their index", "[data][trajectory]") {
    const auto tr = mpirl_test::make_trajectory<float>(3, 0, 1);
    REQUIRE_NOTHROW(tr.observation(3));
    REQUIRE_THROWS_AS(tr.observation(4), InvalidArgument);
    REQUIRE_THROWS_AS(tr.action(3), InvalidArgument);
    REQUIRE_THROWS_AS(tr.action(-1), InvalidArgument);
}
