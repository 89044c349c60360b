// The PPO-based baselines GAIL, DVD and GoalPro on a small maze: end-to-end
// runs with finite diagnostics, bit-identical resume from a checkpoint, the
// errors they must raise, and that their reward models learn what they
// should (GAIL's D prefers demo actions, GoalPro's P rises along the demos).
#include <catch2/catch.hpp>

#include <mpirl/data/collect.hpp>
#include <mpirl/envs/maze2d.hpp>
#include <mpirl/envs/maze2d_expert.hpp>
#include <mpirl/irl/airl.hpp>
#include <mpirl/irl/dvd.hpp>
#include <mpirl/irl/gail.hpp>
#include <mpirl/irl/goalpro.hpp>
#include <mpirl/irl/oracle.hpp>
#include <mpirl/irl/registry.hpp>
#include <mpirl/irl/sqil.hpp>
#include <mpirl/rl/sac.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

using namespace mpirl;
using Env = envs::Maze2DF;

namespace {

constexpr Index kTarget = 0;
constexpr Index kHorizon = 100;

Env small_env() {
    auto o = envs::Maze2DOptions::preset("umaze");
    o.horizon = kHorizon;
    return Env(o);
}

/// `n_target` demos of the target task and `n_pool` of each other task.
data::MultiTaskDataset<float> make_demos(Index n_target, Index n_pool) {
    Env env = small_env();
    envs::Maze2DExpert expert;
    auto act = [&expert](const Env& e, const VectorF&, Rng& r) { return expert.act(e, r); };
    data::MultiTaskDataset<float> demos;
    for (Index t = 0; t < env.num_tasks(); ++t) {
        const Index n = t == kTarget ? n_target : n_pool;
        if (n == 0) continue;
        env.set_task(t);
        Rng rng(101 + static_cast<std::uint64_t>(t));
        for (auto& d : data::collect(env, act, n, rng).demos) demos.add(std::move(d));
    }
    return demos;
}

irl::TrainOptions small_train(Index total_steps) {
    irl::TrainOptions t;
    t.total_steps = total_steps;
    t.rollout_steps = 400;
    t.num_envs = 2;
    t.eval_interval = 0;
    t.eval_episodes = 4;
    return t;
}

rl::PpoConfig small_ppo() {
    rl::PpoConfig c;
    c.hidden = {32, 32};
    c.epochs = 4;
    return c;
}

rl::BcOptions small_bc() {
    rl::BcOptions b;
    b.epochs = 20;
    return b;
}

irl::GailConfig gail_config(Index total_steps) {
    irl::GailConfig c;
    c.train = small_train(total_steps);
    c.discriminator.hidden = {32, 32};
    c.stage1.bc = small_bc();
    c.policy_buffer = 2000;
    return c;
}

irl::DvdConfig dvd_config(Index total_steps) {
    irl::DvdConfig c;
    c.train = small_train(total_steps);
    c.discriminator.lstm_hidden = 16;
    c.discriminator.lstm_layers = 1;
    c.discriminator.head_hidden = {32, 32};
    c.stage1.bc = small_bc();
    c.disc_steps = 40;
    return c;
}

irl::GoalProConfig goalpro_config(Index total_steps) {
    irl::GoalProConfig c;
    c.train = small_train(total_steps);
    c.proximity.hidden = {32, 32};
    c.proximity.batch_size = 128;
    c.delta = std::exp(-1.0 / static_cast<double>(kHorizon));  // the documented choice for this horizon
    c.stage1.bc = small_bc();
    c.prox_iterations = 20;
    c.policy_buffer = 2000;
    return c;
}

irl::AirlConfig airl_config(Index total_steps) {
    irl::AirlConfig c;
    c.train = small_train(total_steps);
    c.discriminator.g_hidden = {32, 32};
    c.discriminator.h_hidden = {32, 32};
    c.stage1.bc = small_bc();
    c.policy_buffer = 2000;
    return c;
}

irl::OracleConfig oracle_config(Index total_steps) {
    irl::OracleConfig c;
    c.train = small_train(total_steps);
    c.stage1.bc = small_bc();
    return c;
}

/// The small maze paying a constant true reward of 0.25 per step: a
/// reward model that reads the environment's reward labels every step 0.25.
struct QuarterRewardMaze : Env {
    QuarterRewardMaze() : Env(small_env()) {}
    StepResult<float> step(const VectorF& a) {
        StepResult<float> r = Env::step(a);
        r.reward = 0.25f;
        return r;
    }
};

rl::SacConfig small_sac() {
    rl::SacConfig c;
    c.hidden = {32, 32};
    c.batch_size = 64;
    c.buffer_capacity = 10000;
    c.learning_starts = 200;
    c.utd_ratio = 0.25;
    return c;
}

/// Trains `m`, recording every diagnostic of every iteration, and checks
/// they are finite and the history holds evaluations with success in [0, 1].
template <class Method>
std::map<std::string, double> run_and_check(Method& m, bool ppo = true) {
    std::map<std::string, double> seen;
    Index iterations = 0;
    bool finite = true;
    std::string bad;
    m.add_callback([&](const irl::IterationInfo& it) {
        if (it.iteration > 0) ++iterations;
        for (const auto& [k, v] : it.diagnostics) {
            seen[k] = v;
            if (!std::isfinite(v)) {
                finite = false;
                bad = k;
            }
        }
        return false;
    });
    const irl::EvalPoint last = m.train();
    INFO("non-finite diagnostic: " << bad);
    CHECK(finite);
    CHECK(iterations >= 3);
    CHECK(m.env_steps() >= m.train_options().total_steps);
    REQUIRE(m.history().size() == 2);  // at step 0 and at the end
    CHECK(m.history().front().env_steps == 0);
    CHECK(m.history().back().env_steps == m.env_steps());
    for (const auto& e : m.history()) {
        CHECK(e.success_rate >= 0.0);
        CHECK(e.success_rate <= 1.0);
        CHECK(std::isfinite(e.mean_return));
    }
    CHECK(last.env_steps == m.env_steps());
    for (const char* k : {"reward/mean", "rollout/success", "time/collect", "time/policy_update"})
        CHECK(seen.count(k) == 1);
    for (const char* k : {"ppo/approx_kl", "ppo/value_loss"}) CHECK(seen.count(k) == (ppo ? 1u : 0u));
    CHECK(seen.count("sac/critic_loss") == (ppo ? 0u : 1u));
    return seen;
}

bool same(std::span<const float> a, std::span<const float> b) {
    return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin());
}

