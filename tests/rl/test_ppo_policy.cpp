// PPO's policy parameterisations and fine-tuning options: the pure
// functions of rl/ppo_policy.hpp against finite differences and closed
// forms, PPO's whole minibatch loss in the new modes against finite
// differences, and the behaviour of step control (adaptive KL, early stop,
// schedules), critic warm-up, the demonstration regularisers, truncation
// as terminal, checkpoints and errors.
#include <catch2/catch.hpp>

#include <mpirl/envs/sanity.hpp>
#include <mpirl/eval/evaluate.hpp>
#include <mpirl/rl/ppo.hpp>
#include <mpirl/rl/ppo_policy.hpp>

#include <cmath>
#include <filesystem>
#include <functional>

using namespace mpirl;
using envs::PointGoal;
using rl::Ppo;
using rl::PpoConfig;
using rl::VecEnv;

namespace {

// Central difference of f in every entry of m (perturbed in place).
MatrixD numeric(const std::function<double()>& f, MatrixD& m, double h = 1e-6) {
    MatrixD g(m.rows(), m.cols());
    for (Index k = 0; k < m.size(); ++k) {
        const double keep = m.data()[k];
        m.data()[k] = keep + h;
        const double up = f();
        m.data()[k] = keep - h;
        const double down = f();
        m.data()[k] = keep;
        g.data()[k] = (up - down) / (2 * h);
    }
    return g;
}

void require_close(const MatrixD& analytic, const MatrixD& num, const char* what) {
    REQUIRE(analytic.rows() == num.rows());
    REQUIRE(analytic.cols() == num.cols());
    REQUIRE(analytic.cwiseAbs().maxCoeff() > 1e-4);  // not a comparison against zero
    for (Index k = 0; k < analytic.size(); ++k) {
        INFO(what << " entry " << k);
        REQUIRE(analytic.data()[k] == Approx(num.data()[k]).margin(1e-7).epsilon(1e-5));
    }
}

MatrixD random_matrix(Index r, Index c, Rng& rng, double scale = 1.0) {
    MatrixD m(r, c);
    rng.fill_normal(m);
    return m * scale;
}

}  // namespace

TEST_CASE("BoundedLogStd: robot-learning's form, its derivative and inverse", "[rl][ppo][policy]") {
    const rl::BoundedLogStd<double> f{-10.0, 2.0};
    MatrixD h(1, 3);
    h << 0.0, 100.0, -100.0;
    const MatrixD ls = f(h);
    REQUIRE(ls(0, 0) == Approx(-4.0));  // -10 + 6 (tanh 0 + 1): sigma about 0.018
    REQUIRE(ls(0, 1) == Approx(2.0));
    REQUIRE(ls(0, 2) == Approx(-10.0));
    Rng rng(1);
    MatrixD x = random_matrix(2, 4, rng);
    const MatrixD d = f.derivative(x);
    MatrixD num(2, 4);
    for (Index k = 0; k < x.size(); ++k) {
        MatrixD one = MatrixD::Zero(2, 4);
        one.data()[k] = 1.0;
        num.data()[k] = (f(x + 1e-6 * one)(k % 2, k / 2) - f(x - 1e-6 * one)(k % 2, k / 2)) / 2e-6;
    }
    require_close(d, num, "d log sigma / dh");
    REQUIRE(f(MatrixD::Constant(1, 1, f.inverse(-3.0)))(0, 0) == Approx(-3.0));
}

TEST_CASE("Gaussian log-prob: closed form and its gradient", "[rl][ppo][policy]") {
    Rng rng(2);
    MatrixD mean = random_matrix(3, 5, rng), log_std = random_matrix(3, 5, rng, 0.3);
    const MatrixD u = mean + random_matrix(3, 5, rng);
    const RowVector<double> lp = rl::gaussian_log_prob<double>(mean, log_std, u);
    double expect = 0;
    for (Index i = 0; i < 3; ++i) {
        const double s = std::exp(log_std(i, 1));
        expect += -0.5 * std::pow((u(i, 1) - mean(i, 1)) / s, 2) - std::log(s) - 0.5 * std::log(2 * M_PI);
    }
    REQUIRE(lp(1) == Approx(expect));
    RowVector<double> c(5);
    c << 0.3, -1.0, 0.5, 2.0, -0.7;
    MatrixD dm, dls;
    rl::gaussian_log_prob_backward<double>(mean, log_std, u, c, dm, dls);
    auto f = [&] { return (rl::gaussian_log_prob<double>(mean, log_std, u).array() * c.array()).sum(); };
    require_close(dm, numeric(f, mean), "d/dmean");
    require_close(dls, numeric(f, log_std), "d/dlog_std");
}

TEST_CASE("tanh log-determinant: exact where the naive form is, finite far out", "[rl][ppo][policy]") {
    MatrixD u(2, 2);
    u << 0.3, -1.2, 2.0, 40.0;
    const RowVector<double> d = rl::tanh_log_det<double>(u);
    REQUIRE(d(0) == Approx(std::log(1 - std::pow(std::tanh(0.3), 2)) + std::log(1 - std::pow(std::tanh(2.0), 2))));
    REQUIRE(std::isfinite(d(1)));
    REQUIRE(d(1) == Approx(std::log(1 - std::pow(std::tanh(-1.2), 2)) + 2 * (std::log(2.0) - 40.0)));
}

