// needs: box2d
// The Box2D tabletop suite at a glance: renders every task (its first state
// and the state at the expert's first success, side by side) to PNG files,
// and prints a markdown table of success rates per task with every factor of
// variation on: the scripted expert (clean and noisy), a uniformly random
// policy and the best constant action (the no-skill floors).
//
//   tabletop_gallery --out docs/images/tabletop --episodes 50 --seed 1
#include <mpirl/envs/box2d/tabletop.hpp>
#include <mpirl/envs/box2d/tabletop_expert.hpp>
#include <mpirl/envs/box2d/tabletop_render.hpp>

#include <CLI/CLI.hpp>

#include <cstdio>
#include <filesystem>
#include <functional>
#include <string>

using mpirl::Image;
using mpirl::Rng;
using mpirl::Vector;
using namespace mpirl::envs;

namespace {

TabletopOptions all_factors() {
    TabletopOptions o;
    o.factors = FactorConfig::all();
    return o;
}

/// Fraction of `episodes` episodes in which `policy` succeeded.
double success_rate(TabletopEnv& env, int episodes, std::uint64_t seed,
                    const std::function<Vector<double>(const TabletopEnv&, Rng&)>& policy) {
    Rng rng(seed);
    int wins = 0;
    for (int e = 0; e < episodes; ++e) {
        env.reset(rng);
        while (!env.episode_over()) env.step(policy(env, rng));
        wins += env.episode_success() ? 1 : 0;
    }
    return static_cast<double>(wins) / episodes;
}

/// The start of an expert episode and its first successful state, side by side.
Image start_and_success(const std::string& task, std::uint64_t seed, int ppm) {
    TabletopEnv env(task, all_factors());
    TabletopExpert expert;
    Rng rng(seed);
    env.reset(rng);
    const Image first = render_tabletop(env, {.pixels_per_metre = ppm});
    while (!env.episode_over() && !env.step(expert.act(env)).success) {
    }
    const Image solved = render_tabletop(env, {.pixels_per_metre = ppm});
    const int gap = 6;
    Image both(2 * first.width() + gap, first.height(), mpirl::colors::white);
    for (int y = 0; y < first.height(); ++y)
        for (int x = 0; x < first.width(); ++x) {
            both.set(x, y, first.pixel(x, y));
            both.set(x + first.width() + gap, y, solved.pixel(x, y));
        }
    return both;
}

}  // namespace

int main(int argc, char** argv) try {
    CLI::App app{"Render every tabletop task and print success rates per task"};
    std::string out;
    int episodes = 50;
    std::uint64_t seed = 1;
    int ppm = 250;
    double noise = 0.3;
    app.add_option("--out", out, "folder for <task>.png (none: no renders)");
    app.add_option("--episodes", episodes, "episodes per task and policy (0: no table)")->check(CLI::NonNegativeNumber);
    app.add_option("--seed", seed, "seed of the resets");
    app.add_option("--ppm", ppm, "pixels per metre of the renders")->check(CLI::Range(50, 2000));
    app.add_option("--noise", noise, "action noise of the noisy expert")->check(CLI::NonNegativeNumber);
    CLI11_PARSE(app, argc, argv);

    if (!out.empty()) {
        std::filesystem::create_directories(out);
        for (const auto& task : TabletopEnv::all_task_names())
            mpirl::write_png(std::filesystem::path(out) / (task + ".png"), start_and_success(task, seed, ppm));
        std::printf("wrote %zu renders to %s\n", TabletopEnv::all_task_names().size(), out.c_str());
    }
    if (episodes == 0) return 0;

    // the constant actions tried for the floor: every direction of the unit
    // square's corners and edges, and standing still, with the grip open or closed
    std::vector<Vector<double>> constants;
    for (double dx : {-1.0, 0.0, 1.0})
        for (double dy : {-1.0, 0.0, 1.0})
            for (double g : {-1.0, 1.0}) {
                Vector<double> a(3);
                a << dx, dy, g;
                constants.push_back(a);
            }
    std::printf("| task | expert | expert, noise %.1f | random | best constant (dx, dy, grip) |\n", noise);
    std::printf("| --- | --- | --- | --- | --- |\n");
    for (const auto& task : TabletopEnv::all_task_names()) {
        TabletopEnv env(task, all_factors());
        TabletopExpert clean, noisy({.action_noise = noise});
        const double e = success_rate(env, episodes, seed, [&](const TabletopEnv& s, Rng& r) { return clean.act(s, r); });
        const double n = success_rate(env, episodes, seed, [&](const TabletopEnv& s, Rng& r) { return noisy.act(s, r); });
        const double rnd = success_rate(env, episodes, seed, [](const TabletopEnv&, Rng& r) {
            Vector<double> a(3);
            for (int i = 0; i < 3; ++i) a(i) = r.uniform(-1.0, 1.0);
            return a;
        });
        double best = -1.0;
        Vector<double> best_a;
        for (const auto& c : constants) {
            const double s = success_rate(env, episodes, seed, [&c](const TabletopEnv&, Rng&) { return c; });
            if (s > best) {
                best = s;
                best_a = c;
            }
        }
        std::printf("| %s | %.0f%% | %.0f%% | %.0f%% | %.0f%% (%+.0f, %+.0f, %+.0f) |\n", task.c_str(), 100 * e,
                    100 * n, 100 * rnd, 100 * best, best_a(0), best_a(1), best_a(2));
        std::fflush(stdout);
    }
    return 0;
} catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
}