/// Trains 1600 steps uninterrupted, and 800 steps with a checkpoint then a
/// fresh method resumed from it for the rest; the final agents and
/// histories must be identical.
template <class Method, class MakeConfig>
void check_resume(MakeConfig make_config, const data::MultiTaskDataset<float>& demos, const std::string& tag) {
    const std::filesystem::path ckpt =
        std::filesystem::temp_directory_path() / ("mpirl_test_ppo_baselines_" + tag + ".ckpt");
    std::filesystem::remove(ckpt);
    const Env env = small_env();
    auto full_cfg = make_config(1600);
    full_cfg.train.eval_interval = 800;

    Method full(env, demos, kTarget, full_cfg, small_ppo(), 3);
    full.train();

    auto first_cfg = full_cfg;
    first_cfg.train.total_steps = 800;
    first_cfg.train.checkpoint_path = ckpt;
    first_cfg.train.checkpoint_interval = 800;
    {
        Method first(env, demos, kTarget, first_cfg, small_ppo(), 3);
        first.train();
        REQUIRE(first.env_steps() == 800);
    }
    REQUIRE(std::filesystem::exists(ckpt));
    Method resumed(env, demos, kTarget, full_cfg, small_ppo(), 99);  // the seed is restored from the file
    REQUIRE(resumed.resume_if_present(ckpt));
    CHECK(resumed.env_steps() == 800);
    resumed.train();
    std::filesystem::remove(ckpt);

    CHECK(resumed.env_steps() == full.env_steps());
    CHECK(resumed.iteration() == full.iteration());
    CHECK(same(resumed.agent().policy_net().parameters(), full.agent().policy_net().parameters()));
    CHECK(same(resumed.agent().value_net().parameters(), full.agent().value_net().parameters()));
    REQUIRE(resumed.history().size() == full.history().size());
    CHECK(full.history().size() == 3);
    for (std::size_t k = 0; k < full.history().size(); ++k) {
        CHECK(resumed.history()[k].env_steps == full.history()[k].env_steps);
        CHECK(resumed.history()[k].success_rate == full.history()[k].success_rate);
        CHECK(resumed.history()[k].mean_return == full.history()[k].mean_return);
    }
}

/// Target demos whose observations have one entry too many.
data::MultiTaskDataset<float> wrong_dim_demos() {
    const Index obs_dim = small_env().obs_dim() + 1, T = 10;
    data::MultiTaskDataset<float> d;
    for (Index task : {Index{0}, Index{1}}) {
        data::Trajectory<float> tr(MatrixF::Zero(obs_dim, T + 1), MatrixF::Zero(2, T), VectorF::Zero(T),
                             std::vector<bool>(T, false), std::vector<bool>(T, false), false, task, 0);
        d.add(std::move(tr));
    }
    return d;
}

