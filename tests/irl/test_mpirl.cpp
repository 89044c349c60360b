// MPIRL (irl/mpirl.hpp) end to end on small mazes: a few iterations with
// finite diagnostics, checkpoint / resume bit-identical to an uninterrupted
// run, the two reward ablations, P pretraining ordering corridor states by
// their distance to the target goal, and the errors of bad demos and configs.
// Networks are shrunk through the config structs so every case is fast.
#include <catch2/catch.hpp>

#include <mpirl/data/collect.hpp>
#include <mpirl/envs/maze2d.hpp>
#include <mpirl/envs/maze2d_expert.hpp>
#include <mpirl/irl/mpirl.hpp>
#include <mpirl/rl/sac.hpp>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

using namespace mpirl;

namespace {

using Env = envs::Maze2DF;
using Method = irl::Mpirl<Env>;

Env small_maze(Index horizon = 100) {
    envs::Maze2DOptions o = envs::Maze2DOptions::preset("umaze");
    o.horizon = horizon;
    return Env(o);
}

/// `per_task[t]` expert demos of task t (none when 0), as make_demos in
/// examples/maze2d_mpirl.cpp.
data::MultiTaskDataset<float> expert_demos(Env env, const std::vector<Index>& per_task, std::uint64_t seed) {
    envs::Maze2DExpert expert;
    auto act = [&expert](const Env& e, const VectorF&, Rng& r) { return expert.act(e, r); };
    data::MultiTaskDataset<float> demos;
    for (Index t = 0; t < static_cast<Index>(per_task.size()); ++t) {
        const Index n = per_task[static_cast<std::size_t>(t)];
        if (n == 0) continue;
        env.set_task(t);
        Rng rng(seed * 7919 + 101 + static_cast<std::uint64_t>(t));
        for (auto& d : data::collect(env, act, n, rng).demos) demos.add(std::move(d));
    }
    return demos;
}

/// 2 target demos of task 0 and 4 demos of each other task of the U maze.
data::MultiTaskDataset<float> small_demos(const Env& env) { return expert_demos(env, {2, 4, 4, 4}, 3); }

irl::MpirlConfig small_config() {
    irl::MpirlConfig c;
    c.train.total_steps = 800;
    c.train.rollout_steps = 400;
    c.train.num_envs = 2;
    c.train.eval_interval = 0;
    c.train.eval_episodes = 3;
    c.discriminator.lstm_hidden = 16;
    c.discriminator.head_hidden = {32};
    c.discriminator.positives_per_task = 32;
    c.proximity.hidden = {32};
    c.proximity.batch_size = 128;
    c.proximity_data.gamma = 1.0 / 100.0;  // the horizon
    c.proximity_data.relabel_batch = 16;
    c.stage1.bc.epochs = 10;
    c.prox_pretrain_epochs = 3;
    c.prox_epoch_iterations = 20;
    c.disc_pretrain_steps = 20;
    c.stage1.value_warmup_epochs = 2;
    c.disc_updates = 2;
    c.prox_iterations = 10;
    c.policy_buffer = 2000;
    return c;
}

rl::PpoConfig small_ppo() {
    rl::PpoConfig p;
    p.hidden = {32, 32};
    p.epochs = 3;
    p.minibatch_size = 128;
    return p;
}

/// Fixed probe states of the U maze (random positions in the free cells,
/// random velocities, the real ball coordinates) and actions.
struct Probe {
    MatrixF obs, act;
};
Probe make_probe(const Env& env, Index n) {
    Env e = env;
    Rng rng(12345);
    Probe p{MatrixF(env.obs_dim(), n), MatrixF(env.act_dim(), n)};
    for (Index j = 0; j < n; ++j) p.obs.col(j) = e.reset(rng);
    rng.fill_uniform(p.act, -1, 1);
    return p;
}

/// Everything the comparisons of a resumed run look at.
struct Snapshot {
    std::vector<float> policy, value, log_std, actions;
    VectorF disc, prox;
    std::vector<irl::EvalPoint> history;
    Index env_steps = 0, iteration = 0, policy_states = 0;
};
Snapshot snapshot(Method& m, const Probe& p) {
    Snapshot s;
    const auto pp = m.agent().policy_net().parameters();
    const auto vp = m.agent().value_net().parameters();
    s.policy.assign(pp.begin(), pp.end());
    s.value.assign(vp.begin(), vp.end());
    const VectorF ls = m.agent().head().log_std();
    s.log_std.assign(ls.data(), ls.data() + ls.size());
    const MatrixF mean = m.agent().act_deterministic(p.obs);  // through the observation normaliser
    s.actions.assign(mean.data(), mean.data() + mean.size());
    auto& disc = m.discriminator();
    const MatrixF& seq = disc.sequence(m.demos(), m.target_task(), 0);
    s.disc = disc.probability(seq, p.obs, p.act);
    s.prox = m.proximity().predict(p.obs);
    s.history = m.history();
    s.env_steps = m.env_steps();
    s.iteration = m.iteration();
    s.policy_states = m.proximity_data().num_policy_states();
    return s;
}

void require_same(const Snapshot& a, const Snapshot& b) {
    REQUIRE(a.env_steps == b.env_steps);
    REQUIRE(a.iteration == b.iteration);
    REQUIRE(a.policy_states == b.policy_states);
    REQUIRE(a.policy == b.policy);
    REQUIRE(a.value == b.value);
    REQUIRE(a.log_std == b.log_std);
    REQUIRE(a.actions == b.actions);
    REQUIRE(a.disc == b.disc);
    REQUIRE(a.prox == b.prox);
    REQUIRE(a.history.size() == b.history.size());
    for (std::size_t k = 0; k < a.history.size(); ++k) {
        INFO("evaluation " << k);
        REQUIRE(a.history[k].env_steps == b.history[k].env_steps);
        REQUIRE(a.history[k].success_rate == b.history[k].success_rate);
        REQUIRE(a.history[k].mean_return == b.history[k].mean_return);
    }
}

std::filesystem::path temp_dir(const std::string& name) {
    const auto d = std::filesystem::temp_directory_path() / name;
    std::filesystem::remove_all(d);
    std::filesystem::create_directories(d);
    return d;
}

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

}  // namespace

