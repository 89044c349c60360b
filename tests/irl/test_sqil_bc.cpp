// SQIL and BC as methods: SQIL runs end to end with the gradient steps its
// update-to-data ratio grants, its critic values the target demos above its
// own replay, its batches have the 50/40/10 composition (and drop D_multi's
// share without a pool), and a resumed run matches an uninterrupted one
// bit for bit. BC fits the target demos (and nothing else), round-trips
// through its checkpoint, and rejects bad demonstrations.
#include <catch2/catch.hpp>

#include <mpirl/data/collect.hpp>
#include <mpirl/envs/maze2d.hpp>
#include <mpirl/envs/maze2d_expert.hpp>
#include <mpirl/irl/bc.hpp>
#include <mpirl/irl/sqil.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <set>
#include <span>
#include <vector>

using namespace mpirl;
using Env = envs::Maze2DF;

namespace {

constexpr Index kTarget = 1;

Env small_env() {
    auto o = envs::Maze2DOptions::preset("umaze");
    o.horizon = 100;
    return Env(o);
}

// n_target demos of the target task and n_pool of each other task.
data::MultiTaskDataset<float> make_demos(Index n_target, Index n_pool, std::uint64_t seed = 11) {
    Env env = small_env();
    envs::Maze2DExpert expert;
    auto act = [&expert](const Env& e, const VectorF&, Rng& r) { return expert.act(e, r); };
    data::MultiTaskDataset<float> demos;
    for (Index t = 0; t < env.num_tasks(); ++t) {
        const Index n = t == kTarget ? n_target : n_pool;
        if (n == 0) continue;
        env.set_task(t);
        Rng rng(seed * 7919 + static_cast<std::uint64_t>(t));
        for (auto& d : data::collect(env, act, n, rng).demos) demos.add(std::move(d));
    }
    return demos;
}

rl::SacConfig small_sac() {
    rl::SacConfig c;
    c.hidden = {32, 32};
    c.batch_size = 64;
    c.learning_starts = 200;
    c.buffer_capacity = 10'000;
    return c;
}

irl::SqilConfig small_sqil(Index total_steps) {
    irl::SqilConfig c;
    c.train.total_steps = total_steps;
    c.train.rollout_steps = 200;
    c.train.num_envs = 2;
    c.train.eval_interval = 400;
    c.train.eval_episodes = 2;
    return c;
}

rl::PpoConfig small_ppo() {
    rl::PpoConfig c;
    c.hidden = {64, 64};
    return c;
}

bool same(std::span<const float> a, std::span<const float> b) {
    return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin());
}

bool same_history(const std::vector<irl::EvalPoint>& a, const std::vector<irl::EvalPoint>& b) {
    if (a.size() != b.size()) return false;
    for (std::size_t k = 0; k < a.size(); ++k)
        if (a[k].env_steps != b[k].env_steps || a[k].success_rate != b[k].success_rate ||
            a[k].mean_return != b[k].mean_return)
            return false;
    return true;
}

using Column = std::vector<float>;
Column column(const MatrixF& m, Index j) { return Column(m.col(j).data(), m.col(j).data() + m.rows()); }

// Every [s; a] of the given tasks' demos.
std::set<Column> demo_pairs(const data::MultiTaskDataset<float>& d, const std::vector<Index>& tasks) {
    auto [obs, act] = data::stack_pairs_of(d, tasks);
    MatrixF x(obs.rows() + act.rows(), obs.cols());
    x << obs, act;
    std::set<Column> out;
    for (Index j = 0; j < x.cols(); ++j) out.insert(column(x, j));
    return out;
}

std::set<Column> replay_pairs(const rl::ReplayBuffer<float>& b) {
    std::set<Column> out;
    for (Index i = 0; i < b.size(); ++i) {
        const TransitionBatch<float> t = b.at(i);
        MatrixF x(t.obs.rows() + t.act.rows(), 1);
        x << t.obs, t.act;
        out.insert(column(x, 0));
    }
    return out;
}

Column batch_pair(const rl::ReplaySample<float>& s, Index j) {
    MatrixF x(s.batch.obs.rows() + s.batch.act.rows(), 1);
    x << s.batch.obs.col(j), s.batch.act.col(j);
    return column(x, 0);
}

double mean_q(rl::Sac<float>& sac, const MatrixF& obs, const MatrixF& act) {
    MatrixF x(obs.rows() + act.rows(), obs.cols());
    x << obs, act;
    return static_cast<double>(sac.q1().forward(x).mean());
}

// A demo with one observation entry too many for Maze2D.
data::Trajectory<float> wrong_dims_demo(Index task) {
    const Index T = 5;
    return data::Trajectory<float>(MatrixF::Zero(5, T + 1), MatrixF::Zero(2, T), VectorF::Zero(T), std::vector<bool>(T, false),
                             std::vector<bool>(T, false), false, task);
}

}  // namespace

