// Maze2D: layout parsing and validation, dynamics against hand-integrated
// steps, exact wall collisions (no tunnelling, sliding), episodes, errors,
// determinism.
#include <catch2/catch.hpp>

#include <mpirl/core/serialize.hpp>
#include <mpirl/envs/maze2d.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <numbers>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <unistd.h>

using mpirl::Rng;
using mpirl::envs::Maze2D;
using mpirl::envs::Maze2DOptions;
using mpirl::envs::Maze2DState;
using mpirl::envs::MazeCell;
using mpirl::envs::MazeLayout;
using Vec2 = Eigen::Vector2d;

namespace {

constexpr const char* kOpen =
    "#######\n"
    "#OOOOO#\n"
    "#OOOOO#\n"
    "#OOOOO#\n"
    "#######";

Maze2DOptions open_options() {
    Maze2DOptions o;
    o.layout = kOpen;
    o.goals = {{1, 1}, {3, 5}};
    return o;
}

Eigen::VectorXd act(double x, double y) {
    Eigen::VectorXd a(2);
    a << x, y;
    return a;
}

const double kMass = 4.0 / 3.0 * std::numbers::pi * 0.001 * 1000.0;

// One step of the documented dynamics, by hand (no walls).
void hand_step(Vec2& x, Vec2& v, Vec2 u, bool implicit = true) {
    const double h = 0.01, m = kMass, gear = 100.0, damping = 1.0;
    u = u.cwiseMax(-1.0).cwiseMin(1.0);
    v = v.cwiseMax(-5.0).cwiseMin(5.0);
    if (implicit) {
        v = (m * v + h * gear * u) / (m + h * damping);
    } else {
        v = v + h * (gear * u - damping * v) / m;
    }
    x = x + h * v;
}

std::uint64_t fnv(std::uint64_t h, double value) {
    unsigned char bytes[sizeof(double)];
    std::memcpy(bytes, &value, sizeof(double));
    for (unsigned char b : bytes) {
        h ^= b;
        h *= 0x100000001b3ULL;
    }
    return h;
}

// A position drawn uniformly in a random free cell, at least r from walls.
Vec2 random_free_position(const MazeLayout& layout, Rng& rng, double r) {
    for (;;) {
        const MazeCell c = layout.free_cells()[static_cast<std::size_t>(
            rng.index(static_cast<mpirl::Index>(layout.free_cells().size())))];
        const Vec2 p = MazeLayout::center(c) + Vec2(rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5));
        if (layout.wall_distance(p) >= r) return p;
    }
}

}  // namespace

TEST_CASE("MazeLayout: D4RL layouts parse with the right cells", "[envs][maze2d]") {
    const MazeLayout large(mpirl::envs::maze_layouts::large_maze);
    REQUIRE(large.rows() == 9);
    REQUIRE(large.cols() == 12);
    REQUIRE(large.free_cells().size() == 46);
    REQUIRE(large.is_wall({0, 0}));
    REQUIRE(large.is_free({1, 1}));
    REQUIRE(large.is_wall({1, 5}));
    REQUIRE(large.is_wall({-1, 3}));  // outside the grid counts as wall
    REQUIRE(large.marked_goals().size() == 1);
    REQUIRE(large.marked_goals()[0] == MazeCell{7, 9});
    REQUIRE(MazeLayout::named("medium").free_cells().size() == 26);
    REQUIRE(MazeLayout::named("umaze").free_cells().size() == 7);
    REQUIRE_THROWS_AS(MazeLayout::named("huge"), mpirl::InvalidArgument);
    // D4RL's own separator and 'G' / ' ' / '0' cells.
    const MazeLayout d4rl("#####\\#G 0#\\#####");
    REQUIRE(d4rl.rows() == 3);
    REQUIRE(d4rl.free_cells().size() == 3);
    REQUIRE(MazeLayout(large.to_string()).to_string() == large.to_string());
    // Free cells in row-major order, as D4RL's sorted reset locations.
    const auto& f = large.free_cells();
    for (std::size_t k = 1; k < f.size(); ++k)
        REQUIRE((f[k - 1].row < f[k].row || (f[k - 1].row == f[k].row && f[k - 1].col < f[k].col)));
}