/// A rollout-like batch of demo transitions.
TransitionBatch<float> demo_batch(const data::MultiTaskDataset<float>& demos, Index n, float env_reward) {
    Rng rng(5);
    TransitionBatch<float> b = demos.task(kTarget).sample_transitions(n, rng);
    b.env_reward.setConstant(env_reward);
    return b;
}

}  // namespace

TEST_CASE("GAIL: a short run on a small maze with finite diagnostics and evaluations", "[irl][gail]") {
    irl::Gail<Env> m(small_env(), make_demos(2, 3), kTarget, gail_config(1200), small_ppo(), 1);
    const auto seen = run_and_check(m);
    for (const char* k : {"disc/loss", "disc/expert_acc", "disc/other_acc", "reward/D", "time/disc_update"})
        CHECK(seen.count(k) == 1);
    CHECK(m.policy_pairs().size() == 1200);
}

TEST_CASE("DVD: a short run on a small maze with finite diagnostics and evaluations", "[irl][dvd]") {
    irl::Dvd<Env> m(small_env(), make_demos(2, 3), kTarget, dvd_config(1200), small_ppo(), 1);
    const auto seen = run_and_check(m);
    CHECK(seen.count("reward/D") == 1);
    CHECK(m.offline_stats().steps == 40);
    CHECK(std::isfinite(m.offline_stats().loss));
    // 4 tasks: 128 pairs per step = 4 x (16 positives + 16 negatives)
    CHECK(m.discriminator().options().positives_per_task == 16);
}

TEST_CASE("GoalPro: a short run on a small maze with finite diagnostics and evaluations", "[irl][goalpro]") {
    irl::GoalPro<Env> m(small_env(), make_demos(2, 3), kTarget, goalpro_config(1200), small_ppo(), 1);
    const auto seen = run_and_check(m);
    for (const char* k : {"prox/loss", "reward/P", "time/prox_update"}) CHECK(seen.count(k) == 1);
}

TEST_CASE("AIRL: a short run on a small maze with finite diagnostics and evaluations", "[irl][airl]") {
    irl::Airl<Env> m(small_env(), make_demos(2, 3), kTarget, airl_config(1200), small_ppo(), 1);
    const auto seen = run_and_check(m);
    for (const char* k : {"disc/loss", "disc/expert_acc", "disc/other_acc", "reward/D", "reward/f", "reward/log_pi",
                          "time/disc_update", "time/store"})
        CHECK(seen.count(k) == 1);
}

TEST_CASE("AIRL: resuming from a checkpoint is bit-identical to an uninterrupted run", "[irl][airl][checkpoint]") {
    check_resume<irl::Airl<Env>>(airl_config, make_demos(2, 3), "airl");
}

TEST_CASE("AIRL: its reward is f - log pi of the agent, or f alone", "[irl][airl]") {
    const auto demos = make_demos(2, 3);
    auto cfg = airl_config(800);
    irl::Airl<Env> m(small_env(), demos, kTarget, cfg, small_ppo(), 1);
    m.train();
    const TransitionBatch<float> b = demo_batch(demos, 64, 0.f);
    Rng rng(2);
    const VectorF f = m.discriminator().f(b.obs, b.act, b.next_obs);
    const VectorF lp = m.agent().log_prob(b.obs, b.act).transpose();
    CHECK((m.reward().label(b, rng) - (f - lp)).cwiseAbs().maxCoeff() < 1e-5f);
    m.reward().form = reward::AirlRewardForm::F;
    CHECK(m.reward().label(b, rng) == f);
    // the environment's reward is never read
    CHECK(m.reward().label(demo_batch(demos, 64, 7.f), rng) == f);
}

TEST_CASE("AIRL: after its updates f scores demo transitions above random-action ones", "[irl][airl]") {
    const auto demos = make_demos(2, 3);
    auto cfg = airl_config(8000);
    cfg.disc_updates = 50;
    irl::Airl<Env> m(small_env(), demos, kTarget, cfg, small_ppo(), 1);
    m.train();
    Rng rng(11);
    const TransitionBatch<float> b = demos.task(kTarget).sample_transitions(400, rng);
    MatrixF random_act(b.act.rows(), b.act.cols());
    rng.fill_uniform(random_act, -1.0, 1.0);
    const double f_demo = static_cast<double>(m.discriminator().f(b.obs, b.act, b.next_obs).mean());
    const double f_random = static_cast<double>(m.discriminator().f(b.obs, random_act, b.next_obs).mean());
    INFO("mean f at demo transitions " << f_demo << ", with random actions " << f_random);
    CHECK(f_demo > f_random + 0.5);
}

