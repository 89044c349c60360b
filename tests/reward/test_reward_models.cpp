// Reward models: GAIL reward forms, the single-task discriminator, the
// multi-task discriminator separating same-task from other-task pairs, the
// proximity model ordering corridor states by distance, the combined reward.
#include <catch2/catch.hpp>

#include <mpirl/reward/airl.hpp>
#include <mpirl/reward/discriminator.hpp>
#include <mpirl/reward/mpirl_reward.hpp>
#include <mpirl/reward/multitask_discriminator.hpp>
#include <mpirl/reward/proximity_model.hpp>

#include "../nn/gradcheck.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <vector>

using namespace mpirl;

namespace {

// A synthetic task family on a 2-D plane: task k moves from a random start
// in direction (cos th_k, sin th_k) with action = that direction.
data::Trajectory<float> synthetic_demo(Index task, Index T, Rng& rng, Index num_tasks) {
    const double th = 2.0 * 3.14159265358979 * static_cast<double>(task) / static_cast<double>(num_tasks);
    MatrixF obs(2, T + 1), act(2, T);
    obs(0, 0) = static_cast<float>(rng.uniform(-1, 1));
    obs(1, 0) = static_cast<float>(rng.uniform(-1, 1));
    for (Index t = 0; t < T; ++t) {
        act(0, t) = static_cast<float>(std::cos(th) + 0.05 * rng.normal());
        act(1, t) = static_cast<float>(std::sin(th) + 0.05 * rng.normal());
        obs.col(t + 1) = obs.col(t) + 0.05f * act.col(t);
    }
    return data::Trajectory<float>(obs, act, VectorF::Zero(T), std::vector<bool>(T, false), std::vector<bool>(T, false), true,
                             task, 0);
}

// Two separable clusters of (s, a) pairs for the single-task
// discriminator: the expert's around x = +1 with action 0.5, the others'
// around x = -1 with action -0.5.
void draw_cluster(Rng& rng, double cx, Index n, MatrixF& obs, MatrixF& act) {
    obs.resize(2, n);
    act.resize(1, n);
    for (Index j = 0; j < n; ++j) {
        obs(0, j) = static_cast<float>(cx + 0.3 * rng.normal());
        obs(1, j) = static_cast<float>(rng.normal());
        act(0, j) = static_cast<float>(cx > 0 ? 0.5 : -0.5);
    }
}

/// A D (2 x 64) trained 300 steps on the clusters from fixed seeds; its
/// updates draw from `step_rng`. `last` receives the last step's stats.
reward::Discriminator<float> train_on_clusters(reward::DiscriminatorOptions o, Rng& step_rng,
                                               reward::DiscriminatorStats* last = nullptr) {
    Rng init(11), data(12);
    o.hidden = {64, 64};
    reward::Discriminator<float> d(2, 1, o, init);
    MatrixF eo, ea, oo, oa;
    draw_cluster(data, 1.0, 512, eo, ea);
    d.fit_input_scaler(eo, ea);
    for (int i = 0; i < 300; ++i) {
        draw_cluster(data, 1.0, 64, eo, ea);
        draw_cluster(data, -1.0, 64, oo, oa);
        const auto st = d.update(eo, ea, oo, oa, &step_rng);
        if (last) *last = st;
    }
    return d;
}

/// The mean squared input gradient of D's logit on the segment between the clusters.
double slope_between_clusters(reward::Discriminator<float>& d) {
    MatrixF x(3, 41);
    for (Index j = 0; j < 41; ++j) x.col(j) << -1.0f + 0.05f * float(j), 0.0f, -0.5f + 0.025f * float(j);
    return nn::input_gradient_penalty(d.network(), x, {.coef = 1.0, .target = 0.0});
}

data::MultiTaskDataset<float> synthetic_dataset(Index num_tasks, Index demos, Index T, Rng& rng) {
    data::MultiTaskDataset<float> d;
    for (Index k = 0; k < num_tasks; ++k)
        for (Index i = 0; i < demos; ++i) d.add(synthetic_demo(k, T, rng, num_tasks));
    return d;
}

/// A small D(tau, s, a) (LSTM 16, head 2 x 64, every 4th demo step, 32
/// positives per task) trained 250 offline steps on `data`; `last` gets the
/// last step's stats.
reward::MultiTaskDiscriminator<float> trained_multitask(reward::MultiTaskDiscriminatorOptions o,
                                                        const data::MultiTaskDataset<float>& data, Rng& rng,
                                                        reward::MultiTaskDiscriminatorStats& last) {
    o.lstm_hidden = 16;
    o.head_hidden = {64, 64};
    o.demo_stride = 4;
    o.positives_per_task = 32;
    reward::MultiTaskDiscriminator<float> d(2, 2, o, rng);
    const auto all = data.task(0).all_pairs();
    d.fit_input_scaler(all.obs, all.act);
    for (int i = 0; i < 250; ++i) last = d.update_from(data, nullptr, nullptr, rng);
    return d;
}

/// An untrained D(tau, s, a) (LSTM 8, head 16) and P (16) over 2-D states and actions.
struct TinyRewardModels {
    reward::MultiTaskDiscriminator<float> d;
    reward::ProximityModel<float> p;
};
TinyRewardModels tiny_reward_models(Rng& rng) {
    reward::MultiTaskDiscriminatorOptions o;
    o.lstm_hidden = 8;
    o.head_hidden = {16};
    reward::ProximityModelOptions mo;
    mo.hidden = {16};
    return {reward::MultiTaskDiscriminator<float>(2, 2, o, rng), reward::ProximityModel<float>(2, mo, rng)};
}

}  // namespace

