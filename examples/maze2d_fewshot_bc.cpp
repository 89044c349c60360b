// Few-shot behaviour cloning on Maze2D, the paper's BC baseline: the waypoint
// expert records a few demos of the target task (random starts), the PPO
// actor's mean is cloned on them (MSE, paper Eq. 5), and the deterministic
// policy is evaluated on fresh starts beside the expert and the no-skill
// floors. Writes a PNG of the demos (pink) and cloned-policy rollouts (blue).
//
//   maze2d_fewshot_bc [--layout large] [--task 0] [--demos 2] [--seeds 3]
//                     [--episodes 50] [--epochs 300] [--png maze2d_bc.png]
#include <mpirl/data/collect.hpp>
#include <mpirl/envs/maze2d.hpp>
#include <mpirl/envs/maze2d_expert.hpp>
#include <mpirl/envs/maze2d_render.hpp>
#include <mpirl/eval/evaluate.hpp>
#include <mpirl/eval/progress.hpp>
#include <mpirl/rl/ppo.hpp>

#include <CLI/CLI.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

namespace {

using Env = mpirl::envs::Maze2DF;
using Agent = mpirl::rl::Ppo<float>;

struct Args {
    std::string layout = "large";
    mpirl::Index task = 0;
    mpirl::Index demos = 2;
    int seeds = 3;
    mpirl::Index episodes = 50;
    mpirl::Index epochs = 300;
    std::string png = "maze2d_bc.png";
};

std::vector<Eigen::Vector2d> rollout_path(Env& env, Agent& agent, mpirl::Rng& rng) {
    mpirl::VectorF obs = env.reset(rng);
    std::vector<Eigen::Vector2d> path{env.position()};
    mpirl::MatrixF batch(obs.size(), 1);
    while (!env.episode_over()) {
        batch.col(0) = obs;
        obs = env.step(agent.act_deterministic(batch).col(0)).obs;
        path.push_back(env.position());
    }
    return path;
}

}  // namespace

