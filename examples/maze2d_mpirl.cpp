// The main job: MPIRL on Maze2D from few target demos and a multi-task pool
// (paper section 6, Maze2D). The waypoint expert records the demos on the
// fly unless demo files are given; MPIRL pretrains (BC + P), then trains
// PPO on R = D + lambda * P, evaluating the deterministic policy on fresh
// starts. Writes into --out: learning_curve.csv / .svg, heat maps of D and P
// over the maze at the end (and every --heatmap-interval steps), and the
// final policy's success from each start cell (start_success.txt, also
// printed), and prints the final success rate, wall time and peak memory.
//
//   maze2d_mpirl [--steps 300000] [--seed 0] [--target-demos 2] [--pool-demos 200]
//                [--out maze2d_mpirl_out] [--demos file.h5]
#include <mpirl/data/collect.hpp>
#include <mpirl/envs/maze2d.hpp>
#include <mpirl/envs/maze2d_expert.hpp>
#include <mpirl/envs/maze2d_render.hpp>
#include <mpirl/eval/csv.hpp>
#include <mpirl/eval/plot.hpp>
#include <mpirl/eval/progress.hpp>
#include <mpirl/irl/mpirl.hpp>

#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace {

using Env = mpirl::envs::Maze2DF;
using S = float;
using Method = mpirl::irl::Mpirl<Env>;

struct Args {
    std::string layout = "large";
    mpirl::Index target = 0;
    mpirl::Index target_demos = 2;
    mpirl::Index pool_demos = 200;
    mpirl::Index steps = 300000;
    mpirl::Index eval_interval = 20000;
    mpirl::Index eval_episodes = 10;
    mpirl::Index heatmap_interval = 0;
    double lambda = 1.0;
    std::string policy_label = "prediction";  // P's initial label of policy states: prediction or minimum
    double c_thresh = 0.5;
    std::string shaping = "additive";  // the proximity term: additive (lambda P(s)) or potential
    mpirl::Index relabel_passes = 1;
    double disc_lr = 1e-3;
    std::string disc_input = "state-action";
    std::string disc_negatives = mpirl::irl::MpirlConfig{}.current_rollout_negatives ? "current-rollout" : "fifo";
    // PPO's Maze2D configuration, the fine-tuning preset with wide exploration
    // (the runner's default on Maze2D too, docs/algorithms.md); flags set some fields
    mpirl::rl::PpoConfig ppo = mpirl::rl::exploring_fine_tuning_ppo_config();
    mpirl::Index final_episodes = 100;
    std::uint64_t seed = 0;
    std::string out = "maze2d_mpirl_out";
    bool resume = false;
    bool verbose = false;
    bool anneal = false;
    double sigma_anneal = 0.0;
};

mpirl::data::MultiTaskDataset<S> make_demos(Env env, const Args& a) {
    mpirl::envs::Maze2DExpert expert;
    auto act = [&expert](const Env& e, const mpirl::VectorF&, mpirl::Rng& r) { return expert.act(e, r); };
    mpirl::data::MultiTaskDataset<S> demos;
    for (mpirl::Index t = 0; t < env.num_tasks(); ++t) {
        const mpirl::Index n = t == a.target ? a.target_demos : a.pool_demos;
        if (n == 0) continue;
        env.set_task(t);
        mpirl::Rng rng(a.seed * 7919 + 101 + static_cast<std::uint64_t>(t));
        for (auto& d : mpirl::data::collect(env, act, n, rng).demos) demos.add(std::move(d));
    }
    return demos;
}

void write_heatmaps(Method& m, const std::filesystem::path& dir, const std::string& tag) {
    Env& env = m.eval_env();
    // D(tau_T, s, pi(s)) and P(s) with the ball at rest at each grid point.
    const auto d_field = mpirl::envs::evaluate_grid_batch(
        env,
        [&](const mpirl::MatrixF& obs) {
            mpirl::Rng r(7);
            const mpirl::MatrixF a = m.agent().act_deterministic(obs);
            return mpirl::VectorF(m.discriminator_reward().probability(obs, a, r));
        },
        4);
    const auto p_field =
        mpirl::envs::evaluate_grid_batch(env, [&](const mpirl::MatrixF& obs) { return m.proximity().predict(obs); }, 4);
    mpirl::envs::Maze2DRenderOptions ro;
    ro.draw_agent = false;
    ro.heatmap.lo = 0.0;
    ro.heatmap.hi = 1.0;
    mpirl::envs::render_png(dir / ("heatmap_D" + tag + ".png"), env, ro, &d_field);
    ro.heatmap.lo = -1.0;
    ro.heatmap.hi = 0.0;
    mpirl::envs::render_png(dir / ("heatmap_P" + tag + ".png"), env, ro, &p_field);
}

}  // namespace