TEST_CASE("GAIL reward forms match their closed forms", "[reward][gail]") {
    VectorD z(3);
    z << -2.0, 0.0, 3.0;
    const VectorD a = gail_reward<double>(z, reward::GailRewardForm::NegLogOneMinusD);
    const VectorD b = gail_reward<double>(z, reward::GailRewardForm::LogD);
    const VectorD c = gail_reward<double>(z, reward::GailRewardForm::Logit);
    for (Index i = 0; i < 3; ++i) {
        const double d = 1.0 / (1.0 + std::exp(-z(i)));
        REQUIRE(a(i) == Approx(-std::log(1.0 - d)));
        REQUIRE(b(i) == Approx(std::log(d)));
        REQUIRE(c(i) == Approx(std::log(d) - std::log(1.0 - d)));
    }
    // stable far in the tails
    VectorD big(2);
    big << -80.0, 80.0;
    REQUIRE(gail_reward<double>(big, reward::GailRewardForm::NegLogOneMinusD).allFinite());
    REQUIRE(gail_reward<double>(big, reward::GailRewardForm::LogD)(0) == Approx(-80.0));
}

TEST_CASE("Discriminator separates expert from other pairs", "[reward][discriminator]") {
    Rng rng(11);
    reward::DiscriminatorOptions o;
    o.hidden = {64, 64};
    reward::Discriminator<float> d(2, 1, o, rng);
    auto draw = [&](double cx, Index n, MatrixF& obs, MatrixF& act) {
        obs.resize(2, n);
        act.resize(1, n);
        for (Index j = 0; j < n; ++j) {
            obs(0, j) = static_cast<float>(cx + 0.3 * rng.normal());
            obs(1, j) = static_cast<float>(rng.normal());
            act(0, j) = static_cast<float>(cx > 0 ? 0.5 : -0.5);
        }
    };
    MatrixF eo, ea, oo, oa;
    draw(1.0, 512, eo, ea);
    draw(-1.0, 512, oo, oa);
    d.fit_input_scaler(eo, ea);
    reward::DiscriminatorStats st;
    for (int i = 0; i < 150; ++i) {
        draw(1.0, 64, eo, ea);
        draw(-1.0, 64, oo, oa);
        st = d.update(eo, ea, oo, oa);
    }
    REQUIRE(st.expert_accuracy > 0.95);
    REQUIRE(st.other_accuracy > 0.95);
    draw(1.0, 100, eo, ea);
    draw(-1.0, 100, oo, oa);
    REQUIRE(d.probability(eo, ea).mean() > 0.9f);
    REQUIRE(d.probability(oo, oa).mean() < 0.1f);
    REQUIRE_THROWS_AS(d.update(eo, ea, MatrixF(2, 0), MatrixF(1, 0)), InvalidArgument);
    REQUIRE_THROWS_AS(d.logits(MatrixF::Zero(3, 4), MatrixF::Zero(1, 4)), ShapeError);
}

TEST_CASE("Discriminator: a gradient penalty keeps D's slope bounded between expert and other pairs",
          "[reward][discriminator]") {
    auto with_penalty = [](double gp, double target) {
        reward::DiscriminatorOptions o;
        o.grad_penalty = gp;
        o.grad_penalty_target = target;
        return o;
    };
    Rng r0(5), r1(5), r2(5), r3(5);
    reward::DiscriminatorStats plain, pen, again, two_sided;
    auto d0 = train_on_clusters(with_penalty(0.0, 1.0), r0, &plain);
    auto d1 = train_on_clusters(with_penalty(10.0, 0.0), r1, &pen);
    auto d2 = train_on_clusters(with_penalty(10.0, 0.0), r2, &again);
    auto d3 = train_on_clusters(with_penalty(10.0, 1.0), r3, &two_sided);
    CHECK_FALSE(plain.penalised);
    CHECK(pen.penalised);
    CHECK(pen.gradient_penalty >= 0.0);
    // All three separate the clusters.
    for (const auto* st : {&plain, &pen, &two_sided}) {
        CHECK(st->expert_accuracy > 0.95);
        CHECK(st->other_accuracy > 0.95);
    }
    // Zero-centred: the slope falls well below the plain D's; two-sided: it
    // sits near the target norm 1.
    const double s0 = slope_between_clusters(d0), s1 = slope_between_clusters(d1), s3 = slope_between_clusters(d3);
    CAPTURE(s0, s1, s3);
    CHECK(s1 < 0.25 * s0);
    CHECK(s3 == Approx(1.0).margin(0.5));
    CHECK(s3 < 0.5 * s0);
    // Same seeds, same discriminator; without a penalty the step's Rng is not drawn from.
    CHECK(std::equal(d1.network().parameters().begin(), d1.network().parameters().end(),
                     d2.network().parameters().begin()));
    Rng fresh(5);
    CHECK(r0() == fresh());
    // Errors.
    MatrixF eo = MatrixF::Ones(2, 4), ea = MatrixF::Ones(1, 4);
    CHECK_THROWS_WITH(d1.update(eo, ea, eo, ea), Catch::Contains("gradient penalty or instance noise needs an Rng"));
    reward::DiscriminatorOptions bad;
    bad.grad_penalty = -1.0;
    Rng rng(1);
    CHECK_THROWS_WITH(reward::Discriminator<float>(2, 1, bad, rng), Catch::Contains("grad_penalty must be finite and >= 0"));
    bad.grad_penalty = 1.0;
    bad.grad_penalty_target = std::numeric_limits<double>::infinity();
    CHECK_THROWS_WITH(reward::Discriminator<float>(2, 1, bad, rng), Catch::Contains("grad_penalty_target"));
}

