// The runner's library half (mpirl/experiment/): the settings table drives
// flags, config.json and validation consistently; families resolve tasks and
// seed demos from the seed alone; a sweep over a user's own family writes
// every output, resumes without redoing a finished run, and gives the same
// curves whatever the number of parallel jobs.
#include <catch2/catch.hpp>

#include <mpirl/envs/sanity.hpp>
#include <mpirl/experiment/experiment.hpp>
#include <mpirl/experiment/families/sanity.hpp>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <set>
#include <sstream>
#include <string>
#include <vector>

using namespace mpirl;
namespace ex = mpirl::experiment;
namespace fs = std::filesystem;

namespace {

/// A user's own family: the PointGoal arena, goals as tasks, the scripted expert.
struct PointFamily {
    using Env = envs::PointGoal<float>;
    static constexpr std::string_view name = "point";
    static Env make(const ex::Settings& s) {
        envs::PointGoalOptions o;
        o.horizon = s.horizon > 0 ? s.horizon : 30;
        return Env(o);
    }
    static Index default_target(const Env&) { return 1; }
    static std::string task_name(const Env&, Index t) { return "goal" + std::to_string(t); }
    static std::vector<Index> default_pool(const Env&, Index target) { return {target == 0 ? Index(2) : Index(0)}; }
    static Index default_target_demos(const Env&, Index) { return 3; }
    static Index horizon(const Env& env) { return env.horizon(); }
    static data::TaskDataset<float> demos(Env env, Index task, Index n, Rng& rng) {
        env.set_task(task);
        auto act = [](const Env& e, const VectorF&, Rng&) { return e.expert_action(); };
        return data::TaskDataset<float>(data::collect(env, act, n, rng).demos);
    }
    static void defaults(ex::Settings& s) { s.pool_demos = 4; }
};
static_assert(ex::EnvFamily<PointFamily>);
static_assert(ex::EnvFamily<ex::Maze2DFamily>);
static_assert(ex::EnvFamily<ex::BlockStackingFamily>);
struct NotAFamily {
    using Env = envs::PointGoal<float>;
};
static_assert(!ex::EnvFamily<NotAFamily>);

std::string read_text(const fs::path& p) {
    std::ifstream in(p);
    std::stringstream b;
    b << in.rdbuf();
    return b.str();
}

/// curve.csv without its wall-time column.
std::string curve_without_wall(const fs::path& p) {
    std::istringstream in(read_text(p));
    std::string line, out;
    while (std::getline(in, line)) out += line.substr(0, line.rfind(',')) + "\n";
    return out;
}

ex::Settings tiny_sweep(const fs::path& out, int jobs) {
    ex::Settings s = ex::family_defaults<PointFamily>();
    s.methods = {"bc", "gail"};
    s.seeds = 2;
    s.steps = 2000;
    s.rollout_steps = 1000;
    s.eval_interval = 1000;
    s.eval_episodes = 2;
    s.final_eval_episodes = 2;
    s.checkpoint_interval = 1000;
    s.jobs = jobs;
    s.out = out.string();
    return s;
}

}  // namespace

TEST_CASE("experiment: every setting has one flag and one config key, in config.json in the table's order") {
    std::set<std::string> flags, keys;
    for (const auto& o : ex::options()) {
        CHECK(o.name().rfind("--", 0) == 0);
        CHECK(flags.insert(o.name()).second);
        if (!o.key.empty()) CHECK(keys.insert(o.key).second);
        CHECK(ex::find_option(o.name()) == &o);
    }
    const ex::Json j = ex::settings_json(ex::Settings{});
    CHECK(j.size() == keys.size());
    auto it = j.begin();
    for (const auto& o : ex::options())
        if (!o.key.empty()) CHECK((it++).key() == o.key);
    CHECK(j.at("ppo_init_log_std") == ex::Settings{}.ppo_log_std);
    CHECK(j.at("methods").size() == ex::Settings{}.methods.size());
    CHECK_FALSE(j.contains("out"));  // where a sweep is written is not what it is
    CHECK(ex::find_option("--nope") == nullptr);
}