TEST_CASE("MazeLayout: invalid layouts are rejected naming the row and column", "[envs][maze2d]") {
    REQUIRE_THROWS_WITH(MazeLayout("#####\n#OO#\n#####"), Catch::Contains("row 1 has 4 characters"));
    REQUIRE_THROWS_AS(MazeLayout("#####\n#OO#\n#####"), mpirl::InvalidArgument);
    REQUIRE_THROWS_WITH(MazeLayout("#####\n#OOOO\n#####"), Catch::Contains("row 1, column 4"));
    REQUIRE_THROWS_WITH(MazeLayout("#####\n#OOOO\n#####"), Catch::Contains("closed by walls"));
    REQUIRE_THROWS_WITH(MazeLayout("#O###\n#OOO#\n#####"), Catch::Contains("row 0, column 1"));
    REQUIRE_THROWS_WITH(MazeLayout("#####\n#O#O#\n#####"), Catch::Contains("row 1, column 3 is not reachable"));
    REQUIRE_THROWS_WITH(MazeLayout("#####\n#OxO#\n#####"),
                        Catch::Contains("unknown character 'x' at row 1, column 2"));
    REQUIRE_THROWS_AS(MazeLayout("#####\n#####\n#####"), mpirl::InvalidArgument);  // no free cell
    REQUIRE_THROWS_AS(MazeLayout(""), mpirl::InvalidArgument);
    REQUIRE_THROWS_AS(MazeLayout("##\n##"), mpirl::InvalidArgument);
}

TEST_CASE("MazeLayout: world/cell mapping, wall distance and shortest paths", "[envs][maze2d]") {
    const MazeLayout m(mpirl::envs::maze_layouts::u_maze);
    REQUIRE(MazeLayout::center({3, 2}) == Vec2(3, 2));
    REQUIRE(m.cell_at({2.6, 2.4}) == MazeCell{3, 2});
    REQUIRE(m.cell_at({1.49, 3.51}) == MazeCell{1, 4});
    REQUIRE(m.point_in_wall({2.0, 1.0}));
    REQUIRE(m.point_in_wall({1.5, 2.0}));  // on the boundary of wall cell (2, 2)
    REQUIRE_FALSE(m.point_in_wall({1.4, 2.0}));
    REQUIRE(m.wall_distance({1.0, 1.0}) == Approx(0.5));
    REQUIRE(m.wall_distance({1.2, 2.0}) == Approx(0.3));
    REQUIRE(m.wall_distance({2.0, 2.0}) == 0.0);
    // U-maze: (1,1) -> (1,3) -> (3,3) -> (3,1): 6 moves.
    const auto path = m.shortest_path({1, 1}, {3, 1});
    REQUIRE(path.size() == 7);
    REQUIRE(path.front() == MazeCell{1, 1});
    REQUIRE(path[3] == MazeCell{2, 3});
    REQUIRE(path.back() == MazeCell{3, 1});
    const auto dist = m.distances_from({1, 1});
    REQUIRE(dist[m.index({3, 1})] == 6);
    REQUIRE(dist[m.index({0, 0})] == -1);
    REQUIRE_THROWS_AS(m.shortest_path({2, 2}, {1, 1}), mpirl::InvalidArgument);
}