TEST_CASE("Discriminator: label smoothing bounds D's confidence, instance noise flattens its slope",
          "[reward][discriminator]") {
    auto train = [](double smoothing, double noise) {
        reward::DiscriminatorOptions o;
        o.label_smoothing = smoothing;
        o.instance_noise = noise;
        Rng step(5);
        return train_on_clusters(o, step);
    };
    Rng probe(77);
    MatrixF eo, ea, oo, oa;
    draw_cluster(probe, 1.0, 200, eo, ea);
    draw_cluster(probe, -1.0, 200, oo, oa);
    auto plain = train(0.0, 0.0), smooth = train(0.2, 0.0), noisy = train(0.0, 1.0);
    const double p_plain = plain.probability(eo, ea).mean(), p_smooth = smooth.probability(eo, ea).mean();
    const double q_smooth = smooth.probability(oo, oa).mean();
    CAPTURE(p_plain, p_smooth, q_smooth);
    CHECK(p_plain > 0.97);
    CHECK(p_smooth == Approx(0.8).margin(0.06));  // the target 1 - 0.2, not 1
    CHECK(q_smooth == Approx(0.2).margin(0.06));
    const double s_plain = slope_between_clusters(plain), s_noisy = slope_between_clusters(noisy);
    CAPTURE(s_plain, s_noisy);
    CHECK(s_noisy < 0.5 * s_plain);
    CHECK(noisy.probability(eo, ea).mean() > 0.8f);  // still separates
    // Errors.
    Rng rng(1);
    reward::DiscriminatorOptions bad;
    bad.label_smoothing = 0.5;
    CHECK_THROWS_WITH(reward::Discriminator<float>(2, 1, bad, rng), Catch::Contains("label_smoothing must lie in [0, 0.5)"));
    bad.label_smoothing = 0.0;
    bad.instance_noise = -1.0;
    CHECK_THROWS_WITH(reward::Discriminator<float>(2, 1, bad, rng), Catch::Contains("instance_noise must be finite"));
    CHECK_THROWS_WITH(noisy.update(eo, ea, oo, oa), Catch::Contains("instance noise needs an Rng"));
}

TEST_CASE("Discriminator without the action scores a state alike for every action", "[reward][discriminator]") {
    reward::DiscriminatorOptions o;
    o.sees_action = false;
    o.grad_penalty = 10.0;
    o.instance_noise = 0.2;
    Rng step(21);
    reward::DiscriminatorStats last;
    reward::Discriminator<float> d = train_on_clusters(o, step, &last);
    REQUIRE(last.penalised);
    // the clusters differ in the state too, so D(s) still separates them
    Rng data(30);
    MatrixF eo, ea, oo, oa;
    draw_cluster(data, 1.0, 200, eo, ea);
    draw_cluster(data, -1.0, 200, oo, oa);
    REQUIRE(d.probability(eo, ea).mean() > 0.8f);
    REQUIRE(d.probability(oo, oa).mean() < 0.2f);
    // and any action gives the same score
    const MatrixF other_actions = MatrixF::Constant(1, 200, -3.0f);
    REQUIRE(d.logits(eo, other_actions) == d.logits(eo, ea));
    // with the action seen, swapping the expert's action for the others' changes D
    Rng step2(21);
    reward::Discriminator<float> full = train_on_clusters({}, step2);
    REQUIRE((full.logits(eo, other_actions) - full.logits(eo, ea)).cwiseAbs().maxCoeff() > 0.1f);
}

TEST_CASE("Multi-task discriminator separates same-task from other-task pairs", "[reward][multitask]") {
    Rng rng(5);
    const Index K = 3;
    const auto data = synthetic_dataset(K, 6, 40, rng);
    reward::MultiTaskDiscriminatorStats st;
    auto d = trained_multitask({}, data, rng, st);
    CHECK(st.expert_accuracy > 0.9);
    CHECK(st.other_accuracy > 0.9);
    // held-out demos: D(tau_i, pairs of task i) high, D(tau_i, pairs of task j) low
    Rng fresh(77);
    double same = 0, other = 0;
    for (Index i = 0; i < K; ++i) {
        const auto tau = synthetic_demo(i, 40, fresh, K);
        const MatrixF seq = d.make_sequence(tau.observations(), tau.actions());
        for (Index j = 0; j < K; ++j) {
            const auto pairs = synthetic_demo(j, 40, fresh, K);
            const float p = d.probability(seq, pairs.observations().leftCols(40), pairs.actions()).mean();
            (i == j ? same : other) += p;
        }
    }
    same /= K;
    other /= K * (K - 1);
    REQUIRE(same > 0.8);
    REQUIRE(other < 0.2);

    // policy pairs are negatives for every task
    MatrixF pol_obs = MatrixF::Random(2, 200), pol_act = MatrixF::Random(2, 200) * 3.0f;
    for (int i = 0; i < 50; ++i) st = d.update_from(data, &pol_obs, &pol_act, rng);
    REQUIRE(st.other_accuracy > 0.8);

    // the reward model conditions on the target demos
    reward::TargetDiscriminatorReward<float> reward(d, data, 1);
    TransitionBatch<float> b;
    const auto target_pairs = data.task(1).sample_pairs(50, rng);
    b.obs = target_pairs.obs;
    b.act = target_pairs.act;
    b.next_obs = target_pairs.obs;
    const VectorF r = reward.label(b, rng);
    REQUIRE(r.size() == 50);
    REQUIRE(r.mean() > 0.7f);
    reward::TargetDiscriminatorReward<float> mean_reward(d, data, 1, reward::DemoConditioning::MeanOfAll);
    REQUIRE(mean_reward.label(b, rng).mean() > 0.7f);
}