TEST_CASE("SQIL: a few iterations end to end with finite diagnostics and the utd ratio's gradient steps", "[irl][sqil]") {
    auto demos = make_demos(2, 2);
    const auto [t_obs, t_act] = data::stack_pairs_of(demos, {kTarget});
    irl::Sqil<Env> m(small_env(), demos, kTarget, small_sqil(800), small_sac(), 3);
    REQUIRE(m.uses_pool());
    REQUIRE(m.target_buffer().size() == 200);
    REQUIRE(m.pool_buffer().size() == 600);
    std::vector<irl::IterationInfo> infos;
    m.add_callback([&](const irl::IterationInfo& it) {
        infos.push_back(it);
        return false;
    });
    const irl::EvalPoint last = m.train();
    REQUIRE(m.env_steps() == 800);
    REQUIRE(last.env_steps == 800);
    REQUIRE(m.history().size() == 3);  // steps 0, 400, 800
    REQUIRE(m.agent().replay_buffer().size() == 800);
    // utd 1: one gradient step per env step after the first 200 (learning_starts)
    REQUIRE(m.agent().gradient_steps() == 600);
    REQUIRE(infos.size() == 5);  // the step-0 evaluation and 4 iterations
    REQUIRE(infos[1].diagnostics.at("sqil/gradient_steps") == 0.0);
    for (std::size_t k = 2; k < infos.size(); ++k) {
        REQUIRE(infos[k].diagnostics.at("sqil/gradient_steps") == 200.0);
        REQUIRE(infos[k].diagnostics.count("sac/critic_loss") == 1);
        for (const auto& [key, v] : infos[k].diagnostics) {
            INFO(key);
            REQUIRE(std::isfinite(v));
        }
    }
    // reward 1 on D and 0 on the replay: the critic values the demos' pairs higher
    Rng rr(5);
    const auto rs = m.agent().replay_buffer().sample(800, rr);
    const double q_demo = mean_q(m.agent(), t_obs, t_act);
    const double q_replay = mean_q(m.agent(), rs.batch.obs, rs.batch.act);
    INFO("Q on D " << q_demo << ", on the replay " << q_replay);
    REQUIRE(q_demo > q_replay + 0.2);
}

TEST_CASE("SQIL: batches are half target demos with reward 1, 40% replay and 10% D_multi with reward 0", "[irl][sqil]") {
    auto demos = make_demos(2, 2);
    irl::Sqil<Env> m(small_env(), demos, kTarget, small_sqil(200), small_sac(), 4);
    m.train();  // one iteration fills the agent's replay buffer
    const std::set<Column> target = demo_pairs(demos, {kTarget});
    const std::set<Column> pool = demo_pairs(demos, pool_tasks(demos, kTarget));
    const std::set<Column> replay = replay_pairs(m.agent().replay_buffer());
    Rng rng(8);
    const rl::ReplaySample<float> b = m.sample_batch(256, rng);
    REQUIRE(b.size() == 256);
    REQUIRE((b.reward.array() == 1.0f).count() == 128);
    REQUIRE((b.reward.array() == 0.0f).count() == 128);
    // columns come in source order: 128 of D, 102 of the replay, 26 of D_multi
    for (Index j = 0; j < 256; ++j) {
        const Column p = batch_pair(b, j);
        INFO("column " << j);
        if (j < 128) {
            REQUIRE(b.reward(j) == 1.0f);
            REQUIRE(b.terminal(j) == 0.0f);
            REQUIRE(target.count(p) == 1);
        } else if (j < 230) {
            REQUIRE(b.reward(j) == 0.0f);
            REQUIRE(replay.count(p) == 1);
        } else {
            REQUIRE(b.reward(j) == 0.0f);
            REQUIRE(b.terminal(j) == 0.0f);
            REQUIRE(pool.count(p) == 1);
        }
    }

    SECTION("without a pool the D_multi share is dropped and 50/40 renormalised") {
        irl::Sqil<Env> alone(small_env(), demos.select({kTarget}), kTarget, small_sqil(200), small_sac(), 4);
        alone.train();
        REQUIRE_FALSE(alone.uses_pool());
        REQUIRE(alone.mix().size() == 2);
        const std::set<Column> own = replay_pairs(alone.agent().replay_buffer());
        const rl::ReplaySample<float> c = alone.sample_batch(256, rng);
        REQUIRE((c.reward.array() == 1.0f).count() == 142);  // 256 * 5 / 9 = 142.2
        for (Index j = 142; j < 256; ++j) REQUIRE(own.count(batch_pair(c, j)) == 1);
    }
    SECTION("so is it with multitask_fraction 0") {
        auto cfg = small_sqil(200);
        cfg.multitask_fraction = 0.0;
        irl::Sqil<Env> none(small_env(), demos, kTarget, cfg, small_sac(), 4);
        REQUIRE_FALSE(none.uses_pool());
        REQUIRE(none.mix().size() == 2);
    }
}