int main(int argc, char** argv) try {
    Args a;
    CLI::App app{"MPIRL on Maze2D from few target demos and a multi-task pool (the paper's main setting)"};
    app.add_option("--layout", a.layout, "maze layout: umaze, medium or large")->capture_default_str();
    app.add_option("--target", a.target, "target task (goal ball index)")->capture_default_str();
    app.add_option("--target-demos", a.target_demos, "target-task demos")->capture_default_str()->check(CLI::PositiveNumber);
    app.add_option("--pool-demos", a.pool_demos, "demos of each other task (the multi-task pool)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    app.add_option("--steps", a.steps, "environment steps of training")->capture_default_str()->check(CLI::PositiveNumber);
    app.add_option("--eval-interval", a.eval_interval, "env steps between evaluations")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    app.add_option("--eval-episodes", a.eval_episodes, "episodes per evaluation")->capture_default_str()->check(CLI::PositiveNumber);
    app.add_option("--heatmap-interval", a.heatmap_interval, "env steps between heat-map snapshots (0: end only)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    app.add_option("--lambda", a.lambda, "weight of the proximity reward")->capture_default_str()->check(CLI::NonNegativeNumber);
    app.add_option("--prox-policy-label", a.policy_label,
                   "initial proximity label of stored policy states: prediction (P's, the paper) or minimum (-1)")
        ->capture_default_str()
        ->check(CLI::IsMember({"prediction", "minimum"}));
    app.add_option("--c-thresh", a.c_thresh, "D above this flags a state expert in relabelling")
        ->capture_default_str()
        ->check(CLI::Range(0.0, 1.0));
    app.add_option("--prox-shaping", a.shaping,
                   "the proximity term: additive (lambda P(s), the paper) or potential (lambda (P(s') - P(s)))")
        ->capture_default_str()
        ->check(CLI::IsMember({"additive", "potential"}));
    app.add_option("--relabel-passes", a.relabel_passes, "proximity relabelling passes (of 64 anchors) per iteration")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    app.add_option("--disc-lr", a.disc_lr, "the discriminator's learning rate")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    app.add_option("--disc-input", a.disc_input, "the discriminator head's input: state-action (the paper) or state")
        ->capture_default_str()
        ->check(CLI::IsMember({"state-action", "state"}));
    app.add_option("--disc-negatives", a.disc_negatives,
                   "the discriminator's policy negatives: fifo (the last 20000 pairs) or current-rollout (this "
                   "iteration's only)")
        ->capture_default_str()
        ->check(CLI::IsMember({"fifo", "current-rollout"}));
    app.add_option("--init-log-std", a.ppo.init_log_std, "PPO's initial log standard deviation (after BC)")
        ->capture_default_str();
    app.add_option("--log-std-max", a.ppo.log_std_max, "upper bound of PPO's state-dependent log-std")
        ->capture_default_str();
    app.add_option("--adaptive-kl", a.ppo.adaptive_kl,
                   "PPO's KL target of the adaptive actor step (0: a fixed step, no step control)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    app.add_option("--target-kl", a.ppo.target_kl,
                   "PPO stops an update's epochs once a minibatch's approximate KL exceeds 1.5 x this (0: off)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    app.add_option("--bc-coef", a.ppo.bc_coef, "weight of PPO's BC term on the target demos (0: off)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    app.add_option("--ent", a.ppo.ent_coef, "PPO's entropy coefficient")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    app.add_option("--deterministic-average", a.ppo.deterministic_average,
                   "evaluate the mean action of a Polyak average of the actor's weights with this decay per update, "
                   "in [0, 1) (0: the current weights)")
        ->capture_default_str()
        ->check(CLI::Range(0.0, 0.999999));
    app.add_option("--final-episodes", a.final_episodes,
                   "episodes of the final evaluation (deterministic and stochastic policy, fresh starts)")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    app.add_option("--seed", a.seed, "seed of demos, networks and rollouts")->capture_default_str();
    app.add_option("--out", a.out, "output folder")->capture_default_str();
    app.add_flag("--resume", a.resume, "continue from the checkpoint in --out if there is one");
    app.add_flag("--lr-anneal", a.anneal, "anneal PPO's learning rate linearly to 0 over --steps");
    app.add_option("--sigma-anneal", a.sigma_anneal,
                   "anneal the sampling sigma log-linearly to this factor of the policy's over --steps (0: off)")
        ->capture_default_str()
        ->check(CLI::Range(0.0, 1.0));
    app.add_flag("--verbose", a.verbose, "print the method's diagnostics after every iteration");
    CLI11_PARSE(app, argc, argv);

    const auto t0 = std::chrono::steady_clock::now();
    const std::filesystem::path out(a.out);
    std::filesystem::create_directories(out);
    Env env(mpirl::envs::Maze2DOptions::preset(a.layout));
    if (a.target < 0 || a.target >= env.num_tasks())
        throw mpirl::InvalidArgument("--target must lie in [0, " + std::to_string(env.num_tasks() - 1) + "]");

    auto demos = make_demos(env, a);
    std::printf("Maze2D %s, target task %ld: %ld target demos, pool of %ld tasks x %ld demos (%ld transitions)\n",
                a.layout.c_str(), static_cast<long>(a.target), static_cast<long>(a.target_demos),
                static_cast<long>(demos.num_tasks() - 1), static_cast<long>(a.pool_demos),
                static_cast<long>(demos.num_transitions()));

    mpirl::irl::MpirlConfig cfg;
    cfg.train.total_steps = a.steps;
    cfg.train.eval_interval = a.eval_interval;
    cfg.train.eval_episodes = a.eval_episodes;
    cfg.train.checkpoint_path = out / "checkpoint.bin";
    cfg.train.checkpoint_interval = 50000;
    cfg.train.final_eval_episodes = a.final_episodes;
    cfg.reward.lambda_prox = a.lambda;
    cfg.proximity_data.gamma = 1.0 / static_cast<double>(env.options().horizon);
    cfg.proximity_data.policy_label =
        a.policy_label == "minimum" ? mpirl::reward::PolicyLabel::Minimum : mpirl::reward::PolicyLabel::Prediction;
    cfg.c_thresh = a.c_thresh;
    cfg.reward.shaping = a.shaping == "potential" ? mpirl::reward::ProximityShaping::PotentialDifference
                                                  : mpirl::reward::ProximityShaping::Additive;
    cfg.relabel_passes = a.relabel_passes;
    cfg.discriminator.lr = a.disc_lr;
    cfg.discriminator.head_sees_action = a.disc_input != "state";
    cfg.current_rollout_negatives = a.disc_negatives == "current-rollout";
    mpirl::rl::PpoConfig ppo = a.ppo;
    if (a.anneal) ppo.lr_anneal_steps = a.steps;
    if (a.sigma_anneal > 0) {
        ppo.sigma_anneal_steps = a.steps;
        ppo.sigma_final_scale = a.sigma_anneal;
    }
    Method m(env, std::move(demos), a.target, cfg, ppo, a.seed);
    if (a.resume && m.resume_if_present(cfg.train.checkpoint_path))
        std::printf("resumed from %s at %ld env steps\n", cfg.train.checkpoint_path.string().c_str(),
                    static_cast<long>(m.env_steps()));

    const bool append = a.resume && std::filesystem::exists(out / "learning_curve.csv") && !m.history().empty();
    mpirl::eval::CsvWriter csv(out / "learning_curve.csv", {"env_steps", "success_rate", "return", "wall_s"}, append);
    if (!append)
        for (const auto& e : m.history()) csv.row({double(e.env_steps), e.success_rate, e.mean_return, e.wall_seconds});
    mpirl::eval::ProgressLine progress(a.steps);
    mpirl::Index next_heatmap = a.heatmap_interval > 0 ? (m.env_steps() / a.heatmap_interval + 1) * a.heatmap_interval : 0;
    bool first_eval_written = !m.history().empty();
    std::optional<mpirl::eval::FinalEvaluation> start_eval;  // the final evaluation's episodes, on the stage-1 policy
    m.add_callback([&](const mpirl::irl::IterationInfo& it) {
        if (it.iteration == 0 && it.evaluation) start_eval = m.evaluate_final();
        if (it.evaluation) {
            const auto& e = *it.evaluation;
            csv.row({double(e.env_steps), e.success_rate, e.mean_return, e.wall_seconds});
        }
        if (a.heatmap_interval > 0 && it.env_steps >= next_heatmap) {
            write_heatmaps(m, out, "_" + std::to_string(it.env_steps));
            while (next_heatmap <= it.env_steps) next_heatmap += a.heatmap_interval;
        }
        if (a.verbose) {
            std::fprintf(stderr, "it %ld steps %ld", static_cast<long>(it.iteration), static_cast<long>(it.env_steps));
            for (const auto& [k, v] : it.diagnostics) std::fprintf(stderr, " %s=%.4g", k.c_str(), v);
            std::fprintf(stderr, "\n");
        }
        progress.update(it.env_steps, it.latest ? it.latest->success_rate : -1.0);
        return false;
    });
    const auto final_point = m.train();
    progress.finish(m.env_steps());
    if (!first_eval_written && !m.history().empty() && m.history().size() == 1)
        csv.row({double(final_point.env_steps), final_point.success_rate, final_point.mean_return,
                 final_point.wall_seconds});

    // The learning curve as SVG, from the whole history (resumed runs included).
    mpirl::eval::LinePlot plot;
    plot.title = "MPIRL on Maze2D " + a.layout + ", task " + std::to_string(a.target) + ", " +
                 std::to_string(a.target_demos) + " target demos";
    plot.x_label = "environment steps";
    plot.y_label = "success rate";
    plot.y_min = 0.0;
    plot.y_max = 1.0;
    mpirl::eval::PlotSeries series;
    series.name = "MPIRL (seed " + std::to_string(a.seed) + ")";
    for (const auto& e : m.history()) {
        series.x.push_back(double(e.env_steps));
        series.y.push_back(e.success_rate);
    }
    plot.series.push_back(series);
    mpirl::eval::write_svg(out / "learning_curve.svg", plot);
    write_heatmaps(m, out, "");

    const auto final_eval = m.evaluate_final();
    // Where the final policy fails: its success from each start cell.
    mpirl::Rng cell_rng(a.seed ^ 0x5ce11ULL);
    const auto by_cell = mpirl::envs::success_by_start_cell(
        m.eval_env(), [&](const mpirl::MatrixF& obs) { return m.agent().act_deterministic(obs); }, 5, cell_rng);
    mpirl::write_file_atomic(out / "start_success.txt", by_cell.text(m.eval_env().goal_cell(a.target)));

    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const auto& h = m.history();
    const auto best = *std::max_element(h.begin(), h.end(), [](const auto& x, const auto& y) {
        return x.success_rate < y.success_rate;
    });
    std::printf("success after stage 1 (BC + P pretraining) %.0f%%, best %.0f%% at %ld env steps\n",
                100.0 * h.front().success_rate, 100.0 * best.success_rate, static_cast<long>(best.env_steps));
    std::printf("last evaluation %.0f%% (%ld episodes at %ld env steps)\n", 100.0 * final_point.success_rate,
                static_cast<long>(a.eval_episodes), static_cast<long>(final_point.env_steps));
    if (start_eval)
        std::printf("stage 1 on the final evaluation's episodes: %.1f%% (deterministic), %.1f%% (stochastic)\n",
                    100.0 * start_eval->deterministic.success_rate, 100.0 * start_eval->stochastic.success_rate);
    std::printf("final success rate %.1f%% (deterministic policy, %ld fresh episodes; stochastic policy %.1f%%)\n",
                100.0 * final_eval.deterministic.success_rate, static_cast<long>(final_eval.episodes),
                100.0 * final_eval.stochastic.success_rate);
    std::printf("success by start cell, deterministic policy, %ld episodes each (GG: the goal):\n%s",
                static_cast<long>(by_cell.episodes_per_cell), by_cell.text(m.eval_env().goal_cell(a.target)).c_str());
    std::printf("wrote %s/{learning_curve.csv,learning_curve.svg,heatmap_D.png,heatmap_P.png,start_success.txt}\n",
                a.out.c_str());
    std::printf("wall time %s, peak memory %.0f MiB\n", mpirl::eval::format_duration(wall).c_str(), mpirl::eval::peak_rss_mib());
    return 0;
} catch (const std::exception& e) {
    std::fprintf(stderr, "maze2d_mpirl: %s\n", e.what());
    return 1;
}