TEST_CASE("GAIL, DVD and GoalPro: short runs with SAC as the agent", "[irl][sac]") {
    const auto demos = make_demos(2, 3);
    {
        irl::Gail<Env, rl::Sac<float>> m(small_env(), demos, kTarget, gail_config(1200), small_sac(), 1);
        run_and_check(m, false);
    }
    {
        irl::Dvd<Env, rl::Sac<float>> m(small_env(), demos, kTarget, dvd_config(1200), small_sac(), 1);
        run_and_check(m, false);
    }
    {
        irl::GoalPro<Env, rl::Sac<float>> m(small_env(), demos, kTarget, goalpro_config(1200), small_sac(), 1);
        run_and_check(m, false);
    }
}

TEST_CASE("GAIL: D's negatives from the current rollout only, also across a resume", "[irl][gail][checkpoint]") {
    // a FIFO smaller than a rollout: replacing it with a rollout grows it, and a checkpoint keeps that
    auto current = [](Index steps) {
        irl::GailConfig c = gail_config(steps);
        c.current_rollout_negatives = true;
        c.policy_buffer = 100;
        return c;
    };
    irl::Gail<Env> m(small_env(), make_demos(2, 3), kTarget, current(1200), small_ppo(), 1);
    run_and_check(m);
    CHECK(m.policy_pairs().size() == 400);
    check_resume<irl::Gail<Env>>(current, make_demos(2, 3), "gail_current_rollout");
}

TEST_CASE("GAIL: resuming from a checkpoint is bit-identical to an uninterrupted run", "[irl][gail][checkpoint]") {
    check_resume<irl::Gail<Env>>(gail_config, make_demos(2, 3), "gail");
}

TEST_CASE("GoalPro: resuming from a checkpoint is bit-identical to an uninterrupted run",
          "[irl][goalpro][checkpoint]") {
    check_resume<irl::GoalPro<Env>>(goalpro_config, make_demos(2, 3), "goalpro");
}

TEST_CASE("DVD: resuming from a checkpoint is bit-identical to an uninterrupted run", "[irl][dvd][checkpoint]") {
    check_resume<irl::Dvd<Env>>(dvd_config, make_demos(2, 3), "dvd");
}

TEST_CASE("DVD: without multi-task demos it throws InvalidArgument", "[irl][dvd]") {
    const auto demos = make_demos(2, 0);
    REQUIRE(demos.num_tasks() == 1);
    CHECK_THROWS_AS(irl::Dvd<Env>(small_env(), demos, kTarget, dvd_config(1200), small_ppo(), 1), InvalidArgument);
    CHECK_THROWS_WITH(irl::Dvd<Env>(small_env(), demos, kTarget, dvd_config(1200), small_ppo(), 1),
                      Catch::Contains("D_multi"));
}

TEST_CASE("GAIL: offline discriminator pretraining without multi-task demos throws InvalidArgument", "[irl][gail]") {
    auto cfg = gail_config(1200);
    cfg.disc_pretrain_steps = 10;
    CHECK_THROWS_AS(irl::Gail<Env>(small_env(), make_demos(2, 0), kTarget, cfg, small_ppo(), 1), InvalidArgument);
}

TEST_CASE("IRL configurations: a bad field is an InvalidArgument naming the config, the field and its value", "[irl]") {
    auto gail = gail_config(1200);
    gail.disc_batch = 0;
    CHECK_THROWS_WITH(irl::Gail<Env>::check_config(gail), "GailConfig: disc_batch must be >= 1 (got 0)");
    gail = gail_config(1200);
    gail.multitask_negative_fraction = 1.5;
    CHECK_THROWS_WITH(irl::Gail<Env>::check_config(gail),
                      "GailConfig: multitask_negative_fraction must lie in [0, 1] (got 1.5)");
    gail = gail_config(1200);
    gail.train.num_envs = -2;  // the trainer's options, named under the method's config
    CHECK_THROWS_WITH(irl::Gail<Env>::check_config(gail), "GailConfig: num_envs must be >= 1 (got -2)");
    gail = gail_config(1200);
    gail.train.checkpoint_interval = 100;
    CHECK_THROWS_WITH(irl::Gail<Env>::check_config(gail), Catch::Contains("checkpoint_path is empty"));

    irl::GoalProConfig goalpro;
    goalpro.prox_iterations = -1;
    CHECK_THROWS_WITH(irl::GoalPro<Env>::check_config(goalpro), "GoalProConfig: prox_iterations must be >= 0 (got -1)");
    irl::MpirlConfig mpirl;
    mpirl.c_thresh = 1.0;
    CHECK_THROWS_WITH(irl::Mpirl<Env>::check_config(mpirl), "MpirlConfig: c_thresh must lie in (0, 1) (got 1)");
    mpirl = irl::MpirlConfig{};
    mpirl.prox_epoch_iterations = 0;
    CHECK_THROWS_WITH(irl::Mpirl<Env>::check_config(mpirl), "MpirlConfig: prox_epoch_iterations must be >= 1 (got 0)");
    irl::DvdConfig dvd;
    dvd.disc_steps = -3;
    CHECK_THROWS_AS(irl::Dvd<Env>::check_config(dvd), InvalidArgument);
    CHECK_NOTHROW(irl::Dvd<Env>::check_config(irl::DvdConfig{}));
    CHECK_NOTHROW(irl::Mpirl<Env>::check_config(irl::MpirlConfig{}));
}

