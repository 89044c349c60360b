// SAC: the soft TD target and the temperature step against hand-computed
// values, replay consistency, learning both sanity environments, mixed
// batches, bit-identical resume and thread-count independence.
#include <catch2/catch.hpp>

#include <mpirl/envs/sanity.hpp>
#include <mpirl/eval/evaluate.hpp>
#include <mpirl/rl/algorithm.hpp>
#include <mpirl/rl/checkpoint.hpp>
#include <mpirl/rl/sac.hpp>

#include <cmath>
#include <filesystem>

using namespace mpirl;
using envs::KeyDoor;
using envs::PointGoal;
using rl::Sac;
using rl::SacConfig;
using rl::VecEnv;

namespace {

SacConfig small_config() {
    SacConfig c;
    c.hidden = {64, 64};
    c.batch_size = 128;
    c.buffer_capacity = 100'000;
    return c;
}

template <class Env>
double success_rate(Sac<float>& sac, Env env, Index episodes, std::uint64_t seed) {
    Rng rng(seed);
    eval::EvalOptions opt;
    opt.episodes = episodes;
    return eval::evaluate_policy(env, sac, rng, opt).success_rate;
}

bool same(std::span<const float> a, std::span<const float> b) {
    return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin());
}

bool same_agent(Sac<float>& a, Sac<float>& b) {
    return same(a.actor().parameters(), b.actor().parameters()) && same(a.q1().parameters(), b.q1().parameters()) &&
           same(a.q2().parameters(), b.q2().parameters()) &&
           same(a.q1_target().parameters(), b.q1_target().parameters()) &&
           same(a.q2_target().parameters(), b.q2_target().parameters()) && a.alpha() == b.alpha();
}

}  // namespace

TEST_CASE("SAC: soft TD target against hand-computed values", "[rl][sac]") {
    // gamma 0.9, alpha 0.1.
    //   j0: min(2, 1.5) - 0.1 * (-1) = 1.6;  y = 1 + 0.9 * 1.6 = 2.44
    //   j1: terminal: y = r = 0.5 (no bootstrap)
    //   j2: truncated transitions are not terminal: min(-1, -0.5) - 0.1 * 0.5 = -1.05; y = 0.9 * -1.05
    VectorD r(3), term(3);
    r << 1.0, 0.5, 0.0;
    term << 0, 1, 0;
    RowVector<double> q1(3), q2(3), lp(3);
    q1 << 2.0, 3.0, -1.0;
    q2 << 1.5, 4.0, -0.5;
    lp << -1.0, 0.2, 0.5;
    const VectorD y = rl::sac_td_target<double>(r, term, q1, q2, lp, 0.9, 0.1);
    REQUIRE(y(0) == Approx(2.44));
    REQUIRE(y(1) == Approx(0.5));
    REQUIRE(y(2) == Approx(-0.945));
    REQUIRE_THROWS_AS(rl::sac_td_target<double>(r, term, q1, q2, RowVector<double>::Zero(2), 0.9, 0.1), ShapeError);
}

TEST_CASE("SAC: temperature step against hand-computed values", "[rl][sac]") {
    SacConfig c = small_config();
    c.init_alpha = 0.5;
    c.alpha_lr = 0.01;
    Rng rng(1);
    Sac<float> sac(4, 2, c, rng);
    REQUIRE(sac.target_entropy() == -2.0);  // -|A|
    // mean log pi = 1.5, so log pi + target = -0.5: the policy's entropy (-1.5)
    // is above the target (-2) and alpha must fall. d loss / d log alpha = 0.5;
    // Adam's first step moves by lr * g / (|g| + eps) = 0.01.
    RowVector<float> lp(2);
    lp << 1.0f, 2.0f;
    const double loss = sac.update_temperature(lp);
    REQUIRE(loss == Approx(-std::log(0.5) * -0.5).epsilon(1e-6));
    REQUIRE(std::log(sac.alpha()) == Approx(std::log(0.5) - 0.01).epsilon(1e-5));
    // A policy below the target entropy raises alpha.
    lp << 3.0f, 3.0f;  // entropy -3 < -2: log pi + target = 1, g = -1
    sac.update_temperature(lp);
    // Adam's moments: m = 0.9*0.05 + 0.1*(-1) = -0.055, v = 0.999*0.00025 + 0.001 = 0.00124975
    const double m_hat = -0.055 / (1 - 0.81), v_hat = 0.00124975 / (1 - 0.998001);
    const double expected = std::log(0.5) - 0.01 - 0.01 * m_hat / (std::sqrt(v_hat) + 1e-8);
    REQUIRE(std::log(sac.alpha()) == Approx(expected).epsilon(1e-5));
}