TEST_CASE("Maze2D: observation layout, defaults and option validation", "[envs][maze2d]") {
    Maze2D env;
    REQUIRE(env.obs_dim() == 12);
    REQUIRE(env.act_dim() == 2);
    REQUIRE(env.num_tasks() == 4);
    REQUIRE(env.horizon() == 1500);
    REQUIRE(env.layout().rows() == 9);
    Rng rng(3);
    const Eigen::VectorXd obs = env.reset(rng);
    REQUIRE(obs.size() == 12);
    REQUIRE(obs(0) == env.position().x());
    REQUIRE(obs(3) == env.velocity().y());
    for (mpirl::Index k = 0; k < 4; ++k) {
        const MazeCell g = env.goal_cell(k);
        REQUIRE(obs(4 + 2 * k) == g.row);
        REQUIRE(obs(5 + 2 * k) == g.col);
    }
    REQUIRE(env.options().physics.mass == Approx(4.18879).epsilon(1e-5));

    Maze2DOptions bad;
    bad.goals = {{0, 0}};
    REQUIRE_THROWS_WITH(Maze2D(bad), Catch::Contains("goals[0]") && Catch::Contains("wall"));
    bad.goals = {{1, 1}, {1, 1}};
    REQUIRE_THROWS_WITH(Maze2D(bad), Catch::Contains("same cell"));
    bad.goals = {};
    REQUIRE_THROWS_AS(Maze2D(bad), mpirl::InvalidArgument);
    Maze2DOptions o;
    o.horizon = 0;
    REQUIRE_THROWS_WITH(Maze2D(o), Catch::Contains("horizon"));
    o = {};
    o.physics.timestep = -0.01;
    REQUIRE_THROWS_WITH(Maze2D(o), Catch::Contains("physics.timestep"));
    o = {};
    o.physics.radius = 0.5;
    REQUIRE_THROWS_WITH(Maze2D(o), Catch::Contains("physics.radius"));
    o = {};
    o.start_position_noise = 0.45;
    REQUIRE_THROWS_WITH(Maze2D(o), Catch::Contains("start_position_noise"));
    REQUIRE_THROWS_AS(Maze2DOptions::preset("nope"), mpirl::InvalidArgument);
    REQUIRE(Maze2D(Maze2DOptions::preset("medium")).layout().rows() == 8);
    REQUIRE(Maze2D(Maze2DOptions::preset("umaze")).num_tasks() == 4);
}

TEST_CASE("Maze2D: bad actions, tasks and call order throw", "[envs][maze2d]") {
    Maze2D env;
    REQUIRE_THROWS_AS(env.step(act(0, 0)), mpirl::StateError);  // before reset
    Rng rng(1);
    env.reset(rng);
    Eigen::VectorXd three(3);
    three << 0, 0, 0;
    REQUIRE_THROWS_AS(env.step(three), mpirl::ShapeError);
    REQUIRE_THROWS_AS(env.step(act(std::nan(""), 0)), mpirl::NumericError);
    REQUIRE_THROWS_AS(env.step(act(0, INFINITY)), mpirl::NumericError);
    REQUIRE_THROWS_WITH(env.set_task(4), Catch::Contains("task 4 is out of range [0, 4)"));
    REQUIRE_THROWS_AS(env.set_task(-1), mpirl::InvalidArgument);
    env.set_task(2);
    REQUIRE(env.task() == 2);
    REQUIRE_THROWS_AS(env.set_state({Vec2(0.0, 0.0), Vec2::Zero()}), mpirl::InvalidArgument);  // in a wall
    REQUIRE_THROWS_WITH(env.set_state({Vec2(1.0, 0.55), Vec2::Zero()}), Catch::Contains("overlaps a wall"));
    REQUIRE_THROWS_AS(env.set_state({Vec2(1.0, 1.0), Vec2(NAN, 0)}), mpirl::InvalidArgument);
    env.set_state({Vec2(1.0, 0.6), Vec2::Zero()});  // touching is fine
    REQUIRE(env.position() == Vec2(1.0, 0.6));
}