TEST_CASE("PPO baselines: demos of other dimensions than the environment throw ShapeError", "[irl]") {
    const auto bad = wrong_dim_demos();
    CHECK_THROWS_AS(irl::Gail<Env>(small_env(), bad, kTarget, gail_config(1200), small_ppo(), 1), ShapeError);
    CHECK_THROWS_AS(irl::Dvd<Env>(small_env(), bad, kTarget, dvd_config(1200), small_ppo(), 1), ShapeError);
    CHECK_THROWS_AS(irl::GoalPro<Env>(small_env(), bad, kTarget, goalpro_config(1200), small_ppo(), 1), ShapeError);
    CHECK_THROWS_AS(irl::Airl<Env>(small_env(), bad, kTarget, airl_config(1200), small_ppo(), 1), ShapeError);
}

TEST_CASE("PPO baselines: invalid configurations and a missing target task throw", "[irl]") {
    const auto demos = make_demos(1, 1);
    auto g = gail_config(1200);
    g.multitask_negative_fraction = 1.5;
    CHECK_THROWS_AS(irl::Gail<Env>(small_env(), demos, kTarget, g, small_ppo(), 1), InvalidArgument);
    auto d = dvd_config(1200);
    d.disc_steps = -1;
    CHECK_THROWS_AS(irl::Dvd<Env>(small_env(), demos, kTarget, d, small_ppo(), 1), InvalidArgument);
    auto p = goalpro_config(1200);
    p.delta = 0.0;
    CHECK_THROWS_AS(irl::GoalPro<Env>(small_env(), demos, kTarget, p, small_ppo(), 1), InvalidArgument);
    auto a = airl_config(1200);
    a.discriminator.gamma = -0.1;
    CHECK_THROWS_AS(irl::Airl<Env>(small_env(), demos, kTarget, a, small_ppo(), 1), InvalidArgument);
    a = airl_config(1200);
    a.stage1.value_warmup_epochs = -1;
    CHECK_THROWS_WITH(irl::Airl<Env>(small_env(), demos, kTarget, a, small_ppo(), 1),
                      Catch::Contains("value_warmup_epochs"));
    const auto only_target = make_demos(1, 0);
    CHECK_THROWS_AS(irl::GoalPro<Env>(small_env(), only_target, 2, goalpro_config(1200), small_ppo(), 1),
                    InvalidArgument);
}

TEST_CASE("GAIL: after its updates D scores demo pairs above policy and random-action pairs", "[irl][gail]") {
    // 20 iterations of 50 D steps: enough for D to learn the demo's actions,
    // not only its states (after a few steps random actions at demo states
    // still score nearly as high as the demo's own).
    const auto demos = make_demos(2, 3);
    auto cfg = gail_config(8000);
    cfg.disc_updates = 50;
    irl::Gail<Env> m(small_env(), demos, kTarget, cfg, small_ppo(), 1);
    m.train();
    auto [obs, act] = data::stack_pairs_of(demos, {kTarget});
    MatrixF random_act(act.rows(), act.cols());
    Rng rng(11);
    rng.fill_uniform(random_act, -1.0, 1.0);
    auto& disc = m.discriminator();
    const double d_demo = static_cast<double>(disc.probability(obs, act).mean());
    const double d_random = static_cast<double>(disc.probability(obs, random_act).mean());
    const double d_policy =
        static_cast<double>(disc.probability(m.policy_pairs().observations(), m.policy_pairs().actions()).mean());
    INFO("mean D at demo pairs " << d_demo << ", at the demo states with random actions " << d_random
                                 << ", at recent policy pairs " << d_policy);
    CHECK(d_demo > d_random + 0.3);
    CHECK(d_demo > d_policy + 0.3);
}