TEST_CASE("Entropy terms: Gaussian closed form, squashed estimate and its reparameterised gradient",
          "[rl][ppo][policy]") {
    Rng rng(3);
    MatrixD mean = random_matrix(2, 6, rng), log_std = random_matrix(2, 6, rng, 0.4);
    const MatrixD eps = random_matrix(2, 6, rng);
    const auto g = rl::gaussian_entropy<double>(log_std);
    REQUIRE(g.value == Approx(log_std.sum() / 6 + 2 * (0.5 + 0.5 * std::log(2 * M_PI))));
    // the squashed estimate at u = mean + sigma eps, eps held fixed
    auto value = [&] {
        const MatrixD u = mean + MatrixD(log_std.array().exp().matrix()).cwiseProduct(eps);
        return rl::squashed_entropy<double>(mean, log_std, u).value;
    };
    const MatrixD u = mean + MatrixD(log_std.array().exp().matrix()).cwiseProduct(eps);
    const auto e = rl::squashed_entropy<double>(mean, log_std, u);
    REQUIRE(e.value == Approx(g.value + rl::tanh_log_det<double>(u).sum() / 6));
    REQUIRE(e.value < g.value);  // squashing into (-1, 1) only loses entropy
    require_close(e.dmean, numeric(value, mean), "dH/dmean");
    require_close(e.dlog_std, numeric(value, log_std), "dH/dlog_std");
}

TEST_CASE("KL to a reference Gaussian: zero at equality, closed form, gradient", "[rl][ppo][policy]") {
    Rng rng(4);
    MatrixD mean = random_matrix(2, 4, rng), log_std = random_matrix(2, 4, rng, 0.5);
    const MatrixD rm = random_matrix(2, 4, rng), rls = random_matrix(2, 4, rng, 0.5);
    REQUIRE(rl::gaussian_kl<double>(mean, log_std, mean, log_std).value == Approx(0.0).margin(1e-12));
    MatrixD a(1, 1), b(1, 1), c(1, 1), d(1, 1);
    a << 0.5;
    b << std::log(0.5);
    c << -0.5;
    d << std::log(2.0);
    // KL(N(0.5, 0.5^2) || N(-0.5, 2^2)) = log 4 + (0.25 + 1) / 8 - 1/2
    REQUIRE(rl::gaussian_kl<double>(a, b, c, d).value == Approx(std::log(4.0) + 1.25 / 8 - 0.5));
    const auto k = rl::gaussian_kl<double>(mean, log_std, rm, rls);
    REQUIRE(k.value > 0);
    auto f = [&] { return rl::gaussian_kl<double>(mean, log_std, rm, rls).value; };
    require_close(k.dmean, numeric(f, mean), "dKL/dmean");
    require_close(k.dlog_std, numeric(f, log_std), "dKL/dlog_std");
}

TEST_CASE("BC term: MSE and its gradient", "[rl][ppo][policy]") {
    Rng rng(5);
    MatrixD a = random_matrix(2, 3, rng);
    const MatrixD t = random_matrix(2, 3, rng);
    const auto b = rl::bc_mse<double>(a, t);
    REQUIRE(b.value == Approx((a - t).squaredNorm() / 6));
    require_close(b.daction, numeric([&] { return rl::bc_mse<double>(a, t).value; }, a), "dBC/da");
    REQUIRE_THROWS_AS(rl::bc_mse<double>(a, MatrixD(3, 3)), ShapeError);
}

TEST_CASE("PPO: the whole minibatch loss matches finite differences in every new mode", "[rl][ppo][policy]") {
    struct Mode {
        rl::LogStdMode log_std;
        rl::ActionMode action;
        bool kl, bc;
        const char* name;
    };
    const Mode modes[] = {
        {rl::LogStdMode::StateDependent, rl::ActionMode::TanhGaussian, true, true, "state log-std, tanh-Gaussian, KL, BC"},
        {rl::LogStdMode::StateDependent, rl::ActionMode::Clip, false, true, "state log-std, clip, bounded mean, BC"},
        {rl::LogStdMode::StateIndependent, rl::ActionMode::TanhGaussian, true, false, "shared log-std, tanh-Gaussian, KL"},
        {rl::LogStdMode::StateIndependent, rl::ActionMode::Clip, true, true, "shared log-std, clip, KL, BC"},
    };
    for (const Mode& mode : modes) {
        INFO(mode.name);
        PpoConfig c;
        c.hidden = {5};
        // The squashed entropy's gradient holds the state's noise eps fixed
        // (reparameterised; its own test above checks it that way); here u is
        // fixed instead, so its finite difference would differ by design.
        c.ent_coef = mode.action == rl::ActionMode::TanhGaussian ? 0.0 : 0.05;
        c.log_std_mode = mode.log_std;
        c.action_mode = mode.action;
        c.init_log_std = -0.5;
        c.ref_kl_coef = mode.kl ? 0.7 : 0.0;
        c.bc_coef = mode.bc ? 0.4 : 0.0;
        c.policy_head_gain = 0.5;  // log-std outputs that vary with the state
        Rng rng(12);
        Ppo<double> ppo(3, 2, c, rng);
        if (mode.kl) {
            ppo.set_reference_policy();
            // move the actor away from its reference, so the KL has a gradient
            for (double& p : ppo.policy_net().parameters()) p += 0.05 * rng.normal();
            for (double& p : ppo.head().parameters()) p += 0.1;
        }
        if (mode.bc) ppo.set_demonstrations(random_matrix(3, 7, rng), random_matrix(2, 7, rng, 0.5));
        const Index b = 6;
        const MatrixD obs = random_matrix(3, b, rng);
        const auto [mean, log_std] = ppo.distribution(obs);
        REQUIRE(mean.rows() == 2);
        REQUIRE(log_std.cols() == b);
        if (mode.log_std == rl::LogStdMode::StateDependent)
            REQUIRE(log_std.row(0).maxCoeff() - log_std.row(0).minCoeff() > 1e-3);
        const MatrixD u = mean + MatrixD(log_std.array().exp().matrix()).cwiseProduct(random_matrix(2, b, rng));
        VectorD old_lp = rl::gaussian_log_prob<double>(mean, log_std, u).transpose();
        const double shift[6] = {0.05, -0.4, 0.3, -0.02, 0.5, -0.6};
        for (Index j = 0; j < b; ++j) old_lp(j) += shift[j];
        VectorD adv(b), ret(b), old_v(b);
        adv << 1.0, -0.5, 2.0, -1.5, 0.7, 0.3;
        ret << 0.5, -1.0, 2.0, 0.1, -0.3, 1.2;
        old_v = ppo.value(obs).row(0).transpose();
        const MatrixD x = ppo.normalizer().normalize(obs);
        auto loss = [&] { return ppo.minibatch_loss(x, u, old_lp, adv, ret, old_v); };
        auto check = [&](std::span<double> params, std::span<double> grads, const char* what) {
            loss();
            const std::vector<double> g(grads.begin(), grads.end());
            double largest = 0;
            for (double v : g) largest = std::max(largest, std::abs(v));
            INFO(what << " largest gradient " << largest);
            REQUIRE(largest > 1e-3);
            for (std::size_t k = 0; k < params.size(); k += 2) {
                const double keep = params[k], h = 1e-6;
                params[k] = keep + h;
                const double up = loss();
                params[k] = keep - h;
                const double down = loss();
                params[k] = keep;
                INFO(what << " parameter " << k);
                REQUIRE(g[k] == Approx((up - down) / (2 * h)).margin(1e-7).epsilon(1e-5));
            }
        };
        check(ppo.policy_net().parameters(), ppo.policy_net().gradients(), "policy");
        if (mode.log_std == rl::LogStdMode::StateIndependent)
            check(ppo.head().parameters(), ppo.head().gradients(), "log-std");
    }
}