TEST_CASE("Multi-task discriminator: the gradient penalty reaches head and encoder exactly (double)",
          "[reward][multitask][gradcheck]") {
    for (bool sees_action : {true, false}) {
        CAPTURE(sees_action);
        Rng rng(21);
        reward::MultiTaskDiscriminatorOptions o;
        o.lstm_hidden = 3;
        o.lstm_layers = 2;
        o.head_hidden = {5};
        o.grad_penalty = 2.0;
        o.head_sees_action = sees_action;
        reward::MultiTaskDiscriminator<double> d(2, 1, o, rng);
        std::vector<MatrixD> seqs(2, MatrixD(3, 4));
        for (auto& q : seqs) rng.fill_uniform(q, -1, 1);
        std::vector<reward::DiscriminatorGroup<double>> groups(2);
        const Index sizes[2] = {5, 4};
        for (int k = 0; k < 2; ++k) {
            auto& g = groups[static_cast<std::size_t>(k)];
            g.sequence = k;
            g.obs.resize(2, sizes[k]);
            g.act.resize(1, sizes[k]);
            rng.fill_uniform(g.obs, -1, 1);
            rng.fill_uniform(g.act, -1, 1);
            g.labels = VectorD::Zero(sizes[k]);
            for (Index j = 0; j < sizes[k]; j += 2) g.labels(j) = 1;  // mixed order: 3 + 2 and 2 + 2
        }
        const std::span<const MatrixD> sp(seqs);
        auto penalty = [&] {
            Rng r(9);
            return d.penalty_gradient(sp, groups, r);
        };
        REQUIRE(penalty() > 0);
        const VectorD head_g = Eigen::Map<const VectorD>(d.head().gradients().data(), d.head().parameter_count());
        const VectorD enc_g =
            Eigen::Map<const VectorD>(d.encoder().gradients().data(), static_cast<Index>(d.encoder().gradients().size()));
        CHECK(enc_g.norm() > 0);
        CHECK(nn_test::max_rel_error(head_g, nn_test::numeric_gradient(penalty, d.head().parameters())) < 1e-5);
        CHECK(nn_test::max_rel_error(enc_g, nn_test::numeric_gradient(penalty, d.encoder().parameters())) < 1e-5);
    }
    Rng rng(1);
    reward::MultiTaskDiscriminatorOptions bad;
    bad.grad_penalty = -0.1;
    CHECK_THROWS_WITH(reward::MultiTaskDiscriminator<float>(2, 1, bad, rng), Catch::Contains("grad_penalty must be finite"));
}

TEST_CASE("Multi-task discriminator: a penalised update reports its penalty and needs an Rng", "[reward][multitask]") {
    Rng rng(4);
    const auto demos = synthetic_dataset(3, 4, 30, rng);
    reward::MultiTaskDiscriminatorOptions o;
    o.lstm_hidden = 8;
    o.head_hidden = {16};
    o.positives_per_task = 8;
    reward::MultiTaskDiscriminator<float> plain(2, 2, o, rng);
    o.grad_penalty = 10.0;
    reward::MultiTaskDiscriminator<float> pen(2, 2, o, rng);
    CHECK_FALSE(plain.update_from(demos, nullptr, nullptr, rng).penalised);
    const auto st = pen.update_from(demos, nullptr, nullptr, rng);
    CHECK(st.penalised);
    CHECK(st.gradient_penalty > 0.0);
    std::vector<MatrixF> seqs(1, MatrixF::Zero(4, 3));
    std::vector<reward::DiscriminatorGroup<float>> groups(1);
    groups[0].obs = MatrixF::Zero(2, 2);
    groups[0].act = MatrixF::Zero(2, 2);
    groups[0].labels = VectorF(2);
    groups[0].labels << 1, 0;
    CHECK_THROWS_WITH(pen.update(std::span<const MatrixF>(seqs), groups), Catch::Contains("needs an Rng"));
}