TEST_CASE("MPIRL runs a few iterations on the U maze with finite diagnostics", "[irl][mpirl]") {
    const Env env = small_maze();
    irl::MpirlConfig cfg = small_config();
    cfg.train.total_steps = 1000;  // rounded up to whole rollouts: 3 x 400
    Method m(env, small_demos(env), 0, cfg, small_ppo(), 7);
    std::vector<irl::IterationInfo> infos;
    m.add_callback([&](const irl::IterationInfo& it) {
        infos.push_back(it);
        return false;
    });
    const irl::EvalPoint last = m.train();

    REQUIRE(m.pretrained());
    REQUIRE(m.env_steps() == 1200);
    REQUIRE(m.agent().total_steps() == 1200);
    REQUIRE(m.iteration() == 3);
    // The step-0 evaluation, then one call per iteration.
    REQUIRE(infos.size() == 4);
    REQUIRE(infos[0].evaluation);
    REQUIRE(infos[0].evaluation->env_steps == 0);
    for (Index k = 1; k <= 3; ++k) {
        const auto& it = infos[static_cast<std::size_t>(k)];
        INFO("iteration " << k);
        REQUIRE(it.method == "mpirl");
        REQUIRE(it.iteration == k);
        REQUIRE(it.env_steps == 400 * k);
        REQUIRE(it.evaluation.has_value() == (k == 3));  // eval_interval 0: at the end only
        for (const char* key : {"reward/D", "reward/P", "reward/mean", "disc/loss", "disc/expert_acc", "disc/other_acc",
                                "prox/loss", "prox/new_expert_states", "ppo/policy_loss", "ppo/value_loss",
                                "ppo/approx_kl", "rollout/success", "time/collect", "time/store", "time/label",
                                "time/policy_update", "time/disc_update", "time/prox_update", "time/relabel"}) {
            INFO(key);
            REQUIRE(it.diagnostics.count(key) == 1);
        }
        for (const auto& [key, v] : it.diagnostics) {
            INFO(key << " = " << v);
            REQUIRE(std::isfinite(v));
            if (key.rfind("time/", 0) == 0) REQUIRE(v >= 0.0);
        }
        const auto& d = it.diagnostics;
        REQUIRE(d.at("reward/D") > 0.0);
        REQUIRE(d.at("reward/D") < 1.0);
        REQUIRE(d.at("reward/P") >= -1.0);
        REQUIRE(d.at("reward/P") <= 0.0);
        REQUIRE(d.at("disc/expert_acc") >= 0.0);
        REQUIRE(d.at("disc/expert_acc") <= 1.0);
        REQUIRE(d.at("rollout/success") >= 0.0);
        REQUIRE(d.at("rollout/success") <= 1.0);
        // the probes of D and P
        for (const char* key : {"disc/D_target_demos", "disc/D_pool_demos"}) {
            REQUIRE(d.at(key) > 0.0);
            REQUIRE(d.at(key) < 1.0);
        }
        REQUIRE(d.at("disc/D_target_demos") > d.at("disc/D_pool_demos"));  // D was pretrained to tell them apart
        REQUIRE(d.at("prox/P_target_demos") >= -1.0);
        REQUIRE(d.at("prox/P_target_demos") <= 0.0);
        REQUIRE(d.at("prox/flagged_states") >= 0.0);
        REQUIRE(std::abs(d.at("prox/label_minus_P_policy")) <= 1.0);
    }

    REQUIRE(m.history().size() == 2);
    REQUIRE(m.history().front().env_steps == 0);
    REQUIRE(m.history().back().env_steps == 1200);
    REQUIRE(last.env_steps == 1200);
    for (const auto& e : m.history()) {
        REQUIRE(e.success_rate >= 0.0);
        REQUIRE(e.success_rate <= 1.0);
        REQUIRE(std::isfinite(e.mean_return));
    }
    // Every finished policy episode went into D_prox: 2 envs x 2 episodes of
    // 100 steps per 400-step rollout.
    REQUIRE(m.proximity_data().num_policy_states() == 1200);
    // The learned reward stays in its ranges on fresh states.
    const Probe p = make_probe(env, 64);
    const VectorF prox = m.proximity().predict(p.obs);
    REQUIRE(prox.allFinite());
    REQUIRE(prox.maxCoeff() <= 0.0f);
    REQUIRE(prox.minCoeff() >= -1.0f);
    Rng r(1);
    const VectorF dv = m.discriminator_reward().probability(p.obs, p.act, r);
    REQUIRE(dv.allFinite());
    REQUIRE(dv.minCoeff() > 0.0f);
    REQUIRE(dv.maxCoeff() < 1.0f);

    // train() again with the budget spent runs nothing and evaluates no more.
    m.train();
    REQUIRE(m.iteration() == 3);
    REQUIRE(m.history().size() == 2);
}

