// Trains Reacher's SAC expert (the one the runner's --env reacher records
// demos with) and prints its training time and its success rate and mean
// return against a uniform random policy and an arm held still, over the
// same fresh episodes.
//
//   reacher_expert                          the runner's expert (seed 0, default options)
//   reacher_expert --seeds 3 --steps 10000  three seeds of a smaller budget
//
// --seed, --seeds  first seed and how many (one expert per seed)
// --steps          SAC's environment steps (ReacherSacExpertOptions::steps)
// --hidden         hidden width of both layers of the actor and critics
// --episodes       evaluation episodes per expert
#include <mpirl/experiment/reacher_expert.hpp>

#include <CLI/CLI.hpp>

#include <cstdint>
#include <cstdio>
#include <exception>

int main(int argc, char** argv) try {
    namespace ex = mpirl::experiment;
    ex::ReacherSacExpertOptions opt;
    std::uint64_t seed = 0;
    int seeds = 1;
    mpirl::Index hidden = opt.hidden.front(), episodes = 200;
    CLI::App app("Train Reacher's SAC expert and measure it against a uniform random policy");
    app.add_option("--seed", seed, "first seed")->capture_default_str();
    app.add_option("--seeds", seeds, "experts to train, seeds seed, seed + 1, ...")->check(CLI::Range(1, 100))
        ->capture_default_str();
    app.add_option("--steps", opt.steps, "SAC's environment steps")->check(CLI::PositiveNumber)->capture_default_str();
    app.add_option("--hidden", hidden, "hidden width (two layers)")->check(CLI::PositiveNumber)->capture_default_str();
    app.add_option("--episodes", episodes, "evaluation episodes")->check(CLI::PositiveNumber)->capture_default_str();
    CLI11_PARSE(app, argc, argv);
    opt.hidden = {hidden, hidden};

    constexpr std::uint64_t kEvalSeed = 12345;  // the same evaluation episodes for every expert
    mpirl::Rng floor_starts(kEvalSeed), floor_actions(kEvalSeed + 1);
    const auto floor =
        ex::reacher_random_floor(mpirl::envs::Reacher<float>(opt.env), episodes, floor_starts, floor_actions);
    std::printf("random policy: success %.1f%%, mean return %.2f (%ld episodes)\n", 100 * floor.success_rate,
                floor.mean_return, static_cast<long>(episodes));
    mpirl::Rng still_starts(kEvalSeed);
    mpirl::envs::Reacher<float> still_env(opt.env);
    const auto still = mpirl::eval::evaluate(
        still_env, [](const mpirl::VectorF&) { return mpirl::VectorF::Zero(2).eval(); }, still_starts,
        mpirl::eval::EvalOptions{.episodes = episodes});
    std::printf("arm held still: success %.1f%%, mean return %.2f\n", 100 * still.success_rate, still.mean_return);
    for (int k = 0; k < seeds; ++k) {
        ex::ReacherSacExpert expert(opt);
        mpirl::Rng rng(seed + static_cast<std::uint64_t>(k));
        const auto& rep = expert.train(rng);
        mpirl::Rng eval_rng(kEvalSeed);
        const auto r = expert.evaluate(mpirl::envs::Reacher<float>(opt.env), episodes, eval_rng);
        std::printf("seed %llu: trained %ld steps (%ld gradient steps) in %.1f s; success %.1f%%, mean return %.2f\n",
                    static_cast<unsigned long long>(seed + static_cast<std::uint64_t>(k)),
                    static_cast<long>(rep.env_steps), static_cast<long>(rep.gradient_steps), rep.seconds,
                    100 * r.success_rate, r.mean_return);
    }
    return 0;
} catch (const std::exception& e) {
    std::fprintf(stderr, "reacher_expert: %s\n", e.what());
    return 1;
}