TEST_CASE("experiment: validate names the flag of a bad value") {
    auto fails = [](auto edit, const std::string& what) {
        ex::Settings s;
        edit(s);
        CHECK_THROWS_WITH(ex::validate(s), Catch::Contains(what));
        CHECK_THROWS_AS(ex::validate(s), InvalidArgument);
    };
    CHECK_NOTHROW(ex::validate(ex::Settings{}));
    fails([](ex::Settings& s) { s.steps = -5; }, "--steps: must be a number > 0, got -5");
    fails([](ex::Settings& s) { s.seeds = 0; }, "--seeds: must be in [1, 1000]");
    fails([](ex::Settings& s) { s.ppo_action = "cube"; }, "--ppo-action: 'cube' is not one of clip, squash, tanh");
    fails([](ex::Settings& s) { s.methods = {"bc", "moon"}; }, "--methods: unknown method 'moon'");
    fails([](ex::Settings& s) { s.methods = {"bc", "bc"}; }, "--methods: 'bc' is listed twice");
    fails([](ex::Settings& s) { s.methods.clear(); }, "--methods: no method given");
    fails([](ex::Settings& s) { s.no_pool = true, s.pool_tasks = {"1"}; }, "--no-pool and --pool-tasks exclude");
    fails([](ex::Settings& s) { s.ppo_log_std = std::nan(""); }, "--ppo-init-log-std: must be a finite number");
    fails([](ex::Settings& s) { s.first_seed = 2147483647, s.seeds = 2; }, "--first-seed: 2147483647 + 2 seeds exceeds");
    fails([](ex::Settings& s) { s.ppo_lr = std::nan(""); }, "--ppo-lr");
    // The defaults that mean "the family's" pass; a value set to the same rule's bad side does not.
    ex::Settings unset;
    unset.target_demos = -1;
    CHECK_NOTHROW(ex::validate(unset));
    fails([](ex::Settings& s) { s.target_demos = -3; }, "--target-demos");
}

TEST_CASE("experiment: a config the library rejects is reported by the flag that sets it") {
    CHECK(ex::flags_named_in("PpoConfig: bc_coef_decay must lie in (0, 1]") == "--ppo-bc-decay");
    CHECK(ex::flags_named_in("epochs and minibatch_size must be > 0") == "--ppo-epochs, --ppo-minibatch");
    CHECK(ex::flags_named_in("nothing we know") == "");
    ex::Settings s = ex::family_defaults<PointFamily>();
    s.ppo_bc_decay = 0;
    s.methods = {"gail"};
    CHECK_THROWS_WITH(ex::check_configs<PointFamily>(s),
                      Catch::Contains("--ppo-bc-decay") && Catch::Contains("before any run started"));
}

TEST_CASE("experiment: a family's defaults apply where the user set nothing") {
    const ex::Settings maze = ex::family_defaults<ex::Maze2DFamily>();
    const rl::PpoConfig exploring = rl::exploring_fine_tuning_ppo_config();
    CHECK(maze.env == "maze2d");
    CHECK(maze.ppo_bc_coef == exploring.bc_coef);
    CHECK(maze.ppo_log_std == exploring.init_log_std);
    CHECK(maze.ppo_target_kl == exploring.target_kl);
    CHECK(maze.ppo_ent == exploring.ent_coef);
    CHECK(exploring.ent_coef != rl::fine_tuning_ppo_config().ent_coef);
    CHECK(ex::ppo_config(maze, 1000).adaptive_kl == exploring.adaptive_kl);
    const ex::Settings blocks = ex::family_defaults<ex::BlockStackingFamily>();
    CHECK(blocks.env == "block-stacking");
    CHECK(ex::settings_json(blocks).at("ppo_bc_coef") == ex::settings_json(ex::Settings{}).at("ppo_bc_coef"));
    CHECK(ex::family_defaults<PointFamily>().pool_demos == 4);
}

TEST_CASE("experiment: the reward settings pick the families' true rewards") {
    ex::Settings s = ex::family_defaults<ex::Maze2DFamily>();
    CHECK(ex::Maze2DFamily::make(s).options().reward == envs::Maze2DReward::Sparse);
    s.maze_reward = "geodesic";
    s.maze_shaping = 4.0;
    const auto maze = ex::Maze2DFamily::make(s);
    CHECK(maze.options().reward == envs::Maze2DReward::Geodesic);
    CHECK(maze.options().shaping_per_cell == 4.0);
    s.maze_reward = "dense";
    CHECK(ex::Maze2DFamily::make(s).options().reward == envs::Maze2DReward::Dense);
    s.maze_reward = "cliff";
    CHECK_THROWS_WITH(ex::validate(s), Catch::Contains("--maze-reward: 'cliff' is not one of sparse, dense, geodesic"));
    s.maze_reward = "geodesic";
    s.maze_shaping = -1.0;
    CHECK_THROWS_WITH(ex::validate(s), Catch::Contains("--maze-shaping"));
}