TEST_CASE("SAC: replay holds (s, a, s') as the environment produced them", "[rl][sac]") {
    SacConfig c = small_config();
    c.learning_starts = 20;
    Rng rng(2);
    PointGoal<float> proto;
    Sac<float> sac(4, 2, c, rng);
    VecEnv<PointGoal<float>> vec(proto, 2);
    const auto r = sac.collect(vec, 60, rng);  // 10 random steps per env, then the actor
    REQUIRE(sac.replay_buffer().size() == 60);
    REQUIRE(sac.total_steps() == 60);
    for (Index j = 0; j < 60; ++j) {
        const auto t = sac.replay_buffer().at(j);
        REQUIRE(t.obs == r.obs.col(j));
        REQUIRE(t.act == r.env_actions.col(j));
        REQUIRE(t.next_obs == r.next_obs.col(j));
        // s_{t+1} of one step is s of the next step of the same env (no episode ended here)
        if (j + 2 < 60) REQUIRE(r.next_obs.col(j) == r.obs.col(j + 2));
        // the point moves by at most one step of 0.1 per axis
        REQUIRE((t.next_obs.topRows(2) - t.obs.topRows(2)).cwiseAbs().maxCoeff() <= 0.1f + 1e-6f);
    }
    REQUIRE(r.env_actions.cwiseAbs().maxCoeff() <= 1.0f);
}

TEST_CASE("SAC learns PointGoal: >= 90% success within 8k steps", "[rl][sac][learning]") {
    // Seeds 1-3 reached 100% at 5k steps while developing.
    Rng rng(1);
    PointGoal<float> env;
    Sac<float> sac(env.obs_dim(), env.act_dim(), small_config(), rng);
    VecEnv<PointGoal<float>> vec(env, 4);
    EnvironmentReward<float> reward;
    sac.learn(vec, 8000, reward, rng);
    REQUIRE(sac.gradient_steps() == 8000 - 1000);  // utd 1 after 1000 warm-up steps
    const double sr = success_rate(sac, env, 100, 77);
    INFO("deterministic success rate " << sr);
    REQUIRE(sr >= 0.9);
}