TEST_CASE("PPO: state-dependent log-std starts where init_log_std says, and acts within bounds",
          "[rl][ppo][policy]") {
    PpoConfig c;
    c.hidden = {16};
    c.log_std_mode = rl::LogStdMode::StateDependent;
    c.init_log_std = -3.0;
    Rng rng(3);
    Ppo<float> ppo(4, 2, c, rng);
    REQUIRE(ppo.policy_net().out_dim() == 4);
    const MatrixF obs = random_matrix(4, 50, rng).cast<float>();
    const auto [mean, log_std] = ppo.distribution(obs);
    REQUIRE(log_std.mean() == Approx(-3.0).margin(0.05));  // a head gain of 0.01 keeps h near the bias
    c.action_mode = rl::ActionMode::TanhGaussian;
    Ppo<float> tanh_ppo(4, 2, c, rng);
    const MatrixF a = tanh_ppo.act(obs, rng);
    REQUIRE(a.cwiseAbs().maxCoeff() < 1.0f);
    // a user network with the wrong output count is refused, naming the expected shape
    nn::Mlp<float> wrong(4, {8}, 2, nn::Activation::Relu, nn::Activation::Identity, rng);
    nn::Mlp<float> value(4, {8}, 1, nn::Activation::Relu, nn::Activation::Identity, rng);
    REQUIRE_THROWS_WITH((Ppo<float>(4, 2, wrong, value, c)), Catch::Contains("2 * act_dim"));
}

namespace {
PpoConfig point_config() {
    PpoConfig c;
    c.hidden = {32, 32};
    c.minibatch_size = 64;
    c.epochs = 4;
    return c;
}

rl::Rollout<float> labelled_rollout(Ppo<float>& ppo, VecEnv<PointGoal<float>>& vec, Rng& rng) {
    auto r = ppo.collect(vec, 512, rng);
    EnvironmentReward<float> reward;
    ppo.label(r, reward, rng);
    return r;
}
}  // namespace

TEST_CASE("PPO: critic warm-up updates leave the actor untouched, then it moves", "[rl][ppo][policy]") {
    PpoConfig c = point_config();
    c.critic_warmup_updates = 2;
    Rng rng(5);
    PointGoal<float> env;
    Ppo<float> ppo(env.obs_dim(), env.act_dim(), c, rng);
    VecEnv<PointGoal<float>> vec(env, 4);
    const std::vector<float> actor0(ppo.policy_net().parameters().begin(), ppo.policy_net().parameters().end());
    const std::vector<float> value0(ppo.value_net().parameters().begin(), ppo.value_net().parameters().end());
    for (int k = 0; k < 2; ++k) {
        auto r = labelled_rollout(ppo, vec, rng);
        const rl::PpoStats st = ppo.update(r, rng);
        REQUIRE_FALSE(st.actor_updated);
    }
    REQUIRE(std::equal(actor0.begin(), actor0.end(), ppo.policy_net().parameters().begin()));
    REQUIRE_FALSE(std::equal(value0.begin(), value0.end(), ppo.value_net().parameters().begin()));
    auto r = labelled_rollout(ppo, vec, rng);
    REQUIRE(ppo.update(r, rng).actor_updated);
    REQUIRE_FALSE(std::equal(actor0.begin(), actor0.end(), ppo.policy_net().parameters().begin()));
}

