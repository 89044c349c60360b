// A sweep over your own environment family: the runner's library half
// (mpirl/experiment/) runs MPIRL and the baselines x seeds on any
// environment that implements experiment::EnvFamily, with the same outputs
// as run_experiment (curves, summary.md with mean +- std, plots, resume
// after a kill). Here the family is the multi-task PointGoal arena with a
// scripted expert; yours would wrap your simulator the same way.
//
//   custom_sweep [out folder] [env steps per run]
#include <mpirl/envs/sanity.hpp>
#include <mpirl/experiment/experiment.hpp>

#include <cstdio>
#include <string>
#include <vector>

namespace ex = mpirl::experiment;
using mpirl::Index;

struct PointGoalFamily {
    using Env = mpirl::envs::PointGoal<float>;
    static constexpr std::string_view name = "point-goal";

    static Env make(const ex::Settings& s) {
        mpirl::envs::PointGoalOptions o;
        if (s.horizon > 0) o.horizon = s.horizon;
        return Env(o);
    }
    static Index default_target(const Env&) { return 0; }
    static std::string task_name(const Env&, Index t) { return "goal" + std::to_string(t); }
    static std::vector<Index> default_pool(const Env& env, Index target) {
        std::vector<Index> pool;
        for (Index t = 0; t < env.num_tasks(); ++t)
            if (t != target) pool.push_back(t);
        return pool;
    }
    static Index default_target_demos(const Env&, Index) { return 2; }
    static Index horizon(const Env& env) { return env.horizon(); }
    static mpirl::data::TaskDataset<float> demos(Env env, Index task, Index n, mpirl::Rng& rng) {
        env.set_task(task);
        auto expert = [](const Env& e, const mpirl::VectorF&, mpirl::Rng&) { return e.expert_action(); };
        return mpirl::data::TaskDataset<float>(mpirl::data::collect(env, expert, n, rng).demos);
    }
    // Optional: this family's own defaults for what the user does not set.
    static void defaults(ex::Settings& s) {
        s.pool_demos = 20;
        s.eval_interval = 5000;
        s.checkpoint_interval = 5000;
    }
};
static_assert(ex::EnvFamily<PointGoalFamily>);  // one readable error if not

int main(int argc, char** argv) try {
    ex::Settings s = ex::family_defaults<PointGoalFamily>();
    s.methods = {"mpirl", "bc", "gail"};
    s.seeds = 2;
    s.steps = argc > 2 ? std::stol(argv[2]) : 40000;
    s.eval_episodes = 10;
    s.final_eval_episodes = 20;
    s.out = argc > 1 ? argv[1] : "custom_sweep_out";
    return ex::run_sweep<PointGoalFamily>(s);  // writes <out>/summary.md, curves.svg, per-run curves
} catch (const std::exception& e) {
    std::fprintf(stderr, "custom_sweep: %s\n", e.what());
    return 1;
}
