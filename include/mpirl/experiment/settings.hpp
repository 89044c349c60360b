// mpirl/experiment/settings.hpp
// The settings of one sweep (methods x seeds on one environment family and
// target task) and the one table that drives them: each entry is a field of
// Settings, its command-line flag, its key in config.json, its help line and
// the check of its value. The runner's CLI, the config echo, the resume
// check and validate() all read this table; a new setting is one field and
// one row.
#pragma once

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdio>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <variant>
#include <vector>

#include <nlohmann/json.hpp>

#include "mpirl/core/error.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/irl/common.hpp"
#include "mpirl/rl/ppo.hpp"

namespace mpirl::experiment {

using Json = nlohmann::ordered_json;

/// Every method the runner knows: the registry's, plus MPIRL's two
/// ablations (D only, P only) and the Oracle (PPO on the true reward).
inline const std::vector<std::string>& method_names() {
    static const std::vector<std::string> names = {"mpirl", "mpirl-disc-only", "mpirl-prox-only", "bc",     "gail",
                                                   "airl",  "dvd",             "sqil",            "goalpro", "oracle"};
    return names;
}

/// The methods MPIRL's headline compares against: not its ablations, not the Oracle.
inline bool is_baseline(const std::string& m) { return m.rfind("mpirl", 0) != 0 && m != "oracle"; }

/// The most runs in parallel `jobs` accepts (0: one per core, at most this).
inline constexpr int kMaxJobs = 256;

/// `jobs` as a sweep uses it: 0 (or less) is the number of cores, in [1, kMaxJobs].
inline int resolved_jobs(int jobs) {
    return jobs > 0 ? jobs : static_cast<int>(std::clamp(std::thread::hardware_concurrency(), 1u, unsigned(kMaxJobs)));
}

/// The settings' names of PPO's modes.
inline std::string name_of(rl::LogStdMode m) { return m == rl::LogStdMode::StateDependent ? "state" : "shared"; }
inline std::string name_of(rl::ActionMode m) {
    switch (m) {
        case rl::ActionMode::Clip: return "clip";
        case rl::ActionMode::Squash: return "squash";
        case rl::ActionMode::TanhGaussian: return "tanh";
    }
    return "clip";
}
inline std::string name_of(rl::AdvantageNorm m) {
    switch (m) {
        case rl::AdvantageNorm::None: return "none";
        case rl::AdvantageNorm::Minibatch: return "minibatch";
        case rl::AdvantageNorm::Rollout: return "rollout";
    }
    return "minibatch";
}

/// The settings of a sweep. Defaults are the library's (PPO: the
/// fine-tuning preset); an environment family may change some for its
/// environment (EnvFamily::defaults), where the user did not set them.
/// `layout`, `horizon`, `block_reward` and `maze_reward` are read by the
/// families that have them.
struct Settings {
    std::string env = "maze2d";
    std::string layout = "large";
    Index horizon = 0;                    // 0: the environment's
    std::string block_reward = "sparse";  // Block Stacking's true reward (the Oracle's): sparse or staged
    std::string maze_reward = "sparse";   // Maze2D's true reward (the Oracle's): sparse, dense or geodesic
    double maze_shaping = 10.0;           // the geodesic reward's pay per cell of corridor distance gained
    std::string target;                   // index or name; empty: the family's default target task
    Index target_demos = -1;              // <= 0: the family's default for the target
    std::vector<std::string> pool_tasks;  // indices or names; empty: the family's default pool
    bool no_pool = false;
    Index pool_demos = 200;
    Index pool_count = 0;  // > 0: only the first pool_count tasks of the pool
    std::vector<std::string> methods = {"mpirl", "bc", "gail", "dvd", "sqil", "goalpro"};
    int seeds = 4;
    int first_seed = 0;
    Index steps = 500000;
    Index sqil_steps = 0;  // > 0: SQIL's own budget (it converges sooner and costs more per step)
    Index eval_interval = 25000;
    Index eval_episodes = 10;
    Index checkpoint_interval = 50000;
    double lambda = 1.0;
    double sqil_utd = 1.0;
    // PPO, one configuration for every PPO-based method and the Oracle
    double ppo_lr = fine_tuning().learning_rate;
    double ppo_ent = fine_tuning().ent_coef;
    double ppo_log_std = fine_tuning().init_log_std;
    double ppo_target_kl = fine_tuning().target_kl;
    std::string ppo_log_std_mode = name_of(fine_tuning().log_std_mode);  // shared or state
    std::string ppo_action = name_of(fine_tuning().action_mode);         // clip, squash or tanh
    std::string ppo_adv_norm = name_of(fine_tuning().advantage_norm);    // minibatch, rollout or none
    std::string ppo_lr_schedule = "constant";  // constant, linear or halving, over the run's steps
    double ppo_adaptive_kl = fine_tuning().adaptive_kl;
    double ppo_adaptive_lr_start = fine_tuning().adaptive_lr_start;
    double ppo_adaptive_lr_max = fine_tuning().adaptive_lr_max;
    double ppo_sigma_anneal = 1.0;  // sigma's factor at the end of each run (1: no annealing)
    Index ppo_epochs = fine_tuning().epochs;
    Index ppo_minibatch = fine_tuning().minibatch_size;
    double ppo_max_grad_norm = fine_tuning().max_grad_norm;
    double ppo_bc_coef = fine_tuning().bc_coef;
    double ppo_bc_decay = fine_tuning().bc_coef_decay;
    double ppo_ref_kl = fine_tuning().ref_kl_coef;
    double ppo_ref_kl_decay = fine_tuning().ref_kl_decay;
    Index ppo_critic_warmup = fine_tuning().critic_warmup_updates;
    double ppo_deterministic_average = fine_tuning().deterministic_average;
    double ppo_gamma = fine_tuning().gamma;
    double ppo_gae_lambda = fine_tuning().gae_lambda;
    bool ppo_truncation_terminal = !fine_tuning().bootstrap_truncation;
    Index final_eval_episodes = 100;
    Index rollout_steps = irl::TrainOptions{}.rollout_steps;
    Index stagger_period = 0;
    Index disc_updates = 5;
    double disc_lr = 1e-3;  // the discriminator's Adam step (MPIRL, GAIL, AIRL; paper C.4)
    std::string disc_input = "state-action";  // MPIRL's D head: state-action (the paper) or state
    std::string shaping = "additive";  // MPIRL's proximity term: additive or potential
    std::string prox_policy_label = "prediction";  // MPIRL's initial label of policy states: prediction or minimum
    double c_thresh = 0.5;                         // MPIRL: D above this flags an expert state (MpirlConfig)
    Index relabel_passes = 1;                      // MPIRL: relabelling passes per iteration (MpirlConfig)
    Index mpirl_disc_pretrain = 200;               // MPIRL: offline D steps before stage 2 (MpirlConfig)
    std::string stage1_normalizer = "all-demos";  // all-demos (D U D_multi), target-demos (D), balanced, covering
    Index stage1_bc_epochs = rl::BcOptions{}.epochs;  // the PPO-based methods' stage-1 cloning (Stage1Options::bc)
    double gail_grad_penalty = 0.0;                // GAIL: D's gradient-penalty weight (DiscriminatorOptions; robot-learning: 10)
    double mpirl_grad_penalty = 0.0;               // MPIRL: D(tau, s, a)'s gradient-penalty weight (MultiTaskDiscriminatorOptions)
    double disc_label_smoothing = 0.0;             // MPIRL and GAIL: D's BCE targets 1 - eps and eps
    double disc_instance_noise = 0.0;              // MPIRL and GAIL: std of noise on D's standardised training inputs
    std::string disc_negatives = "fifo";           // MPIRL and GAIL: D's policy negatives, fifo or current-rollout
    Index disc_policy_buffer = 20000;              // MPIRL and GAIL: the FIFO's size in pairs (policy_buffer)
    std::string gail_disc_input = "state-action";  // GAIL: D sees state-action (the usual) or state (D(s))
    std::string gail_reward = "neg-log-one-minus-d";  // GAIL: reward form, neg-log-one-minus-d, log-d or logit
    double gail_pool_negatives = 0.5;              // GAIL: share of D's negatives from the pool (multitask_negative_fraction)
    std::string mpirl_disc_reward = "probability"; // MPIRL: D's reward term, probability, neg-log-one-minus-d or logit
    std::string prox_flags = "permanent";          // MPIRL: relabelling's expert flags, permanent or retested
    Index prox_cut_after_success = -1;             // MPIRL: P's target states end this many after the first success (-1: whole demos)
    double prox_gamma = 0.0;                       // MPIRL: P's label decrement per step (0: 1 / horizon)
    Index prox_anchors = 64;                       // MPIRL: anchors per relabelling pass (relabel_batch)
    Index prox_ensemble = 1;                       // MPIRL and GoalPro: proximity networks in the ensemble
    double prox_disagreement = 0.0;                // MPIRL and GoalPro: reward penalty per unit of the ensemble's std
    Index reference_episodes = 0;      // episodes of the random policy and the expert behind summary.md's normalised score
    int jobs = 0;                      // runs in parallel; 0: one per core
    std::string out = "experiment_out";
    Index kill_after_steps = 0;  // testing aid: exit abruptly once a run passes this many steps

