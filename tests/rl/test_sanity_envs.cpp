// The analytic sanity environments: dynamics, rewards, success, experts,
// multi-task goals and checkpoints.
#include <catch2/catch.hpp>

#include <mpirl/envs/sanity.hpp>

#include <filesystem>

using namespace mpirl;
using envs::KeyDoor;
using envs::KeyDoorOptions;
using envs::PointGoal;
using envs::PointGoalOptions;
using envs::SanityReward;

TEST_CASE("PointGoal: kinematics, dense and sparse reward, truncation at the horizon", "[rl][envs]") {
    PointGoalOptions opt;
    opt.horizon = 5;
    PointGoal<double> env(opt);
    Rng rng(3);
    const VectorD o0 = env.reset(rng);
    REQUIRE(o0.size() == 4);
    REQUIRE(o0.head(2) == env.position());
    REQUIRE(o0.tail(2) == env.goal());
    VectorD a(2);
    a << 0.5, -3.0;  // the second component is clipped to -1
    const VectorD p0 = env.position();
    const auto r = env.step(a);
    REQUIRE(env.position()(0) == Approx(std::clamp(p0(0) + 0.05, -1.0, 1.0)));
    REQUIRE(env.position()(1) == Approx(std::clamp(p0(1) - 0.1, -1.0, 1.0)));
    REQUIRE(r.reward == Approx(-(env.position() - env.goal()).norm()));
    REQUIRE_FALSE(r.truncated);
    for (int t = 1; t < 4; ++t) REQUIRE_FALSE(env.step(a).truncated);
    const auto last = env.step(a);
    REQUIRE(last.truncated);
    REQUIRE_FALSE(last.terminated);
    REQUIRE_THROWS_AS(env.step(a), StateError);

    opt.reward = SanityReward::Sparse;
    opt.horizon = 50;
    PointGoal<double> sparse(opt);
    sparse.reset(rng);
    bool reached = false;
    for (int t = 0; t < 50; ++t) {
        const auto s = sparse.step(sparse.expert_action());
        REQUIRE(s.reward == (s.success ? 1.0 : 0.0));
        reached = reached || s.success;
    }
    REQUIRE(reached);  // the greedy expert always arrives within the horizon
}

TEST_CASE("PointGoal: goals lie around the current task's centre, observe_goal off hides them", "[rl][envs]") {
    PointGoalOptions opt;
    opt.num_tasks = 4;
    opt.goal_jitter = 0.1;
    opt.observe_goal = false;
    PointGoal<float> env(opt);
    REQUIRE(env.obs_dim() == 2);
    Rng rng(9);
    for (Index task = 0; task < 4; ++task) {
        env.set_task(task);
        for (int k = 0; k < 20; ++k) {
            env.reset(rng);
            REQUIRE((env.goal() - env.task_centre(task)).norm() <= 0.1f + 1e-6f);
        }
    }
    REQUIRE((env.task_centre(0) - env.task_centre(2)).norm() == Approx(1.2).margin(1e-6));
    REQUIRE_THROWS_AS(env.set_task(4), InvalidArgument);
    PointGoalOptions bad;
    bad.horizon = 0;
    REQUIRE_THROWS_WITH(PointGoal<float>(bad), Catch::Contains("horizon"));
}

TEST_CASE("PointGoal: wrong-sized or non-finite action is rejected", "[rl][envs]") {
    PointGoal<float> env;
    Rng rng(1);
    env.reset(rng);
    REQUIRE_THROWS_AS(env.step(VectorF::Zero(3)), ShapeError);
    VectorF a = VectorF::Zero(2);
    a(0) = std::numeric_limits<float>::quiet_NaN();
    REQUIRE_THROWS_AS(env.step(a), NumericError);
}

TEST_CASE("KeyDoor: the door counts only after the key, the expert solves it", "[rl][envs]") {
    KeyDoorOptions opt;
    opt.reward = SanityReward::Sparse;
    KeyDoor<double> env(opt);
    Rng rng(5);
    int solved = 0;
    for (int ep = 0; ep < 20; ++ep) {
        env.reset(rng);
        bool success = false;
        for (Index t = 0; t < env.horizon(); ++t) {
            const auto r = env.step(env.expert_action());
            REQUIRE(r.obs(6) == (env.has_key() ? 1.0 : 0.0));
            REQUIRE(r.reward == (r.success ? 1.0 : 0.0));
            if (r.success) REQUIRE(env.has_key());
            success = success || r.success;
        }
        solved += success;
    }
    REQUIRE(solved == 20);

    // Going straight to the door without the key never succeeds.
    env.reset(rng);
    while (env.has_key()) env.reset(rng);
    for (Index t = 0; t < env.horizon(); ++t) {
        VectorD a = ((env.door() - env.position()) / 0.1).cwiseMax(-1.0).cwiseMin(1.0);
        const auto r = env.step(a);
        if (!env.has_key()) REQUIRE_FALSE(r.success);
    }
}

TEST_CASE("KeyDoor: dense reward is minus the remaining path and does not drop at pickup", "[rl][envs]") {
    KeyDoor<double> env;
    Rng rng(8);
    env.reset(rng);
    while (env.has_key()) env.reset(rng);
    double prev = -1e9;
    bool picked = false;
    for (Index t = 0; t < env.horizon(); ++t) {
        const bool had = env.has_key();
        const auto r = env.step(env.expert_action());
        if (!env.has_key())
            REQUIRE(r.reward == Approx(-((env.position() - env.key()).norm() + (env.key() - env.door()).norm())));
        else
            REQUIRE(r.reward == Approx(-(env.position() - env.door()).norm()));
        if (!had && env.has_key()) picked = true;
        REQUIRE(r.reward >= prev - 1e-9);  // the expert's remaining path never grows
        prev = r.reward;
    }
    REQUIRE(picked);
}

TEST_CASE("Sanity envs: save and load restore the episode exactly", "[rl][envs]") {
    const auto path = std::filesystem::temp_directory_path() / "mpirl_test_rl_sanity.bin";
    KeyDoor<float> a;
    Rng rng(2);
    a.reset(rng);
    for (int t = 0; t < 7; ++t) a.step(a.expert_action());
    {
        ArchiveWriter w;
        a.save(w, "env");
        w.save(path, "MPIRLTST", 1);
    }
    KeyDoor<float> b;
    ArchiveReader r(path, "MPIRLTST", 1, 1);
    b.load(r, "env");
    for (int t = 0; t < 20; ++t) {
        VectorF act(2);
        act << 0.3f, -0.7f;
        const auto ra = a.step(act), rb = b.step(act);
        REQUIRE(ra.obs == rb.obs);
        REQUIRE(ra.reward == rb.reward);
    }
    std::filesystem::remove(path);
}