TEST_CASE("experiment: the proximity settings reach MPIRL's configuration, and bad ones are named") {
    using M = irl::Mpirl<PointFamily::Env>;
    ex::Settings s = ex::family_defaults<PointFamily>();
    const irl::TrainOptions t;
    CHECK(ex::method_config<M>(s, "mpirl", t, 100).proximity_data.policy_label == reward::PolicyLabel::Prediction);
    CHECK(ex::method_config<M>(s, "mpirl", t, 100).disc_pretrain_steps == irl::MpirlConfig{}.disc_pretrain_steps);
    s.prox_policy_label = "minimum";
    s.c_thresh = 0.7;
    s.relabel_passes = 3;
    s.mpirl_disc_pretrain = 1000;
    const auto c = ex::method_config<M>(s, "mpirl", t, 100);
    CHECK(c.disc_pretrain_steps == 1000);
    CHECK(ex::method_config<irl::Gail<PointFamily::Env>>(s, "gail", t, 100).disc_pretrain_steps ==
          irl::GailConfig{}.disc_pretrain_steps);
    CHECK(c.proximity_data.policy_label == reward::PolicyLabel::Minimum);
    CHECK(c.c_thresh == 0.7);
    CHECK(c.relabel_passes == 3);
    s.disc_lr = 1e-4;
    CHECK(ex::method_config<M>(s, "mpirl", t, 100).discriminator.lr == 1e-4);
    CHECK(ex::method_config<irl::Gail<PointFamily::Env>>(s, "gail", t, 100).discriminator.lr == 1e-4);
    s.disc_lr = 1e-3;
    using G = irl::Gail<PointFamily::Env>;
    CHECK(ex::method_config<G>(s, "gail", t, 100).discriminator.grad_penalty ==
          reward::DiscriminatorOptions{}.grad_penalty);
    s.gail_grad_penalty = 10;
    CHECK(ex::method_config<G>(s, "gail", t, 100).discriminator.grad_penalty == 10);
    s.gail_grad_penalty = -1;
    CHECK_THROWS_WITH(ex::validate(s), Catch::Contains("--gail-grad-penalty"));
    s.gail_grad_penalty = 0;
    CHECK(ex::method_config<M>(s, "mpirl", t, 100).discriminator.grad_penalty ==
          reward::MultiTaskDiscriminatorOptions{}.grad_penalty);
    s.mpirl_grad_penalty = 5;
    CHECK(ex::method_config<M>(s, "mpirl", t, 100).discriminator.grad_penalty == 5);
    CHECK(ex::method_config<G>(s, "gail", t, 100).discriminator.grad_penalty == 0);  // each method its own
    s.mpirl_grad_penalty = -2;
    CHECK_THROWS_WITH(ex::validate(s), Catch::Contains("--mpirl-grad-penalty"));
    s.mpirl_grad_penalty = 0;
    s.disc_label_smoothing = 0.1;
    s.disc_instance_noise = 0.3;
    for (double v : {ex::method_config<M>(s, "mpirl", t, 100).discriminator.label_smoothing,
                     ex::method_config<G>(s, "gail", t, 100).discriminator.label_smoothing})
        CHECK(v == 0.1);
    CHECK(ex::method_config<M>(s, "mpirl", t, 100).discriminator.instance_noise == 0.3);
    CHECK(ex::method_config<G>(s, "gail", t, 100).discriminator.instance_noise == 0.3);
    s.disc_label_smoothing = 0.5;
    CHECK_THROWS_WITH(ex::validate(s), Catch::Contains("--disc-label-smoothing"));
    s.disc_label_smoothing = 0;
    s.disc_instance_noise = -0.1;
    CHECK_THROWS_WITH(ex::validate(s), Catch::Contains("--disc-instance-noise"));
    s.disc_instance_noise = 0;
    CHECK(ex::method_config<M>(s, "mpirl", t, 100).discriminator.head_sees_action);
    s.disc_input = "state";
    CHECK_FALSE(ex::method_config<M>(s, "mpirl", t, 100).discriminator.head_sees_action);
    s.disc_input = "action";
    CHECK_THROWS_WITH(ex::validate(s), Catch::Contains("--disc-input"));
    s.disc_input = "state-action";
    CHECK(ex::settings_json(s).at("prox_policy_label") == "minimum");
    s.prox_policy_label = "maximum";
    CHECK_THROWS_WITH(ex::validate(s), Catch::Contains("--prox-policy-label"));
    s.prox_policy_label = "minimum";
    s.mpirl_disc_pretrain = -1;
    CHECK_THROWS_WITH(ex::validate(s), Catch::Contains("--mpirl-disc-pretrain"));
    s.mpirl_disc_pretrain = 0;
    CHECK(ex::method_config<M>(s, "mpirl", t, 100).disc_pretrain_steps == 0);
    s.c_thresh = 1.0;  // inside the flag's range, refused by MPIRL's own check, which names the flag
    s.methods = {"mpirl"};
    CHECK_THROWS_WITH(ex::check_configs<PointFamily>(s), Catch::Contains("--c-thresh"));
}