TEST_CASE("Maze2D: free-space dynamics match hand-integrated steps", "[envs][maze2d]") {
    for (const bool implicit : {true, false}) {
        Maze2DOptions o = open_options();
        o.physics.implicit_damping = implicit;
        Maze2D env(o);
        Rng rng(5);
        env.reset(rng);
        Vec2 x(2.0, 3.0), v(0.3, -0.2);
        env.set_state({x, v});
        Rng actions(9);
        for (int t = 0; t < 40; ++t) {
            const Vec2 u(actions.uniform(-0.3, 0.3), actions.uniform(-0.3, 0.3));
            const auto r = env.step(act(u.x(), u.y()));
            hand_step(x, v, u, implicit);
            REQUIRE(env.last_contacts() == 0);
            REQUIRE(r.obs(0) == Approx(x.x()).margin(1e-12));
            REQUIRE(r.obs(1) == Approx(x.y()).margin(1e-12));
            REQUIRE(r.obs(2) == Approx(v.x()).margin(1e-12));
            REQUIRE(r.obs(3) == Approx(v.y()).margin(1e-12));
        }
    }
    // Implicit damping: v' = (m v + h gear u) / (m + h damping), by the numbers.
    Maze2D env(open_options());
    Rng rng(1);
    env.reset(rng);
    env.set_state({Vec2(2, 3), Vec2(1.0, 0.0)});
    const auto r = env.step(act(0.5, 0.0));
    REQUIRE(r.obs(2) == Approx((kMass * 1.0 + 0.01 * 100 * 0.5) / (kMass + 0.01)).epsilon(1e-14));
}

TEST_CASE("Maze2D: actions are clipped to [-1, 1] and velocity to 5 before each step", "[envs][maze2d]") {
    Maze2D a(open_options()), b(open_options());
    Rng rng(2);
    a.reset(rng);
    b.reset(rng);
    a.set_state({Vec2(2, 3), Vec2::Zero()});
    b.set_state({Vec2(2, 3), Vec2::Zero()});
    const auto ra = a.step(act(7.0, -3.0));
    const auto rb = b.step(act(1.0, -1.0));
    REQUIRE(ra.obs == rb.obs);

    a.set_state({Vec2(2, 3), Vec2(40.0, -40.0)});
    const auto rc = a.step(act(0.0, 0.0));
    const double v5 = kMass * 5.0 / (kMass + 0.01);
    REQUIRE(rc.obs(2) == Approx(v5).epsilon(1e-14));
    REQUIRE(rc.obs(3) == Approx(-v5).epsilon(1e-14));
    REQUIRE(rc.obs(0) == Approx(2.0 + 0.01 * v5).epsilon(1e-14));
    // Full throttle: the speed stays within the clip plus one step's push.
    a.set_state({Vec2(2, 1), Vec2::Zero()});
    double vmax = 0;
    for (int t = 0; t < 25; ++t) vmax = std::max(vmax, a.step(act(0.0, 1.0)).obs(3));
    REQUIRE(vmax == Approx((kMass * 5.0 + 1.0) / (kMass + 0.01)).epsilon(1e-12));
}

TEST_CASE("Maze2D: a ball driven into a wall stops on it and slides along it", "[envs][maze2d]") {
    Maze2D env(open_options());
    Rng rng(4);
    env.reset(rng);
    // Wall row 0 has its face at x = 0.5; the ball centre stops at 0.6.
    Vec2 x(1.2, 1.5), v(-3.0, 2.0);
    env.set_state({x, v});
    bool touched = false;
    for (int t = 0; t < 60; ++t) {
        const Vec2 u(-1.0, 0.3);
        const auto r = env.step(act(u.x(), u.y()));
        hand_step(x, v, u);  // free flight; only the normal (x) motion is blocked
        if (x.x() < 0.6) {
            touched = true;
            REQUIRE(r.obs(0) == Approx(0.6).margin(1e-8));
            REQUIRE(r.obs(0) >= 0.6);
            REQUIRE(r.obs(2) == 0.0);  // normal velocity removed
            // Tangential motion and velocity as without the wall.
            REQUIRE(r.obs(1) == Approx(x.y()).margin(1e-12));
            REQUIRE(r.obs(3) == Approx(v.y()).margin(1e-12));
            x.x() = r.obs(0);
            v.x() = 0.0;
        } else {
            REQUIRE(r.obs(0) == Approx(x.x()).margin(1e-12));
        }
        if (x.y() > 4.5) break;
    }
    REQUIRE(touched);

    // Pushed diagonally into the (1, 1) corner, the ball rests at (0.6, 0.6).
    env.set_state({Vec2(1.5, 1.5), Vec2::Zero()});
    for (int t = 0; t < 200; ++t) env.step(act(-1.0, -1.0));
    REQUIRE(env.position().x() == Approx(0.6).margin(1e-8));
    REQUIRE(env.position().y() == Approx(0.6).margin(1e-8));
    REQUIRE(env.position().x() >= 0.6);
    REQUIRE(env.position().y() >= 0.6);
    REQUIRE(env.velocity().norm() < 0.3);  // one step's push, removed by the next contact
}

