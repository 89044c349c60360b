// Maze2D expert (D4RL's waypoint controller): plans, success rates over many
// seeded episodes per task, holding at the goal, determinism; and the
// no-skill floors (best constant action, random policy).
#include <catch2/catch.hpp>

#include <mpirl/envs/maze2d.hpp>
#include <mpirl/envs/maze2d_expert.hpp>

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

using mpirl::Index;
using mpirl::Rng;
using mpirl::envs::Maze2D;
using mpirl::envs::Maze2DExpert;
using mpirl::envs::Maze2DExpertOptions;
using mpirl::envs::Maze2DOptions;
using mpirl::envs::MazeCell;
using mpirl::envs::MazeLayout;

namespace {

struct Rates {
    double success = 0;  // latched over the episode
    double final = 0;    // success flag of the last step (still holding the goal)
};

Rates expert_rates(const Maze2DOptions& o, Index task, int episodes, std::uint64_t seed,
                   Maze2DExpertOptions eo = {}) {
    Maze2D env(o);
    env.set_task(task);
    Maze2DExpert expert(eo);
    Rng rng(seed);
    Rates r;
    Eigen::VectorXd obs;
    for (int e = 0; e < episodes; ++e) {
        env.reset(rng);
        bool any = false, last = false;
        while (!env.episode_over()) {
            last = env.step_into(expert.act(env, rng), obs).success;
            any = any || last;
        }
        r.success += any ? 1 : 0;
        r.final += last ? 1 : 0;
    }
    r.success /= episodes;
    r.final /= episodes;
    return r;
}

}  // namespace

TEST_CASE("Maze2DExpert: waypoints follow a shortest cell path, jittered except the goal", "[envs][maze2d]") {
    const MazeLayout m(mpirl::envs::maze_layouts::u_maze);
    Maze2DExpert expert;
    Rng rng(1);
    expert.plan(m, {1.05, 0.95}, {3, 1}, rng);
    const auto& w = expert.waypoints();
    REQUIRE(w.size() == 6);  // (1,2) (1,3) (2,3) (3,3) (3,2) (3,1)
    const std::vector<MazeCell> cells{{1, 2}, {1, 3}, {2, 3}, {3, 3}, {3, 2}, {3, 1}};
    for (std::size_t k = 0; k < w.size(); ++k) {
        const Eigen::Vector2d off = w[k] - MazeLayout::center(cells[k]);
        REQUIRE(off.cwiseAbs().maxCoeff() <= 0.1);
        if (k + 1 < w.size()) REQUIRE(off.norm() > 0.0);
    }
    REQUIRE(w.back() == MazeLayout::center({3, 1}));
    // Already in the goal cell: a single waypoint, the goal centre.
    expert.plan(m, {3.1, 1.0}, {3, 1}, rng);
    REQUIRE(expert.waypoints().size() == 1);

    // PD law, clipped: 10 (w - x) - v.
    Maze2DExpertOptions no_jitter;
    no_jitter.waypoint_jitter = 0.0;
    Maze2DExpert plain(no_jitter);
    plain.plan(m, {1.0, 1.0}, {1, 3}, rng);
    const Eigen::Vector2d a = plain.act({1.0, 1.95}, {0.2, 0.4}, rng);
    REQUIRE(a.x() == Approx(10 * (1.0 - 1.0) - 0.2));
    REQUIRE(a.y() == Approx(10 * (2.0 - 1.95) - 0.4));
    REQUIRE(plain.act({1.0, 1.0}, {0.0, 0.0}, rng) == Eigen::Vector2d(0.0, 1.0));  // clipped
    REQUIRE(plain.next_waypoint() == 1);  // (1,2) was reached within 0.1 above

    REQUIRE_THROWS_AS(Maze2DExpert().act({1, 1}, {0, 0}, rng), mpirl::StateError);
    REQUIRE_THROWS_AS(expert.plan(m, {2.0, 2.0}, {3, 1}, rng), mpirl::InvalidArgument);  // ball in a wall
    REQUIRE_THROWS_AS(expert.plan(m, {1.0, 1.0}, {2, 2}, rng), mpirl::InvalidArgument);  // goal is a wall
    Maze2DExpertOptions bad;
    bad.reach_threshold = 0.0;
    REQUIRE_THROWS_AS(Maze2DExpert(bad), mpirl::InvalidArgument);
}

TEST_CASE("Maze2DExpert: >= 99% success on 100 seeded episodes of every LARGE_MAZE task, holding the goal",
          "[envs][maze2d]") {
    const Maze2DOptions o;  // the paper's setup: LARGE_MAZE, four balls, horizon 1500
    for (Index task = 0; task < 4; ++task) {
        const Rates r = expert_rates(o, task, 100, 100 + static_cast<std::uint64_t>(task));
        INFO("task " << task << ": success " << r.success << ", at the goal at the horizon " << r.final);
        REQUIRE(r.success >= 0.99);
        REQUIRE(r.final >= 0.99);
    }
}

TEST_CASE("Maze2DExpert: also on the medium and U mazes, and with action noise", "[envs][maze2d]") {
    for (const char* name : {"medium", "umaze"}) {
        Maze2DOptions o = Maze2DOptions::preset(name);
        o.horizon = 800;  // the expert needs under 200 steps on average here
        for (Index task = 0; task < 4; ++task) {
            const Rates r = expert_rates(o, task, 100, 7 + static_cast<std::uint64_t>(task));
            INFO(name << " task " << task << ": " << r.success);
            REQUIRE(r.success >= 0.99);
        }
    }
    Maze2DExpertOptions noisy;
    noisy.action_noise = 0.3;
    const Rates r = expert_rates(Maze2DOptions{}, 0, 100, 3, noisy);
    INFO("noisy expert, task 0: " << r.success);
    REQUIRE(r.success >= 0.99);
}