TEST_CASE("Multi-task discriminator: label smoothing bounds D's confidence, and noise needs an Rng", "[reward][multitask]") {
    Rng rng(5);
    const auto data = synthetic_dataset(3, 6, 40, rng);
    reward::MultiTaskDiscriminatorOptions o;
    o.label_smoothing = 0.2;
    o.instance_noise = 0.1;
    reward::MultiTaskDiscriminatorStats st;
    auto d = trained_multitask(o, data, rng, st);
    CHECK(st.expert_accuracy > 0.9);
    CHECK(st.other_accuracy > 0.9);
    Rng fresh(77);
    const auto tau = synthetic_demo(1, 40, fresh, 3);
    const auto same = synthetic_demo(1, 40, fresh, 3), other = synthetic_demo(2, 40, fresh, 3);
    const MatrixF seq = d.make_sequence(tau.observations(), tau.actions());
    const float p_same = d.probability(seq, same.observations().leftCols(40), same.actions()).mean();
    const float p_other = d.probability(seq, other.observations().leftCols(40), other.actions()).mean();
    CAPTURE(p_same, p_other);
    CHECK(p_same == Approx(0.8).margin(0.08));  // the target 1 - 0.2
    CHECK(p_other == Approx(0.2).margin(0.08));
    std::vector<MatrixF> seqs(1, MatrixF::Zero(4, 3));
    std::vector<reward::DiscriminatorGroup<float>> groups(1);
    groups[0].obs = MatrixF::Zero(2, 2);
    groups[0].act = MatrixF::Zero(2, 2);
    groups[0].labels = VectorF(2);
    groups[0].labels << 1, 0;
    CHECK_THROWS_WITH(d.update(std::span<const MatrixF>(seqs), groups), Catch::Contains("instance noise needs an Rng"));
    reward::MultiTaskDiscriminatorOptions bad;
    bad.label_smoothing = -0.1;
    CHECK_THROWS_WITH(reward::MultiTaskDiscriminator<float>(2, 2, bad, rng), Catch::Contains("label_smoothing"));
    bad.label_smoothing = 0;
    bad.instance_noise = std::numeric_limits<double>::quiet_NaN();
    CHECK_THROWS_WITH(reward::MultiTaskDiscriminator<float>(2, 2, bad, rng), Catch::Contains("instance_noise"));
}

TEST_CASE("Multi-task discriminator without the action in its head scores a state alike for every action",
          "[reward][multitask]") {
    Rng rng(8);
    const auto data = synthetic_dataset(3, 6, 40, rng);
    reward::MultiTaskDiscriminatorOptions o;
    o.lstm_hidden = 16;
    o.head_hidden = {32, 32};
    o.demo_stride = 4;
    o.positives_per_task = 32;
    o.head_sees_action = false;
    reward::MultiTaskDiscriminator<float> d(2, 2, o, rng);
    const auto all = data.task(0).all_pairs();
    d.fit_input_scaler(all.obs, all.act);
    MatrixF pol_obs = MatrixF::Random(2, 200) * 3.0f, pol_act = MatrixF::Random(2, 200);
    reward::MultiTaskDiscriminatorStats st;
    for (int i = 0; i < 100; ++i) st = d.update_from(data, &pol_obs, &pol_act, rng);
    REQUIRE(std::isfinite(st.loss));
    // policy states spread over [-3, 3]^2 against demo states near their paths: told apart by the state
    REQUIRE(st.other_accuracy > 0.6);
    const auto tau = data.task(1).demos().front();
    const MatrixF seq = d.make_sequence(tau.observations(), tau.actions());
    const MatrixF obs = tau.observations().leftCols(40);
    const VectorF p = d.probability(seq, obs, tau.actions());
    REQUIRE(p == d.probability(seq, obs, MatrixF::Random(2, 40) * 5.0f));
    REQUIRE(p == d.probability(seq, obs, MatrixF::Zero(2, 40)));
    // the paper's head does see it
    o.head_sees_action = true;
    reward::MultiTaskDiscriminator<float> e(2, 2, o, rng);
    e.fit_input_scaler(all.obs, all.act);
    const MatrixF eseq = e.make_sequence(tau.observations(), tau.actions());
    REQUIRE(e.probability(eseq, obs, tau.actions()) != e.probability(eseq, obs, MatrixF::Zero(2, 40)));
}

TEST_CASE("Multi-task discriminator: strided sequences, errors, checkpoints", "[reward][multitask]") {
    Rng rng(2);
    reward::MultiTaskDiscriminatorOptions o;
    o.lstm_hidden = 8;
    o.head_hidden = {16};
    o.demo_stride = 10;
    o.demo_max_length = 20;
    reward::MultiTaskDiscriminator<float> d(2, 2, o, rng);
    REQUIRE(d.make_sequence(MatrixF::Zero(2, 101), MatrixF::Zero(2, 100)).cols() == 10);
    REQUIRE(d.make_sequence(MatrixF::Zero(2, 1001), MatrixF::Zero(2, 1000)).cols() == 20);  // stride grows to 50
    REQUIRE_THROWS_AS(d.make_sequence(MatrixF::Zero(2, 1), MatrixF::Zero(2, 0)), InvalidArgument);
    data::MultiTaskDataset<float> one;
    one.add(synthetic_demo(0, 10, rng, 2));
    REQUIRE_THROWS_WITH(d.update_from(one, nullptr, nullptr, rng), Catch::Contains("no negatives"));
    data::MultiTaskDataset<float> empty;
    REQUIRE_THROWS_AS(d.update_from(empty, nullptr, nullptr, rng), StateError);
    reward::MultiTaskDiscriminatorOptions bad = o;
    bad.policy_negative_fraction = 1.5;
    REQUIRE_THROWS_AS(reward::MultiTaskDiscriminator<float>(2, 2, bad, rng), InvalidArgument);

    const auto data = synthetic_dataset(2, 2, 20, rng);
    d.update_from(data, nullptr, nullptr, rng);
    const auto path = std::filesystem::temp_directory_path() / "mpirl_test_mtd.bin";
    ArchiveWriter w;
    d.save(w, "d");
    w.save(path, "MPIRLTST", 1);
    Rng other(99);
    reward::MultiTaskDiscriminator<float> e(2, 2, o, other);
    ArchiveReader r(path, "MPIRLTST", 1, 1);
    e.load(r, "d");
    const auto tau = data.task(0).demo(0);
    const MatrixF s1 = d.make_sequence(tau.observations(), tau.actions());
    const MatrixF s2 = e.make_sequence(tau.observations(), tau.actions());
    REQUIRE(s1 == s2);
    REQUIRE(d.probability(s1, tau.observations().leftCols(20), tau.actions()) ==
            e.probability(s2, tau.observations().leftCols(20), tau.actions()));
    // continuing training from the checkpoint matches the original bit for bit
    Rng ra(3), rb(3);
    d.update_from(data, nullptr, nullptr, ra);
    e.update_from(data, nullptr, nullptr, rb);
    REQUIRE(d.probability(s1, tau.observations().leftCols(20), tau.actions()) ==
            e.probability(s2, tau.observations().leftCols(20), tau.actions()));
}

