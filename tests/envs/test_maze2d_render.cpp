// Maze2D heat maps and renders: grid evaluation (per point and batched),
// masking of walls, and what the PNG shows (walls, balls, task ring, agent,
// trajectory, heat map overlay).
#include <catch2/catch.hpp>

#include <mpirl/envs/maze2d.hpp>
#include <mpirl/envs/maze2d_render.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <vector>

using mpirl::Index;
using mpirl::Rgb;
using mpirl::Rng;
using mpirl::envs::Maze2D;
using mpirl::envs::Maze2DOptions;
using mpirl::envs::MazeGrid;

namespace {

// Distance from the ball to ball k, read from the observation alone.
double distance_to_ball(const Eigen::VectorXd& obs, Index k) {
    return std::hypot(obs(0) - obs(4 + 2 * k), obs(1) - obs(5 + 2 * k));
}

}  // namespace

TEST_CASE("evaluate_grid: a field of the observation over maze positions, NaN in walls", "[envs][maze2d]") {
    Maze2D env(Maze2DOptions::preset("umaze"));  // 5 x 5, balls (1,1) (1,3) (3,3) (3,1)
    const mpirl::Matrix<double> f =
        mpirl::envs::evaluate_grid(env, [](const Eigen::VectorXd& o) { return distance_to_ball(o, 0); }, 4);
    REQUIRE(f.rows() == 20);
    REQUIRE(f.cols() == 20);
    // Entry (a, b) sits at x = -0.5 + (a + 0.5) / 4; (6, 6) is (1.125, 1.125).
    REQUIRE(f(6, 6) == Approx(std::hypot(0.125, 0.125)));
    REQUIRE(f(5, 13) == Approx(std::hypot(-0.125 + 0.0, 2.875 - 1.0)));
    REQUIRE(std::isnan(f(0, 0)));    // border wall
    REQUIRE(std::isnan(f(10, 6)));   // wall cell (2, 1)
    REQUIRE_FALSE(std::isnan(f(10, 14)));  // free cell (2, 3)
    Index free_points = 0;
    for (Index a = 0; a < f.rows(); ++a)
        for (Index b = 0; b < f.cols(); ++b) free_points += std::isnan(f(a, b)) ? 0 : 1;
    REQUIRE(free_points == 7 * 16);

    // The velocity is zero and the balls are the env's at every point.
    const auto speed_and_balls = [&](const Eigen::VectorXd& o) {
        double dev = std::abs(o(2)) + std::abs(o(3));
        for (Index k = 0; k < 4; ++k) dev += (o.segment(4 + 2 * k, 2) - env.ball_positions()[static_cast<std::size_t>(k)]).norm();
        return dev;
    };
    const mpirl::Matrix<double> zero = mpirl::envs::evaluate_grid(env, speed_and_balls, 2);
    for (Index a = 0; a < zero.rows(); ++a)
        for (Index b = 0; b < zero.cols(); ++b)
            if (!std::isnan(zero(a, b))) REQUIRE(zero(a, b) == 0.0);

    // The batched form gives the same matrix from one call.
    int calls = 0;
    const mpirl::Matrix<double> g = mpirl::envs::evaluate_grid_batch(
        env,
        [&](const mpirl::Matrix<double>& batch) {
            ++calls;
            Eigen::RowVectorXd out(batch.cols());
            for (Index j = 0; j < batch.cols(); ++j) out(j) = distance_to_ball(batch.col(j), 0);
            return out;
        },
        4);
    REQUIRE(calls == 1);
    REQUIRE(((g.array() == f.array()) || (g.array().isNaN() && f.array().isNaN())).all());

    REQUIRE_THROWS_AS(mpirl::envs::evaluate_grid(env, [](const Eigen::VectorXd&) { return NAN; }, 2),
                      mpirl::NumericError);
    REQUIRE_THROWS_AS(mpirl::envs::evaluate_grid(env, [](const Eigen::VectorXd&) { return 0.0; }, 0),
                      mpirl::InvalidArgument);
    REQUIRE_THROWS_AS(mpirl::envs::evaluate_grid_batch(
                          env, [](const mpirl::Matrix<double>&) { return Eigen::VectorXd::Zero(3).eval(); }, 2),
                      mpirl::ShapeError);
    const MazeGrid grid = MazeGrid::over(env.layout(), 1);
    REQUIRE(grid.points.size() == 7);
    REQUIRE_THROWS_AS(grid.scatter(Eigen::VectorXd::Zero(6)), mpirl::ShapeError);
}