TEST_CASE("Maze2D: exact time of impact against a thin wall at any speed", "[envs][maze2d]") {
    // One wall cell (1, 2) between two free cells; a naive step of 10 cells
    // would jump straight through it.
    Maze2DOptions o;
    o.layout = "#####\n#O#O#\n#OOO#\n#####";
    o.goals = {{1, 3}};
    o.physics.max_speed = 1000.0;
    Maze2D env(o);
    Rng rng(1);
    env.reset(rng);
    env.set_state({Vec2(1.0, 1.0), Vec2(0.0, 1000.0)});
    const auto r = env.step(act(0.0, 1.0));
    REQUIRE(r.obs(1) == Approx(1.4).margin(1e-8));
    REQUIRE(r.obs(1) <= 1.4);
    REQUIRE(r.obs(0) == Approx(1.0).margin(1e-12));
    REQUIRE(r.obs(3) == 0.0);
    REQUIRE(env.last_contacts() >= 1);
    // Aimed just inside the wall's convex corner (1.5, 1.5): the ball clips
    // the corner off-centre, is deflected and stays clear of every wall.
    env.set_state({Vec2(1.0, 1.0), Vec2(300.0, 250.0)});
    env.step(act(0.0, 0.0));
    REQUIRE(env.last_contacts() >= 1);
    REQUIRE(env.layout().wall_distance(env.position()) >= 0.1 - 1e-9);
    REQUIRE(env.layout().is_free(env.layout().cell_at(env.position())));
}

TEST_CASE("Maze2D: no tunnelling into walls or corners from many angles and speeds", "[envs][maze2d]") {
    for (const double max_speed : {5.0, 60.0, 500.0}) {
        Maze2DOptions o;  // LARGE_MAZE
        o.physics.max_speed = max_speed;
        o.horizon = 1000000;
        Maze2D env(o);
        Rng rng(11);
        env.reset(rng);
        const double r = o.physics.radius;
        int contacts = 0;
        for (int trial = 0; trial < 1500; ++trial) {
            const double phi = rng.uniform(0.0, 2.0 * std::numbers::pi);
            Vec2 dir(std::cos(phi), std::sin(phi));
            dir /= dir.cwiseAbs().maxCoeff();  // on the clip boundary: the largest speed per axis
            env.set_state({random_free_position(env.layout(), rng, r), max_speed * dir});
            for (int t = 0; t < 8; ++t) {
                const Vec2 before = env.position();
                env.step(act(dir.x(), dir.y()));
                contacts += env.last_contacts();
                const Vec2 after = env.position();
                REQUIRE(env.layout().wall_distance(after) >= r - 1e-9);
                if (max_speed <= 5.0) {
                    // At the speeds the clip allows, nothing on the straight
                    // path from start to end of a step is inside a wall.
                    for (int k = 0; k <= 20; ++k)
                        REQUIRE_FALSE(env.layout().point_in_wall(before + (after - before) * (k / 20.0)));
                }
            }
        }
        REQUIRE(contacts > 500);  // the test drove into walls, not only free space
    }
}