TEST_CASE("Proximity pretraining with relabelling orders corridor states by distance", "[reward][proximity]") {
    // 1-D corridor [0, 1]; expert (target) states at the far end, multi-task
    // demos walk from random starts to the end in 50 steps or fewer.
    Rng rng(8);
    const Index T = 50;
    reward::ProximityOptions po;
    po.gamma = 1.0 / T;
    po.relabel_batch = 64;
    po.target_fraction = 0.2;
    reward::ProximityDataset<float> data(1, 1, po);
    for (int i = 0; i < 2; ++i) {
        MatrixF s(1, 10);
        for (Index t = 0; t < 10; ++t) s(0, t) = static_cast<float>(0.9 + 0.01 * t + 0.002 * rng.uniform());
        data.add_target(s, MatrixF::Zero(1, 10));
    }
    for (int i = 0; i < 40; ++i) {
        const double start = rng.uniform(0.0, 0.8);
        MatrixF s(1, T);
        for (Index t = 0; t < T; ++t) s(0, t) = static_cast<float>(start + (1.0 - start) * double(t) / double(T - 1));
        data.add_multitask(s, MatrixF::Zero(1, T));
    }
    reward::ProximityModelOptions mo;
    mo.hidden = {32, 32};
    mo.batch_size = 128;
    reward::ProximityModel<float> p(1, mo, rng);
    MatrixF all(1, 101);
    for (Index i = 0; i <= 100; ++i) all(0, i) = static_cast<float>(i) / 100.0f;
    p.fit_input_scaler(all);
    for (int epoch = 0; epoch < 30; ++epoch) {
        p.train(data, 50, rng);
        data.relabel([&](const MatrixF& s) { return p.predict(s); }, rng);
    }
    const VectorF v = p.predict(all);
    REQUIRE((v.array() <= 0.0f).all());
    REQUIRE((v.array() >= -1.0f).all());
    // monotone on a coarse grid, near 0 at the goal, clearly lower far away
    // (multi-task states in the goal region are not flagged expert during
    // pretraining, so P there sits a little below 0)
    for (Index i = 0; i + 10 <= 90; i += 10) REQUIRE(v(i) < v(i + 10));
    REQUIRE(v(95) > -0.25f);
    REQUIRE(v(0) < v(50));
    REQUIRE(v(50) < v(90));
    REQUIRE(v(0) < -0.4f);
}

TEST_CASE("MPIRL reward combines D and P, with shaping and ablations", "[reward][mpirl]") {
    Rng rng(4);
    const auto data = synthetic_dataset(2, 2, 20, rng);
    auto [d, p] = tiny_reward_models(rng);
    reward::TargetDiscriminatorReward<float> dr(d, data, 0);
    TransitionBatch<float> b;
    b.obs = MatrixF::Random(2, 8);
    b.act = MatrixF::Random(2, 8);
    b.next_obs = MatrixF::Random(2, 8);
    reward::MpirlRewardOptions ro;
    ro.lambda_prox = 0.5;
    reward::MpirlReward<float> r(dr, p, ro);
    Rng a(1), c(1);
    const VectorF full = r.label(b, a);
    const auto t = r.terms(b, c);
    REQUIRE(full.isApprox(t.discriminator + 0.5f * t.proximity));
    REQUIRE(t.proximity.isApprox(p.predict(b.obs)));
    ro.shaping = reward::ProximityShaping::PotentialDifference;
    reward::MpirlReward<float> shaped(dr, p, ro);
    Rng e(1);
    REQUIRE(shaped.terms(b, e).proximity.isApprox(p.predict(b.next_obs) - p.predict(b.obs)));
    ro.use_discriminator = false;
    ro.shaping = reward::ProximityShaping::Additive;
    reward::MpirlReward<float> prox_only(dr, p, ro);
    REQUIRE(prox_only.label(b, e).isApprox(0.5f * p.predict(b.obs)));
    ro.use_proximity = false;
    REQUIRE_THROWS_AS(reward::MpirlReward<float>(dr, p, ro), InvalidArgument);
    ro.use_discriminator = true;
    ro.lambda_prox = -1;
    REQUIRE_THROWS_AS(reward::MpirlReward<float>(dr, p, ro), InvalidArgument);
}

