// PPO: the assembled minibatch gradient against finite differences,
// learning both sanity environments, bit-identical resume and thread-count
// independence, behaviour cloning and value warm-up, and error reporting.
#include <catch2/catch.hpp>

#include <mpirl/envs/sanity.hpp>
#include <mpirl/eval/evaluate.hpp>
#include <mpirl/rl/algorithm.hpp>
#include <mpirl/rl/checkpoint.hpp>
#include <mpirl/rl/ppo.hpp>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <vector>

using namespace mpirl;
using envs::KeyDoor;
using envs::PointGoal;
using rl::Ppo;
using rl::PpoConfig;
using rl::VecEnv;

static_assert(rl::OnlineAlgorithm<Ppo<float>, PointGoal<float>, EnvironmentReward<float>>);
static_assert(!rl::OnlineAlgorithm<Ppo<float>, PointGoal<double>, EnvironmentReward<float>>);

namespace {

// Small networks keep the tests fast; the defaults (2x256) are exercised
// by the benchmarks.
PpoConfig small_config() {
    PpoConfig c;
    c.hidden = {64, 64};
    c.minibatch_size = 128;
    c.normalize_reward = true;
    return c;
}

template <class Env>
double success_rate(Ppo<float>& ppo, Env env, Index episodes, std::uint64_t seed) {
    ppo.normalizer().freeze();
    Rng rng(seed);
    eval::EvalOptions opt;
    opt.episodes = episodes;
    const double sr = eval::evaluate_policy(env, ppo, rng, opt).success_rate;
    ppo.normalizer().unfreeze();
    return sr;
}

bool same_parameters(std::span<const float> a, std::span<const float> b) {
    return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin());
}

template <class P>
bool same_agent(P& a, P& b) {
    return same_parameters(a.policy_net().parameters(), b.policy_net().parameters()) &&
           same_parameters(a.value_net().parameters(), b.value_net().parameters()) &&
           same_parameters(a.head().parameters(), b.head().parameters());
}

}  // namespace

TEST_CASE("PPO: the minibatch gradient matches finite differences", "[rl][ppo]") {
    // Clip mode with a tanh-bounded mean, and Squash mode (unbounded mean) with value clipping.
    for (const bool squash : {false, true}) {
        const bool clip_value = squash;
        PpoConfig c;
        c.hidden = {5};
        c.ent_coef = 0.03;
        c.clip_range_value = clip_value ? 0.05 : 0.0;
        c.action_mode = squash ? rl::ActionMode::Squash : rl::ActionMode::Clip;
        c.init_log_std = -0.3;
        Rng rng(11);
        Ppo<double> ppo(3, 2, c, rng);
        const Index b = 6;
        MatrixD obs(3, b), u(2, b);
        rng.fill_normal(obs);
        // the Gaussian's mean: the deterministic action before squashing
        const MatrixD det = ppo.act_deterministic(obs);
        const MatrixD mean = squash ? MatrixD(det.array().atanh().matrix()) : det;
        rng.fill_normal(u);
        u = mean + 0.5 * u;
        // old log-probs put some ratios inside and some outside the clip range
        VectorD old_lp(b), adv(b), ret(b), old_v(b);
        const RowVector<double> lp = ppo.head().log_prob(mean, u);
        const double shift[6] = {0.05, -0.4, 0.3, -0.02, 0.5, -0.6};
        for (Index j = 0; j < b; ++j) old_lp(j) = lp(j) + shift[j];
        adv << 1.0, -0.5, 2.0, -1.5, 0.7, 0.3;
        ret << 0.5, -1.0, 2.0, 0.1, -0.3, 1.2;
        const MatrixD v = ppo.value(obs);
        for (Index j = 0; j < b; ++j) old_v(j) = v(0, j) + (j % 2 ? 0.2 : -0.01);
        // minibatch_loss takes normalised observations; the fresh normaliser is the identity up to its prior
        const MatrixD x = ppo.normalizer().normalize(obs);
        ppo.minibatch_loss(x, u, old_lp, adv, ret, old_v);
        auto check = [&](std::span<double> params, std::span<double> grads, const char* what) {
            const std::vector<double> g(grads.begin(), grads.end());
            double largest = 0;
            for (double x : g) largest = std::max(largest, std::abs(x));
            INFO(what << " largest gradient " << largest);
            REQUIRE(largest > 1e-3);  // the comparison below is not against (near) zero
            for (std::size_t k = 0; k < params.size(); k += 3) {
                const double keep = params[k], h = 1e-6;
                params[k] = keep + h;
                const double up = ppo.minibatch_loss(x, u, old_lp, adv, ret, old_v);
                params[k] = keep - h;
                const double down = ppo.minibatch_loss(x, u, old_lp, adv, ret, old_v);
                params[k] = keep;
                INFO(what << " parameter " << k << (squash ? " (squash, value clipping)" : " (clip, bounded mean)"));
                REQUIRE(g[k] == Approx((up - down) / (2 * h)).margin(1e-7).epsilon(1e-5));
            }
        };
        check(ppo.policy_net().parameters(), ppo.policy_net().gradients(), "policy");
        ppo.minibatch_loss(x, u, old_lp, adv, ret, old_v);
        check(ppo.head().parameters(), ppo.head().gradients(), "log-std");
        ppo.minibatch_loss(x, u, old_lp, adv, ret, old_v);
        check(ppo.value_net().parameters(), ppo.value_net().gradients(), "value");
    }
}