TEST_CASE("SAC learns KeyDoor: >= 40% success within 25k steps", "[rl][sac][learning][slow]") {
    // With 64-unit critics one seed in three stalled near the mean door
    // position for 30k steps; 128 units and lr 1e-3 reached 52-96% at 25k
    // over seeds 1-4 while developing. Random actions never succeed.
    SacConfig c = small_config();
    c.hidden = {128, 128};
    c.actor_lr = c.critic_lr = c.alpha_lr = 1e-3;
    Rng rng(1);
    KeyDoor<float> env;
    Sac<float> sac(env.obs_dim(), env.act_dim(), c, rng);
    VecEnv<KeyDoor<float>> vec(env, 4);
    EnvironmentReward<float> reward;
    sac.learn(vec, 25'000, reward, rng);
    const double sr = success_rate(sac, env, 100, 78);
    INFO("deterministic success rate " << sr);
    REQUIRE(sr >= 0.4);
}

namespace {

struct CountingReward {
    Index calls = 0, last = 0;
    VectorF label(const TransitionBatch<float>& b, Rng&) {
        ++calls;
        last = b.size();
        return -b.obs.topRows(2).colwise().norm().transpose();  // any function of the batch
    }
};

}  // namespace

TEST_CASE("SAC: batches mixed from several buffers in set proportions", "[rl][sac]") {
    SacConfig c = small_config();
    c.hidden = {16};
    c.batch_size = 100;
    c.learning_starts = 50;
    Rng rng(3);
    PointGoal<float> env;
    Sac<float> sac(4, 2, c, rng);
    // "demonstrations": expert transitions in a buffer of their own, rewarded 1
    rl::ReplayBuffer<float> demos(4, 2, 1000);
    VectorF o = env.reset(rng);
    for (int t = 0; t < 50; ++t) {
        const VectorF a = env.expert_action();
        const auto s = env.step(a);
        demos.add(MatrixF(o), MatrixF(a), MatrixF(s.obs), VectorF::Constant(1, s.reward), std::vector<std::uint8_t>{0});
        o = s.obs;
    }
    CountingReward model;
    const std::vector<rl::MixSource<float>> mix = {{&demos, 0.5, 1.0f}, {&sac.replay_buffer(), 0.5, std::nullopt}};
    VecEnv<PointGoal<float>> vec(env, 2);
    Index updates = 0;
    sac.learn(vec, 200, mix, model, rng, [&](Sac<float>&, const rl::Rollout<float>&, const rl::SacStats& st) {
        updates += st.gradient_steps;
    });
    REQUIRE(updates == 150);
    REQUIRE(model.calls == 150);  // once per gradient step,
    REQUIRE(model.last == 50);    // on the replay half only
    REQUIRE(sac.replay_buffer().size() == 200);
    REQUIRE(demos.size() == 50);  // sources are read, never written
}

TEST_CASE("SAC: save mid-training, restore, finish bit-identical to an uninterrupted run", "[rl][sac][checkpoint]") {
    SacConfig c = small_config();
    c.hidden = {16, 16};
    c.batch_size = 32;
    c.learning_starts = 100;
    c.utd_ratio = 0.75;  // fractional credit carries across the checkpoint
    const PointGoal<float> env;
    EnvironmentReward<float> reward;

    Rng rng_a(6);
    Sac<float> a(4, 2, c, rng_a);
    VecEnv<PointGoal<float>> vec_a(env, 3);
    a.learn(vec_a, 600, reward, rng_a);

    Rng rng_b(6);
    Sac<float> b(4, 2, c, rng_b);
    VecEnv<PointGoal<float>> vec_b(env, 3);
    b.learn(vec_b, 300, reward, rng_b);
    const auto path = std::filesystem::temp_directory_path() / "mpirl_test_rl_sac_resume.bin";
    rl::save_training_state(path, b, vec_b, rng_b);

    Rng other(42);
    Sac<float> c2(4, 2, c, other);
    VecEnv<PointGoal<float>> vec_c(env, 3);
    Rng rng_c(0);
    rl::load_training_state(path, c2, vec_c, rng_c);
    REQUIRE(c2.replay_buffer().size() == 300);
    c2.learn(vec_c, 300, reward, rng_c);
    REQUIRE(c2.total_steps() == a.total_steps());
    REQUIRE(c2.gradient_steps() == a.gradient_steps());
    REQUIRE(same_agent(a, c2));
    REQUIRE(rng_c == rng_a);

    const auto agent_path = std::filesystem::temp_directory_path() / "mpirl_test_rl_sac_agent.bin";
    a.save(agent_path);
    Sac<float> d(4, 2, c, other);
    d.load(agent_path);
    REQUIRE(same_agent(a, d));
    REQUIRE(d.replay_buffer().size() == a.replay_buffer().size());
    SacConfig bigger = c;
    bigger.hidden = {17, 16};
    Sac<float> wrong(4, 2, bigger, other);
    REQUIRE_THROWS_AS(wrong.load(agent_path), FormatError);
    std::filesystem::remove(path);
    std::filesystem::remove(agent_path);
}

TEST_CASE("SAC: two threads give bit-identical parameters to one", "[rl][sac]") {
    auto run = [](int threads) {
        SacConfig c = small_config();
        c.hidden = {32, 32};
        c.batch_size = 64;
        c.learning_starts = 100;
        c.threads = threads;
        Rng rng(9);
        const KeyDoor<float> env;
        Sac<float> sac(env.obs_dim(), env.act_dim(), c, rng);
        VecEnv<KeyDoor<float>> vec(env, 2);
        EnvironmentReward<float> reward;
        sac.learn(vec, 400, reward, rng);
        return sac;
    };
    Sac<float> one = run(1), two = run(2);
    REQUIRE(same_agent(one, two));
}

static_assert(rl::OnlineAlgorithm<Sac<float>, PointGoal<float>, EnvironmentReward<float>>);

namespace {

// What an IRL method's loop looks like, for any OnlineAlgorithm.
template <class Algo, class Env, class Model>
    requires rl::OnlineAlgorithm<Algo, Env, Model>
Index online_loop(Algo& algo, VecEnv<Env>& vec, Model& model, Rng& rng, int iterations, Index steps) {
    Index episodes = 0;
    for (int i = 0; i < iterations; ++i) {
        auto rollout = algo.collect(vec, steps, rng);
        episodes += static_cast<Index>(rollout.episodes.size());  // e.g. into a proximity dataset
        algo.train(rollout, model, rng);
    }
    return episodes;
}

}  // namespace

TEST_CASE("SAC: collect then train, as an IRL loop drives it", "[rl][sac]") {
    SacConfig c = small_config();
    c.hidden = {16};
    c.batch_size = 32;
    c.learning_starts = 150;
    c.utd_ratio = 0.5;
    Rng rng(4);
    PointGoal<float> env;
    Sac<float> sac(4, 2, c, rng);
    VecEnv<PointGoal<float>> vec(env, 2);
    EnvironmentReward<float> reward;
    const Index episodes = online_loop(sac, vec, reward, rng, 3, 100);
    REQUIRE(sac.total_steps() == 300);
    REQUIRE(sac.gradient_steps() == 75);  // 0.5 per step beyond the first 150
    REQUIRE(episodes == 6);               // 150 steps per env, horizon 50
}

TEST_CASE("SAC: mismatched environments and bad configurations raise clear errors", "[rl][sac]") {
    Rng rng(0);
    SacConfig c = small_config();
    c.hidden = {8};
    Sac<float> sac(4, 2, c, rng);
    VecEnv<KeyDoor<float>> keydoor(KeyDoor<float>(), 2);
    REQUIRE_THROWS_AS(sac.collect(keydoor, 4, rng), ShapeError);
    EnvironmentReward<float> reward;
    REQUIRE_THROWS_AS(sac.update(reward, rng, 1), StateError);  // empty replay buffer
    SacConfig bad = c;
    bad.tau = 1.5;
    REQUIRE_THROWS_WITH(Sac<float>(4, 2, bad, rng), Catch::Contains("tau"));
    REQUIRE_THROWS_AS(sac.act_deterministic(MatrixF::Zero(5, 1)), ShapeError);
}
