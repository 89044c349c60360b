// Plugging in your own environment (the README's example): a 1-D reaching
// task with two goals (two tasks), a scripted expert that records demos, and
// MPIRL trained on it from 2 demos of the target task and a pool of 50 demos
// of the other task. No reward is read by MPIRL; the env's success flag is
// used for evaluation only.
#include <mpirl/mpirl.hpp>

#include <algorithm>
#include <cstdio>

struct Line {                                         // your simulator
    using Scalar = float;                             // float: the fast kernels
    float x = 0;
    int t = 0, task_ = 0;
    mpirl::Index obs_dim() const { return 1; }
    mpirl::Index act_dim() const { return 1; }
    float goal() const { return task_ == 0 ? 0.8f : -0.8f; }
    mpirl::VectorF reset(mpirl::Rng& rng) {          // all randomness from here
        x = static_cast<float>(rng.uniform(-1, 1));
        t = 0;
        return mpirl::VectorF::Constant(1, x);
    }
    mpirl::StepResult<float> step(const mpirl::VectorF& a) {
        mpirl::check_action(a, 1, "Line");            // wrong size -> mpirl::ShapeError
        x = std::clamp(x + 0.05f * std::clamp(a(0), -1.0f, 1.0f), -1.0f, 1.0f);
        const bool at_goal = std::abs(x - goal()) < 0.05f;
        return {mpirl::VectorF::Constant(1, x), at_goal ? 1.0f : 0.0f,
                /*terminated*/ false, /*truncated*/ ++t >= 60, /*success*/ at_goal};
    }
    // Optional: a multi-task environment, and checkpoints mid-episode.
    mpirl::Index num_tasks() const { return 2; }
    mpirl::Index task() const { return task_; }
    void set_task(mpirl::Index k) { task_ = static_cast<int>(k); }
};
static_assert(mpirl::MultiTaskEnvironment<Line>);     // one readable error if not

int main() {
    Line env;
    auto expert = [](const Line& e, const mpirl::VectorF& obs, mpirl::Rng&) {
        return mpirl::VectorF::Constant(1, std::clamp(20.0f * (e.goal() - obs(0)), -1.0f, 1.0f));
    };
    mpirl::data::MultiTaskDataset<float> demos;             // target task 0, pool task 1
    mpirl::Rng rng(0);                                // same seed, same result
    for (mpirl::Index task : {0, 1}) {
        env.set_task(task);
        for (auto& d : mpirl::data::collect(env, expert, task == 0 ? 2 : 50, rng).demos) demos.add(std::move(d));
    }
    mpirl::irl::MpirlConfig cfg;                      // the paper's defaults
    cfg.train.total_steps = 40000;
    cfg.train.eval_interval = 10000;
    cfg.proximity_data.gamma = 1.0 / 60;              // 1 / horizon
    mpirl::Mpirl<Line> mpirl(env, demos, /*target task*/ 0, cfg);
    mpirl.add_callback(mpirl::irl::on_evaluation([](const mpirl::irl::EvalPoint& e) {
        std::printf("%7ld steps: success %.0f%%\n", static_cast<long>(e.env_steps), 100 * e.success_rate);
    }));
    mpirl.train();                                    // BC + P pretraining, then PPO on D + lambda P
}