TEST_CASE("PPO: the adaptive-KL rule cuts an oversized step and keeps the KL near its target",
          "[rl][ppo][policy]") {
    // lr 1e-2 at sigma 0.05: without control the first update's approximate KL is huge
    auto first_kl = [](double adaptive) {
        PpoConfig c = point_config();
        c.learning_rate = 1e-2;
        c.init_log_std = -3.0;
        c.adaptive_kl = adaptive;
        Rng rng(6);
        PointGoal<float> env;
        Ppo<float> ppo(env.obs_dim(), env.act_dim(), c, rng);
        VecEnv<PointGoal<float>> vec(env, 4);
        double kl = 0, scale = 0;
        for (int k = 0; k < 3; ++k) {
            auto r = labelled_rollout(ppo, vec, rng);
            const rl::PpoStats st = ppo.update(r, rng);
            kl = st.approx_kl;
            scale = ppo.adaptive_lr_scale();
        }
        return std::pair{kl, scale};
    };
    const auto [kl_off, scale_off] = first_kl(0.0);
    const auto [kl_on, scale_on] = first_kl(0.01);
    INFO("approx KL without / with the rule: " << kl_off << " / " << kl_on);
    REQUIRE(scale_off == 1.0);
    REQUIRE(scale_on < 0.1);
    REQUIRE(kl_on < 0.1 * kl_off);
    REQUIRE(kl_on < 0.05);
}

TEST_CASE("PPO: the adaptive-KL rule starts from adaptive_lr_start and never exceeds adaptive_lr_max",
          "[rl][ppo][policy]") {
    // one epoch of 4 minibatches, and a KL target far above what these steps
    // reach, so the rule multiplies the step by 1.5 after every minibatch
    auto run = [](double start, double max_lr) {
        PpoConfig c = point_config();
        c.learning_rate = 3e-4;
        c.epochs = 1;
        c.minibatch_size = 128;
        c.init_log_std = -1.0;
        c.adaptive_kl = 0.5;
        c.adaptive_lr_start = start;
        c.adaptive_lr_max = max_lr;
        Rng rng(8);
        PointGoal<float> env;
        Ppo<float> ppo(env.obs_dim(), env.act_dim(), c, rng);
        const double scale0 = ppo.adaptive_lr_scale();
        VecEnv<PointGoal<float>> vec(env, 4);
        auto r = labelled_rollout(ppo, vec, rng);
        const rl::PpoStats st = ppo.update(r, rng);
        REQUIRE(st.minibatches == 4);
        REQUIRE(st.approx_kl < 0.25);
        return std::tuple{scale0, st.actor_lr_peak, st.actor_learning_rate};
    };
    const auto [scale_default, peak_default, end_default] = run(0.0, 1e-2);
    REQUIRE(scale_default == 1.0);
    REQUIRE(peak_default == Approx(3e-4 * 1.5 * 1.5 * 1.5));  // the step of the last minibatch
    REQUIRE(end_default == Approx(3e-4 * 1.5 * 1.5 * 1.5 * 1.5));
    [[maybe_unused]] const auto [scale_small, peak_small, end_small] = run(3e-6, 1e-2);
    REQUIRE(scale_small == Approx(0.01));
    REQUIRE(peak_small == Approx(3e-6 * 1.5 * 1.5 * 1.5));
    [[maybe_unused]] const auto [scale_capped, peak_capped, end_capped] = run(0.0, 6e-4);
    REQUIRE(peak_capped == Approx(6e-4));
    REQUIRE(end_capped == Approx(6e-4));
}

TEST_CASE("PPO: the KL early stop ends the epochs of an update", "[rl][ppo][policy]") {
    PpoConfig c = point_config();
    c.learning_rate = 1e-2;
    c.init_log_std = -3.0;
    c.target_kl = 0.01;
    Rng rng(7);
    PointGoal<float> env;
    Ppo<float> ppo(env.obs_dim(), env.act_dim(), c, rng);
    VecEnv<PointGoal<float>> vec(env, 4);
    auto r = labelled_rollout(ppo, vec, rng);
    const rl::PpoStats st = ppo.update(r, rng);
    REQUIRE(st.early_stopped);
    REQUIRE(st.minibatches < c.epochs * (512 / 64));
}

TEST_CASE("PPO: with the KL early stop, the adaptive rule sees the KL that stopped the update",
          "[rl][ppo][policy]") {
    // lr 1e-2 at sigma 0.05: the first minibatch's step overshoots, the second stops the update
    PpoConfig c = point_config();
    c.learning_rate = 1e-2;
    c.init_log_std = -3.0;
    c.adaptive_kl = 0.01;
    c.target_kl = 0.01;
    Rng rng(6);
    PointGoal<float> env;
    Ppo<float> ppo(env.obs_dim(), env.act_dim(), c, rng);
    VecEnv<PointGoal<float>> vec(env, 4);
    for (int k = 0; k < 3; ++k) {
        auto r = labelled_rollout(ppo, vec, rng);
        const double before = ppo.adaptive_lr_scale();
        const rl::PpoStats st = ppo.update(r, rng);
        INFO("update " << k << ": minibatches " << st.minibatches << ", scale " << before << " -> "
                       << ppo.adaptive_lr_scale());
        REQUIRE(st.early_stopped);
        // x1.5 after the first step (its KL, read before it, is 0), then /1.5 at the stop:
        // the step size never grows while every update is stopped
        REQUIRE(ppo.adaptive_lr_scale() <= before * (1 + 1e-9));
    }
}