TEST_CASE("experiment: the reward-strength settings reach GAIL's, MPIRL's and GoalPro's configurations") {
    using M = irl::Mpirl<PointFamily::Env>;
    using G = irl::Gail<PointFamily::Env>;
    using P = irl::GoalPro<PointFamily::Env>;
    ex::Settings s = ex::family_defaults<PointFamily>();
    const irl::TrainOptions t;
    {  // the defaults are the library's
        const auto m = ex::method_config<M>(s, "mpirl", t, 100);
        const auto g = ex::method_config<G>(s, "gail", t, 100);
        const irl::MpirlConfig dm;
        const irl::GailConfig dg;
        CHECK(m.current_rollout_negatives == dm.current_rollout_negatives);
        CHECK(m.policy_buffer == dm.policy_buffer);
        CHECK(g.current_rollout_negatives == dg.current_rollout_negatives);
        CHECK(g.policy_buffer == dg.policy_buffer);
        CHECK(g.multitask_negative_fraction == dg.multitask_negative_fraction);
        CHECK(m.reward.disc_term == dm.reward.disc_term);
        CHECK(m.proximity_data.retest_flags == dm.proximity_data.retest_flags);
        CHECK(m.target_cut_after_success == dm.target_cut_after_success);
        CHECK(m.proximity_data.gamma == Approx(1.0 / 100));
        CHECK(m.proximity_data.relabel_batch == dm.proximity_data.relabel_batch);
        CHECK(m.proximity.ensemble == dm.proximity.ensemble);
        CHECK(m.proximity.disagreement_penalty == dm.proximity.disagreement_penalty);
    }
    CHECK(ex::method_config<G>(s, "gail", t, 100).discriminator.sees_action);
    CHECK(ex::method_config<G>(s, "gail", t, 100).reward_form == irl::GailConfig{}.reward_form);
    s.gail_reward = "logit";
    CHECK(ex::method_config<G>(s, "gail", t, 100).reward_form == reward::GailRewardForm::Logit);
    s.gail_reward = "log-d";
    CHECK(ex::method_config<G>(s, "gail", t, 100).reward_form == reward::GailRewardForm::LogD);
    s.gail_disc_input = "state";
    CHECK_FALSE(ex::method_config<G>(s, "gail", t, 100).discriminator.sees_action);
    CHECK(ex::method_config<M>(s, "mpirl", t, 100).discriminator.head_sees_action);  // each method its own
    s.disc_negatives = "current-rollout";
    s.disc_policy_buffer = 5000;
    s.gail_pool_negatives = 0;
    s.mpirl_disc_reward = "logit";
    s.prox_flags = "retested";
    s.prox_cut_after_success = 10;
    s.prox_gamma = 0.002;
    s.prox_anchors = 128;
    s.prox_ensemble = 5;
    s.prox_disagreement = 0.5;
    ex::validate(s);
    const auto m = ex::method_config<M>(s, "mpirl", t, 100);
    const auto g = ex::method_config<G>(s, "gail", t, 100);
    const auto p = ex::method_config<P>(s, "goalpro", t, 100);
    CHECK(m.current_rollout_negatives);
    CHECK(g.current_rollout_negatives);
    CHECK(m.policy_buffer == 5000);
    CHECK(g.policy_buffer == 5000);
    CHECK(g.multitask_negative_fraction == 0);
    CHECK(m.reward.disc_term == reward::DiscriminatorTerm::Logit);
    s.mpirl_disc_reward = "neg-log-one-minus-d";
    CHECK(ex::method_config<M>(s, "mpirl", t, 100).reward.disc_term == reward::DiscriminatorTerm::NegLogOneMinusD);
    CHECK(m.proximity_data.retest_flags);
    CHECK(m.target_cut_after_success == 10);
    CHECK(m.proximity_data.gamma == 0.002);
    CHECK(m.proximity_data.relabel_batch == 128);
    for (const auto& o : {m.proximity, p.proximity}) {
        CHECK(o.ensemble == 5);
        CHECK(o.disagreement_penalty == 0.5);
    }
    CHECK(ex::settings_json(s).at("prox_flags") == "retested");
    const std::vector<std::pair<std::function<void(ex::Settings&)>, std::string>> bad = {
        {[](ex::Settings& x) { x.disc_negatives = "all"; }, "--disc-negatives"},
        {[](ex::Settings& x) { x.disc_policy_buffer = 0; }, "--disc-policy-buffer"},
        {[](ex::Settings& x) { x.gail_pool_negatives = 1.5; }, "--gail-pool-negatives"},
        {[](ex::Settings& x) { x.gail_disc_input = "action"; }, "--gail-disc-input"},
        {[](ex::Settings& x) { x.gail_reward = "probability"; }, "--gail-reward"},
        {[](ex::Settings& x) { x.mpirl_disc_reward = "log-d"; }, "--mpirl-disc-reward"},
        {[](ex::Settings& x) { x.prox_flags = "sometimes"; }, "--prox-flags"},
        {[](ex::Settings& x) { x.prox_cut_after_success = -2; }, "--prox-cut-after-success"},
        {[](ex::Settings& x) { x.prox_gamma = 2; }, "--prox-gamma"},
        {[](ex::Settings& x) { x.prox_anchors = 0; }, "--prox-anchors"},
        {[](ex::Settings& x) { x.prox_ensemble = 0; }, "--prox-ensemble"},
        {[](ex::Settings& x) { x.prox_disagreement = -1; }, "--prox-disagreement"},
    };
    for (const auto& [edit, flag] : bad) {
        ex::Settings x = ex::family_defaults<PointFamily>();
        edit(x);
        CHECK_THROWS_WITH(ex::validate(x), Catch::Contains(flag));
    }
}