    static const rl::PpoConfig& fine_tuning() {
        static const rl::PpoConfig c = rl::fine_tuning_ppo_config();
        return c;
    }
};

/// The env-step budget of one method's runs.
inline Index steps_of(const Settings& s, const std::string& method) {
    return method == "sqil" && s.sqil_steps > 0 ? s.sqil_steps : s.steps;
}

/// How a value is checked (on the command line and by validate()).
struct Check {
    enum class Kind { None, Positive, NonNegative, Range, OneOf } kind = Kind::None;
    double lo = 0, hi = 0;             // Range: [lo, hi], or [lo, hi) when hi_open
    std::vector<std::string> choices;  // OneOf
    /// The field's default means "unset" (the family's or the library's
    /// choice) and is accepted even where the check would refuse it.
    bool default_means_unset = false;
    bool hi_open = false;

    static Check none() { return {}; }
    static Check positive(bool unset = false) { return {Kind::Positive, 0, 0, {}, unset}; }
    static Check non_negative() { return {Kind::NonNegative, 0, 0, {}, false}; }
    static Check range(double lo, double hi) { return {Kind::Range, lo, hi, {}, false}; }
    /// [lo, hi): the upper end refused (a decay that must stay below 1).
    static Check range_below(double lo, double hi) { return {Kind::Range, lo, hi, {}, false, true}; }
    static Check one_of(std::vector<std::string> c) { return {Kind::OneOf, 0, 0, std::move(c), false}; }
};

using Field = std::variant<Index Settings::*, int Settings::*, double Settings::*, bool Settings::*,
                           std::string Settings::*, std::vector<std::string> Settings::*>;

/// One setting: a field of Settings, its flag, its config.json key, its help
/// and check, and the names the library's own config checks use for the
/// fields it sets (so a library error is reported by flag).
struct Option {
    std::string flag;  // "--ppo-lr"; a switch may name its negation: "--a,!--b"
    std::string key;   // config.json key; empty: not part of the sweep's identity (jobs, out)
    Field field;
    std::string help;
    Check check;
    std::vector<std::string> library_fields = {};
    bool show_default = true;
    bool hidden = false;  // testing aids: not in --help