TEST_CASE("MPIRL with SAC as the agent: D and P learn and SAC trains on R = D + lambda P", "[irl][mpirl][sac]") {
    const Env env = small_maze();
    irl::MpirlConfig cfg = small_config();
    cfg.train.total_steps = 1200;
    rl::SacConfig sac;
    sac.hidden = {32, 32};
    sac.batch_size = 64;
    sac.learning_starts = 200;
    irl::Mpirl<Env, rl::Sac<float>> m(env, small_demos(env), 0, cfg, sac, 7);
    std::map<std::string, double> seen;
    m.add_callback([&](const irl::IterationInfo& it) {
        for (const auto& [k, v] : it.diagnostics) seen[k] = v;
        return false;
    });
    m.train();
    REQUIRE(m.env_steps() == 1200);
    for (const char* key : {"reward/D", "reward/P", "disc/loss", "prox/loss", "sac/critic_loss", "sac/alpha"}) {
        INFO(key);
        REQUIRE(seen.count(key) == 1);
        REQUIRE(std::isfinite(seen.at(key)));
    }
    CHECK(m.agent().gradient_steps() > 0);
    CHECK(m.proximity_data().num_policy_states() == 1200);
}

TEST_CASE("MPIRL: a run resumed from a mid-run checkpoint equals an uninterrupted run", "[irl][mpirl][checkpoint]") {
    const Env env = small_maze();
    const data::MultiTaskDataset<float> demos = small_demos(env);
    const Probe probe = make_probe(env, 32);
    const auto dir = temp_dir("mpirl_test_irl_mpirl_resume");
    irl::MpirlConfig cfg = small_config();
    cfg.train.total_steps = 1600;
    cfg.train.eval_interval = 800;

    // Uninterrupted.
    Method a(env, demos, 0, cfg, small_ppo(), 11);
    a.train();
    const Snapshot sa = snapshot(a, probe);
    REQUIRE(sa.env_steps == 1600);
    REQUIRE(sa.history.size() == 3);  // 0, 800, 1600

    // Stopped by a callback at the midpoint, which writes the checkpoint.
    irl::MpirlConfig cfg_b = cfg;
    cfg_b.train.checkpoint_path = dir / "checkpoint.bin";
    cfg_b.train.checkpoint_interval = 800;
    {
        Method b(env, demos, 0, cfg_b, small_ppo(), 11);
        b.add_callback([](const irl::IterationInfo& it) { return it.env_steps >= 800; });
        b.train();
        REQUIRE(b.env_steps() == 800);
    }
    REQUIRE(std::filesystem::exists(cfg_b.train.checkpoint_path));

    // A fresh object with the same config and demos (a different seed: every
    // weight and Rng must come from the file), loaded and finished.
    Method c(env, demos, 0, cfg_b, small_ppo(), 999);
    c.load(cfg_b.train.checkpoint_path);
    REQUIRE(c.pretrained());
    REQUIRE(c.env_steps() == 800);
    REQUIRE(c.iteration() == 2);
    REQUIRE(c.history().size() == 2);
    c.train();
    require_same(sa, snapshot(c, probe));

    SECTION("loading a checkpoint of another method throws FormatError naming the file") {
        ArchiveWriter w;
        w.write_string("method", "gail");
        w.write_i64("iteration", 1);
        const auto other = dir / "other_method.bin";
        w.save(other, irl::kMethodStateMagic, irl::kMethodStateVersion);
        try {
            c.load(other);
            FAIL("no exception");
        } catch (const FormatError& e) {
            INFO(e.what());
            REQUIRE(contains(e.what(), other.string()));
            REQUIRE(contains(e.what(), "gail"));
        }
        // Refused before anything was read into the object.
        require_same(sa, snapshot(c, probe));
    }

    SECTION("loading a truncated checkpoint throws FormatError naming the file") {
        const auto full = std::filesystem::file_size(cfg_b.train.checkpoint_path);
        const auto cut = dir / "truncated.bin";
        std::filesystem::copy_file(cfg_b.train.checkpoint_path, cut, std::filesystem::copy_options::overwrite_existing);
        std::filesystem::resize_file(cut, full / 2);
        try {
            c.load(cut);
            FAIL("no exception");
        } catch (const FormatError& e) {
            INFO(e.what());
            REQUIRE(contains(e.what(), cut.string()));
        }
        require_same(sa, snapshot(c, probe));
        // resume_if_present: a missing file is no error, a broken one is.
        REQUIRE_FALSE(c.resume_if_present(dir / "missing.bin"));
        REQUIRE_THROWS_AS(c.resume_if_present(cut), FormatError);
    }

    SECTION("a checkpoint of differently sized networks throws FormatError") {
        irl::MpirlConfig wide = cfg_b;
        wide.proximity.hidden = {48};
        Method d(env, demos, 0, wide, small_ppo(), 11);
        REQUIRE_THROWS_AS(d.load(cfg_b.train.checkpoint_path), FormatError);
    }
    std::filesystem::remove_all(dir);
}