TEST_CASE("SQIL: a run resumed from a midpoint checkpoint matches an uninterrupted one bit for bit", "[irl][sqil]") {
    namespace fs = std::filesystem;
    const fs::path dir = fs::temp_directory_path() / "mpirl_test_irl";
    fs::create_directories(dir);
    const fs::path ckpt = dir / "sqil_resume.bin";
    fs::remove(ckpt);
    auto demos = make_demos(2, 1);
    auto cfg = small_sqil(800);
    cfg.train.checkpoint_path = ckpt;
    cfg.train.checkpoint_interval = 400;
    rl::SacConfig sac = small_sac();
    sac.utd_ratio = 0.7;  // fractional credit carries across the checkpoint

    irl::Sqil<Env> full(small_env(), demos, kTarget, cfg, sac, 21);
    full.train();

    {
        irl::Sqil<Env> first(small_env(), demos, kTarget, cfg, sac, 21);
        first.add_callback([](const irl::IterationInfo& it) { return it.env_steps >= 400; });
        first.train();
        REQUIRE(first.env_steps() == 400);
    }
    irl::Sqil<Env> resumed(small_env(), demos, kTarget, cfg, sac, 99);  // the seed is restored by load
    REQUIRE(resumed.resume_if_present(ckpt));
    REQUIRE(resumed.env_steps() == 400);
    resumed.train();

    REQUIRE(resumed.env_steps() == 800);
    REQUIRE(resumed.agent().gradient_steps() == full.agent().gradient_steps());
    REQUIRE(full.agent().gradient_steps() == 420);  // floor(0.7 * 600)
    REQUIRE(same(resumed.agent().actor().parameters(), full.agent().actor().parameters()));
    REQUIRE(same(resumed.agent().q1().parameters(), full.agent().q1().parameters()));
    REQUIRE(same(resumed.agent().q2_target().parameters(), full.agent().q2_target().parameters()));
    REQUIRE(resumed.agent().alpha() == full.agent().alpha());
    REQUIRE(same_history(resumed.history(), full.history()));

    // another method's checkpoint, or other demos, are refused by name
    irl::Bc<Env> bc(small_env(), demos, kTarget, {}, small_ppo(), 1);
    REQUIRE_THROWS_AS(bc.load(ckpt), FormatError);
    irl::Sqil<Env> other(small_env(), make_demos(3, 1), kTarget, cfg, sac, 21);
    REQUIRE_THROWS_AS(other.load(ckpt), FormatError);
    fs::remove(ckpt);
}

TEST_CASE("SQIL: bad configurations and demonstrations throw", "[irl][sqil]") {
    auto demos = make_demos(1, 1);
    auto cfg = small_sqil(200);
    cfg.demo_fraction = 0.0;
    REQUIRE_THROWS_AS(irl::Sqil<Env>(small_env(), demos, kTarget, cfg, small_sac(), 1), InvalidArgument);
    cfg = small_sqil(200);
    cfg.multitask_fraction = -0.1;
    REQUIRE_THROWS_AS(irl::Sqil<Env>(small_env(), demos, kTarget, cfg, small_sac(), 1), InvalidArgument);
    REQUIRE_THROWS_AS(irl::Sqil<Env>(small_env(), demos.without(kTarget), kTarget, small_sqil(200), small_sac(), 1),
                      InvalidArgument);
    data::MultiTaskDataset<float> wrong;
    wrong.add(wrong_dims_demo(kTarget));
    REQUIRE_THROWS_AS(irl::Sqil<Env>(small_env(), wrong, kTarget, small_sqil(200), small_sac(), 1), ShapeError);
    // the reward model of constant-reward batches must never be called
    irl::detail::NoRewardModel<float> none;
    Rng rng(1);
    REQUIRE_THROWS_AS(none.label(TransitionBatch<float>{}, rng), StateError);
}

