// Reacher: forward kinematics, the documented dynamics and reward against
// hand-computed steps, success radius, clipping, the target annulus,
// truncation, errors, checkpoints and determinism.
#include <catch2/catch.hpp>

#include <mpirl/core/serialize.hpp>
#include <mpirl/envs/reacher.hpp>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

using namespace mpirl;
using envs::Reacher;
using envs::ReacherOptions;

namespace {

VectorF act(float a1, float a2) {
    VectorF a(2);
    a << a1, a2;
    return a;
}

/// Writes the env's episode state to a temporary archive and loads it into `into`.
template <class S>
void round_trip(const Reacher<S>& from, Reacher<S>& into, const std::string& tag) {
    const auto path = std::filesystem::temp_directory_path() /
                      ("mpirl_reacher_" + tag + "_" +
                       std::to_string(std::chrono::steady_clock::now().time_since_epoch().count()) + ".bin");
    ArchiveWriter w;
    from.save(w, "env");
    w.save(path, "MPIRLENV", 1);
    ArchiveReader r(path, "MPIRLENV", 1, 1);  // reads the whole file
    std::filesystem::remove(path);
    into.load(r, "env");
    r.expect_end();
}

}  // namespace

TEST_CASE("Reacher: forward kinematics at known angles", "[envs][reacher]") {
    const ReacherOptions o;  // links 0.1 and 0.11
    const double pi = std::numbers::pi;
    CHECK(Reacher<double>::fingertip(o, 0, 0).isApprox(Eigen::Vector2d(0.21, 0.0)));
    CHECK(Reacher<double>::fingertip(o, pi / 2, 0).isApprox(Eigen::Vector2d(0.0, 0.21), 1e-12));
    const Eigen::Vector2d elbow_up = Reacher<double>::fingertip(o, 0, pi / 2);
    CHECK(elbow_up(0) == Approx(0.1));
    CHECK(elbow_up(1) == Approx(0.11));
    const Eigen::Vector2d folded = Reacher<double>::fingertip(o, 0, pi);  // the second link points back
    CHECK(folded(0) == Approx(-0.01));
    CHECK(folded(1) == Approx(0.0).margin(1e-12));
    const Eigen::Vector2d back = Reacher<double>::fingertip(o, pi, -pi / 2);  // elbow at (-0.1, 0), link 2 up
    CHECK(back(0) == Approx(-0.1));
    CHECK(back(1) == Approx(0.11));
}

TEST_CASE("Reacher: a step follows the documented dynamics, observation and reward", "[envs][reacher]") {
    ReacherOptions o;
    o.start_noise = 0.3;
    Reacher<double> env(o);
    Rng rng(4);
    const VectorD obs0 = env.reset(rng);
    REQUIRE(obs0.size() == 10);
    const Eigen::Vector2d q0 = env.angles(), target = env.target();
    CHECK(env.velocities() == Eigen::Vector2d::Zero());
    CHECK(obs0(0) == Approx(std::cos(q0(0))));
    CHECK(obs0(3) == Approx(std::sin(q0(1))));

    VectorD a(2);
    a << 0.5, -0.25;
    const double h = o.dt, k = 1.0 + o.dt * o.damping;
    Eigen::Vector2d w = (h * o.max_accel * Eigen::Vector2d(0.5, -0.25)) / k;  // from rest
    Eigen::Vector2d q = q0 + h * w;
    auto r = env.step(a);
    CHECK(env.velocities().isApprox(w));
    CHECK(env.angles().isApprox(q));
    Eigen::Vector2d tip = Reacher<double>::fingertip(o, q(0), q(1));
    CHECK(r.reward == Approx(-(tip - target).norm() - o.ctrl_cost * (0.25 + 0.0625)));
    VectorD expected(10);
    expected << std::cos(q(0)), std::cos(q(1)), std::sin(q(0)), std::sin(q(1)), target(0), target(1), w(0), w(1),
        tip(0) - target(0), tip(1) - target(1);
    CHECK(r.obs.isApprox(expected));

    // A second step: the damping acts on the velocity carried over.
    a << -1.0, 1.0;
    w = (w + h * o.max_accel * Eigen::Vector2d(-1.0, 1.0)) / k;
    q += h * w;
    r = env.step(a);
    CHECK(env.velocities().isApprox(w));
    CHECK(env.angles().isApprox(q));
    tip = Reacher<double>::fingertip(o, q(0), q(1));
    CHECK(r.reward == Approx(-(tip - target).norm() - o.ctrl_cost * 2.0));
    CHECK(env.distance() == Approx((tip - target).norm()));
}