TEST_CASE("PPO: step-halving and linear learning-rate schedules", "[rl][ppo][policy]") {
    for (const auto sched : {rl::LrSchedule::StepHalving, rl::LrSchedule::Linear}) {
        PpoConfig c = point_config();
        c.learning_rate = 1e-3;
        c.lr_anneal_steps = 2560;  // five rollouts
        c.lr_schedule = sched;
        c.lr_step_fraction = 0.4;  // halve every 1024 steps
        c.epochs = 1;
        Rng rng(8);
        PointGoal<float> env;
        Ppo<float> ppo(env.obs_dim(), env.act_dim(), c, rng);
        VecEnv<PointGoal<float>> vec(env, 4);
        std::vector<double> lr;
        for (int k = 0; k < 5; ++k) {
            auto r = labelled_rollout(ppo, vec, rng);
            lr.push_back(ppo.update(r, rng).learning_rate);
        }
        // steps done before each update: 0, 512, 1024, 1536, 2048
        if (sched == rl::LrSchedule::StepHalving) {
            const double expect[5] = {1e-3, 1e-3, 5e-4, 5e-4, 2.5e-4};
            for (int k = 0; k < 5; ++k) REQUIRE(lr[static_cast<std::size_t>(k)] == Approx(expect[k]));
        } else {
            for (int k = 0; k < 5; ++k) REQUIRE(lr[static_cast<std::size_t>(k)] == Approx(1e-3 * (1 - 512.0 * k / 2560)));
        }
    }
}

TEST_CASE("PPO: advantages standardised over the rollout, per minibatch or not at all", "[rl][ppo][policy]") {
    // With the advantages scaled by 100 the update is the same under either
    // standardisation (scale-free), and differs without it.
    auto params_after = [](rl::AdvantageNorm norm, float scale) {
        PpoConfig c = point_config();
        c.advantage_norm = norm;
        c.epochs = 1;
        c.minibatch_size = 512;  // one minibatch: rollout and minibatch standardisation coincide
        Rng rng(9);
        PointGoal<float> env;
        Ppo<float> ppo(env.obs_dim(), env.act_dim(), c, rng);
        VecEnv<PointGoal<float>> vec(env, 4);
        auto r = labelled_rollout(ppo, vec, rng);
        r.rewards *= scale;
        ppo.update(r, rng);
        return std::vector<float>(ppo.policy_net().parameters().begin(), ppo.policy_net().parameters().end());
    };
    const auto rollout1 = params_after(rl::AdvantageNorm::Rollout, 1.0f);
    const auto minibatch1 = params_after(rl::AdvantageNorm::Minibatch, 1.0f);
    const auto none1 = params_after(rl::AdvantageNorm::None, 1.0f);
    double diff = 0, diff_none = 0;
    for (std::size_t k = 0; k < rollout1.size(); ++k) {
        diff = std::max(diff, static_cast<double>(std::abs(rollout1[k] - minibatch1[k])));
        diff_none = std::max(diff_none, static_cast<double>(std::abs(rollout1[k] - none1[k])));
    }
    REQUIRE(diff < 1e-4);  // the same standardisation up to the unbiased-std epsilon
    REQUIRE(diff_none > 1e-4);
}

TEST_CASE("PPO: truncation treated as terminal drops the bootstrap value", "[rl][ppo][policy]") {
    for (const bool bootstrap : {true, false}) {
        PpoConfig c = point_config();
        c.bootstrap_truncation = bootstrap;
        Rng rng(10);
        PointGoal<float> env;  // truncates at its horizon
        Ppo<float> ppo(env.obs_dim(), env.act_dim(), c, rng);
        VecEnv<PointGoal<float>> vec(env, 4);
        auto r = ppo.collect(vec, 2048, rng);
        REQUIRE_FALSE(r.truncated_index.empty());
        const double sum = r.bootstrap_values.cwiseAbs().sum();
        if (bootstrap)
            REQUIRE(sum > 0);
        else
            REQUIRE(sum == 0);
    }
}

TEST_CASE("PPO: the BC term pulls the actor to the demonstrations, the KL term holds it at its reference",
          "[rl][ppo][policy]") {
    // Demonstrations of one constant action; with a large BC weight a few
    // updates move the deterministic action toward it. The KL term, with the
    // reference frozen at the start, keeps the actor nearer its start than
    // training without it.
    Rng demo_rng(1);
    const MatrixF demo_obs = random_matrix(4, 200, demo_rng).cast<float>();
    const MatrixF demo_act = MatrixF::Constant(2, 200, 0.6f);
    auto run = [&](double bc, double kl) {
        PpoConfig c = point_config();
        c.bc_coef = bc;
        c.bc_coef_decay = 0.9;
        c.ref_kl_coef = kl;
        c.learning_rate = 1e-3;
        Rng rng(11);
        PointGoal<float> env;
        Ppo<float> ppo(env.obs_dim(), env.act_dim(), c, rng);
        ppo.set_demonstrations(demo_obs, demo_act);
        VecEnv<PointGoal<float>> vec(env, 4);
        const MatrixF start = ppo.act_deterministic(demo_obs);
        rl::PpoStats st;
        for (int k = 0; k < 4; ++k) {
            auto r = labelled_rollout(ppo, vec, rng);
            st = ppo.update(r, rng);
        }
        if (bc > 0) REQUIRE(st.bc_weight == Approx(bc * std::pow(0.9, 3)));
        if (kl > 0) REQUIRE(ppo.has_reference_policy());
        const MatrixF end = ppo.act_deterministic(demo_obs);
        return std::pair{static_cast<double>((end - demo_act).squaredNorm() / end.size()),
                         static_cast<double>((end - start).squaredNorm() / end.size())};
    };
    const auto [mse_plain, move_plain] = run(0.0, 0.0);
    const auto [mse_bc, move_bc] = run(5.0, 0.0);
    const auto [mse_kl, move_kl] = run(0.0, 50.0);
    INFO("demo MSE plain / BC: " << mse_plain << " / " << mse_bc << "; movement plain / KL: " << move_plain << " / "
                                 << move_kl);
    REQUIRE(mse_bc < 0.5 * mse_plain);
    REQUIRE(move_kl < 0.5 * move_plain);
}