TEST_CASE("experiment: the averaged actor and the stage-1 options reach every PPO-based method") {
    using M = irl::Mpirl<PointFamily::Env>;
    using G = irl::Gail<PointFamily::Env>;
    using O = irl::Oracle<PointFamily::Env>;
    using B = irl::Bc<PointFamily::Env>;
    ex::Settings s = ex::family_defaults<PointFamily>();
    const irl::TrainOptions t;
    CHECK(ex::ppo_config(s, 1000).deterministic_average == rl::fine_tuning_ppo_config().deterministic_average);
    CHECK(ex::method_config<M>(s, "mpirl", t, 100).stage1.bc.epochs == irl::Stage1Options{}.bc.epochs);
    using N = irl::Stage1Options::Normalizer;
    CHECK(ex::method_config<M>(s, "mpirl", t, 100).stage1.normalizer == N::AllDemos);
    s.ppo_deterministic_average = 0.9;
    s.stage1_bc_epochs = 300;
    s.stage1_normalizer = "target-demos";
    ex::validate(s);
    CHECK(ex::method_config<G>(s, "gail", t, 100).stage1.normalizer == N::TargetDemos);
    s.stage1_normalizer = "balanced";
    ex::validate(s);
    CHECK(ex::method_config<M>(s, "mpirl", t, 100).stage1.normalizer == N::Balanced);
    CHECK(ex::method_config<O>(s, "oracle", t, 100).stage1.normalizer == N::Balanced);
    s.stage1_normalizer = "covering";
    ex::validate(s);
    CHECK(ex::method_config<G>(s, "gail", t, 100).stage1.normalizer == N::Covering);
    s.stage1_normalizer = "target-demos";
    CHECK(ex::ppo_config(s, 1000).deterministic_average == 0.9);
    CHECK(ex::method_config<M>(s, "mpirl", t, 100).stage1.bc.epochs == 300);
    CHECK(ex::method_config<G>(s, "gail", t, 100).stage1.bc.epochs == 300);
    CHECK(ex::method_config<O>(s, "oracle", t, 100).stage1.bc.epochs == 300);
    CHECK(ex::method_config<B>(s, "bc", t, 100).bc.epochs == irl::BcConfig{}.bc.epochs);  // BC keeps its own
    CHECK(ex::settings_json(s).at("stage1_bc_epochs") == 300);
    s.ppo_deterministic_average = 1.5;
    CHECK_THROWS_WITH(ex::validate(s), Catch::Contains("--ppo-deterministic-average"));
    s.ppo_deterministic_average = 1.0;  // the row's range is half-open: an average that never moves is refused
    CHECK_THROWS_WITH(ex::validate(s), Catch::Contains("--ppo-deterministic-average: must be in [0, 1), got 1"));
    s.ppo_deterministic_average = 0.999;
    ex::validate(s);
    s.ppo_deterministic_average = 0;
    s.stage1_bc_epochs = 0;
    CHECK_THROWS_WITH(ex::validate(s), Catch::Contains("--stage1-bc-epochs"));
    s.stage1_bc_epochs = 100;
    s.stage1_normalizer = "pool";
    CHECK_THROWS_WITH(ex::validate(s), Catch::Contains("--stage1-normalizer"));
}