int main(int argc, char** argv) try {
    static_assert(mpirl::MultiTaskEnvironment<Env>);
    Args a;
    CLI::App app{"Few-shot behaviour cloning on Maze2D (the paper's BC baseline)"};
    app.add_option("--layout", a.layout, "maze layout: umaze, medium or large")->capture_default_str();
    app.add_option("--task", a.task, "target task (goal ball index)")->capture_default_str();
    app.add_option("--demos", a.demos, "target-task demos to clone")->capture_default_str()->check(CLI::PositiveNumber);
    app.add_option("--seeds", a.seeds, "independent runs (demo sets and initialisations)")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    app.add_option("--episodes", a.episodes, "evaluation episodes per run")->capture_default_str()->check(CLI::PositiveNumber);
    app.add_option("--epochs", a.epochs, "BC passes over the demos")->capture_default_str()->check(CLI::PositiveNumber);
    app.add_option("--png", a.png, "render of demos and cloned rollouts")->capture_default_str();
    CLI11_PARSE(app, argc, argv);

    const auto t0 = std::chrono::steady_clock::now();
    Env env(mpirl::envs::Maze2DOptions::preset(a.layout));
    if (a.task < 0 || a.task >= env.num_tasks())
        throw mpirl::InvalidArgument("--task must lie in [0, " + std::to_string(env.num_tasks() - 1) + "]");
    env.set_task(a.task);
    mpirl::envs::Maze2DExpert expert;

    std::printf("Maze2D %s, target task %ld, %ld demos, %d seeds, %ld evaluation episodes each\n", a.layout.c_str(),
                static_cast<long>(a.task), static_cast<long>(a.demos), a.seeds, static_cast<long>(a.episodes));

    // Expert reference on the same evaluation protocol.
    mpirl::Rng expert_rng(99);
    int expert_wins = 0;
    for (mpirl::Index e = 0; e < a.episodes; ++e) {
        env.reset(expert_rng);
        bool won = false;
        while (!env.episode_over()) won = env.step(expert.act(env, expert_rng)).success || won;
        expert_wins += won;
    }

    std::vector<double> rates;
    std::vector<std::vector<Eigen::Vector2d>> demo_paths, policy_paths;
    for (int seed = 0; seed < a.seeds; ++seed) {
        mpirl::Rng rng(1000 + static_cast<std::uint64_t>(seed));
        auto act_on_env = [&expert](const Env& e, const mpirl::VectorF&, mpirl::Rng& r) { return expert.act(e, r); };
        const auto demos = mpirl::data::collect(env, act_on_env, a.demos, rng);
        mpirl::MatrixF obs, act;
        mpirl::Index total = 0;
        for (const auto& d : demos.demos) total += d.length();
        obs.resize(env.obs_dim(), total);
        act.resize(env.act_dim(), total);
        mpirl::Index c = 0;
        for (const auto& d : demos.demos) {
            obs.middleCols(c, d.length()) = d.observations().leftCols(d.length());
            act.middleCols(c, d.length()) = d.actions();
            c += d.length();
        }
        Agent agent(env.obs_dim(), env.act_dim(), mpirl::rl::PpoConfig{}, rng);
        mpirl::rl::BcOptions bc;
        bc.epochs = a.epochs;
        const double loss = agent.bc_pretrain(obs, act, bc, rng);
        agent.normalizer().freeze();
        mpirl::Rng eval_rng(5000 + static_cast<std::uint64_t>(seed));
        const auto r = mpirl::eval::evaluate_policy(env, agent, eval_rng, {a.episodes, 1000000});
        rates.push_back(r.success_rate);
        std::printf("  seed %d: %ld demo steps, BC loss %.4f, success %.0f%% (%ld/%ld)\n", seed,
                    static_cast<long>(total), loss, 100.0 * r.success_rate,
                    static_cast<long>(std::lround(r.success_rate * double(a.episodes))), static_cast<long>(a.episodes));
        if (seed == 0) {
            for (const auto& d : demos.demos) {
                std::vector<Eigen::Vector2d> p;
                for (mpirl::Index t = 0; t <= d.length(); ++t)
                    p.emplace_back(d.observations()(0, t), d.observations()(1, t));
                demo_paths.push_back(std::move(p));
            }
            mpirl::Rng show(42);
            for (int k = 0; k < 4; ++k) policy_paths.push_back(rollout_path(env, agent, show));
        }
    }
    double mean = 0, var = 0;
    for (double r : rates) mean += r / static_cast<double>(rates.size());
    for (double r : rates) var += (r - mean) * (r - mean) / static_cast<double>(rates.size());

    // Cloned rollouts in blue from the renderer, the demos drawn over them in pink.
    mpirl::envs::Maze2DRenderOptions ro;
    ro.trajectories = policy_paths;
    ro.trajectory_color = {40, 90, 220};
    ro.draw_agent = false;
    mpirl::Image img = mpirl::envs::render_maze2d(env, ro);
    const double s = ro.pixels_per_cell;
    for (const auto& p : demo_paths)
        for (std::size_t k = 1; k < p.size(); ++k)
            img.line((p[k - 1].y() + 0.5) * s, (p[k - 1].x() + 0.5) * s, (p[k].y() + 0.5) * s, (p[k].x() + 0.5) * s,
                     {230, 60, 150}, 3.0);
    mpirl::write_png(a.png, img);

    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("expert success %.0f%%; BC from %ld demos: %.0f%% +- %.0f%% over %d seeds\n",
                100.0 * expert_wins / double(a.episodes), static_cast<long>(a.demos), 100.0 * mean,
                100.0 * std::sqrt(var), a.seeds);
    std::printf("wrote %s; wall time %s, peak memory %.0f MiB\n", a.png.c_str(), mpirl::eval::format_duration(wall).c_str(),
                mpirl::eval::peak_rss_mib());
    return 0;
} catch (const std::exception& e) {
    std::fprintf(stderr, "maze2d_fewshot_bc: %s\n", e.what());
    return 1;
}