TEST_CASE("MPIRL reward: D's term as probability, -log(1 - D) or logit", "[reward][mpirl]") {
    Rng rng(5);
    const auto data = synthetic_dataset(2, 3, 20, rng);
    auto [d, p] = tiny_reward_models(rng);
    TransitionBatch<float> b;
    b.obs = MatrixF::Random(2, 16) * 3.0f;
    b.act = MatrixF::Random(2, 16) * 3.0f;
    for (auto cond : {reward::DemoConditioning::SampleOne, reward::DemoConditioning::MeanOfAll}) {
        reward::TargetDiscriminatorReward<float> dr(d, data, 0, cond);
        Rng r0(3), r1(3);
        const VectorF prob = dr.probability(b.obs, b.act, r0);
        const VectorF z = dr.logits(b.obs, b.act, r1);  // the same demo drawn under SampleOne
        for (Index i = 0; i < z.size(); ++i) REQUIRE(1.0 / (1.0 + std::exp(-double(z(i)))) == Approx(prob(i)).epsilon(1e-4));
        auto term = [&](reward::DiscriminatorTerm form) {
            reward::MpirlRewardOptions ro;
            ro.disc_term = form;
            reward::MpirlReward<float> r(dr, p, ro);
            Rng g(3);
            return VectorF(r.terms(b, g).discriminator);
        };
        REQUIRE(term(reward::DiscriminatorTerm::Probability).isApprox(prob));
        REQUIRE(term(reward::DiscriminatorTerm::Logit).isApprox(z, 1e-4f));
        const VectorF nl = term(reward::DiscriminatorTerm::NegLogOneMinusD);
        for (Index i = 0; i < nl.size(); ++i) {
            REQUIRE(nl(i) == Approx(-std::log(1.0 - double(prob(i)))).epsilon(1e-3));
            REQUIRE(nl(i) > 0.0f);
        }
    }
}

TEST_CASE("Proximity ensemble: P is the members' mean and the reward subtracts their disagreement",
          "[reward][proximity]") {
    reward::ProximityModelOptions mo;
    mo.hidden = {16};
    MatrixF s = MatrixF::Random(3, 40);
    {  // one member: score() is predict(), and the first network is drawn as before
        Rng a(9), b(9);
        reward::ProximityModel<float> one(3, mo, a);
        mo.ensemble = 3;
        mo.disagreement_penalty = 2.0;
        reward::ProximityModel<float> three(3, mo, b);
        REQUIRE(one.score(s) == one.predict(s));
        REQUIRE(three.ensemble_size() == 3);
        REQUIRE(three.members(s).col(0) == one.predict(s));
        const MatrixF m = three.members(s);
        const VectorF mean = m.rowwise().mean();
        REQUIRE(three.predict(s).isApprox(mean));
        for (Index i = 0; i < s.cols(); ++i) {
            double var = 0.0;
            for (Index k = 0; k < 3; ++k) var += std::pow(double(m(i, k)) - double(mean(i)), 2) / 3.0;
            REQUIRE(three.score(s)(i) == Approx(double(mean(i)) - 2.0 * std::sqrt(var)).margin(1e-5));
        }
        // different initial weights: the members disagree before training
        REQUIRE((m.col(0) - m.col(1)).cwiseAbs().maxCoeff() > 1e-3f);
    }
    // training pulls every member to the labels, and their disagreement shrinks where data is
    Rng rng(10);
    reward::ProximityOptions po;
    po.relabel_batch = 8;
    reward::ProximityDataset<float> data(3, 1, po);
    MatrixF target = MatrixF::Random(3, 30);
    target.row(0).array() += 3.0f;
    data.add_target(target, MatrixF::Zero(1, 30));
    MatrixF other = MatrixF::Random(3, 60);
    other.row(0).array() -= 3.0f;
    data.add_multitask(other, MatrixF::Zero(1, 60));
    mo.ensemble = 4;
    mo.disagreement_penalty = 1.0;
    mo.batch_size = 64;
    reward::ProximityModel<float> ens(3, mo, rng);
    const double sd_before = (ens.predict(target) - ens.score(target)).mean();
    const double loss0 = ens.train(data, 1, rng);
    ens.train(data, 300, rng);
    const double loss = ens.train(data, 20, rng);
    REQUIRE(loss < 0.1 * loss0);
    const MatrixF mt = ens.members(target), mn = ens.members(other);
    INFO("members on target states: min " << mt.minCoeff() << ", mean " << mt.mean() << "; on the others: max "
                                          << mn.maxCoeff());
    // (measured: target states min -0.30, mean -0.15; the others at most -0.87)
    REQUIRE(mt.mean() > -0.25f);
    REQUIRE((mt.array() > -0.45f).all());
    REQUIRE((mn.array() < -0.75f).all());
    REQUIRE((ens.predict(target) - ens.score(target)).mean() < sd_before);
    // checkpoints hold every member
    const auto path = std::filesystem::temp_directory_path() / "mpirl_prox_ensemble.bin";
    {
        ArchiveWriter w;
        ens.save(w, "p");
        w.save(path, "MPIRLTST", 1);
    }
    Rng other_rng(77);
    reward::ProximityModel<float> back(3, mo, other_rng);
    {
        ArchiveReader r(path, "MPIRLTST", 1, 1);
        back.load(r, "p");
    }
    REQUIRE(back.members(target) == ens.members(target));
    mo.ensemble = 2;
    reward::ProximityModel<float> smaller(3, mo, other_rng);
    {
        ArchiveReader r(path, "MPIRLTST", 1, 1);
        smaller.load(r, "p");  // extra members in the file are not read
    }
    mo.ensemble = 5;
    reward::ProximityModel<float> larger(3, mo, other_rng);
    {
        ArchiveReader r(path, "MPIRLTST", 1, 1);
        REQUIRE_THROWS_AS(larger.load(r, "p"), FormatError);
    }
    std::filesystem::remove(path);
    mo.ensemble = 0;
    REQUIRE_THROWS_WITH(reward::ProximityModel<float>(3, mo, rng), Catch::Contains("ensemble"));
    mo.ensemble = 2;
    mo.disagreement_penalty = -1.0;
    REQUIRE_THROWS_WITH(reward::ProximityModel<float>(3, mo, rng), Catch::Contains("disagreement_penalty"));
}