TEST_CASE("render_maze2d: walls, balls, the task ring, the agent and trajectories", "[envs][maze2d]") {
    Maze2D env(Maze2DOptions::preset("umaze"));
    env.set_task(1);  // ball at (1, 3)
    Rng rng(1);
    env.reset(rng);
    env.set_state({Eigen::Vector2d(3.0, 2.0), Eigen::Vector2d::Zero()});
    mpirl::envs::Maze2DRenderOptions opt;
    opt.pixels_per_cell = 40;
    opt.trajectories = {{{3.0, 1.0}, {3.0, 3.0}}};
    const mpirl::Image img = mpirl::envs::render_maze2d(env, opt);
    REQUIRE(img.width() == 200);
    REQUIRE(img.height() == 200);
    // World (x, y) -> pixel ((y + 0.5) * 40, (x + 0.5) * 40).
    REQUIRE(img.pixel(5, 5) == opt.wall_color);              // cell (0, 0)
    REQUIRE(img.pixel(60, 100) == opt.wall_color);           // cell (2, 1)
    REQUIRE(img.pixel(100, 60) == opt.floor_color);          // cell (1, 2), nothing drawn there
    REQUIRE(img.pixel(60, 60) == Rgb{220, 40, 40});          // ball 0 at (1, 1)
    REQUIRE(img.pixel(140, 60) == Rgb{40, 160, 60});         // ball 1 at (1, 3), the task's
    REQUIRE(img.pixel(140 + 10, 60) == mpirl::colors::black);  // its ring, radius 0.26 cells
    REQUIRE_FALSE(img.pixel(60 + 10, 60) == mpirl::colors::black);  // no ring round ball 0
    REQUIRE(img.pixel(100, 140) == opt.agent_color);         // the agent at (3, 2)
    REQUIRE(img.pixel(80, 140) == opt.trajectory_color);     // trajectory along row 3
    opt.draw_agent = false;
    opt.draw_balls = false;
    opt.trajectories.clear();
    const mpirl::Image bare = mpirl::envs::render_maze2d(env, opt);
    REQUIRE(bare.pixel(100, 140) == opt.floor_color);
    REQUIRE(bare.pixel(60, 60) == opt.floor_color);
    opt.pixels_per_cell = 1;
    REQUIRE_THROWS_AS(mpirl::envs::render_maze2d(env, opt), mpirl::InvalidArgument);
}

TEST_CASE("render_png: a heat map overlay under the walls, written as a PNG", "[envs][maze2d]") {
    Maze2D env(Maze2DOptions::preset("umaze"));
    Rng rng(2);
    env.reset(rng);
    const mpirl::Matrix<double> field =
        mpirl::envs::evaluate_grid(env, [](const Eigen::VectorXd& o) { return -distance_to_ball(o, 0); }, 1);
    mpirl::envs::Maze2DRenderOptions opt;
    opt.pixels_per_cell = 20;
    opt.draw_agent = false;
    opt.draw_balls = false;
    opt.heatmap.map = mpirl::Colormap::Gray;
    const mpirl::Image img = mpirl::envs::render_maze2d(env, opt, &field);
    // Cell (1, 1) holds the maximum (0), cell (3, 3) the minimum (-sqrt 8);
    // cell (1, 2), at distance 1, sits in between.
    REQUIRE(img.pixel(30, 30) == Rgb{255, 255, 255});
    REQUIRE(img.pixel(70, 70) == Rgb{0, 0, 0});
    REQUIRE(img.pixel(50, 30) == mpirl::colormap((std::sqrt(8.0) - 1.0) / std::sqrt(8.0), mpirl::Colormap::Gray));
    REQUIRE(img.pixel(30, 50) == opt.wall_color);  // walls are drawn over the masked cells

    const auto dir = std::filesystem::temp_directory_path() / "mpirl_test_maze2d";
    std::filesystem::create_directories(dir);
    const auto path = dir / "heat.png";
    mpirl::envs::render_png(path, env, opt, &field);
    std::ifstream in(path, std::ios::binary);
    const std::vector<unsigned char> bytes{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
    REQUIRE(bytes.size() > 24);
    REQUIRE(bytes[1] == 'P');
    REQUIRE(bytes[19] == 100);  // width 100 (big-endian u32 at byte 16)
    REQUIRE(bytes[23] == 100);
    REQUIRE_THROWS_AS(mpirl::envs::render_png(dir / "missing" / "x.png", env, opt), mpirl::IoError);
}