TEST_CASE("PPO learns PointGoal: >= 90% success within 30k steps", "[rl][ppo][learning]") {
    // Seeds 1-3 reach 100% by 20k steps while developing; 30k leaves a margin.
    Rng rng(1);
    PointGoal<float> env;
    Ppo<float> ppo(env.obs_dim(), env.act_dim(), small_config(), rng);
    VecEnv<PointGoal<float>> vec(env, 8);
    EnvironmentReward<float> reward;
    ppo.learn(vec, {30'000, 1024}, reward, rng);
    REQUIRE(ppo.total_steps() == 30'720);  // whole rollouts of 1024
    const double sr = success_rate(ppo, env, 100, 77);
    INFO("deterministic success rate " << sr);
    REQUIRE(sr >= 0.9);
}

TEST_CASE("PPO learns KeyDoor: >= 60% success within 150k steps", "[rl][ppo][learning][slow]") {
    // Seeds 1-6 gave 75-100% at 150k steps while developing (57-100% at 120k).
    Rng rng(2);
    KeyDoor<float> env;
    Ppo<float> ppo(env.obs_dim(), env.act_dim(), small_config(), rng);
    VecEnv<KeyDoor<float>> vec(env, 8);
    EnvironmentReward<float> reward;
    ppo.learn(vec, {150'000, 1024}, reward, rng);
    const double sr = success_rate(ppo, env, 100, 78);
    INFO("deterministic success rate " << sr);
    REQUIRE(sr >= 0.6);
}

TEST_CASE("PPO: save mid-training, restore, finish bit-identical to an uninterrupted run", "[rl][ppo][checkpoint]") {
    PpoConfig c = small_config();
    c.hidden = {16, 16};
    c.minibatch_size = 64;
    c.epochs = 3;
    c.lr_anneal_steps = 2048;
    c.clip_range_value = 0.5;
    const PointGoal<float> env;
    EnvironmentReward<float> reward;

    Rng rng_a(5);
    Ppo<float> a(env.obs_dim(), env.act_dim(), c, rng_a);
    VecEnv<PointGoal<float>> vec_a(env, 4);
    a.learn(vec_a, {1024, 256}, reward, rng_a);

    Rng rng_b(5);
    Ppo<float> b(env.obs_dim(), env.act_dim(), c, rng_b);
    VecEnv<PointGoal<float>> vec_b(env, 4);
    b.learn(vec_b, {512, 256}, reward, rng_b);
    const auto path = std::filesystem::temp_directory_path() / "mpirl_test_rl_ppo_resume.bin";
    rl::save_training_state(path, b, vec_b, rng_b);

    Rng other(999);
    Ppo<float> c2(env.obs_dim(), env.act_dim(), c, other);  // different initial weights, overwritten by load
    VecEnv<PointGoal<float>> vec_c(env, 4);
    Rng rng_c(0);
    rl::load_training_state(path, c2, vec_c, rng_c);
    REQUIRE(c2.total_steps() == 512);
    {  // the same bytes loaded from memory give the same state, and the same checks apply
        std::ifstream in(path, std::ios::binary);
        const std::vector<unsigned char> bytes{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
        Ppo<float> m(env.obs_dim(), env.act_dim(), c, other);
        VecEnv<PointGoal<float>> vec_m(env, 4);
        Rng rng_m(1);
        rl::load_training_state(bytes, "in memory", m, vec_m, rng_m);
        REQUIRE(same_agent(m, c2));
        REQUIRE(rng_m == rng_c);
        const std::vector<unsigned char> cut(bytes.begin(), bytes.end() - 1);
        REQUIRE_THROWS_WITH(rl::load_training_state(cut, "in memory", m, vec_m, rng_m),
                            Catch::StartsWith("in memory: ") && Catch::Contains("does not match its header"));
    }
    c2.learn(vec_c, {512, 256}, reward, rng_c);
    REQUIRE(c2.total_steps() == a.total_steps());
    REQUIRE(same_agent(a, c2));
    REQUIRE(rng_c == rng_a);

    // The agent file on its own round-trips too.
    const auto agent_path = std::filesystem::temp_directory_path() / "mpirl_test_rl_ppo_agent.bin";
    a.save(agent_path);
    Ppo<float> d(env.obs_dim(), env.act_dim(), c, other);
    d.load(agent_path);
    REQUIRE(same_agent(a, d));
    MatrixF probe(4, 3);
    Rng pr(3);
    pr.fill_uniform(probe, -1, 1);
    REQUIRE(d.act_deterministic(probe) == a.act_deterministic(probe));
    Ppo<float> wrong(2, 2, c, other);
    REQUIRE_THROWS_AS(wrong.load(agent_path), FormatError);
    std::filesystem::remove(path);
    std::filesystem::remove(agent_path);
}

TEST_CASE("PPO: two threads give bit-identical parameters to one", "[rl][ppo]") {
    auto run = [](int threads) {
        PpoConfig c = small_config();
        c.hidden = {32, 32};
        c.threads = threads;
        Rng rng(8);
        const KeyDoor<float> env;
        Ppo<float> ppo(env.obs_dim(), env.act_dim(), c, rng);
        VecEnv<KeyDoor<float>> vec(env, 4);
        EnvironmentReward<float> reward;
        ppo.learn(vec, {1024, 512}, reward, rng);
        return ppo;
    };
    Ppo<float> one = run(1), two = run(2);
    REQUIRE(same_agent(one, two));
}

TEST_CASE("PPO: diagnostics of an update are consistent", "[rl][ppo]") {
    PpoConfig c = small_config();
    c.hidden = {32, 32};
    c.minibatch_size = 100;  // 512 = 5 x 100 + 12: the last minibatch is partial
    c.epochs = 4;
    Rng rng(3);
    const PointGoal<float> env;
    Ppo<float> ppo(env.obs_dim(), env.act_dim(), c, rng);
    VecEnv<PointGoal<float>> vec(env, 4);
    EnvironmentReward<float> reward;
    rl::Rollout<float> r = ppo.collect(vec, 512, rng);
    REQUIRE(r.size() == 512);
    REQUIRE_THROWS_AS(ppo.update(r, rng), StateError);  // not labelled yet
    ppo.label(r, reward, rng);
    REQUIRE(r.rewards == r.env_rewards);
    REQUIRE(r.labelled);
    // 128 steps in each of 4 envs with horizon 50: two truncations per env
    REQUIRE(r.truncated_index.size() == 8);
    REQUIRE(r.episodes.size() == 8);
    REQUIRE(r.episodes[0].length() == 50);
    const rl::PpoStats st = ppo.update(r, rng);
    REQUIRE(st.minibatches == 4 * 6);
    REQUIRE(st.epochs == 4);
    REQUIRE(st.approx_kl >= 0.0);
    REQUIRE(st.clip_fraction >= 0.0);
    REQUIRE(st.clip_fraction <= 1.0);
    REQUIRE(std::isfinite(st.explained_variance));
    REQUIRE(st.entropy == Approx(2 * (0.5 + 0.5 * std::log(2 * 3.14159265358979)) + 2 * st.log_std_mean));
    REQUIRE(st.learning_rate == Approx(3e-4));
    REQUIRE(st.grad_norm > 0.0);

    // Early stopping on KL ends the epochs before all minibatches ran.
    c.target_kl = 1e-6;
    Rng rng2(3);
    Ppo<float> strict(env.obs_dim(), env.act_dim(), c, rng2);
    rl::Rollout<float> r2 = strict.collect(vec, 512, rng2);
    strict.label(r2, reward, rng2);
    const rl::PpoStats st2 = strict.update(r2, rng2);
    REQUIRE(st2.early_stopped);
    REQUIRE(st2.minibatches < 4 * 6);

    // Squash mode stores the pre-squash sample and executes its tanh.
    c.target_kl = 0;
    c.action_mode = rl::ActionMode::Squash;
    Rng rng3(3);
    Ppo<float> squash(env.obs_dim(), env.act_dim(), c, rng3);
    rl::Rollout<float> r3 = squash.collect(vec, 64, rng3);
    REQUIRE(r3.env_actions.isApprox(MatrixF(r3.actions.array().tanh().matrix())));
    REQUIRE(r3.actions.cwiseAbs().maxCoeff() > 1.0f);  // some samples lie beyond the bounds before squashing
    REQUIRE(r3.env_actions.cwiseAbs().maxCoeff() < 1.0f);
    // Clip mode executes the clipped sample.
    REQUIRE(r.env_actions == MatrixF(r.actions.cwiseMax(-1.f).cwiseMin(1.f)));
}

TEST_CASE("PPO: BC pre-training keeps the mean bounded and the log-std, value warm-up fits returns", "[rl][ppo]") {
    // Expert demonstrations on PointGoal.
    PointGoal<float> env;
    Rng rng(4);
    std::vector<VectorF> os, as;
    for (int ep = 0; ep < 40; ++ep) {
        VectorF o = env.reset(rng);
        for (Index t = 0; t < env.horizon(); ++t) {
            VectorF a = env.expert_action() * 1.5f;  // demo actions beyond the bounds are clipped to [-1, 1]
            os.push_back(o);
            as.push_back(a);
            o = env.step(a).obs;
        }
    }
    MatrixF obs(4, static_cast<Index>(os.size())), act(2, static_cast<Index>(as.size()));
    for (std::size_t k = 0; k < os.size(); ++k) {
        obs.col(static_cast<Index>(k)) = os[k];
        act.col(static_cast<Index>(k)) = as[k];
    }
    PpoConfig c = small_config();
    Ppo<float> ppo(4, 2, c, rng);
    const VectorF log_std_before = ppo.head().log_std();
    rl::BcOptions bo;
    bo.epochs = 30;
    const double loss = ppo.bc_pretrain(obs, act, bo, rng);
    INFO("BC loss " << loss);
    REQUIRE(loss < 0.05);
    REQUIRE(VectorF(ppo.head().log_std()) == log_std_before);
    REQUIRE(ppo.normalizer().stats().count() > 1000.0);  // seeded from the demonstrations
    MatrixF far(4, 50);
    rng.fill_uniform(far, -30.0, 30.0);  // far outside the data
    REQUIRE(ppo.act_deterministic(far).cwiseAbs().maxCoeff() <= 1.0f);
    REQUIRE(success_rate(ppo, env, 50, 9) >= 0.8);

    VecEnv<PointGoal<float>> vec(env, 4);
    EnvironmentReward<float> reward;
    rl::Rollout<float> r = ppo.collect(vec, 1024, rng);
    ppo.label(r, reward, rng);
    const auto before = rl::compute_gae(r, c.gamma, c.gae_lambda);
    const double ev_before = rl::explained_variance(r.values, before.returns);
    ppo.warmup_value(r, 20, rng);
    const auto after = rl::compute_gae(r, c.gamma, c.gae_lambda);
    const double ev_after = rl::explained_variance(r.values, after.returns);
    INFO("explained variance " << ev_before << " -> " << ev_after);
    REQUIRE(ev_after > 0.5);
    REQUIRE(ev_after > ev_before);
}

namespace {

struct NanAfter {  // PointGoal whose observation turns NaN at step 3 of env copy 1
    using Scalar = float;
    PointGoal<float> inner;
    int id = 0, t = 0;
    Index obs_dim() const { return 4; }
    Index act_dim() const { return 2; }
    VectorF reset(Rng& rng) {
        t = 0;
        return inner.reset(rng);
    }
    StepResult<float> step(const VectorF& a) {
        auto r = inner.step(a);
        if (id == 1 && ++t == 3) r.obs(2) = std::numeric_limits<float>::quiet_NaN();
        return r;
    }
};

struct WrongSizeReward {
    VectorF label(const TransitionBatch<float>& b, Rng&) const { return VectorF::Zero(b.size() - 1); }
};

}  // namespace

TEST_CASE("PPO: mismatched environments, bad observations and bad rewards raise clear errors", "[rl][ppo]") {
    Rng rng(0);
    PpoConfig c = small_config();
    c.hidden = {8};
    Ppo<float> ppo(4, 2, c, rng);
    VecEnv<KeyDoor<float>> keydoor(KeyDoor<float>(), 2);
    REQUIRE_THROWS_WITH(ppo.collect(keydoor, 16, rng), Catch::Contains("obs_dim 7"));
    std::vector<NanAfter> envs(2);
    envs[1].id = 1;
    VecEnv<NanAfter> broken(std::move(envs));
    REQUIRE_THROWS_WITH(ppo.collect(broken, 16, rng),
                        Catch::Contains("environment 1") && Catch::Contains("non-finite observation"));
    VecEnv<PointGoal<float>> vec(PointGoal<float>(), 2);
    auto r = ppo.collect(vec, 16, rng);
    WrongSizeReward bad;
    REQUIRE_THROWS_WITH(ppo.label(r, bad, rng), Catch::Contains("reward model"));
    REQUIRE_THROWS_AS(ppo.act(MatrixF::Zero(3, 1), rng), ShapeError);
    PpoConfig wrong = c;
    wrong.minibatch_size = 0;
    REQUIRE_THROWS_WITH(Ppo<float>(4, 2, wrong, rng), Catch::Contains("minibatch_size"));
}

TEST_CASE("PPO: learn's rollout length is its own, and a bad one is refused", "[rl][ppo]") {
    PpoConfig c = small_config();
    c.hidden = {16};
    Rng rng(5);
    const PointGoal<float> env;
    Ppo<float> ppo(env.obs_dim(), env.act_dim(), c, rng);
    VecEnv<PointGoal<float>> vec(env, 4);
    EnvironmentReward<float> reward;
    std::vector<Index> sizes;
    ppo.learn(vec, {600, 200}, reward, rng, [&](Ppo<float>&, const rl::Rollout<float>& r, const rl::PpoStats&) {
        sizes.push_back(r.size());
    });
    REQUIRE(sizes == std::vector<Index>{200, 200, 200});
    REQUIRE(ppo.updates() == 3);
    REQUIRE_THROWS_AS(ppo.learn(vec, {600, 0}, reward, rng), InvalidArgument);
    REQUIRE_THROWS_AS(ppo.learn(vec, {-1, 200}, reward, rng), InvalidArgument);
    REQUIRE(ppo.updates() == 3);
}