TEST_CASE("Maze2D: episodes run to the horizon, success is per step", "[envs][maze2d]") {
    Maze2DOptions o = open_options();
    o.horizon = 30;
    Maze2D env(o);
    Rng rng(6);
    env.reset(rng);
    for (int t = 1; t <= 30; ++t) {
        const auto r = env.step(act(0.1, 0.1));
        REQUIRE_FALSE(r.terminated);
        REQUIRE(r.truncated == (t == 30));
    }
    REQUIRE(env.episode_over());
    REQUIRE_THROWS_AS(env.step(act(0, 0)), mpirl::StateError);
    env.reset(rng);
    REQUIRE(env.elapsed_steps() == 0);

    // Success and reward of the task's ball; sparse and dense rewards.
    env.set_task(0);  // ball at (1, 1)
    Maze2DState s{Vec2(1.5, 1.0), Vec2::Zero()};
    REQUIRE(env.success(s));
    REQUIRE(env.true_reward(s) == 1.0);
    s.position = Vec2(1.0, 1.51);
    REQUIRE_FALSE(env.success(s));
    REQUIRE(env.true_reward(s) == 0.0);
    REQUIRE_FALSE(env.success(s, 0));
    REQUIRE(env.goal_distance(s, 1) == Approx(std::hypot(2.0, 3.49)));
    Maze2DOptions dense = open_options();
    dense.reward = mpirl::envs::Maze2DReward::Dense;
    REQUIRE(Maze2D(dense).true_reward(s) == Approx(std::exp(-0.51)));

    // The flag is per step, not latched: on while within the radius, off
    // again once the ball has rolled out.
    env.set_state({Vec2(1.0, 1.0), Vec2(0.0, 4.0)});
    std::vector<bool> flags;
    for (int t = 0; t < 25; ++t) {
        const auto r = env.step(act(0.0, 0.0));
        REQUIRE(r.success == (env.goal_distance(env.state(), 0) <= 0.5));
        flags.push_back(r.success);
    }
    REQUIRE(flags.front());
    REQUIRE_FALSE(flags.back());

    // terminate_on_success ends the episode at the first success.
    o.terminate_on_success = true;
    Maze2D term(o);
    term.reset(rng);
    term.set_state({Vec2(1.0, 1.52), Vec2(0.0, -3.0)});
    const auto r = term.step(act(0.0, -1.0));
    REQUIRE(r.success);
    REQUIRE(r.terminated);
    REQUIRE_FALSE(r.truncated);
    REQUIRE_THROWS_AS(term.step(act(0, 0)), mpirl::StateError);
}

TEST_CASE("Maze2D: the geodesic reward pays corridor progress, and its shaping telescopes over an episode",
          "[envs][maze2d]") {
    Maze2DOptions o;  // LARGE, task 0's ball at (7, 1); the dead end (5,4), (6,4), (7,4), (7,5) opens at (7, 6)
    o.reward = mpirl::envs::Maze2DReward::Geodesic;
    REQUIRE(o.shaping_per_cell == 10.0);
    o.shaping_per_cell = 1.0;
    Maze2D env(o);
    const std::vector<int> moves = env.layout().distances_from({7, 1});
    // At every free cell's centre the corridor distance is the cell moves to the goal cell.
    for (const MazeCell c : env.layout().free_cells())
        REQUIRE(env.corridor_distance({MazeLayout::center(c), Vec2::Zero()}, 0) ==
                Approx(moves[env.layout().index(c)]).margin(1e-12));
    REQUIRE(env.corridor_distance({Vec2(7.0, 1.3), Vec2::Zero()}, 0) == Approx(0.3));
    const Maze2DState dead_end{Vec2(7.0, 4.0), Vec2::Zero()};
    REQUIRE(env.goal_distance(dead_end, 0) == Approx(3.0));
    REQUIRE(env.corridor_distance(dead_end, 0) > 15.0);  // out through (7, 6), round by row 3
    // A step from (7, 4) towards the exit is paid, one towards the goal through the wall costs;
    // D4RL's dense reward says the opposite.
    const Maze2DState east{Vec2(7.0, 4.2), Vec2::Zero()}, west{Vec2(7.0, 3.8), Vec2::Zero()};
    REQUIRE(env.true_reward(dead_end, east) == Approx(0.2));
    REQUIRE(env.true_reward(dead_end, west) == Approx(-0.2));
    Maze2DOptions d = o;
    d.reward = mpirl::envs::Maze2DReward::Dense;
    REQUIRE(Maze2D(d).true_reward(west) > Maze2D(d).true_reward(east));
    o.shaping_per_cell = 2.5;
    REQUIRE(Maze2D(o).true_reward(dead_end, east) == Approx(0.5));
    // Over an episode the rewards sum to the success steps plus the corridor
    // distance at the start minus at the end.
    Rng rng(11);
    env.reset(rng);
    const double start = env.corridor_distance(env.state(), 0);
    double sum = 0.0, successes = 0.0;
    while (!env.episode_over()) {
        const auto r = env.step(act(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)));
        sum += r.reward;
        successes += r.success ? 1.0 : 0.0;
    }
    REQUIRE(sum == Approx(successes + start - env.corridor_distance(env.state(), 0)).margin(1e-6));
    REQUIRE(start - env.corridor_distance(env.state(), 0) != 0.0);
    o.shaping_per_cell = -1.0;
    REQUIRE_THROWS_WITH(Maze2D(o), Catch::Contains("shaping_per_cell must be finite and >= 0"));
    REQUIRE_THROWS_AS(env.corridor_distance(dead_end, 4), mpirl::InvalidArgument);
}