TEST_CASE("GoalPro: after pretraining P is higher at late demo states than at early ones", "[irl][goalpro]") {
    irl::GoalPro<Env> m(small_env(), make_demos(2, 3), kTarget, goalpro_config(0), small_ppo(), 1);
    m.train();  // stage 1 only: the budget is spent
    REQUIRE(m.env_steps() == 0);
    for (const auto& d : m.demos().task(kTarget).demos()) {
        const Index T = d.length(), q = (T + 1) / 4;
        const VectorF p = m.proximity().predict(d.observations().leftCols(T + 1));
        const double early = static_cast<double>(p.head(q).mean()), late = static_cast<double>(p.tail(q).mean());
        INFO("mean P over the first quarter " << early << ", over the last quarter " << late);
        CHECK(late > early + 0.1);
    }
}

TEST_CASE("PPO baselines: the reward models ignore the environment's reward", "[irl]") {
    const auto demos = make_demos(2, 3);
    Rng rng(3);
    irl::Gail<Env> gail(small_env(), demos, kTarget, gail_config(0), small_ppo(), 1);
    gail.train();
    CHECK(gail.reward().label(demo_batch(demos, 64, 0.f), rng) == gail.reward().label(demo_batch(demos, 64, 7.f), rng));
    irl::GoalPro<Env> goalpro(small_env(), demos, kTarget, goalpro_config(0), small_ppo(), 1);
    goalpro.train();
    CHECK(goalpro.reward().label(demo_batch(demos, 64, 0.f), rng) ==
          goalpro.reward().label(demo_batch(demos, 64, 7.f), rng));
    irl::Dvd<Env> dvd(small_env(), demos, kTarget, dvd_config(0), small_ppo(), 1);
    dvd.train();
    Rng r1(4), r2(4);  // DVD draws the conditioning demo from the Rng
    CHECK(dvd.reward().label(demo_batch(demos, 64, 0.f), r1) == dvd.reward().label(demo_batch(demos, 64, 7.f), r2));
}

TEST_CASE("Stage 1: the normaliser is fitted on every demo state, on the target demos, on both half each, "
          "or to cover them",
          "[irl][oracle]") {
    using N = irl::Stage1Options::Normalizer;
    auto stats_after_stage1 = [](N which, const data::MultiTaskDataset<float>& demos) {
        auto cfg = oracle_config(400);  // the normaliser stays frozen through the RL steps
        cfg.stage1.normalizer = which;
        irl::Oracle<Env> m(small_env(), demos, kTarget, cfg, small_ppo(), 1);
        m.train();
        REQUIRE(m.agent().normalizer().frozen());
        return m.agent().normalizer().stats();
    };
    const auto demos = make_demos(2, 3);
    std::vector<Index> pool;
    for (Index id : demos.task_ids())
        if (id != kTarget) pool.push_back(id);
    const Eigen::MatrixXd t = data::stack_pairs_of(demos, {kTarget}).first.cast<double>();
    const Eigen::MatrixXd p = data::stack_pairs_of(demos, pool).first.cast<double>();
    const Eigen::MatrixXd all = data::stack_pairs_of(demos, demos.task_ids()).first.cast<double>();
    const Eigen::VectorXd mu_target = t.rowwise().mean();
    const Eigen::VectorXd mu_pool = p.rowwise().mean();
    const Eigen::VectorXd mu_all = all.rowwise().mean();
    REQUIRE((mu_target - mu_all).cwiseAbs().maxCoeff() > 1e-2);  // the fits differ, so the checks can fail
    REQUIRE(p.cols() != t.cols());                                // and half each is not the counts' weighting
    CHECK((stats_after_stage1(N::AllDemos, demos).mean() - mu_all).cwiseAbs().maxCoeff() < 1e-5);
    CHECK((stats_after_stage1(N::TargetDemos, demos).mean() - mu_target).cwiseAbs().maxCoeff() < 1e-5);
    // Balanced, by hand: the half-and-half mixture's mean and (population) variance.
    const Eigen::VectorXd var_t = (t.colwise() - mu_target).array().square().rowwise().mean();
    const Eigen::VectorXd var_p = (p.colwise() - mu_pool).array().square().rowwise().mean();
    const Eigen::VectorXd mu_half = 0.5 * (mu_target + mu_pool);
    const Eigen::VectorXd var_half = 0.5 * (var_t + var_p) + 0.25 * (mu_target - mu_pool).array().square().matrix();
    REQUIRE((mu_half - mu_all).cwiseAbs().maxCoeff() > 1e-3);
    const auto half = stats_after_stage1(N::Balanced, demos);
    CHECK((half.mean() - mu_half).cwiseAbs().maxCoeff() < 1e-5);
    // (The statistics' prior, a pseudo-count 1e-4 of variance 1, moves a constant feature's variance by ~1e-5.)
    const Eigen::VectorXd var_all = (all.colwise() - mu_all).array().square().rowwise().mean();
    REQUIRE((var_half - var_all).cwiseAbs().maxCoeff() > 1e-2);
    CHECK((half.var() - var_half).cwiseAbs().maxCoeff() < 1e-4);
    // Covering, by hand: every demo state's centre, each variance raised to the target demos' mean square
    // about it where that is larger.
    const Eigen::VectorXd var_cover =
        var_all.cwiseMax((t.colwise() - mu_all).array().square().rowwise().mean().matrix());
    REQUIRE((var_cover - var_all).cwiseAbs().maxCoeff() > 1e-2);
    const auto cover = stats_after_stage1(N::Covering, demos);
    CHECK((cover.mean() - mu_all).cwiseAbs().maxCoeff() < 1e-5);
    CHECK((cover.var() - var_cover).cwiseAbs().maxCoeff() < 1e-4);
    // Without a pool it is the target demos' fit.
    const auto alone = make_demos(2, 0);
    const Eigen::VectorXd mu_alone = data::stack_pairs_of(alone, {kTarget}).first.cast<double>().rowwise().mean();
    CHECK((stats_after_stage1(N::Balanced, alone).mean() - mu_alone).cwiseAbs().maxCoeff() < 1e-5);
    CHECK((stats_after_stage1(N::Covering, alone).mean() - mu_alone).cwiseAbs().maxCoeff() < 1e-5);
}