TEST_CASE("MPIRL ablations: discriminator only has P = 0, proximity only has R = lambda P", "[irl][mpirl][ablation]") {
    const Env env = small_maze();
    const data::MultiTaskDataset<float> demos = small_demos(env);
    const Probe p = make_probe(env, 48);
    TransitionBatch<float> batch;
    batch.obs = p.obs;
    batch.act = p.act;
    batch.next_obs = p.obs;
    batch.env_reward = VectorF::Zero(p.obs.cols());

    auto one_iteration = [&](Method& m) {
        std::map<std::string, double> diag;
        m.add_callback([&diag](const irl::IterationInfo& it) {
            if (it.iteration == 1) diag = it.diagnostics;
            return false;
        });
        m.train();
        REQUIRE(m.iteration() == 1);
        return diag;
    };

    SECTION("discriminator only") {
        irl::MpirlConfig cfg = small_config();
        cfg.train.total_steps = 400;
        cfg.reward.use_proximity = false;
        Method m(env, demos, 0, cfg, small_ppo(), 5);
        const auto diag = one_iteration(m);
        REQUIRE(diag.at("reward/P") == 0.0);
        REQUIRE(diag.at("reward/D") > 0.0);
        REQUIRE(diag.count("disc/loss") == 1);  // D is trained
        REQUIRE(diag.count("prox/loss") == 0);  // P is not
        Rng r1(9), r2(9);
        const auto terms = m.reward().terms(batch, r1);
        REQUIRE(terms.proximity == VectorF::Zero(batch.size()));
        REQUIRE(terms.discriminator.minCoeff() > 0.0f);
        // P is nonzero on these states, it just does not enter the reward.
        REQUIRE(m.proximity().predict(batch.obs).maxCoeff() < 0.0f);
        REQUIRE(m.reward().label(batch, r2) == terms.discriminator);
    }

    SECTION("proximity only") {
        irl::MpirlConfig cfg = small_config();
        cfg.train.total_steps = 400;
        cfg.reward.use_discriminator = false;
        cfg.reward.lambda_prox = 0.5;
        Method m(env, demos, 0, cfg, small_ppo(), 5);
        const auto diag = one_iteration(m);
        REQUIRE(diag.at("reward/D") == 0.0);
        REQUIRE(diag.at("reward/P") < 0.0);
        REQUIRE(diag.at("reward/mean") == Approx(0.5 * diag.at("reward/P")).epsilon(1e-5));
        REQUIRE(diag.count("disc/loss") == 1);  // D still trained, for the relabelling's expert test
        REQUIRE(diag.count("prox/loss") == 1);
        Rng r(9);
        const VectorF lp = 0.5f * m.proximity().predict(batch.obs);
        const VectorF rew = m.reward().label(batch, r);
        REQUIRE(rew.size() == batch.size());
        REQUIRE((rew - lp).cwiseAbs().maxCoeff() <= 1e-7f);
        REQUIRE(m.reward().terms(batch, r).discriminator == VectorF::Zero(batch.size()));
    }

    SECTION("neither term is an InvalidArgument") {
        irl::MpirlConfig cfg = small_config();
        cfg.reward.use_discriminator = false;
        cfg.reward.use_proximity = false;
        REQUIRE_THROWS_AS(Method(env, demos, 0, cfg, small_ppo(), 5), InvalidArgument);
    }
}