TEST_CASE("Maze2D: starts cover the free cells with D4RL's noise", "[envs][maze2d]") {
    Maze2D env;
    Rng rng(8);
    std::set<std::pair<int, int>> seen;
    double vsum = 0, vsq = 0;
    const int n = 4000;
    for (int e = 0; e < n; ++e) {
        env.reset(rng);
        const MazeCell c = env.layout().cell_at(env.position());
        REQUIRE(env.layout().is_free(c));
        const Vec2 off = env.position() - MazeLayout::center(c);
        REQUIRE(off.cwiseAbs().maxCoeff() <= 0.1);
        seen.insert({c.row, c.col});
        vsum += env.velocity().x() + env.velocity().y();
        vsq += env.velocity().squaredNorm();
    }
    REQUIRE(seen.size() == env.layout().free_cells().size());
    CHECK(std::abs(vsum / (2 * n)) < 0.01);
    CHECK(std::sqrt(vsq / (2 * n)) == Approx(0.1).epsilon(0.05));

    Maze2DOptions o;
    o.start_outside_goal_cell = true;
    Maze2D away(o);
    away.set_task(1);
    for (int e = 0; e < 500; ++e) {
        away.reset(rng);
        REQUIRE_FALSE(away.layout().cell_at(away.position()) == away.goal_cell(1));
    }
}

TEST_CASE("Maze2D: one seed gives bit-identical trajectories", "[envs][maze2d]") {
    const auto run = [](std::uint64_t seed) {
        Maze2D env;
        Rng rng(seed);
        std::uint64_t h = 0xcbf29ce484222325ULL;
        for (int e = 0; e < 3; ++e) {
            env.set_task(e % env.num_tasks());
            Eigen::VectorXd obs = env.reset(rng);
            for (double v : obs) h = fnv(h, v);
            for (int t = 0; t < 300; ++t) {
                const auto r = env.step(act(rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5)));
                for (double v : r.obs) h = fnv(h, v);
                h = fnv(h, r.reward);
            }
        }
        return h;
    };
    REQUIRE(run(42) == run(42));
    REQUIRE(run(42) != run(43));

    // step_into gives exactly what step gives.
    Maze2D a, b;
    Rng ra(5), rb(5);
    a.reset(ra);
    b.reset(rb);
    Eigen::VectorXd out;
    for (int t = 0; t < 200; ++t) {
        const Eigen::VectorXd u = act(ra.uniform(-1, 1), ra.uniform(-1, 1));
        const auto r1 = a.step(u);
        const auto r2 = b.step_into(u, out);
        REQUIRE(r2.obs.size() == 0);
        REQUIRE(r1.obs == out);
        REQUIRE(r1.success == r2.success);
        REQUIRE(r1.reward == r2.reward);
    }
}