TEST_CASE("Reacher: actions are clipped to [-1, 1], in the dynamics and in the control cost", "[envs][reacher]") {
    Reacher<float> big, unit;
    Rng r1(8), r2(8);
    big.reset(r1);
    unit.reset(r2);
    for (int t = 0; t < 5; ++t) {
        const auto a = big.step(act(7.0f, -30.0f));
        const auto b = unit.step(act(1.0f, -1.0f));
        CHECK(a.obs == b.obs);
        CHECK(a.reward == b.reward);
    }
}

TEST_CASE("Reacher: success within the success radius of the target, per step", "[envs][reacher]") {
    ReacherOptions o;
    o.start_noise = 0.0;  // the arm starts stretched along x: the fingertip at (0.21, 0)
    o.target_min_radius = o.target_max_radius = 0.2;
    o.ctrl_cost = 0.0;
    Reacher<double> env(o);
    Rng rng(1);
    bool near_seen = false, far_seen = false;
    for (int e = 0; e < 200 && !(near_seen && far_seen); ++e) {
        env.reset(rng);
        REQUIRE(env.target().norm() == Approx(0.2));
        const auto r = env.step(VectorD::Zero(2));  // the arm stays put
        const double d = (Eigen::Vector2d(0.21, 0.0) - env.target()).norm();
        CHECK(r.reward == Approx(-d));
        CHECK(r.success == (d < o.success_radius));
        near_seen = near_seen || r.success;
        far_seen = far_seen || !r.success;
    }
    CHECK(near_seen);  // a target within 0.02 of the tip was drawn and counted
    CHECK(far_seen);
}

TEST_CASE("Reacher: targets lie uniformly in the annulus, starts near the stretched arm", "[envs][reacher]") {
    ReacherOptions o;
    Reacher<float> env(o);
    Rng rng(5);
    const int n = 4000;
    int inner_half = 0, upper = 0;
    const double mid2 = 0.5 * (o.target_min_radius * o.target_min_radius + o.target_max_radius * o.target_max_radius);
    for (int e = 0; e < n; ++e) {
        env.reset(rng);
        const double r = env.target().norm();
        REQUIRE(r >= o.target_min_radius - 1e-12);
        REQUIRE(r <= o.target_max_radius + 1e-12);
        REQUIRE(env.angles().cwiseAbs().maxCoeff() <= o.start_noise);
        if (r * r < mid2) ++inner_half;  // uniform by area: half of the draws inside the median radius
        if (env.target()(1) > 0) ++upper;
    }
    CHECK(inner_half == Approx(n / 2).margin(4 * std::sqrt(n / 4.0)));
    CHECK(upper == Approx(n / 2).margin(4 * std::sqrt(n / 4.0)));
}

TEST_CASE("Reacher: truncation at the horizon, no termination by default", "[envs][reacher]") {
    ReacherOptions o;
    o.horizon = 7;
    Reacher<float> env(o);
    CHECK(env.horizon() == 7);
    Rng rng(2);
    env.reset(rng);
    for (int t = 1; t < 7; ++t) {
        const auto r = env.step(act(0.3f, 0.3f));
        CHECK_FALSE(r.truncated);
        CHECK_FALSE(r.terminated);
    }
    const auto last = env.step(act(0.3f, 0.3f));
    CHECK(last.truncated);
    CHECK_FALSE(last.terminated);
    CHECK_THROWS_WITH(env.step(act(0, 0)), Catch::Contains("episode is over"));
    env.reset(rng);
    CHECK_NOTHROW(env.step(act(0, 0)));

    // terminate_on_success ends the episode at the first successful step.
    o.horizon = 50;
    o.terminate_on_success = true;
    o.start_noise = 0.0;
    o.success_radius = 0.1;
    o.target_min_radius = o.target_max_radius = 0.2;
    Reacher<float> term(o);
    bool ended = false;
    for (int e = 0; e < 100 && !ended; ++e) {
        term.reset(rng);
        const auto r = term.step(act(0, 0));
        if (r.success) {
            CHECK(r.terminated);
            CHECK_FALSE(r.truncated);
            CHECK_THROWS_AS(term.step(act(0, 0)), StateError);
            ended = true;
        }
    }
    CHECK(ended);
}