// ---- AIRL's discriminator ----

namespace {

reward::AirlBatch<double> random_airl_batch(Index n, Rng& rng, double shift, bool with_done) {
    reward::AirlBatch<double> b;
    b.obs.resize(3, n);
    b.act.resize(2, n);
    b.next_obs.resize(3, n);
    rng.fill_uniform(b.obs, -1.0 + shift, 1.0 + shift);
    rng.fill_uniform(b.act, -1.0, 1.0);
    rng.fill_uniform(b.next_obs, -1.0 + shift, 1.0 + shift);
    b.log_pi.resize(n);
    for (Index j = 0; j < n; ++j) b.log_pi(j) = rng.uniform(-2.0, 1.0);
    if (with_done) {
        b.done = VectorD::Zero(n);
        for (Index j = 0; j < n; j += 3) b.done(j) = 1.0;
    }
    return b;
}

}  // namespace

TEST_CASE("AIRL discriminator: gradients of g and h match finite differences (double)", "[reward][airl][gradcheck]") {
    for (const bool state_only : {false, true}) {
        INFO("state_only " << state_only);
        reward::AirlDiscriminatorOptions o;
        o.g_hidden = {6};
        o.h_hidden = {5};
        o.gamma = 0.9;
        o.state_only = state_only;
        Rng rng(41);
        reward::AirlDiscriminator<double> d(3, 2, o, rng);
        const reward::AirlBatch<double> e = random_airl_batch(7, rng, 0.3, true), p = random_airl_batch(5, rng, -0.3, false);
        d.fit_input_scaler(e.obs, e.act);
        d.loss_and_gradients(e, p);
        for (nn::Mlp<double>* net : {&d.g_network(), &d.h_network()}) {
            const std::vector<double> analytic(net->gradients().begin(), net->gradients().end());
            auto params = net->parameters();
            double worst = 0;
            for (std::size_t k = 0; k < params.size(); ++k) {
                const double keep = params[k], h = 1e-6;
                params[k] = keep + h;
                const double up = d.loss_and_gradients(e, p).loss;
                params[k] = keep - h;
                const double down = d.loss_and_gradients(e, p).loss;
                params[k] = keep;
                worst = std::max(worst, std::abs((up - down) / (2 * h) - analytic[k]));
            }
            CHECK(worst < 1e-7);
        }
    }
}

TEST_CASE("AIRL discriminator: f separates expert from policy transitions, and the logits subtract log pi", "[reward][airl]") {
    reward::AirlDiscriminatorOptions o;
    o.g_hidden = {32};
    o.h_hidden = {32};
    Rng rng(5);
    reward::AirlDiscriminator<float> d(3, 2, o, rng);
    Rng data(6);
    auto batch = [&](double shift) {
        const reward::AirlBatch<double> b = random_airl_batch(64, data, shift, false);
        reward::AirlBatch<float> f{b.obs.cast<float>(), b.act.cast<float>(), b.next_obs.cast<float>(), {},
                           RowVector<float>::Zero(64)};
        return f;
    };
    const reward::AirlBatch<float> e0 = batch(0.5);
    d.fit_input_scaler(e0.obs, e0.act);
    for (int k = 0; k < 300; ++k) d.update(batch(0.5), batch(-0.5));
    const reward::AirlBatch<float> e = batch(0.5), p = batch(-0.5);
    const VectorF fe = d.f(e.obs, e.act, e.next_obs), fp = d.f(p.obs, p.act, p.next_obs);
    CHECK(fe.mean() > fp.mean() + 1.0f);
    reward::AirlBatch<float> shifted = e;
    shifted.log_pi.setConstant(2.0f);
    const VectorF z = d.logits(shifted);
    CHECK((z - (fe.array() - 2.0f).matrix()).cwiseAbs().maxCoeff() < 1e-5f);

    // bad input names what is wrong
    reward::AirlBatch<float> bad = e;
    bad.log_pi.resize(3);
    CHECK_THROWS_AS(d.update(bad, p), ShapeError);
    bad = e;
    bad.next_obs.resize(2, 64);
    CHECK_THROWS_AS(d.update(bad, p), ShapeError);
    bad = e;
    bad.obs(0, 0) = std::numeric_limits<float>::quiet_NaN();
    CHECK_THROWS_AS(d.f(bad.obs, bad.act, bad.next_obs), NumericError);
    reward::AirlDiscriminatorOptions g = o;
    g.gamma = 1.5;
    CHECK_THROWS_AS(reward::AirlDiscriminator<float>(3, 2, g, rng), InvalidArgument);
}