TEST_CASE("PPO: checkpoints keep the reference policy, demonstrations and adaptive step size",
          "[rl][ppo][policy][checkpoint]") {
    PpoConfig c = point_config();
    c.log_std_mode = rl::LogStdMode::StateDependent;
    c.action_mode = rl::ActionMode::TanhGaussian;
    c.init_log_std = -2.0;
    c.adaptive_kl = 0.005;
    c.bc_coef = 0.5;
    c.bc_coef_decay = 0.95;
    c.ref_kl_coef = 0.2;
    PointGoal<float> env;
    Rng demo_rng(2);
    const MatrixF demo_obs = random_matrix(env.obs_dim(), 50, demo_rng).cast<float>();
    const MatrixF demo_act = random_matrix(env.act_dim(), 50, demo_rng, 0.3).cast<float>();
    const auto path = std::filesystem::temp_directory_path() / "mpirl_test_ppo_policy_ckpt.bin";
    auto make = [&](Rng& rng) {
        Ppo<float> p(env.obs_dim(), env.act_dim(), c, rng);
        p.set_demonstrations(demo_obs, demo_act);
        return p;
    };
    Rng rng_a(3);
    Ppo<float> a = make(rng_a);
    VecEnv<PointGoal<float>> vec_a(env, 4);
    for (int k = 0; k < 2; ++k) {
        auto r = labelled_rollout(a, vec_a, rng_a);
        a.update(r, rng_a);
    }
    a.save(path);
    const auto rng_state = rng_a;
    auto vec_b = vec_a;
    for (int k = 0; k < 2; ++k) {
        auto r = labelled_rollout(a, vec_a, rng_a);
        a.update(r, rng_a);
    }
    Rng other(99);
    PpoConfig plain = c;
    Ppo<float> b(env.obs_dim(), env.act_dim(), plain, other);  // no demos, no reference
    b.load(path);
    std::filesystem::remove(path);
    REQUIRE(b.num_demonstrations() == 50);
    REQUIRE(b.has_reference_policy());
    REQUIRE(b.adaptive_lr_scale() != 1.0);
    Rng rng_b = rng_state;
    for (int k = 0; k < 2; ++k) {
        auto r = labelled_rollout(b, vec_b, rng_b);
        b.update(r, rng_b);
    }
    REQUIRE(std::equal(a.policy_net().parameters().begin(), a.policy_net().parameters().end(),
                       b.policy_net().parameters().begin()));
    REQUIRE(a.bc_weight() == b.bc_weight());
}

TEST_CASE("PPO: sigma annealing shrinks the sampling sigma on schedule, and the update sees the rollout's sigma",
          "[rl][ppo][policy]") {
    for (const auto mode : {rl::LogStdMode::StateDependent, rl::LogStdMode::StateIndependent}) {
        INFO("state-dependent log-std: " << (mode == rl::LogStdMode::StateDependent));
        PpoConfig c = point_config();
        c.log_std_mode = mode;
        c.action_mode = mode == rl::LogStdMode::StateDependent ? rl::ActionMode::TanhGaussian : rl::ActionMode::Clip;
        c.init_log_std = -0.5;
        c.sigma_anneal_steps = 1024;  // two rollouts of 512
        c.sigma_final_scale = 0.25;
        c.epochs = 1;
        c.minibatch_size = 512;  // one minibatch: its KL is read before its own step
        c.learning_rate = 1e-12; // ... and nothing moves, so the network's log-std stays put
        c.normalizer.enabled = false;
        Rng rng(21);
        PointGoal<float> env;
        Ppo<float> ppo(env.obs_dim(), env.act_dim(), c, rng);
        VecEnv<PointGoal<float>> vec(env, 4);
        const MatrixF obs = random_matrix(env.obs_dim(), 20, rng).cast<float>();
        const MatrixF ls0 = ppo.distribution(obs).second;
        const double step = std::log(0.25) / 2;  // the log-factor gained per rollout
        for (int k = 0; k < 3; ++k) {
            INFO("rollout " << k);
            auto r = labelled_rollout(ppo, vec, rng);
            REQUIRE(r.log_std_offset == Approx(std::min(k, 2) * step));
            // the stored log-probabilities are those of the annealed Gaussian
            const auto [mean, ls] = ppo.distribution(r.obs);  // now at the next rollout's factor
            const MatrixF drawn = ls.array() + static_cast<float>(r.log_std_offset - std::min(k + 1, 2) * step);
            RowVector<float> logp = rl::gaussian_log_prob<float>(mean, drawn, r.actions);
            if (c.action_mode == rl::ActionMode::TanhGaussian) logp -= rl::tanh_log_det<float>(r.actions);
            for (Index j = 0; j < r.size(); j += 37) REQUIRE(logp(j) == Approx(r.log_probs(j)).margin(1e-3));
            // the update evaluates the rollout with the sigma it was drawn with: ratio 1
            const rl::PpoStats st = ppo.update(r, rng);
            REQUIRE(st.approx_kl < 1e-6);
            REQUIRE(st.clip_fraction == 0.0);
        }
        // after the schedule the factor stays at sigma_final_scale
        const MatrixF ls_end = ppo.distribution(obs).second;
        REQUIRE((ls_end - ls0).mean() == Approx(std::log(0.25)).margin(1e-4));
        // the deterministic action does not depend on the factor
        PpoConfig plain = c;
        plain.sigma_anneal_steps = 0;
        Rng rng_a(9), rng_b(9);
        Ppo<float> annealed(env.obs_dim(), env.act_dim(), c, rng_a), fixed(env.obs_dim(), env.act_dim(), plain, rng_b);
        VecEnv<PointGoal<float>> va(env, 4), vb(env, 4);
        for (int k = 0; k < 2; ++k) {
            annealed.collect(va, 512, rng_a);
            fixed.collect(vb, 512, rng_b);
        }
        REQUIRE(annealed.act_deterministic(obs).isApprox(fixed.act_deterministic(obs)));
        REQUIRE((annealed.distribution(obs).second - fixed.distribution(obs).second).mean() ==
                Approx(std::log(0.25)).margin(1e-4));
    }
}