TEST_CASE("Reacher: bad options, a step before reset, bad actions are refused", "[envs][reacher]") {
    auto refuses = [](auto change, const char* field) {
        ReacherOptions o;
        change(o);
        CHECK_THROWS_AS(Reacher<float>(o), InvalidArgument);
        CHECK_THROWS_WITH(Reacher<float>(o), Catch::Contains(field));
    };
    refuses([](ReacherOptions& o) { o.horizon = 0; }, "horizon");
    refuses([](ReacherOptions& o) { o.link1 = 0; }, "link1");
    refuses([](ReacherOptions& o) { o.link2 = -0.1; }, "link2");
    refuses([](ReacherOptions& o) { o.dt = std::numeric_limits<double>::quiet_NaN(); }, "dt");
    refuses([](ReacherOptions& o) { o.max_accel = 0; }, "max_accel");
    refuses([](ReacherOptions& o) { o.damping = -1; }, "damping");
    refuses([](ReacherOptions& o) { o.ctrl_cost = -0.1; }, "ctrl_cost");
    refuses([](ReacherOptions& o) { o.success_radius = 0; }, "success_radius");
    refuses([](ReacherOptions& o) { o.start_noise = std::numeric_limits<double>::infinity(); }, "start_noise");
    refuses([](ReacherOptions& o) { o.target_min_radius = 0.005; }, "target_min_radius");  // below |0.1 - 0.11|
    refuses([](ReacherOptions& o) { o.target_max_radius = 0.25; }, "target_max_radius");   // beyond 0.21
    refuses([](ReacherOptions& o) { o.target_min_radius = 0.15, o.target_max_radius = 0.1; }, "target_max_radius");

    Reacher<float> env;
    CHECK_THROWS_WITH(env.step(act(0, 0)), Catch::Contains("Reacher::step: call reset()"));
    Rng rng(1);
    env.reset(rng);
    CHECK_THROWS_AS(env.step(VectorF::Zero(3)), ShapeError);
    CHECK_THROWS_WITH(env.step(VectorF::Zero(1)), Catch::Contains("action must have 2 entries"));
    CHECK_THROWS_AS(env.step(act(std::numeric_limits<float>::quiet_NaN(), 0)), NumericError);
    CHECK_THROWS_AS(env.step(act(0, std::numeric_limits<float>::infinity())), NumericError);
}

TEST_CASE("Reacher: save and load mid-episode continue bit-identically", "[envs][reacher][checkpoint]") {
    Reacher<float> env;
    Rng rng(11);
    env.reset(rng);
    for (int t = 0; t < 20; ++t) env.step(act(std::sin(0.3f * t), std::cos(0.7f * t)));
    Reacher<float> copy;
    round_trip(env, copy, "mid");
    CHECK(copy.angles() == env.angles());
    CHECK(copy.velocities() == env.velocities());
    CHECK(copy.target() == env.target());
    CHECK(copy.steps() == env.steps());
    for (int t = 20; t < 50; ++t) {
        const VectorF a = act(std::sin(0.3f * t), std::cos(0.7f * t));
        const auto x = env.step(a), y = copy.step(a);
        REQUIRE(x.obs == y.obs);
        REQUIRE(x.reward == y.reward);
        REQUIRE(x.truncated == y.truncated);
    }
    // An ended episode restores as ended; a fresh environment restores as not started.
    round_trip(env, copy, "ended");
    CHECK_THROWS_WITH(copy.step(act(0, 0)), Catch::Contains("episode is over"));
    round_trip(Reacher<float>(), copy, "fresh");
    CHECK_THROWS_WITH(copy.step(act(0, 0)), Catch::Contains("call reset()"));

    // A step count beyond this environment's horizon is refused, naming the record.
    ReacherOptions shorter;
    shorter.horizon = 10;
    Reacher<float> small(shorter);
    CHECK_THROWS_WITH(round_trip(env, small, "horizon"), Catch::Contains("env.t"));
}

TEST_CASE("Reacher: the same seed gives the same episode, another seed another", "[envs][reacher]") {
    auto run = [](std::uint64_t seed) {
        Reacher<float> env;
        Rng rng(seed);
        std::vector<float> trace;
        VectorF o = env.reset(rng);
        trace.assign(o.data(), o.data() + o.size());
        for (int t = 0; t < 50; ++t) {
            const auto r = env.step(act(static_cast<float>(rng.uniform(-1, 1)), static_cast<float>(rng.uniform(-1, 1))));
            trace.insert(trace.end(), r.obs.data(), r.obs.data() + r.obs.size());
            trace.push_back(r.reward);
        }
        return trace;
    };
    CHECK(run(3) == run(3));
    CHECK(run(3) != run(4));
}
