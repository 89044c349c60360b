// Maze2D at a glance: for each task of a layout preset, the success rate of
// the waypoint expert and the floors a learned policy must beat (the best
// constant action and a uniformly random policy), then a PNG of one expert
// episode over a heat map of the expert's shortest-path distance to the goal.
//
//   maze2d_floor [layout] [episodes] [png]
//     layout    umaze, medium or large (default: large, the paper's setup)
//     episodes  seeded episodes per task and per policy (default 200)
//     png       output path of the render (default maze2d.png)
#include <mpirl/envs/maze2d.hpp>
#include <mpirl/envs/maze2d_expert.hpp>
#include <mpirl/envs/maze2d_render.hpp>

#include <cstdio>
#include <exception>
#include <string>
#include <vector>

int main(int argc, char** argv) try {
    using mpirl::envs::Maze2D;
    static_assert(mpirl::MultiTaskEnvironment<Maze2D>);

    const std::string layout = argc > 1 ? argv[1] : "large";
    const int episodes = argc > 2 ? std::stoi(argv[2]) : 200;
    const std::string png = argc > 3 ? argv[3] : "maze2d.png";
    if (episodes < 1) throw mpirl::InvalidArgument("episodes must be >= 1");

    const mpirl::envs::Maze2DOptions options = mpirl::envs::Maze2DOptions::preset(layout);
    Maze2D env(options);
    mpirl::envs::Maze2DExpert expert;

    // Expert success (latched over the episode) and the step of first success.
    std::vector<double> expert_success, expert_first;
    for (mpirl::Index task = 0; task < env.num_tasks(); ++task) {
        env.set_task(task);
        mpirl::Rng rng(1000 + static_cast<std::uint64_t>(task));
        int wins = 0;
        double first_sum = 0;
        for (int e = 0; e < episodes; ++e) {
            env.reset(rng);
            bool won = false;
            while (!env.episode_over()) {
                const auto r = env.step(expert.act(env, rng));
                if (r.success && !won) first_sum += static_cast<double>(env.elapsed_steps());
                won = won || r.success;
            }
            wins += won ? 1 : 0;
        }
        expert_success.push_back(static_cast<double>(wins) / episodes);
        expert_first.push_back(wins > 0 ? first_sum / wins : 0.0);
    }

    mpirl::Rng floor_rng(7);
    mpirl::envs::Maze2DFloorOptions fo;
    fo.episodes = episodes;
    fo.directions = 16;
    const mpirl::envs::Maze2DFloor floor = mpirl::envs::maze2d_floor(options, floor_rng, fo);

    std::printf("Maze2D %s, horizon %ld, %d episodes per task and policy\n", layout.c_str(),
                static_cast<long>(env.horizon()), episodes);
    std::printf("| task | goal cell | expert | expert first success (steps) | best constant action | "
                "its success | random policy |\n|---|---|---|---|---|---|---|\n");
    for (mpirl::Index task = 0; task < env.num_tasks(); ++task) {
        const auto k = static_cast<std::size_t>(task);
        const mpirl::envs::MazeCell g = env.goal_cell(task);
        std::printf("| %ld | (%d, %d) | %.1f%% | %.0f | (%+.2f, %+.2f) | %.1f%% | %.1f%% |\n", static_cast<long>(task),
                    g.row, g.col, 100.0 * expert_success[k], expert_first[k], floor.best_constant_action[k].x(),
                    floor.best_constant_action[k].y(), 100.0 * floor.best_constant_success[k],
                    100.0 * floor.random_success[k]);
    }

    // One expert episode of task 0 over its distance-to-goal field.
    env.set_task(0);
    mpirl::Rng rng(3);
    env.reset(rng);
    std::vector<Eigen::Vector2d> path{env.position()};
    while (!env.episode_over()) {
        env.step(expert.act(env, rng));
        path.push_back(env.position());
    }
    const std::vector<int> cells = env.layout().distances_from(env.goal_cell(0));
    const mpirl::Matrix<double> field = mpirl::envs::evaluate_grid(
        env,
        [&](const mpirl::VectorD& obs) {
            const auto c = env.layout().cell_at({obs(0), obs(1)});
            return -static_cast<double>(cells[env.layout().index(c)]);
        },
        4);
    mpirl::envs::Maze2DRenderOptions ro;
    ro.trajectories = {path};
    mpirl::envs::render_png(png, env, ro, &field);
    std::printf("wrote %s\n", png.c_str());
    return 0;
} catch (const std::exception& e) {
    std::fprintf(stderr, "maze2d_floor: %s\n", e.what());
    return 1;
}