TEST_CASE("Maze2DExpert: one seed gives the same demonstrations", "[envs][maze2d]") {
    const auto run = [](std::uint64_t seed) {
        Maze2D env;
        env.set_task(1);
        Maze2DExpertOptions eo;
        eo.action_noise = 0.1;
        Maze2DExpert expert(eo);
        Rng rng(seed);
        std::vector<double> xs;
        for (int e = 0; e < 2; ++e) {
            env.reset(rng);
            for (int t = 0; t < 400; ++t) {
                const auto r = env.step(expert.act(env, rng));
                xs.push_back(r.obs(0));
                xs.push_back(r.obs(3));
            }
        }
        return xs;
    };
    REQUIRE(run(9) == run(9));
    REQUIRE(run(9) != run(10));
}

TEST_CASE("maze2d_floor: a constant push solves a dead-end goal, the default floors are low", "[envs][maze2d]") {
    Maze2DOptions corridor;
    corridor.layout = "#######\n#OOOOO#\n#######";
    corridor.goals = {{1, 1}, {1, 3}};
    corridor.horizon = 500;
    Rng rng(4);
    mpirl::envs::Maze2DFloorOptions fo;
    fo.episodes = 40;
    fo.directions = 8;
    const auto f = mpirl::envs::maze2d_floor(corridor, rng, fo);
    REQUIRE(f.best_constant_success.size() == 2);
    // Pushing towards the dead end parks the ball 0.4 from its centre.
    REQUIRE(f.best_constant_success[0] == 1.0);
    REQUIRE(f.best_constant_action[0].y() == Approx(-1.0));
    // The middle cannot be held by a constant push: only passes through it
    // count, and starts beyond it on the far side never get there.
    REQUIRE(f.best_constant_success[1] < 1.0);
    REQUIRE(f.best_constant_success[1] > 0.0);
    for (double v : f.random_success) {
        REQUIRE(v >= 0.0);
        REQUIRE(v <= 1.0);
    }

    // The default LARGE_MAZE goals sit where no-skill policies rarely get.
    Rng rng2(5);
    fo.episodes = 50;
    fo.directions = 16;
    const auto d = mpirl::envs::maze2d_floor(Maze2DOptions{}, rng2, fo);
    for (std::size_t k = 0; k < 4; ++k) {
        INFO("task " << k << ": constant " << d.best_constant_success[k] << ", random " << d.random_success[k]);
        REQUIRE(d.best_constant_success[k] <= 0.3);
        REQUIRE(d.random_success[k] <= 0.35);
    }
    // Deterministic for a seed.
    fo.episodes = 40;
    fo.directions = 8;
    Rng again(4);
    const auto f2 = mpirl::envs::maze2d_floor(corridor, again, fo);
    REQUIRE(f2.best_constant_success == f.best_constant_success);
    REQUIRE(f2.random_success == f.random_success);
}

TEST_CASE("success_by_start_cell: a constant push succeeds from one side of the goal only", "[envs][maze2d]") {
    Maze2DOptions corridor;
    corridor.layout = "#######\n#OOOOO#\n#O#####\n#######";
    corridor.goals = {{1, 3}};
    corridor.horizon = 400;
    mpirl::envs::Maze2D env(corridor);
    env.set_task(0);
    // Push right (+col): every start left of the goal (and the goal cell) passes
    // through it; the two cells right of it push into the east wall; the cell
    // below the corridor's west end pushes into its own east wall.
    auto right = [](const mpirl::MatrixD& obs) {
        mpirl::MatrixD a(2, obs.cols());
        a.row(0).setZero();
        a.row(1).setOnes();
        return a;
    };
    Rng rng(3);
    const auto m = mpirl::envs::success_by_start_cell(env, right, 6, rng);
    REQUIRE(m.success.rows() == 4);
    REQUIRE(m.success.cols() == 7);
    REQUIRE(m.episodes_per_cell == 6);
    REQUIRE(std::isnan(m.success(0, 0)));
    REQUIRE(std::isnan(m.success(2, 2)));
    for (int c : {1, 2, 3}) REQUIRE(m.success(1, c) == 1.0);
    for (int c : {4, 5}) REQUIRE(m.success(1, c) == 0.0);
    REQUIRE(m.success(2, 1) == 0.0);
    REQUIRE(m.overall == Approx(3.0 / 6.0));
    const std::string t = m.text(MazeCell{1, 3});
    REQUIRE(t.find("  ## 100 100  GG   0   0  ##\n") != std::string::npos);
    REQUIRE(t.find("  ##   0  ##  ##  ##  ##  ##\n") != std::string::npos);

    // Same Rng seed, same map; bad input names what is wrong.
    Rng again(3);
    REQUIRE(mpirl::envs::success_by_start_cell(env, right, 6, again).text() == m.text());
    REQUIRE_THROWS_AS(mpirl::envs::success_by_start_cell(env, right, 0, rng), mpirl::InvalidArgument);
    auto wrong = [](const mpirl::MatrixD& obs) { return mpirl::MatrixD::Zero(3, obs.cols()).eval(); };
    REQUIRE_THROWS_WITH(mpirl::envs::success_by_start_cell(env, wrong, 1, rng),
                        Catch::Contains("3x") && Catch::Contains("expected 2x"));
    auto nan = [](const mpirl::MatrixD& obs) {
        mpirl::MatrixD a = mpirl::MatrixD::Zero(2, obs.cols());
        a(0, 0) = std::nan("");
        return a;
    };
    REQUIRE_THROWS_AS(mpirl::envs::success_by_start_cell(env, nan, 1, rng), mpirl::NumericError);
}