TEST_CASE("BC: cloning fits the target demos and ignores D_multi", "[irl][bc]") {
    auto demos = make_demos(2, 2);
    const auto [t_obs, t_act] = data::stack_pairs_of(demos, {kTarget});
    irl::BcConfig cfg;
    cfg.train.eval_episodes = 3;
    irl::Bc<Env> bc(small_env(), demos, kTarget, cfg, small_ppo(), 5);
    int calls = 0;
    irl::IterationInfo seen;
    bc.add_callback([&](const irl::IterationInfo& it) {
        ++calls;
        seen = it;
        return false;
    });
    const double before = bc.demo_mse();
    const irl::EvalPoint p = bc.train();
    const double after = bc.demo_mse();
    INFO("demo MSE before " << before << ", after " << after << ", last epoch loss " << bc.bc_loss());
    REQUIRE(after < 0.01);
    REQUIRE(after < 0.1 * before);
    REQUIRE(bc.bc_loss() < 0.01);
    REQUIRE(seen.diagnostics.at("bc/mse_before") == before);
    REQUIRE(seen.diagnostics.at("bc/mse_after") == after);
    // one flat-line point at step 0, seen once by the callbacks
    REQUIRE(calls == 1);
    REQUIRE(seen.evaluation.has_value());
    REQUIRE(seen.evaluation->success_rate == p.success_rate);
    REQUIRE(bc.env_steps() == 0);
    REQUIRE(bc.history().size() == 1);
    REQUIRE(bc.history()[0].env_steps == 0);
    const irl::EvalPoint again = bc.train();
    REQUIRE(calls == 1);
    REQUIRE(again.success_rate == p.success_rate);
    REQUIRE(bc.history().size() == 1);
    // the normaliser holds the target demo states' statistics, frozen
    REQUIRE(bc.agent().normalizer().frozen());
    const Eigen::VectorXd mu = t_obs.cast<double>().rowwise().mean();
    REQUIRE((bc.agent().normalizer().stats().mean() - mu).cwiseAbs().maxCoeff() < 1e-5);
    // D_multi plays no part: the same clone without it
    irl::Bc<Env> alone(small_env(), demos.select({kTarget}), kTarget, cfg, small_ppo(), 5);
    alone.train();
    REQUIRE((alone.agent().act_deterministic(t_obs).array() == bc.agent().act_deterministic(t_obs).array()).all());
}

TEST_CASE("BC: a checkpoint round trip gives identical actions and history", "[irl][bc]") {
    namespace fs = std::filesystem;
    const fs::path dir = fs::temp_directory_path() / "mpirl_test_irl";
    fs::create_directories(dir);
    const fs::path ckpt = dir / "bc_roundtrip.bin";
    fs::remove(ckpt);
    auto demos = make_demos(2, 0);
    const auto [t_obs, t_act] = data::stack_pairs_of(demos, {kTarget});
    irl::BcConfig cfg;
    cfg.bc.epochs = 50;
    cfg.train.eval_episodes = 2;
    cfg.train.checkpoint_path = ckpt;
    cfg.train.checkpoint_interval = 1;
    irl::Bc<Env> a(small_env(), demos, kTarget, cfg, small_ppo(), 6);
    irl::Bc<Env> b(small_env(), demos, kTarget, cfg, small_ppo(), 7);
    REQUIRE_FALSE(b.resume_if_present(ckpt));
    a.train();  // writes the checkpoint
    REQUIRE((a.agent().act_deterministic(t_obs).array() != b.agent().act_deterministic(t_obs).array()).any());
    REQUIRE(b.resume_if_present(ckpt));
    REQUIRE(b.pretrained());
    REQUIRE((a.agent().act_deterministic(t_obs).array() == b.agent().act_deterministic(t_obs).array()).all());
    REQUIRE(same_history(a.history(), b.history()));
    REQUIRE(b.bc_loss() == a.bc_loss());
    int calls = 0;
    b.add_callback([&](const irl::IterationInfo&) { return ++calls > 0; });
    b.train();  // finished: neither clones nor evaluates again
    REQUIRE(calls == 0);
    REQUIRE((a.agent().act_deterministic(t_obs).array() == b.agent().act_deterministic(t_obs).array()).all());
    // other target demos are refused
    irl::Bc<Env> c(small_env(), make_demos(3, 0), kTarget, cfg, small_ppo(), 6);
    REQUIRE_THROWS_AS(c.load(ckpt), FormatError);
    fs::remove(ckpt);
}

TEST_CASE("BC: an empty target dataset and mismatched dimensions throw", "[irl][bc]") {
    auto demos = make_demos(1, 1);
    REQUIRE_THROWS_AS(irl::Bc<Env>(small_env(), demos.without(kTarget), kTarget, {}, small_ppo(), 1), InvalidArgument);
    data::MultiTaskDataset<float> wrong;
    wrong.add(wrong_dims_demo(kTarget));
    REQUIRE_THROWS_AS(irl::Bc<Env>(small_env(), wrong, kTarget, {}, small_ppo(), 1), ShapeError);
    irl::BcConfig cfg;
    cfg.bc.epochs = 0;
    REQUIRE_THROWS_AS(irl::Bc<Env>(small_env(), demos, kTarget, cfg, small_ppo(), 1), InvalidArgument);
}