TEST_CASE("experiment: tasks resolve by index or name, and bad ones are named") {
    const auto env = ex::BlockStackingFamily::make(ex::Settings{});
    ex::Settings s;
    s.target = "purple_on_blue";
    s.pool_tasks = {"green_on_white", "1"};
    const ex::Tasks t = ex::resolve_tasks<ex::BlockStackingFamily>(s, env);
    CHECK(ex::BlockStackingFamily::task_name(env, t.target) == "purple_on_blue");
    CHECK(t.target_demos == 25);
    REQUIRE(t.pool.size() == 2);
    CHECK(t.pool[1] == 1);
    s.target = "purple_on_moon";
    CHECK_THROWS_WITH(ex::resolve_tasks<ex::BlockStackingFamily>(s, env), Catch::Contains("unknown task 'purple_on_moon'"));
    s.target = "";
    s.pool_tasks = {"1", "1"};
    CHECK_THROWS_WITH(ex::resolve_tasks<ex::BlockStackingFamily>(s, env), Catch::Contains("listed twice"));
    s.pool_tasks = {};
    s.pool_count = 9;
    CHECK_THROWS_WITH(ex::resolve_tasks<ex::BlockStackingFamily>(s, env), Catch::Contains("exceeds the pool"));
    ex::Settings p;
    p.pool_tasks = {"goal1"};
    CHECK_THROWS_WITH(ex::resolve_tasks<PointFamily>(p, PointFamily::make(p)),
                      Catch::Contains("must not contain the target task 1"));
    p.pool_tasks = {};
    p.no_pool = true;
    CHECK(ex::resolve_tasks<PointFamily>(p, PointFamily::make(p)).pool.empty());
}

TEST_CASE("experiment: a run's demos depend on its seed only") {
    ex::Settings s = ex::family_defaults<PointFamily>();
    const auto env = PointFamily::make(s);
    const ex::Tasks t = ex::resolve_tasks<PointFamily>(s, env);
    const auto a = ex::seed_demos<PointFamily>(s, env, t, 3), b = ex::seed_demos<PointFamily>(s, env, t, 3);
    const auto c = ex::seed_demos<PointFamily>(s, env, t, 4);
    REQUIRE(a.num_tasks() == 2);
    CHECK(a.task(1).num_demos() == 3);  // the target, goal1
    CHECK(a.task(0).num_demos() == 4);  // the pool
    CHECK(Matrix<float>(a.task(0).demo(0).observations()) == Matrix<float>(b.task(0).demo(0).observations()));
    CHECK(Matrix<float>(a.task(0).demo(0).observations()) != Matrix<float>(c.task(0).demo(0).observations()));
}

TEST_CASE("experiment: families are picked by name, and an unknown one lists the known ones") {
    using List = ex::FamilyList<ex::Maze2DFamily, PointFamily>;
    CHECK(ex::visit_family("point", []<class F>() { return std::string(F::name); }, List{}) == "point");
    CHECK(List::names() == std::vector<std::string>{"maze2d", "point"});
    CHECK_THROWS_WITH(ex::visit_family("moon", []<class F>() { return 0; }, List{}),
                      Catch::Contains("unknown environment family 'moon' (known: maze2d, point)"));
}

TEST_CASE("experiment: a resumed sweep must be the same sweep, and keys added later count at their defaults") {
    const ex::Json now = ex::settings_json(ex::Settings{});
    ex::Json old = now;
    old.erase("no_pool");  // written by an older runner
    CHECK(ex::same_sweep(old, now));
    ex::Json more = now;
    more["methods"] = {"bc"};  // the method list may grow
    CHECK(ex::same_sweep(more, now));
    ex::Json other = now;
    other["steps"] = 7;
    CHECK_FALSE(ex::same_sweep(other, now));
}

TEST_CASE("experiment: a mean curve's hold is its start against its lowest point after the first part of the budget") {
    ex::MethodStats st;
    st.runs = 4;
    st.x = {0, 50, 100, 300, 400, 500};
    st.mean = {0.8, 0.1, 0.7, 0.5, 0.6, 0.9};  // the fall at step 50 is inside the first 20% (100 steps)
    const ex::CurveHold h = ex::curve_hold(st, 500, 10);
    REQUIRE(h.valid);
    CHECK(h.start == Approx(0.8));
    CHECK(h.lowest == Approx(0.5));
    CHECK(h.lowest_at == Approx(300));
    CHECK(h.point_se == Approx(std::sqrt(0.8 * 0.2 / 40.0)));
    CHECK(ex::curve_hold(st, 500, 100).point_se == Approx(std::sqrt(0.8 * 0.2 / 400.0)));
    CHECK(ex::curve_hold(st, 500, 10, 0.0).lowest == Approx(0.1));  // from the first point on
    st.x.resize(1);
    st.mean.resize(1);  // an offline method: one point, nothing to hold
    CHECK_FALSE(ex::curve_hold(st, 500, 10).valid);
    CHECK_THROWS_AS(ex::curve_hold(st, 0, 10), mpirl::InvalidArgument);
    CHECK_THROWS_WITH(ex::curve_hold(st, 500, 0), Catch::Contains("episodes must be > 0"));
    CHECK_THROWS_WITH(ex::curve_hold(st, 500, 10, 1.0), Catch::Contains("after must be in [0, 1)"));
}