TEST_CASE("MPIRL: pretrained P rises towards the target goal along a corridor", "[irl][mpirl][proximity]") {
    // A straight corridor of 7 cells; task 0's goal at its left end, task 1's
    // at its right end.
    envs::Maze2DOptions o;
    o.layout = "#########\n"
               "#OOOOOOO#\n"
               "#########";
    o.goals = {{1, 1}, {1, 7}};
    o.horizon = 100;
    const Env env(o);
    irl::MpirlConfig cfg = small_config();
    cfg.train.total_steps = 0;  // stage 1 and the step-0 evaluation only
    cfg.prox_pretrain_epochs = 10;
    cfg.prox_epoch_iterations = 50;
    cfg.disc_pretrain_steps = 100;
    Method m(env, expert_demos(env, {4, 20}, 24), 0, cfg, small_ppo(), 3);
    m.train();
    REQUIRE(m.pretrained());
    REQUIRE(m.env_steps() == 0);
    REQUIRE(m.iteration() == 0);
    REQUIRE(m.history().size() == 1);

    // The ball at rest at each cell centre of the corridor.
    MatrixF obs = MatrixF::Zero(env.obs_dim(), 7);
    for (Index j = 0; j < 7; ++j) {
        obs(0, j) = 1.0f;
        obs(1, j) = static_cast<float>(j + 1);
        obs(4, j) = 1.0f;  // ball 0 at (1, 1)
        obs(5, j) = 1.0f;
        obs(6, j) = 1.0f;  // ball 1 at (1, 7)
        obs(7, j) = 7.0f;
    }
    const VectorF prox = m.proximity().predict(obs);
    INFO("P along the corridor, from the target goal: " << prox.transpose());
    REQUIRE(prox.allFinite());
    // Monotone from cell to cell, with a margin every second cell, and a
    // clear span from the target goal to the far end (the other task's goal).
    // (Measured over 10 seeds: the steps every second cell are >= 0.1, the
    // span >= 0.45.)
    for (Index j = 0; j + 1 < 7; ++j) REQUIRE(prox(j) > prox(j + 1));
    REQUIRE(prox(0) > prox(2) + 0.05f);
    REQUIRE(prox(2) > prox(4) + 0.05f);
    REQUIRE(prox(4) > prox(6) + 0.05f);
    REQUIRE(prox(0) - prox(6) > 0.3f);
    REQUIRE(prox(6) < -0.7f);
}