TEST_CASE("PPO: the averaged actor gives the deterministic action, a Polyak average of the weights",
          "[rl][ppo][policy][checkpoint]") {
    PpoConfig c = point_config();
    c.action_mode = rl::ActionMode::TanhGaussian;
    c.learning_rate = 3e-3;
    c.deterministic_average = 0.5;
    c.critic_warmup_updates = 1;  // the warm-up update trains no actor, so it does not start the average
    PpoConfig off = c;
    off.deterministic_average = 0.0;  // the default
    PointGoal<float> env;
    Rng rng(8), rng_off(8);
    Ppo<float> ppo(env.obs_dim(), env.act_dim(), c, rng);
    Ppo<float> plain(env.obs_dim(), env.act_dim(), off, rng_off);
    VecEnv<PointGoal<float>> vec(env, 4), vec_off(env, 4);
    Rng obs_rng(9);
    const MatrixF obs = random_matrix(env.obs_dim(), 40, obs_rng).cast<float>();
    auto params = [](Ppo<float>& p) {
        return std::vector<float>(p.policy_net().parameters().begin(), p.policy_net().parameters().end());
    };
    auto current_mean_action = [&](Ppo<float>& p) { return MatrixF(p.distribution(obs).first.array().tanh()); };
    REQUIRE((ppo.act_deterministic(obs) - current_mean_action(ppo)).cwiseAbs().maxCoeff() == 0.0f);
    auto step_both = [&] {
        auto r = labelled_rollout(ppo, vec, rng);
        auto r_off = labelled_rollout(plain, vec_off, rng_off);
        const bool trained = ppo.update(r, rng).actor_updated;
        plain.update(r_off, rng_off);
        return trained;
    };
    REQUIRE_FALSE(step_both());  // the critic alone
    REQUIRE_FALSE(ppo.has_averaged_actor());
    std::vector<float> expected = params(ppo);
    for (int k = 0; k < 2; ++k) {
        REQUIRE(step_both());
        const std::vector<float> theta = params(ppo);
        for (std::size_t i = 0; i < expected.size(); ++i) expected[i] = 0.5f * expected[i] + 0.5f * theta[i];
    }
    REQUIRE(ppo.has_averaged_actor());
    // training, sampling and the current weights are those of the agent without the average
    REQUIRE(params(ppo) == params(plain));
    Rng a1(3), a2(3);
    REQUIRE((ppo.act(obs, a1) - plain.act(obs, a2)).cwiseAbs().maxCoeff() == 0.0f);
    // off, the deterministic action is the current actor's; on, the average's
    REQUIRE_FALSE(plain.has_averaged_actor());
    REQUIRE((plain.act_deterministic(obs) - current_mean_action(plain)).cwiseAbs().maxCoeff() == 0.0f);
    const MatrixF averaged = ppo.act_deterministic(obs);
    REQUIRE((averaged - current_mean_action(ppo)).cwiseAbs().maxCoeff() > 1e-4f);
    // the averaged actor is the network with the Polyak-averaged weights
    std::copy(expected.begin(), expected.end(), plain.policy_net().parameters().begin());
    const MatrixF by_hand = current_mean_action(plain);
    for (Index k = 0; k < averaged.size(); ++k) REQUIRE(averaged.data()[k] == Approx(by_hand.data()[k]).margin(1e-5));
    // a checkpoint keeps the average
    const auto path = std::filesystem::temp_directory_path() / "mpirl_test_ppo_average_ckpt.bin";
    ppo.save(path);
    Rng other(77);
    Ppo<float> loaded(env.obs_dim(), env.act_dim(), c, other);
    loaded.load(path);
    std::filesystem::remove(path);
    REQUIRE(loaded.has_averaged_actor());
    REQUIRE((loaded.act_deterministic(obs) - averaged).cwiseAbs().maxCoeff() == 0.0f);
}