TEST_CASE("experiment: the normalised score puts the expert at 1 and a random policy at 0") {
    ex::Settings s = ex::family_defaults<PointFamily>();
    const ex::ReferenceReturns ref = ex::reference_returns<PointFamily>(s, 20);
    CHECK(ref.episodes == 20);
    CHECK(ref.expert > ref.random + 5.0);  // dense reward -distance: the expert closes in at once
    CHECK(ref.normalised(ref.expert) == Approx(1.0));
    CHECK(ref.normalised(ref.random) == Approx(0.0));
    CHECK(ref.usable());
    const ex::ReferenceReturns again = ex::reference_returns<PointFamily>(s, 20);
    CHECK(again.random == ref.random);  // fixed seeds of their own
    CHECK(again.expert == ref.expert);
    CHECK_FALSE(ex::ReferenceReturns{}.usable());
    CHECK_THROWS_WITH(ex::reference_returns<PointFamily>(s, 0), Catch::Contains("episodes must be > 0"));

    const fs::path root = fs::temp_directory_path() / "mpirl_test_experiment_reference";
    fs::remove_all(root);
    ex::Settings sweep = tiny_sweep(root, 2);
    sweep.reference_episodes = 20;
    REQUIRE(ex::run_sweep<PointFamily>(sweep) == 0);
    const std::string md = read_text(root / "summary.md");
    CHECK_THAT(md, Catch::Contains("Normalised score") && Catch::Contains("| bc |"));
    const ex::Json j = ex::Json::parse(read_text(root / "reference.json"));
    CHECK(j.at("episodes") == 20);
    CHECK(j.at("random_return").get<double>() == ref.random);
    CHECK(j.at("expert_return").get<double>() == ref.expert);
    // a run's score is its final deterministic return, normalised
    const ex::Json run = ex::Json::parse(read_text(root / "bc" / "seed0" / "summary.json"));
    char cell[32];
    std::snprintf(cell, sizeof cell, "%.2f", ref.normalised(run.at("final_eval").at("deterministic_return").get<double>()));
    CHECK_THAT(md, Catch::Contains(cell));
    fs::remove_all(root);
}

TEST_CASE("experiment: a sweep over a user's family writes every output, resumes, and does not depend on --jobs") {
    const fs::path root = fs::temp_directory_path() / "mpirl_test_experiment_sweep";
    fs::remove_all(root);
    ex::Settings two = tiny_sweep(root / "two", 2);
    two.env = "maze2d";  // run_sweep names the sweep by its family
    REQUIRE(ex::run_sweep<PointFamily>(two) == 0);
    for (const char* f : {"config.json", "summary.md", "curves.svg", "final.svg"}) CHECK(fs::exists(root / "two" / f));
    const std::string md = read_text(root / "two" / "summary.md");
    CHECK_THAT(md, Catch::Contains("| bc |") && Catch::Contains("| gail |"));
    CHECK_THAT(md, Catch::Contains("Hold of the mean curve"));
    CHECK_THAT(read_text(root / "two" / "config.json"), Catch::Contains("\"env\": \"point\""));
    for (const char* m : {"bc", "gail"})
        for (const char* k : {"seed0", "seed1"})
            for (const char* f : {"curve.csv", "summary.json", "config.json", "diagnostics.csv"})
                CHECK(fs::exists(root / "two" / m / k / f));
    // Resume: every run is finished, nothing is trained again.
    const auto stamp = fs::last_write_time(root / "two" / "gail" / "seed1" / "curve.csv");
    REQUIRE(ex::run_sweep<PointFamily>(tiny_sweep(root / "two", 2)) == 0);
    CHECK(fs::last_write_time(root / "two" / "gail" / "seed1" / "curve.csv") == stamp);
    // Another sweep in the same folder is refused.
    ex::Settings other = tiny_sweep(root / "two", 2);
    other.steps = 3000;
    CHECK_THROWS_WITH(ex::run_sweep<PointFamily>(other), Catch::Contains("holds a sweep with other settings"));
    // One job at a time: the same curves.
    REQUIRE(ex::run_sweep<PointFamily>(tiny_sweep(root / "one", 1)) == 0);
    for (const char* m : {"bc", "gail"})
        for (const char* k : {"seed0", "seed1"})
            CHECK(curve_without_wall(root / "one" / m / k / "curve.csv") ==
                  curve_without_wall(root / "two" / m / k / "curve.csv"));
    fs::remove_all(root);
}