TEST_CASE("MPIRL: P's target states end after the first success, D's negatives are the last rollout's",
          "[irl][mpirl][proximity]") {
    const Env env = small_maze();
    const auto demos = small_demos(env);
    Index whole = 0, cut = 0;
    for (const auto& d : demos.task(0).demos()) {
        REQUIRE(d.first_success() >= 0);  // the expert reaches the goal, and collection records when
        REQUIRE(d.first_success() + 7 < d.length());  // and stays there, so the cut drops states
        whole += d.length();
        cut += d.first_success() + 2 + 5;
    }
    irl::MpirlConfig cfg = small_config();
    cfg.train.total_steps = 0;
    Method full(env, demos, 0, cfg, small_ppo(), 1);
    full.train();
    REQUIRE(full.proximity_data().num_target_states() == whole);
    cfg.target_cut_after_success = 5;
    Method trimmed(env, demos, 0, cfg, small_ppo(), 1);
    trimmed.train();
    REQUIRE(trimmed.proximity_data().num_target_states() == cut);
    cfg.target_cut_after_success = -2;
    REQUIRE_THROWS_WITH(Method(env, demos, 0, cfg, small_ppo(), 1), Catch::Contains("target_cut_after_success"));

    cfg = small_config();  // two iterations of 400 steps
    Method fifo(env, demos, 0, cfg, small_ppo(), 1);
    fifo.train();
    REQUIRE(fifo.policy_pairs().size() == 800);
    cfg.current_rollout_negatives = true;
    Method latest(env, demos, 0, cfg, small_ppo(), 1);
    latest.train();
    REQUIRE(latest.policy_pairs().size() == 400);
}

TEST_CASE("MPIRL: bad demos and bad config values raise clear errors", "[irl][mpirl][errors]") {
    const Env env = small_maze();
    const data::MultiTaskDataset<float> demos = small_demos(env);
    const irl::MpirlConfig cfg = small_config();

    auto message_of = [&](auto&& make) -> std::string {
        try {
            make();
        } catch (const InvalidArgument& e) {
            return e.what();
        }
        return "(no InvalidArgument)";
    };

    SECTION("demos of another observation size are a ShapeError") {
        // A U maze with two goal balls has 8-dim observations, not 12.
        envs::Maze2DOptions o = envs::Maze2DOptions::preset("umaze");
        o.horizon = 50;
        o.goals = {{1, 1}, {3, 1}};
        const Env two(o);
        REQUIRE_THROWS_AS(Method(env, expert_demos(two, {2, 2}, 1), 0, cfg, small_ppo(), 1), ShapeError);
    }
    SECTION("a target task without demos is an InvalidArgument naming it") {
        const data::MultiTaskDataset<float> pool = demos.without(0);
        const std::string msg = message_of([&] { Method(env, pool, 0, cfg, small_ppo(), 1); });
        INFO(msg);
        REQUIRE(contains(msg, "target task 0"));
    }
    SECTION("an empty dataset is an InvalidArgument") {
        const std::string msg = message_of([&] { Method(env, data::MultiTaskDataset<float>{}, 0, cfg, small_ppo(), 1); });
        INFO(msg);
        REQUIRE(contains(msg, "no demonstrations"));
    }
    SECTION("a target task outside the environment's tasks is an InvalidArgument") {
        REQUIRE_THROWS_AS(Method(env, demos, 4, cfg, small_ppo(), 1), InvalidArgument);
    }
    SECTION("bad config values are InvalidArguments naming the field") {
        irl::MpirlConfig c = cfg;
        c.c_thresh = 1.5;
        std::string msg = message_of([&] { Method(env, demos, 0, c, small_ppo(), 1); });
        INFO(msg);
        REQUIRE(contains(msg, "c_thresh"));

        c = cfg;
        c.train.rollout_steps = 0;
        msg = message_of([&] { Method(env, demos, 0, c, small_ppo(), 1); });
        INFO(msg);
        REQUIRE(contains(msg, "rollout_steps"));

        c = cfg;
        c.train.checkpoint_interval = 100;  // without a path
        msg = message_of([&] { Method(env, demos, 0, c, small_ppo(), 1); });
        INFO(msg);
        REQUIRE(contains(msg, "checkpoint_path"));

        c = cfg;
        c.policy_buffer = 0;
        msg = message_of([&] { Method(env, demos, 0, c, small_ppo(), 1); });
        INFO(msg);
        REQUIRE(contains(msg, "policy_buffer"));

        c = cfg;
        c.reward.lambda_prox = -1.0;
        msg = message_of([&] { Method(env, demos, 0, c, small_ppo(), 1); });
        INFO(msg);
        REQUIRE(contains(msg, "lambda_prox"));
    }
}