TEST_CASE("Oracle: RL on the environment's own reward from the IRL methods' stage 1", "[irl][oracle]") {
    irl::Oracle<Env> m(small_env(), make_demos(2, 3), kTarget, oracle_config(1200), small_ppo(), 1);
    const auto seen = run_and_check(m);
    CHECK(m.agent().normalizer().frozen());

    // Its reward is the environment's, whatever that is.
    irl::Oracle<QuarterRewardMaze> q(QuarterRewardMaze{}, make_demos(2, 0), kTarget, oracle_config(800), small_ppo(), 1);
    std::vector<double> means;
    q.add_callback([&](const irl::IterationInfo& it) {
        if (it.diagnostics.count("reward/mean")) means.push_back(it.diagnostics.at("reward/mean"));
        return false;
    });
    q.train();
    REQUIRE(means.size() == 2);
    for (double v : means) CHECK(v == Approx(0.25).margin(1e-7));
}

TEST_CASE("Oracle: resuming from a checkpoint is bit-identical to an uninterrupted run", "[irl][oracle][checkpoint]") {
    check_resume<irl::Oracle<Env>>(oracle_config, make_demos(2, 3), "oracle");
}

TEST_CASE("PPO-based methods: one BC start per seed, and fine-tuning with the demonstration terms resumes "
          "bit-identically", "[irl][oracle][checkpoint]") {
    rl::PpoConfig p = rl::fine_tuning_ppo_config();
    p.hidden = {32, 32};
    p.bc_coef = 0.5;
    p.bc_coef_decay = 0.9;
    p.ref_kl_coef = 0.1;
    const auto demos = make_demos(2, 3);
    // At the same seed the Oracle and GAIL clone the same actor (stage 1 has its own Rng stream).
    {
        auto oc = oracle_config(0);
        auto gc = gail_config(0);
        oc.train.total_steps = 0;
        gc.train.total_steps = 0;
        irl::Oracle<Env> o0(small_env(), demos, kTarget, oc, p, 5);
        irl::Gail<Env> g0(small_env(), demos, kTarget, gc, p, 5);
        o0.train();
        g0.train();
        CHECK(same(o0.agent().policy_net().parameters(), g0.agent().policy_net().parameters()));
        CHECK(o0.agent().num_demonstrations() == demos.task(kTarget).num_transitions());
        irl::Oracle<Env> o7(small_env(), demos, kTarget, oc, p, 7);
        o7.train();
        CHECK_FALSE(same(o0.agent().policy_net().parameters(), o7.agent().policy_net().parameters()));
    }
    const std::filesystem::path ckpt = std::filesystem::temp_directory_path() / "mpirl_test_ppo_baselines_finetune.ckpt";
    std::filesystem::remove(ckpt);
    auto full_cfg = oracle_config(1600);
    full_cfg.train.eval_interval = 800;
    irl::Oracle<Env> full(small_env(), demos, kTarget, full_cfg, p, 3);
    full.train();
    CHECK(full.agent().has_reference_policy());
    auto first_cfg = full_cfg;
    first_cfg.train.total_steps = 800;
    first_cfg.train.checkpoint_path = ckpt;
    first_cfg.train.checkpoint_interval = 800;
    {
        irl::Oracle<Env> first(small_env(), demos, kTarget, first_cfg, p, 3);
        first.train();
    }
    irl::Oracle<Env> resumed(small_env(), demos, kTarget, full_cfg, p, 99);
    REQUIRE(resumed.resume_if_present(ckpt));
    resumed.train();
    std::filesystem::remove(ckpt);
    CHECK(same(resumed.agent().policy_net().parameters(), full.agent().policy_net().parameters()));
    CHECK(resumed.agent().bc_weight() == full.agent().bc_weight());
    const eval::FinalEvaluation a = full.evaluate_final(), b = resumed.evaluate_final();
    CHECK(a.episodes == 100);
    CHECK(a.deterministic.returns == b.deterministic.returns);
    CHECK(a.stochastic.returns == b.stochastic.returns);
}

