// mpirl/irl/common.hpp
// What every IRL method shares: the training options (step budget, rollout
// size, evaluation and checkpoint schedule), the evaluation record, the
// callbacks, the demos' checks and the history records of the checkpoints. The online loop itself is the
// Trainer (irl/trainer.hpp).
#pragma once

#include <chrono>
#include <concepts>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "mpirl/core/environment.hpp"
#include "mpirl/core/error.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/data/dataset.hpp"
#include "mpirl/data/pair_buffer.hpp"
#include "mpirl/rl/replay_buffer.hpp"

namespace mpirl::irl {

/// Options of the online loop, the same for every method.
struct TrainOptions {
    Index total_steps = 1'000'000;  ///< environment steps of interaction (the budget)
    Index rollout_steps = 2000;     ///< environment steps per iteration, over all envs (paper: 2000)
    Index num_envs = 8;             ///< copies of the target environment stepped together
    /// > 0 (ours): the training envs' first episodes are cut so that their
    /// episodes run out of phase (rl::VecEnvOptions::stagger_period; set it
    /// to the environment's horizon). 0: they run in lockstep.
    Index stagger_period = 0;
    Index eval_interval = 50'000;   ///< env steps between evaluations (also one at step 0 and one at the end); 0: end only
    Index eval_episodes = 10;       ///< deterministic-policy episodes per evaluation (paper: 10)
    /// Evaluation k resets its episodes from Rng(eval_seed + k), so every
    /// method (and every resumed run) is evaluated on the same variations.
    std::uint64_t eval_seed = 0x5eed'e7a1;
    /// evaluate_final(): episodes of the final evaluation (ours: 10 episodes
    /// give up to 16 points of binomial standard error), deterministic and
    /// stochastic policy, all reset from Rng(final_eval_seed), so every
    /// method of a comparison sees the same starts.
    Index final_eval_episodes = 100;
    std::uint64_t final_eval_seed = 0xf1a1'e7a1;
    std::filesystem::path checkpoint_path;  ///< empty: no checkpoints
    Index checkpoint_interval = 0;          ///< env steps between checkpoints (> 0 with a path)

    void validate(std::string_view who) const {
        ConfigCheck(who)
            .at_least(0, {{"total_steps", total_steps}, {"stagger_period", stagger_period},
                          {"eval_interval", eval_interval}, {"checkpoint_interval", checkpoint_interval}})
            .at_least(1, {{"rollout_steps", rollout_steps}, {"num_envs", num_envs}, {"eval_episodes", eval_episodes},
                          {"final_eval_episodes", final_eval_episodes}})
            .require(checkpoint_interval == 0 || !checkpoint_path.empty(),
                     "checkpoint_interval is set but checkpoint_path is empty", checkpoint_interval);
    }
};

/// One evaluation of the deterministic policy.
struct EvalPoint {
    Index env_steps = 0;        ///< environment steps of training so far
    double success_rate = 0.0;  ///< fraction of episodes whose success flag was ever set
    double mean_return = 0.0;   ///< of the environment's true reward (evaluation only)
    double wall_seconds = 0.0;  ///< training wall time so far (summed over resumed sessions)
};

/// What a callback sees after each iteration.
struct IterationInfo {
    std::string_view method;
    Index iteration = 0;
    Index env_steps = 0;
    Index total_steps = 0;
    double wall_seconds = 0.0;
    double steps_per_second = 0.0;      ///< env steps per wall second in this session
    std::optional<EvalPoint> evaluation;  ///< set when an evaluation ran after this iteration
    std::optional<EvalPoint> latest;      ///< the latest evaluation so far
    std::map<std::string, double> diagnostics;  ///< method-specific ("ppo/approx_kl", "disc/loss", ...)
};

/// A hook run after every iteration; returning true stops training.
using Callback = std::function<bool(const IterationInfo&)>;

/// Stops once an evaluation reaches `rate` (e.g. 1.0).
inline Callback early_stop_at_success(double rate) {
    return [rate](const IterationInfo& it) { return it.evaluation && it.evaluation->success_rate >= rate; };
}

/// Calls `f(point)` after each evaluation (logging, CSV rows, plots).
inline Callback on_evaluation(std::function<void(const EvalPoint&)> f) {
    return [f = std::move(f)](const IterationInfo& it) {
        if (it.evaluation) f(*it.evaluation);
        return false;
    };
}

/// Wall-clock phases of one iteration into IterationInfo::diagnostics as
/// "time/<phase>" in seconds (what the per-phase benchmark reads).
class PhaseTimer {
public:
    explicit PhaseTimer(IterationInfo& info) : info_(&info), last_(std::chrono::steady_clock::now()) {}
    void lap(std::string_view phase) {
        const auto now = std::chrono::steady_clock::now();
        info_->diagnostics["time/" + std::string(phase)] += std::chrono::duration<double>(now - last_).count();
        last_ = now;
    }

private:
    IterationInfo* info_;
    std::chrono::steady_clock::time_point last_;
};

/// Runs `steps` discriminator steps (`step()` returns stats with loss,
/// expert_accuracy and other_accuracy) and records their means as
/// "disc/loss", "disc/expert_acc" and "disc/other_acc" (none when steps is 0).
template <class Step>
void run_disc_steps(Index steps, Step&& step, IterationInfo& info) {
    double loss = 0, acc_e = 0, acc_o = 0, pen = 0;
    bool penalised = false;
    for (Index k = 0; k < steps; ++k) {
        const auto st = step();
        loss += st.loss;
        acc_e += st.expert_accuracy;
        acc_o += st.other_accuracy;
        if constexpr (requires { st.penalised; }) {
            penalised = penalised || st.penalised;
            pen += st.gradient_penalty;
        }
    }
    if (steps == 0) return;
    const double m = static_cast<double>(steps);
    info.diagnostics["disc/loss"] = loss / m;
    info.diagnostics["disc/expert_acc"] = acc_e / m;
    info.diagnostics["disc/other_acc"] = acc_o / m;
    if (penalised) info.diagnostics["disc/grad_penalty"] = pen / m;
}

/// The archive header of the methods' checkpoints (irl::Trainer::save).
inline constexpr std::string_view kMethodStateMagic = "MPIRLIRL";
inline constexpr std::uint32_t kMethodStateVersion = 1;

}  // namespace mpirl::irl