// ---- the pool-free sanity families (experiment/families/sanity.hpp) ----

static_assert(ex::EnvFamily<ex::PointGoalFamily>);
static_assert(ex::EnvFamily<ex::KeyDoorFamily>);
static_assert(ex::EnvFamily<ex::ReacherFamily>);

TEST_CASE("experiment: the sanity families resolve their tasks, single-task ones have task 0 alone") {
    ex::Settings s;
    const auto point = ex::PointGoalFamily::make(s);
    const ex::Tasks pt = ex::resolve_tasks<ex::PointGoalFamily>(s, point);
    CHECK(pt.target == 0);
    CHECK(pt.target_demos == 5);
    CHECK(pt.pool == std::vector<Index>{1, 2, 3});
    ex::Settings none = s;
    none.no_pool = true;
    CHECK(ex::resolve_tasks<ex::PointGoalFamily>(none, point).pool.empty());
    s.horizon = 30;
    CHECK(ex::PointGoalFamily::horizon(ex::PointGoalFamily::make(s)) == 30);
    CHECK(ex::KeyDoorFamily::horizon(ex::KeyDoorFamily::make(s)) == 30);
    CHECK(ex::ReacherFamily::horizon(ex::ReacherFamily::make(s)) == 30);
    s.horizon = 0;
    CHECK(ex::PointGoalFamily::horizon(ex::PointGoalFamily::make(s)) == 50);
    CHECK(ex::KeyDoorFamily::horizon(ex::KeyDoorFamily::make(s)) == 80);
    CHECK(ex::ReacherFamily::horizon(ex::ReacherFamily::make(s)) == 50);

    const auto key_door = ex::KeyDoorFamily::make(s);
    CHECK(ex::task_count(key_door) == 1);
    CHECK(ex::task_count(point) == 4);
    const ex::Tasks kt = ex::resolve_tasks<ex::KeyDoorFamily>(s, key_door);
    CHECK(kt.target == 0);
    CHECK(kt.target_demos == 5);
    CHECK(kt.pool.empty());
    CHECK_THAT(kt.describe, Catch::Contains("key-door (5 demos), pool: none"));
    ex::Settings named = s;
    named.target = "reacher";
    CHECK(ex::resolve_tasks<ex::ReacherFamily>(named, ex::ReacherFamily::make(s)).target == 0);
    named.target = "1";
    CHECK_THROWS_WITH(ex::resolve_tasks<ex::KeyDoorFamily>(named, key_door), Catch::Contains("outside [0, 1)"));
    named.target = "door";
    CHECK_THROWS_WITH(ex::resolve_tasks<ex::KeyDoorFamily>(named, key_door), Catch::Contains("tasks: key-door"));
}

TEST_CASE("experiment: the sanity families' demos have the count and dims asked for, the scripted experts succeed") {
    const ex::Settings s;
    Rng rng(5);
    const auto point = ex::PointGoalFamily::make(s);
    for (Index task : {Index(0), Index(2)}) {
        const auto d = ex::PointGoalFamily::demos(point, task, 6, rng);
        REQUIRE(d.size() == 6);
        for (const auto& t : d.demos()) {
            CHECK(t.task_id() == task);
            CHECK(t.obs_dim() == 4);
            CHECK(t.act_dim() == 2);
            CHECK(t.length() == 50);
            CHECK(t.success());
        }
    }
    const auto kd = ex::KeyDoorFamily::demos(ex::KeyDoorFamily::make(s), 0, 5, rng);
    REQUIRE(kd.size() == 5);
    for (const auto& t : kd.demos()) {
        CHECK(t.task_id() == 0);
        CHECK(t.obs_dim() == 7);
        CHECK(t.act_dim() == 2);
        CHECK(t.length() == 80);
        CHECK(t.success());
    }
    // Reacher's demos come from a SAC expert; a tiny one here (the family's
    // own trains for about 10 s: run_experiment --env reacher uses it).
    ex::ReacherSacExpertOptions tiny;
    tiny.steps = 600;
    tiny.hidden = {16};
    tiny.learning_starts = 200;
    ex::ReacherSacExpert expert(tiny);
    Rng train_rng(1);
    expert.train(train_rng);
    ex::Settings shorter;
    shorter.horizon = 20;
    const auto rd = ex::ReacherFamily::demos_of(expert, ex::ReacherFamily::make(shorter), 3, rng);
    REQUIRE(rd.size() == 3);
    for (const auto& t : rd.demos()) {
        CHECK(t.task_id() == 0);
        CHECK(t.obs_dim() == 10);
        CHECK(t.act_dim() == 2);
        CHECK(t.length() == 20);
        CHECK(t.actions().cwiseAbs().maxCoeff() <= 1.0f);
    }
}