    /// The flag as messages name it ("--a" of "--a,!--b").
    std::string name() const { return flag.substr(0, flag.find(',')); }
};

/// The table, in config.json's key order.
inline const std::vector<Option>& options() {
    using S = Settings;
    using C = Check;
    static const std::vector<Option> table = {
        {"--env", "env", &S::env,
         "environment family: maze2d, block-stacking, tabletop (builds with Box2D), or the pool-free point-goal, "
         "key-door and reacher (docs/environments/sanity.md)",
         C::none()},
        {"--layout", "layout", &S::layout, "Maze2D layout: umaze, medium or large", C::one_of({"umaze", "medium", "large"})},
        {"--horizon", "horizon", &S::horizon,
         "episode length (default: the environment's, Maze2D 1500, Block Stacking 500)", C::positive(true), {},
         false},
        {"--block-reward", "block_reward", &S::block_reward,
         "Block Stacking's true reward, the Oracle's (logged for the others): sparse (1 while stacked) or staged "
         "(SPiRL's stage values 0.125 / 0.25 / 0.75 / 2)",
         C::one_of({"sparse", "staged"})},
        {"--maze-reward", "maze_reward", &S::maze_reward,
         "Maze2D's true reward, the Oracle's (logged for the others): sparse (1 within the success radius), dense "
         "(D4RL's exp(-distance)) or geodesic (sparse plus --maze-shaping per cell of corridor distance gained)",
         C::one_of({"sparse", "dense", "geodesic"})},
        {"--maze-shaping", "maze_shaping", &S::maze_shaping,
         "the geodesic reward's pay per cell of corridor distance gained (Maze2DOptions::shaping_per_cell)",
         C::non_negative()},
        {"--target", "target", &S::target,
         "target task, index or name (default: Maze2D 0, Block Stacking purple_on_blue, tabletop button-press-wall)",
         C::none(), {}, false},
        {"--target-demos", "target_demos", &S::target_demos,
         "target-task demos (default: Maze2D 2, Block Stacking 25, tabletop 2 to 25 by task)", C::positive(true), {},
         false},
        {"--pool-tasks", "pool_tasks", &S::pool_tasks,
         "comma-separated multi-task pool, indices or names (default: the environment's: Maze2D the other balls, "
         "Block Stacking the paper's three, tabletop the paper's ten)",
         C::none(), {}, false},
        {"--pool-demos", "pool_demos", &S::pool_demos, "demos per pool task", C::positive()},
        {"--pool-count", "pool_count", &S::pool_count, "use only the first N tasks of the pool", C::positive(true), {},
         false},
        {"--no-pool", "no_pool", &S::no_pool, "no multi-task pool at all", C::none(), {}, false},
        {"--methods", "methods", &S::methods,
         "comma-separated: mpirl, mpirl-disc-only, mpirl-prox-only, bc, gail, airl, dvd, sqil, goalpro, and oracle "
         "(PPO on the true reward, a reference) (default mpirl,bc,gail,dvd,sqil,goalpro)",
         C::none(), {}, false},
        {"--seeds", "seeds", &S::seeds, "seeds per method", C::range(1, 1000)},
        {"--first-seed", "first_seed", &S::first_seed, "first seed", C::non_negative()},
        {"--steps", "steps", &S::steps, "environment steps per run", C::positive(), {"total_steps"}},
        {"--sqil-steps", "sqil_steps", &S::sqil_steps,
         "SQIL's own env-step budget (default: --steps); its curve then continues flat, dashed", C::positive(true),
         {}, false},
        {"--eval-interval", "eval_interval", &S::eval_interval, "env steps between evaluations", C::positive(),
         {"eval_interval"}},
        {"--eval-episodes", "eval_episodes", &S::eval_episodes, "episodes per evaluation", C::positive(),
         {"eval_episodes"}},
        {"--checkpoint-interval", "checkpoint_interval", &S::checkpoint_interval, "env steps between checkpoints",
         C::positive(), {"checkpoint_interval"}},
        {"--lambda", "lambda", &S::lambda, "MPIRL's proximity weight", C::non_negative()},
        {"--sqil-utd", "sqil_utd", &S::sqil_utd, "SQIL's SAC gradient steps per env step", C::positive(),
         {"utd_ratio"}},
        {"--ppo-lr", "ppo_lr", &S::ppo_lr, "PPO's learning rate (every PPO-based method)", C::positive(),
         {"learning_rate"}},
        {"--ppo-ent", "ppo_ent", &S::ppo_ent, "PPO's entropy coefficient (every PPO-based method)", C::non_negative(),
         {"ent_coef"}},
        {"--ppo-init-log-std", "ppo_init_log_std", &S::ppo_log_std,
         "PPO's initial log standard deviation after BC (0: sigma 1; every PPO-based method; Maze2D's default: 0)",
         C::none(), {"init_log_std"}},
        {"--ppo-target-kl", "ppo_target_kl", &S::ppo_target_kl,
         "PPO stops an update's epochs once the approximate KL exceeds 1.5 x this (0: off; Maze2D's default: 0.1)",
         C::non_negative(), {"target_kl"}},
        {"--ppo-log-std-mode", "ppo_log_std_mode", &S::ppo_log_std_mode,
         "PPO's log-std: shared (one learned vector) or state (a bounded output of the policy network)",
         C::one_of({"shared", "state"})},
        {"--ppo-action", "ppo_action", &S::ppo_action,
         "PPO's action: clip (clip(u), tanh-bounded mean), squash (tanh(u)) or tanh (tanh-squashed Gaussian, "
         "Jacobian in the log-prob)",
         C::one_of({"clip", "squash", "tanh"})},
        {"--ppo-adv-norm", "ppo_adv_norm", &S::ppo_adv_norm,
         "PPO's advantage standardisation: minibatch, rollout or none", C::one_of({"minibatch", "rollout", "none"})},
        {"--ppo-lr-schedule", "ppo_lr_schedule", &S::ppo_lr_schedule,
         "PPO's learning-rate schedule over each run's steps: constant, linear or halving (every fifth)",
         C::one_of({"constant", "linear", "halving"}), {"lr_anneal_steps"}},
        {"--ppo-adaptive-kl", "ppo_adaptive_kl", &S::ppo_adaptive_kl,
         "PPO adapts the actor's step size per minibatch to keep the approximate KL near this (0: off; Maze2D's "
         "default: 0)",
         C::non_negative(), {"adaptive_kl"}},
        {"--ppo-adaptive-lr-start", "ppo_adaptive_lr_start", &S::ppo_adaptive_lr_start,
         "the actor's step size the adaptive-KL rule starts from (0: --ppo-lr)", C::non_negative(),
         {"adaptive_lr_start"}},
        {"--ppo-adaptive-lr-max", "ppo_adaptive_lr_max", &S::ppo_adaptive_lr_max,
         "the largest step size the adaptive-KL rule may give the actor", C::positive(), {"adaptive_lr_max"}},
        {"--ppo-sigma-anneal", "ppo_sigma_anneal", &S::ppo_sigma_anneal,
         "PPO samples with sigma times a factor falling log-linearly from 1 to this over each run's steps (1: off)",
         C::positive(), {"sigma_final_scale", "sigma_anneal_steps"}},
        {"--ppo-epochs", "ppo_epochs", &S::ppo_epochs, "PPO's epochs per update", C::positive(), {"epochs"}},
        {"--ppo-minibatch", "ppo_minibatch", &S::ppo_minibatch, "PPO's minibatch size", C::positive(),
         {"minibatch_size"}},
        {"--ppo-max-grad-norm", "ppo_max_grad_norm", &S::ppo_max_grad_norm, "PPO's global gradient-norm clip (0: off)",
         C::non_negative(), {"max_grad_norm"}},
        {"--ppo-bc-coef", "ppo_bc_coef", &S::ppo_bc_coef,
         "weight of a BC term on the target demos in PPO's loss (DAPG-style; 0: off; Maze2D's default: 0.7)",
         C::non_negative(), {"bc_coef"}},
        {"--ppo-bc-decay", "ppo_bc_decay", &S::ppo_bc_decay, "the BC weight is multiplied by this after every PPO update",
         C::range(0, 1), {"bc_coef_decay"}},
        {"--ppo-ref-kl", "ppo_ref_kl", &S::ppo_ref_kl, "weight of KL(pi || pi_BC), the frozen stage-1 policy (0: off)",
         C::non_negative(), {"ref_kl_coef"}},
        {"--ppo-ref-kl-decay", "ppo_ref_kl_decay", &S::ppo_ref_kl_decay,
         "the KL weight is multiplied by this after every update", C::range(0, 1), {"ref_kl_decay"}},
        {"--ppo-critic-warmup", "ppo_critic_warmup", &S::ppo_critic_warmup,
         "the first this many PPO updates train the critic only", C::non_negative(), {"critic_warmup_updates"}},
        {"--ppo-deterministic-average", "ppo_deterministic_average", &S::ppo_deterministic_average,
         "the mean action (every evaluation) is read from a Polyak average of the actor's weights with this decay "
         "per update, in [0, 1) (0: the current weights)",
         C::range_below(0, 1), {"deterministic_average"}},
        {"--ppo-gamma", "ppo_gamma", &S::ppo_gamma, "PPO's discount per step", C::range(0, 1), {"gamma"}},
        {"--ppo-gae-lambda", "ppo_gae_lambda", &S::ppo_gae_lambda, "PPO's GAE lambda", C::range(0, 1), {"gae_lambda"}},
        {"--ppo-truncation-terminal,!--ppo-truncation-bootstrap", "ppo_truncation_terminal",
         &S::ppo_truncation_terminal,
         "PPO treats time-limit truncation as terminal (no bootstrap; the default), or bootstraps it", C::none()},
        {"--final-eval-episodes", "final_eval_episodes", &S::final_eval_episodes,
         "episodes of each run's final evaluation (deterministic and stochastic; 0: none)", C::non_negative(),
         {"final_eval_episodes"}},
        {"--rollout-steps", "rollout_steps", &S::rollout_steps,
         "environment steps per iteration, over the 8 envs (paper: 2000)", C::positive(), {"rollout_steps"}},
        {"--stagger-period", "stagger_period", &S::stagger_period,
         "cut the training envs' first episodes so their episodes run out of phase; set it to the horizon (Maze2D "
         "1500, Block Stacking and tabletop 500; 0: lockstep)",
         C::non_negative(), {"stagger_period"}},
        {"--disc-updates", "disc_updates", &S::disc_updates, "discriminator steps per iteration (MPIRL, GAIL, AIRL)",
         C::non_negative(), {"disc_updates"}},
        {"--disc-lr", "disc_lr", &S::disc_lr,
         "the discriminator's learning rate (MPIRL, GAIL, AIRL; paper: 1e-3, robot-learning's GAIL: 1e-4)",
         C::positive()},
        {"--disc-input", "disc_input", &S::disc_input,
         "MPIRL's discriminator head sees state-action (the paper) or state (D(tau, s); the demo encoder reads "
         "(s, a) either way)",
         C::one_of({"state-action", "state"})},
        {"--prox-shaping", "shaping", &S::shaping,
         "MPIRL's proximity term: additive (lambda P(s), the paper) or potential (lambda (P(s') - P(s)))",
         C::one_of({"additive", "potential"})},
        {"--prox-policy-label", "prox_policy_label", &S::prox_policy_label,
         "MPIRL's initial proximity label of stored policy states: prediction (P's, the paper) or minimum (-1)",
         C::one_of({"prediction", "minimum"})},
        {"--c-thresh", "c_thresh", &S::c_thresh, "MPIRL: D above this flags a state expert in relabelling",
         C::range(0, 1), {"c_thresh"}},
        {"--relabel-passes", "relabel_passes", &S::relabel_passes,
         "MPIRL: proximity relabelling passes (of 64 anchors each) per iteration", C::non_negative(),
         {"relabel_passes"}},
        {"--stage1-normalizer", "stage1_normalizer", &S::stage1_normalizer,
         "the PPO-based methods' observation normaliser is fitted on every demo state (all-demos), on the target "
         "demos alone (target-demos, as BC's), on the target demos and the pool weighted half each (balanced), or "
         "on every demo state with each feature's scale widened to cover the target demos (covering), then frozen",
         C::one_of({"all-demos", "target-demos", "balanced", "covering"}), {"stage1.normalizer"}},
        {"--stage1-bc-epochs", "stage1_bc_epochs", &S::stage1_bc_epochs,
         "epochs of the PPO-based methods' stage-1 cloning on the target demos (the BC baseline: 300)",
         C::positive(), {"stage1.bc.epochs"}},
        {"--mpirl-disc-pretrain", "mpirl_disc_pretrain", &S::mpirl_disc_pretrain,
         "MPIRL: offline discriminator steps on the target and pool demos before stage 2", C::non_negative(),
         {"disc_pretrain_steps"}},
        {"--gail-grad-penalty", "gail_grad_penalty", &S::gail_grad_penalty,
         "GAIL: weight of a gradient penalty on D at expert-policy interpolates (0: none; robot-learning: 10)",
         C::non_negative(), {"grad_penalty"}},
        {"--disc-label-smoothing", "disc_label_smoothing", &S::disc_label_smoothing,
         "MPIRL and GAIL: the discriminator's BCE targets 1 - eps and eps (0: none)", C::range(0, 0.49),
         {"label_smoothing"}},
        {"--disc-instance-noise", "disc_instance_noise", &S::disc_instance_noise,
         "MPIRL and GAIL: std of Gaussian noise on the discriminator's standardised training inputs (0: none)",
         C::non_negative(), {"instance_noise"}},
        {"--mpirl-grad-penalty", "mpirl_grad_penalty", &S::mpirl_grad_penalty,
         "MPIRL: weight of a gradient penalty on D(tau, s, a)'s (s, a) inputs at expert-negative interpolates (0: none)",
         C::non_negative(), {"grad_penalty"}},
        {"--disc-negatives", "disc_negatives", &S::disc_negatives,
         "MPIRL and GAIL: the discriminator's policy negatives, fifo (the last --disc-policy-buffer pairs) or "
         "current-rollout (this iteration's pairs only, robot-learning's)",
         C::one_of({"fifo", "current-rollout"})},
        {"--disc-policy-buffer", "disc_policy_buffer", &S::disc_policy_buffer,
         "MPIRL and GAIL: policy pairs kept as the discriminator's negatives (with --disc-negatives fifo)",
         C::positive(), {"policy_buffer"}},
        {"--gail-disc-input", "gail_disc_input", &S::gail_disc_input,
         "GAIL: the discriminator sees state-action (the usual) or state (D(s): the action inputs held at 0)",
         C::one_of({"state-action", "state"})},
        {"--gail-reward", "gail_reward", &S::gail_reward,
         "GAIL: the reward from D's logit, neg-log-one-minus-d (-log(1 - D), the default), log-d or logit",
         C::one_of({"neg-log-one-minus-d", "log-d", "logit"})},
        {"--gail-pool-negatives", "gail_pool_negatives", &S::gail_pool_negatives,
         "GAIL: share of the discriminator's negatives drawn from the pool's demos (0: policy pairs only, "
         "robot-learning's)",
         C::range(0, 1), {"multitask_negative_fraction"}},
        {"--mpirl-disc-reward", "mpirl_disc_reward", &S::mpirl_disc_reward,
         "MPIRL: the discriminator's reward term, probability (D, the paper), neg-log-one-minus-d (-log(1 - D)) or "
         "logit (log D - log(1 - D))",
         C::one_of({"probability", "neg-log-one-minus-d", "logit"})},
        {"--prox-flags", "prox_flags", &S::prox_flags,
         "MPIRL: states the discriminator flags expert in relabelling stay flagged, permanent (the paper), or "
         "retested (unflagged when a later pass finds D below --c-thresh)",
         C::one_of({"permanent", "retested"})},
        {"--prox-cut-after-success", "prox_cut_after_success", &S::prox_cut_after_success,
         "MPIRL: P's expert states of a target demo end this many steps after its first success (-1: whole demos)",
         C::range(-1, 1e9), {"target_cut_after_success"}},
        {"--prox-gamma", "prox_gamma", &S::prox_gamma,
         "MPIRL: the proximity label's decrement per step (0: 1 / horizon, the default)", C::range(0, 1)},
        {"--prox-anchors", "prox_anchors", &S::prox_anchors, "MPIRL: anchors per proximity relabelling pass",
         C::positive(), {"relabel_batch"}},
        {"--prox-ensemble", "prox_ensemble", &S::prox_ensemble,
         "MPIRL and GoalPro: proximity networks in an ensemble (P is their mean)", C::range(1, 64), {"ensemble"}},
        {"--prox-disagreement", "prox_disagreement", &S::prox_disagreement,
         "MPIRL and GoalPro: the reward's proximity is lowered by this times the ensemble members' std",
         C::non_negative(), {"disagreement_penalty"}},
        {"--reference-episodes", "", &S::reference_episodes,
         "episodes of a uniform-random policy and of the family's expert on the target task; with N > 0 summary.md "
         "adds the normalised score (return - random) / (expert - random) of each method's final deterministic "
         "policy (the returns are kept in <out>/reference.json; 0: none)",
         C::non_negative()},
        {"--jobs", "", &S::jobs, "runs in parallel, at most 256 (default 0: the number of cores)", C::range(0, kMaxJobs),
         {}, false},
        {"--out", "", &S::out, "output folder (one runner at a time: <out>/.lock)", C::none()},
        {"--kill-after-steps", "", &S::kill_after_steps, "testing aid: exit abruptly once a run passes this step",
         C::none(), {}, false, true},
    };
    return table;
}

/// The option of a flag ("--ppo-lr"), or nullptr.
inline const Option* find_option(const std::string& flag) {
    for (const auto& o : options())
        if (o.name() == flag) return &o;
    return nullptr;
}

/// A setting's value as JSON.
inline Json value_json(const Settings& s, const Option& o) {
    return std::visit([&](auto ptr) { return Json(s.*ptr); }, o.field);
}

/// The config echo (<out>/config.json): every setting with a key, in the table's order.
inline Json settings_json(const Settings& s) {
    Json j = Json::object();
    for (const auto& o : options())
        if (!o.key.empty()) j[o.key] = value_json(s, o);
    return j;
}

/// True if a config echo on disk describes the same sweep (or run) as `now`:
/// the method list and seed count may grow, SQIL's own budget is checked
/// per run, and keys a newer runner added count as equal at their defaults.
inline bool same_sweep(Json old, Json now) {
    const Json defaults = settings_json(Settings{});
    for (const char* k : {"methods", "seeds", "sqil_steps"}) {
        old.erase(k);
        now.erase(k);
    }
    std::vector<std::string> added;
    for (auto it = now.begin(); it != now.end(); ++it)
        if (!old.contains(it.key()) && defaults.contains(it.key()) && it.value() == defaults[it.key()])
            added.push_back(it.key());
    for (const auto& k : added) now.erase(k);
    return old == now;
}

/// The items of a list setting ("a,b,c"); an empty list or an empty item
/// ("a,,b", "a,") is an InvalidArgument naming the flag.
inline std::vector<std::string> split_list(const std::string& text, const std::string& flag, char sep = ',') {
    if (text.empty()) throw InvalidArgument(flag + ": empty list");
    std::vector<std::string> out;
    std::size_t start = 0;
    for (;;) {
        const std::size_t end = text.find(sep, start);
        std::string item = text.substr(start, end == std::string::npos ? std::string::npos : end - start);
        if (item.empty()) throw InvalidArgument(flag + ": empty item in '" + text + "'");
        out.push_back(std::move(item));
        if (end == std::string::npos) return out;
        start = end + 1;
    }
}

namespace detail {
inline std::string num(double x) {
    std::ostringstream o;
    o << x;
    return o.str();
}
}  // namespace detail

/// The flags whose fields a library message names ("--ppo-bc-decay, ..."), or "".
inline std::string flags_named_in(const std::string& message) {
    auto is_word = [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_'; };
    std::string flags;
    for (const auto& o : options())
        for (const auto& field : o.library_fields)
            for (std::size_t at = message.find(field); at != std::string::npos; at = message.find(field, at + 1)) {
                const std::size_t end = at + field.size();
                if ((at > 0 && is_word(message[at - 1])) || (end < message.size() && is_word(message[end]))) continue;
                if (flags.find(o.name()) == std::string::npos) flags += (flags.empty() ? "" : ", ") + o.name();
                break;
            }
    return flags;
}

/// The PPO configuration of every PPO-based method from the ppo_* settings
/// (a learning-rate schedule or sigma annealing runs over `steps`, the
/// run's own budget).
inline rl::PpoConfig ppo_config(const Settings& s, Index steps) {
    using namespace rl;
    PpoConfig c;
    c.learning_rate = s.ppo_lr;
    c.ent_coef = s.ppo_ent;
    c.init_log_std = s.ppo_log_std;
    c.target_kl = s.ppo_target_kl;
    c.log_std_mode = s.ppo_log_std_mode == "state" ? LogStdMode::StateDependent : LogStdMode::StateIndependent;
    c.action_mode = s.ppo_action == "tanh"     ? ActionMode::TanhGaussian
                    : s.ppo_action == "squash" ? ActionMode::Squash
                                               : ActionMode::Clip;
    c.advantage_norm = s.ppo_adv_norm == "none"      ? AdvantageNorm::None
                       : s.ppo_adv_norm == "rollout" ? AdvantageNorm::Rollout
                                                     : AdvantageNorm::Minibatch;
    if (s.ppo_lr_schedule != "constant") {
        c.lr_anneal_steps = std::max<Index>(steps, 1);
        c.lr_schedule = s.ppo_lr_schedule == "halving" ? LrSchedule::StepHalving : LrSchedule::Linear;
    }
    c.adaptive_kl = s.ppo_adaptive_kl;
    c.adaptive_lr_start = s.ppo_adaptive_lr_start;
    c.adaptive_lr_max = s.ppo_adaptive_lr_max;
    if (s.ppo_sigma_anneal != 1.0) {
        c.sigma_anneal_steps = std::max<Index>(steps, 1);
        c.sigma_final_scale = s.ppo_sigma_anneal;
    }
    c.epochs = s.ppo_epochs;
    c.minibatch_size = s.ppo_minibatch;
    c.max_grad_norm = s.ppo_max_grad_norm;
    c.bc_coef = s.ppo_bc_coef;
    c.bc_coef_decay = s.ppo_bc_decay;
    c.ref_kl_coef = s.ppo_ref_kl;
    c.ref_kl_decay = s.ppo_ref_kl_decay;
    c.critic_warmup_updates = s.ppo_critic_warmup;
    c.deterministic_average = s.ppo_deterministic_average;
    c.gamma = s.ppo_gamma;
    c.gae_lambda = s.ppo_gae_lambda;
    c.bootstrap_truncation = !s.ppo_truncation_terminal;
    return c;
}

/// Sets the ppo_* settings from a PPO configuration (a family's preset).
inline void set_ppo(Settings& s, const rl::PpoConfig& c) {
    s.ppo_lr = c.learning_rate;
    s.ppo_ent = c.ent_coef;
    s.ppo_log_std = c.init_log_std;
    s.ppo_target_kl = c.target_kl;
    s.ppo_log_std_mode = name_of(c.log_std_mode);
    s.ppo_action = name_of(c.action_mode);
    s.ppo_adv_norm = name_of(c.advantage_norm);
    s.ppo_adaptive_kl = c.adaptive_kl;
    s.ppo_adaptive_lr_start = c.adaptive_lr_start;
    s.ppo_adaptive_lr_max = c.adaptive_lr_max;
    s.ppo_epochs = c.epochs;
    s.ppo_minibatch = c.minibatch_size;
    s.ppo_max_grad_norm = c.max_grad_norm;
    s.ppo_bc_coef = c.bc_coef;
    s.ppo_bc_decay = c.bc_coef_decay;
    s.ppo_ref_kl = c.ref_kl_coef;
    s.ppo_ref_kl_decay = c.ref_kl_decay;
    s.ppo_critic_warmup = c.critic_warmup_updates;
    s.ppo_deterministic_average = c.deterministic_average;
    s.ppo_gamma = c.gamma;
    s.ppo_gae_lambda = c.gae_lambda;
    s.ppo_truncation_terminal = !c.bootstrap_truncation;
}

/// Checks one setting's value against its row (the command line checks the
/// same on the flag's text, with CLI11's messages).
inline void check_value(const Settings& s, const Option& o) {
    if (o.check.kind == Check::Kind::None) return;
    const Settings defaults;
    if (o.check.default_means_unset && value_json(s, o) == value_json(defaults, o)) return;
    if (o.check.kind == Check::Kind::OneOf) {
        const auto* p = std::get_if<std::string Settings::*>(&o.field);
        if (p == nullptr) return;
        const std::string& v = s.**p;
        if (std::find(o.check.choices.begin(), o.check.choices.end(), v) != o.check.choices.end()) return;
        std::string list;
        for (const auto& c : o.check.choices) list += (list.empty() ? "" : ", ") + c;
        throw InvalidArgument(o.name() + ": '" + v + "' is not one of " + list);
    }
    const Json j = value_json(s, o);
    if (!j.is_number()) return;
    const double v = j.get<double>();
    const bool ok = o.check.kind == Check::Kind::Positive      ? v > 0
                    : o.check.kind == Check::Kind::NonNegative ? v >= 0
                                                               : v >= o.check.lo && (o.check.hi_open ? v < o.check.hi : v <= o.check.hi);
    if (ok && std::isfinite(v)) return;
    throw InvalidArgument(o.name() + ": must be " +
                          (o.check.kind == Check::Kind::Positive      ? std::string("a number > 0")
                           : o.check.kind == Check::Kind::NonNegative ? std::string("a number >= 0")
                                                                      : "in [" + detail::num(o.check.lo) + ", " +
                                                                            detail::num(o.check.hi) + (o.check.hi_open ? ")" : "]")) +
                          ", got " + detail::num(v));
}

/// Every check of the settings that needs no environment: each row's value,
/// then the ones between settings. InvalidArgument naming the flag.
inline void validate(const Settings& s) {
    for (const auto& o : options()) check_value(s, o);
    if (s.first_seed > INT_MAX - (s.seeds - 1))
        throw InvalidArgument("--first-seed: " + std::to_string(s.first_seed) + " + " + std::to_string(s.seeds) +
                              " seeds exceeds the largest seed " + std::to_string(INT_MAX));
    if (s.methods.empty()) throw InvalidArgument("--methods: no method given");
    const auto& known = method_names();
    for (std::size_t i = 0; i < s.methods.size(); ++i) {
        const auto& m = s.methods[i];
        if (std::find(known.begin(), known.end(), m) == known.end())
            throw InvalidArgument("--methods: unknown method '" + m +
                                  "' (known: mpirl, mpirl-disc-only, mpirl-prox-only, bc, gail, airl, dvd, sqil, "
                                  "goalpro, oracle)");
        if (std::find(s.methods.begin(), s.methods.begin() + static_cast<std::ptrdiff_t>(i), m) !=
            s.methods.begin() + static_cast<std::ptrdiff_t>(i))
            throw InvalidArgument("--methods: '" + m + "' is listed twice");
    }
    if (s.no_pool && !s.pool_tasks.empty()) throw InvalidArgument("--no-pool and --pool-tasks exclude each other");
    if (s.out.empty()) throw InvalidArgument("--out: empty path");
    if (!std::isfinite(s.ppo_log_std))
        throw InvalidArgument("--ppo-init-log-std: must be a finite number, got " + detail::num(s.ppo_log_std));
    const rl::PpoConfig c = ppo_config(s, s.steps);
    if (c.log_std_mode == rl::LogStdMode::StateDependent &&
        !(c.init_log_std > c.log_std_min && c.init_log_std < c.log_std_max))
        throw InvalidArgument("--ppo-init-log-std: with --ppo-log-std-mode state it must lie strictly inside (" +
                              detail::num(c.log_std_min) + ", " + detail::num(c.log_std_max) +
                              "), the state-dependent log-std's bounds, got " + detail::num(s.ppo_log_std));
    if (!(c.init_log_std >= -20 && c.init_log_std <= 20))
        throw InvalidArgument("--ppo-init-log-std: must lie in [-20, 20] (sigma e^-20 to e^20), got " +
                              detail::num(s.ppo_log_std));
}

}  // namespace mpirl::experiment