TEST_CASE("PPO: bad fine-tuning options and a missing demonstration set are refused", "[rl][ppo][policy]") {
    Rng rng(4);
    auto make = [&](auto edit) {
        PpoConfig c = point_config();
        edit(c);
        return Ppo<float>(2, 2, c, rng);
    };
    REQUIRE_THROWS_AS(make([](PpoConfig& c) { c.bc_coef = -1; }), InvalidArgument);
    REQUIRE_THROWS_AS(make([](PpoConfig& c) { c.bc_coef_decay = 0; }), InvalidArgument);
    REQUIRE_THROWS_AS(make([](PpoConfig& c) { c.ref_kl_decay = 1.5; }), InvalidArgument);
    REQUIRE_THROWS_AS(make([](PpoConfig& c) { c.adaptive_kl = -0.1; }), InvalidArgument);
    REQUIRE_THROWS_AS(make([](PpoConfig& c) { c.adaptive_lr_min = 0; }), InvalidArgument);
    REQUIRE_THROWS_AS(make([](PpoConfig& c) {
                          c.adaptive_kl = 0.01;
                          c.adaptive_lr_start = 0.5;  // above adaptive_lr_max
                      }),
                      InvalidArgument);
    REQUIRE_THROWS_AS(make([](PpoConfig& c) { c.adaptive_lr_start = -1e-4; }), InvalidArgument);
    REQUIRE_THROWS_AS(make([](PpoConfig& c) { c.log_std_min = 3; }), InvalidArgument);
    REQUIRE_THROWS_AS(make([](PpoConfig& c) { c.lr_step_fraction = 0; }), InvalidArgument);
    REQUIRE_THROWS_AS(make([](PpoConfig& c) { c.critic_warmup_updates = -1; }), InvalidArgument);
    REQUIRE_THROWS_WITH(make([](PpoConfig& c) { c.deterministic_average = 1.0; }),
                        Catch::Contains("deterministic_average"));
    REQUIRE_THROWS_AS(make([](PpoConfig& c) { c.deterministic_average = -0.1; }), InvalidArgument);
    REQUIRE_THROWS_AS(make([](PpoConfig& c) { c.bc_batch_size = 0; }), InvalidArgument);
    REQUIRE_THROWS_AS(make([](PpoConfig& c) { c.sigma_anneal_steps = -1; }), InvalidArgument);
    REQUIRE_THROWS_WITH(make([](PpoConfig& c) { c.sigma_final_scale = 0; }), Catch::Contains("sigma_final_scale"));
    REQUIRE_THROWS_AS(make([](PpoConfig& c) { c.sigma_final_scale = std::nan(""); }), InvalidArgument);
    PpoConfig c = point_config();
    c.bc_coef = 0.1;
    PointGoal<float> env;
    Ppo<float> ppo(env.obs_dim(), env.act_dim(), c, rng);
    VecEnv<PointGoal<float>> vec(env, 4);
    auto r = labelled_rollout(ppo, vec, rng);
    REQUIRE_THROWS_WITH(ppo.update(r, rng), Catch::Contains("set_demonstrations"));
    REQUIRE_THROWS_AS(ppo.set_demonstrations(MatrixF::Zero(3, 4), MatrixF::Zero(2, 4)), ShapeError);
    MatrixF bad = MatrixF::Zero(env.obs_dim(), 4);
    bad(0, 1) = std::numeric_limits<float>::quiet_NaN();
    REQUIRE_THROWS_AS(ppo.set_demonstrations(bad, MatrixF::Zero(2, 4)), NumericError);
}

TEST_CASE("evaluate_final: deterministic and stochastic policy on the same starts", "[rl][ppo][policy][eval]") {
    PointGoal<float> env;
    Rng rng(5);
    PpoConfig c = point_config();
    c.init_log_std = -20.0;  // the stochastic policy equals the deterministic one to float precision
    Ppo<float> ppo(env.obs_dim(), env.act_dim(), c, rng);
    const eval::FinalEvaluation f = eval::evaluate_final(env, ppo, 20, 123);
    REQUIRE(f.episodes == 20);
    REQUIRE(f.deterministic.successes.size() == 20);
    REQUIRE(f.deterministic.successes == f.stochastic.successes);  // same starts, same actions
    for (std::size_t k = 0; k < 20; ++k)  // up to float rounding of mean + 1e-9 * eps
        REQUIRE(f.stochastic.returns[k] == Approx(f.deterministic.returns[k]).epsilon(1e-5));
    const eval::FinalEvaluation again = eval::evaluate_final(env, ppo, 20, 123);
    REQUIRE(again.deterministic.returns == f.deterministic.returns);
    c.init_log_std = 0.0;
    Ppo<float> noisy(env.obs_dim(), env.act_dim(), c, rng);
    const eval::FinalEvaluation g = eval::evaluate_final(env, noisy, 20, 123);
    double differ = 0;
    for (std::size_t k = 0; k < 20; ++k) differ = std::max(differ, std::abs(g.stochastic.returns[k] - g.deterministic.returns[k]));
    REQUIRE(differ > 1.0);
    REQUIRE_THROWS_AS(eval::evaluate_final(env, ppo, 0, 1), InvalidArgument);
}

TEST_CASE("PPO: behaviour cloning holds a state-dependent sigma at its initial value", "[rl][ppo][policy]") {
    // Large inputs make BC's features large; without the hold the log-std
    // outputs would follow them (measured: sigma 1 instead of 0.2 on the tabletop suite).
    PpoConfig c;
    c.hidden = {64, 64};
    c.log_std_mode = rl::LogStdMode::StateDependent;
    c.init_log_std = -1.6;
    c.normalizer.enabled = false;
    Rng rng(13);
    Ppo<float> ppo(6, 2, c, rng);
    const MatrixF obs = random_matrix(6, 400, rng, 30.0).cast<float>();
    const MatrixF act = MatrixF(random_matrix(2, 400, rng).cast<float>().array().tanh().matrix());
    rl::BcOptions bc;
    bc.epochs = 30;
    ppo.bc_pretrain(obs, act, bc, rng);
    const auto [mean, log_std] = ppo.distribution(obs);
    INFO("log-std range after BC " << log_std.minCoeff() << " .. " << log_std.maxCoeff());
    REQUIRE(log_std.mean() == Approx(-1.6).margin(0.1));
    REQUIRE(log_std.maxCoeff() < -1.0);
}
