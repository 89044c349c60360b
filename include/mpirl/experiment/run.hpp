// mpirl/experiment/run.hpp
// One run of a sweep: a method at a seed on a family's environment, its
// demos seeded from the seed alone, resumed from its checkpoint if there is
// one, written as <dir>/curve.csv (env steps, success rate, return, wall
// time), diagnostics.csv and summary.json (the 100-episode evaluations after
// stage 1 and at the end), every file atomically.
#pragma once

#include <atomic>
#include <cmath>
#include <concepts>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/file.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/eval/csv.hpp"
#include "mpirl/eval/progress.hpp"
#include "mpirl/experiment/diagnostics_log.hpp"
#include "mpirl/experiment/family.hpp"
#include "mpirl/experiment/settings.hpp"
#include "mpirl/irl/registry.hpp"

namespace mpirl::experiment {

/// A run's progress (read by the sweep's progress line while it runs) and results.
struct RunState {
    std::string method;
    int seed = 0;
    std::filesystem::path dir;
    std::string name;  // "<method>/seed<k>" (in an analysis "<key>-<label>/<method>/seed<k>"), as --fresh-run takes it
    std::atomic<Index> steps{0};
    std::atomic<double> latest{-1.0};
    std::atomic<int> status{0};  // 0 queued, 1 running, 2 done, 3 failed
    double final_success = 0.0;
    double wall = 0.0;
    std::optional<eval::FinalEvaluation> start_eval, final_eval;  // the 100-episode evaluations
    std::vector<irl::EvalPoint> history;
    std::string error;
};

inline void write_curve(const std::filesystem::path& path, const std::vector<irl::EvalPoint>& h) {
    std::ostringstream o;
    o << "env_steps,success_rate,return,wall_s\n";
    o.precision(10);
    for (const auto& e : h) o << e.env_steps << ',' << e.success_rate << ',' << e.mean_return << ',' << e.wall_seconds << '\n';
    write_file_atomic(path, o.str());
}

/// The training options of a run of `method` at `seed`, checkpointing into `dir`.
inline irl::TrainOptions train_options(const Settings& s, const std::string& method, std::uint64_t seed,
                                       const std::filesystem::path& dir) {
    irl::TrainOptions t;
    t.total_steps = steps_of(s, method);
    t.eval_interval = s.eval_interval;
    t.eval_episodes = s.eval_episodes;
    t.rollout_steps = s.rollout_steps;
    t.stagger_period = s.stagger_period;
    if (s.final_eval_episodes > 0) t.final_eval_episodes = s.final_eval_episodes;
    t.eval_seed = 0x5eed'e7a1ULL + 7919ULL * seed;
    t.checkpoint_path = dir / "checkpoint.bin";
    t.checkpoint_interval = s.checkpoint_interval;
    return t;
}

/// The registry's name of a method of Settings::methods (the MPIRL ablations are MPIRL).
inline std::string registry_name(const std::string& method) {
    return method.rfind("mpirl", 0) == 0 ? "mpirl" : method;
}

/// The configuration the settings give method `name` (M its registry type):
/// the same for the runs and for the check before any run starts.
template <class M>
typename M::config_type method_config(const Settings& s, const std::string& name, const irl::TrainOptions& t,
                                      double horizon) {
    typename M::config_type c;
    c.train = t;
    if constexpr (requires { c.stage1.bc.epochs; }) {
        c.stage1.bc.epochs = s.stage1_bc_epochs;
        using N = irl::Stage1Options::Normalizer;
        c.stage1.normalizer = s.stage1_normalizer == "target-demos" ? N::TargetDemos
                              : s.stage1_normalizer == "balanced"   ? N::Balanced
                              : s.stage1_normalizer == "covering"   ? N::Covering
                                                                    : N::AllDemos;
    }
    if constexpr (M::name == "mpirl") {
        c.reward.lambda_prox = s.lambda;
        c.reward.use_proximity = name != "mpirl-disc-only";
        c.reward.use_discriminator = name != "mpirl-prox-only";
        c.proximity_data.gamma = 1.0 / horizon;
        c.disc_updates = s.disc_updates;
        c.discriminator.lr = s.disc_lr;
        c.discriminator.head_sees_action = s.disc_input != "state";
        c.reward.shaping = s.shaping == "potential" ? reward::ProximityShaping::PotentialDifference : reward::ProximityShaping::Additive;
        c.proximity_data.policy_label =
            s.prox_policy_label == "minimum" ? reward::PolicyLabel::Minimum : reward::PolicyLabel::Prediction;
        c.c_thresh = s.c_thresh;
        c.relabel_passes = s.relabel_passes;
        c.disc_pretrain_steps = s.mpirl_disc_pretrain;
        c.discriminator.grad_penalty = s.mpirl_grad_penalty;
        c.discriminator.label_smoothing = s.disc_label_smoothing;
        c.discriminator.instance_noise = s.disc_instance_noise;
        c.current_rollout_negatives = s.disc_negatives == "current-rollout";
        c.policy_buffer = s.disc_policy_buffer;
        c.reward.disc_term = s.mpirl_disc_reward == "logit"                 ? reward::DiscriminatorTerm::Logit
                             : s.mpirl_disc_reward == "neg-log-one-minus-d" ? reward::DiscriminatorTerm::NegLogOneMinusD
                                                                            : reward::DiscriminatorTerm::Probability;
        c.proximity_data.retest_flags = s.prox_flags == "retested";
        c.target_cut_after_success = s.prox_cut_after_success;
        if (s.prox_gamma > 0.0) c.proximity_data.gamma = s.prox_gamma;
        c.proximity_data.relabel_batch = s.prox_anchors;
        c.proximity.ensemble = s.prox_ensemble;
        c.proximity.disagreement_penalty = s.prox_disagreement;
    } else if constexpr (M::name == "gail" || M::name == "airl") {
        c.disc_updates = s.disc_updates;
        c.discriminator.lr = s.disc_lr;
        if constexpr (M::name == "gail") {
            c.discriminator.grad_penalty = s.gail_grad_penalty;
            c.discriminator.label_smoothing = s.disc_label_smoothing;
            c.discriminator.instance_noise = s.disc_instance_noise;
            c.current_rollout_negatives = s.disc_negatives == "current-rollout";
            c.policy_buffer = s.disc_policy_buffer;
            c.multitask_negative_fraction = s.gail_pool_negatives;
            c.discriminator.sees_action = s.gail_disc_input != "state";
            c.reward_form = s.gail_reward == "logit"   ? reward::GailRewardForm::Logit
                            : s.gail_reward == "log-d" ? reward::GailRewardForm::LogD
                                                       : reward::GailRewardForm::NegLogOneMinusD;
        }
    } else if constexpr (M::name == "goalpro") {
        c.delta = std::exp(-1.0 / horizon);
        c.proximity.ensemble = s.prox_ensemble;
        c.proximity.disagreement_penalty = s.prox_disagreement;
    }
    return c;
}

/// The agent configuration of method M: SAC's for SQIL, `ppo` (one for
/// every PPO-based method) otherwise.
template <class M>
typename M::agent_type::config_type agent_config(const Settings& s, const rl::PpoConfig& ppo) {
    if constexpr (std::same_as<typename M::agent_type::config_type, rl::SacConfig>) {
        rl::SacConfig sac;
        sac.utd_ratio = s.sqil_utd;
        return sac;
    } else {
        return ppo;
    }
}

/// Resumes a run from its checkpoint if there is one. A checkpoint that
/// cannot be read fails the run with a message naming the file and how to
/// start that run over (the sweep's other runs are not affected).
template <class Method>
bool resume_or_explain(Method& m, const std::filesystem::path& checkpoint, const std::string& run_name) {
    try {
        return m.resume_if_present(checkpoint);
    } catch (const Error& e) {
        throw FormatError("cannot resume from the checkpoint '" + checkpoint.string() + "' (" + e.what() +
                          "); to start this run over, run the same command with --fresh-run " + run_name +
                          " (deletes this run's checkpoint and partial outputs, keeps every finished run)");
    }
}

/// Every configuration the sweep's runs will build, checked by the library's
/// own validation before any run starts (and before anything is written):
/// a bad value fails at once, naming its flag, instead of in every run.
template <EnvFamily F>
void check_configs(const Settings& s) {
    validate(s);
    const typename F::Env env = F::make(s);
    const double horizon = static_cast<double>(F::horizon(env));
    for (const auto& name : s.methods) {
        try {
            const irl::TrainOptions t = train_options(s, name, 0, "");
            Rng rng(0);
            irl::visit_method<typename F::Env>(registry_name(name), [&]<class M>() {
                M::check_config(method_config<M>(s, name, t, horizon));
                // The agents' constructors validate their configs; the runner sets
                // neither the widths nor SAC's capacity, so a tiny probe checks the same.
                auto agent = agent_config<M>(s, ppo_config(s, steps_of(s, name)));
                agent.hidden = {1};
                if constexpr (requires { agent.buffer_capacity; }) agent.buffer_capacity = 1;
                typename M::agent_type probe(1, 1, agent, rng);
            });
        } catch (const InvalidArgument& e) {
            const std::string flags = flags_named_in(e.what());
            throw InvalidArgument((flags.empty() ? std::string("invalid settings") : flags) + ": " + e.what() +
                                  " (checked for --methods " + name + " before any run started)");
        }
    }
}

/// Trains one run to its end (resuming from its checkpoint), writing its
/// curve and diagnostics at every evaluation. Throws on failure.
template <EnvFamily F>
void run_one(const Settings& s, RunState& run) {
    using Env = typename F::Env;
    Env env = F::make(s);
    const Tasks tasks = resolve_tasks<F>(s, env);
    const auto seed = static_cast<std::uint64_t>(run.seed);
    data::MultiTaskDataset<float> demos = seed_demos<F>(s, env, tasks, seed);
    const irl::TrainOptions t = train_options(s, run.method, seed, run.dir);
    const std::filesystem::path curve = run.dir / "curve.csv";
    const std::filesystem::path diag_path = run.dir / "diagnostics.csv";
    DiagnosticsLog diag;
    auto go = [&](auto& m) {
        if (resume_or_explain(m, t.checkpoint_path, run.name)) {
            run.steps = m.env_steps();
            diag.read(diag_path, m.env_steps());
        }
        m.add_callback([&](const irl::IterationInfo& it) {
            if (it.iteration == 0 && it.evaluation && s.final_eval_episodes > 0) run.start_eval = m.evaluate_final();
            run.steps = it.env_steps;
            if (it.latest) run.latest = it.latest->success_rate;
            if (it.iteration > 0) diag.add(it.env_steps, it.diagnostics);
            if (it.evaluation) {
                write_curve(curve, m.history());
                diag.write(diag_path);
            }
            if (s.kill_after_steps > 0 && it.env_steps >= s.kill_after_steps) {
                std::fprintf(stderr, "kill_after_steps reached, exiting abruptly\n");
                std::_Exit(9);
            }
            return false;
        });
        const auto last = m.train();
        if (s.final_eval_episodes > 0) {
            if (!run.start_eval && m.history().size() == 1 && m.history().front().env_steps == 0)
                run.start_eval = m.evaluate_final();  // BC (or a resumed run that had not started)
            run.final_eval = m.evaluate_final();
        }
        run.final_success = last.success_rate;
        run.history = m.history();
        run.wall = m.wall_seconds();
        write_curve(curve, run.history);
        diag.write(diag_path);
    };
    const rl::PpoConfig ppo = ppo_config(s, steps_of(s, run.method));  // one for every PPO-based method
    irl::visit_method<Env>(registry_name(run.method), [&]<class M>() {
        const auto cfg = method_config<M>(s, run.method, t, static_cast<double>(F::horizon(env)));
        M m(env, std::move(demos), tasks.target, cfg, agent_config<M>(s, ppo), seed);
        go(m);
    });
}

inline void write_run_summary(const RunState& r) {
    Json j;
    j["method"] = r.method;
    j["seed"] = r.seed;
    j["final_success"] = r.final_success;
    j["final_return"] = r.history.empty() ? 0.0 : r.history.back().mean_return;
    j["env_steps"] = r.history.empty() ? 0 : r.history.back().env_steps;
    j["wall_seconds"] = r.wall;
    j["env_steps_per_second"] = r.wall > 0 && !r.history.empty() ? double(r.history.back().env_steps) / r.wall : 0.0;
    j["peak_rss_mib_process"] = eval::peak_rss_mib();
    auto eval_json = [](const eval::FinalEvaluation& f) {
        Json e;
        e["episodes"] = f.episodes;
        e["deterministic_success"] = f.deterministic.success_rate;
        e["stochastic_success"] = f.stochastic.success_rate;
        e["deterministic_return"] = f.deterministic.mean_return;
        e["stochastic_return"] = f.stochastic.mean_return;
        return e;
    };
    if (r.start_eval) j["stage1_eval"] = eval_json(*r.start_eval);
    if (r.final_eval) j["final_eval"] = eval_json(*r.final_eval);
    write_file_atomic(r.dir / "summary.json", j.dump(2) + "\n");
}

inline bool read_run_summary(RunState& r) {
    const std::filesystem::path p = r.dir / "summary.json";
    if (!std::filesystem::exists(p) || !std::filesystem::exists(r.dir / "curve.csv")) return false;
    try {
        std::ifstream in(p);
        const Json j = Json::parse(in);
        r.final_success = j.at("final_success").get<double>();
        r.wall = j.at("wall_seconds").get<double>();
        auto read_eval = [&](const char* key) -> std::optional<eval::FinalEvaluation> {
            if (!j.contains(key)) return std::nullopt;
            eval::FinalEvaluation f;
            const double episodes = j.at(key).at("episodes").get<double>();  // as a double: no overflowing cast
            if (!(episodes >= 0 && episodes <= 1e9)) throw FormatError("episodes out of range");
            f.episodes = static_cast<Index>(episodes);
            f.deterministic.success_rate = j.at(key).at("deterministic_success").get<double>();
            f.stochastic.success_rate = j.at(key).at("stochastic_success").get<double>();
            f.deterministic.mean_return = j.at(key).value("deterministic_return", 0.0);
            f.stochastic.mean_return = j.at(key).value("stochastic_return", 0.0);
            return f;
        };
        r.start_eval = read_eval("stage1_eval");
        r.final_eval = read_eval("final_eval");
        const auto table = eval::read_csv(r.dir / "curve.csv");
        const auto cs = table.column("env_steps"), cr = table.column("success_rate"), ct = table.column("return"),
                   cw = table.column("wall_s");
        r.history.clear();
        for (const auto& row : table.rows) {
            // a step count outside [0, 1e15] is no curve of ours (and would overflow the cast)
            if (!(row[cs] >= 0 && row[cs] <= 1e15)) return false;
            r.history.push_back({static_cast<Index>(row[cs]), row[cr], row[ct], row[cw]});
        }
        return !r.history.empty();
    } catch (const std::exception&) {
        return false;  // unreadable summary: run it again (from its checkpoint)
    }
}

}  // namespace mpirl::experiment