TEST_CASE("Registry: every method by name, the type handed to a visitor, unknown names throw", "[irl][registry]") {
    const auto names = irl::Methods<Env>::names();
    CHECK(names == std::vector<std::string_view>{"mpirl", "bc", "gail", "airl", "dvd", "sqil", "goalpro", "oracle"});
    const auto demos = make_demos(2, 3);
    // The visitor is instantiated for every method; called for the one named,
    // it builds it in place and trains it (methods are not movable).
    const Index steps = irl::visit_method<Env>("gail", [&]<class M>() -> Index {
        if constexpr (std::is_same_v<M, irl::Gail<Env>>) {
            M m(small_env(), demos, kTarget, gail_config(400), small_ppo(), 1);
            m.train();
            return m.env_steps();
        } else {
            return -1;
        }
    });
    CHECK(steps == 400);
    for (std::string_view n : names) {
        std::string_view seen;
        irl::visit_method<Env>(n, [&]<class M>() { seen = M::name; });
        CHECK(seen == n);
    }
    CHECK(irl::has_method("airl", irl::Methods<Env>{}));
    CHECK_FALSE(irl::has_method("mpirl-disc-only", irl::Methods<Env>{}));
    CHECK_THROWS_AS(irl::visit_method<Env>("nope", []<class M>() {}), InvalidArgument);
    CHECK_THROWS_WITH(irl::visit_method<Env>("nope", []<class M>() {}), Catch::Contains("known: mpirl, bc, gail"));
    // A user's own list.
    using Mine = irl::MethodList<irl::Oracle<Env>, irl::GoalPro<Env>>;
    CHECK(Mine::names() == std::vector<std::string_view>{"oracle", "goalpro"});
    CHECK_THROWS_AS(irl::visit_method("gail", []<class M>() {}, Mine{}), InvalidArgument);
}

TEST_CASE("Agent contracts: PPO is on-policy, SAC off-policy, and every method's default agent starts from the same "
          "networks at a seed", "[irl][registry]") {
    STATIC_REQUIRE(rl::OnPolicyAgent<rl::Ppo<float>, Env>);
    STATIC_REQUIRE_FALSE(rl::OffPolicyAgent<rl::Ppo<float>, Env>);
    STATIC_REQUIRE(rl::OffPolicyAgent<rl::Sac<float>, Env>);
    STATIC_REQUIRE_FALSE(rl::OnPolicyAgent<rl::Sac<float>, Env>);
    STATIC_REQUIRE(rl::LogProbAgent<rl::Ppo<float>>);
    STATIC_REQUIRE(rl::LogProbAgent<rl::Sac<float>>);
    const auto demos = make_demos(2, 3);
    const rl::PpoConfig p = small_ppo();
    irl::Oracle<Env> oracle(small_env(), demos, kTarget, oracle_config(0), p, 4);
    irl::Gail<Env> gail(small_env(), demos, kTarget, gail_config(0), p, 4);
    irl::Airl<Env> airl(small_env(), demos, kTarget, airl_config(0), p, 4);
    CHECK(same(oracle.agent().policy_net().parameters(), gail.agent().policy_net().parameters()));
    CHECK(same(oracle.agent().policy_net().parameters(), airl.agent().policy_net().parameters()));
    irl::Sqil<Env> sqil(small_env(), demos, kTarget, irl::SqilConfig{}, small_sac(), 4);
    irl::Gail<Env, rl::Sac<float>> gail_sac(small_env(), demos, kTarget, gail_config(0), small_sac(), 4);
    CHECK(same(sqil.agent().actor().parameters(), gail_sac.agent().actor().parameters()));
}

TEST_CASE("AIRL with SAC as the agent: a short run with finite diagnostics", "[irl][airl][sac]") {
    irl::Airl<Env, rl::Sac<float>> m(small_env(), make_demos(2, 3), kTarget, airl_config(1200), small_sac(), 1);
    run_and_check(m, false);
}