TEST_CASE("Maze2D: the float version follows the double one", "[envs][maze2d]") {
    mpirl::envs::Maze2DF f;
    Maze2D d;
    Rng r1(3), r2(3);
    const Eigen::VectorXf of = f.reset(r1);
    const Eigen::VectorXd od = d.reset(r2);
    REQUIRE(of.cast<double>().isApprox(od, 1e-6));
    Eigen::VectorXf uf(2);
    uf << 0.5f, -0.25f;
    const auto sf = f.step(uf);
    const auto sd = d.step(uf.cast<double>());
    REQUIRE(sf.obs.cast<double>().isApprox(sd.obs, 1e-6));
}

TEST_CASE("Maze2D: save and load restore the episode exactly, and refuse a checkpoint of another setup",
          "[envs][maze2d]") {
    namespace fs = std::filesystem;
    // One file per process: ctest runs test cases as parallel processes.
    const fs::path path = fs::temp_directory_path() / ("mpirl_maze2d_ckpt_" + std::to_string(::getpid()) + ".bin");
    const auto save = [&](const Maze2D& env) {
        mpirl::ArchiveWriter w;
        env.save(w, "env");
        w.save(path, "MPIRLENV", 1);
    };
    const auto load = [&](Maze2D& env) {
        mpirl::ArchiveReader r(path, "MPIRLENV", 1, 1);
        env.load(r, "env");
    };

    // Mid-episode, pressed against a wall (so the contact count is saved too).
    Maze2D env;  // LARGE_MAZE
    env.set_task(2);
    Rng rng(8);
    env.reset(rng);
    for (int t = 0; t < 120; ++t) env.step(act(1.0, 0.7));
    REQUIRE(env.last_contacts() > 0);
    save(env);
    Maze2D copy;
    load(copy);
    CHECK(copy.state() == env.state());
    CHECK(copy.task() == 2);
    CHECK(copy.elapsed_steps() == 120);
    CHECK(copy.last_contacts() == env.last_contacts());
    Rng actions(4);
    for (int t = 0; t < 50; ++t) {
        const Eigen::VectorXd u = act(actions.uniform(-1, 1), actions.uniform(-1, 1));
        const auto a = env.step(u);
        const auto b = copy.step(u);
        REQUIRE(a.obs == b.obs);
        REQUIRE(a.reward == b.reward);
        REQUIRE(a.success == b.success);
    }

    // An ended episode stays ended; a never-reset env still wants a reset.
    Maze2DOptions short_run;
    short_run.horizon = 10;
    Maze2D ended(short_run);
    ended.reset(rng);
    while (!ended.episode_over()) ended.step(act(0.0, 0.0));
    save(ended);
    Maze2D restored(short_run);
    restored.reset(rng);
    load(restored);
    CHECK(restored.episode_over());
    CHECK_THROWS_AS(restored.step(act(0.0, 0.0)), mpirl::StateError);
    save(Maze2D{});
    Maze2D never_reset(short_run);
    load(never_reset);
    CHECK(never_reset.elapsed_steps() == -1);
    CHECK_THROWS_WITH(never_reset.step(act(0.0, 0.0)), Catch::Contains("call reset()"));

    // Refused, naming the field: a task this maze does not have, a clock past
    // its horizon, a ball inside one of its walls.
    env.set_task(3);
    env.set_state({Vec2(1.0, 6.0), Vec2::Zero()});  // a free cell of LARGE_MAZE, outside the U maze
    save(env);
    Maze2DOptions two_balls;
    two_balls.goals = {{7, 1}, {2, 8}};
    Maze2D two(two_balls);
    CHECK_THROWS_AS(load(two), mpirl::FormatError);
    CHECK_THROWS_WITH(load(two), Catch::Contains("env.task"));
    Maze2DOptions brief;
    brief.horizon = 100;
    Maze2D shorter(brief);
    CHECK_THROWS_WITH(load(shorter), Catch::Contains("env.t'") && Catch::Contains("horizon"));
    Maze2D umaze(Maze2DOptions::preset("umaze"));
    CHECK_THROWS_AS(load(umaze), mpirl::FormatError);
    CHECK_THROWS_WITH(load(umaze), Catch::Contains("env.state") && Catch::Contains("into a wall"));
    fs::remove(path);
}
