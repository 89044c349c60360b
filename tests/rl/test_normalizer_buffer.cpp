// The running observation normaliser and the replay buffer with its
// mixture sampler.
#include <catch2/catch.hpp>

#include <mpirl/rl/normalizer.hpp>
#include <mpirl/rl/replay_buffer.hpp>

#include <cmath>
#include <filesystem>
#include <limits>

using namespace mpirl;
using rl::MixSource;
using rl::ObservationNormalizer;
using rl::ReplayBuffer;
using rl::RunningMeanStd;

namespace {

std::filesystem::path temp_path(const char* name) { return std::filesystem::temp_directory_path() / name; }

}  // namespace

TEST_CASE("RunningMeanStd: batched updates equal the statistics of all data", "[rl][normalizer]") {
    Rng rng(3);
    MatrixD all(3, 500);
    rng.fill_normal(all);
    all.row(0).array() = all.row(0).array() * 4.0 + 2.0;
    all.row(2).array() *= 0.01;
    RunningMeanStd s(3, 1e-12);
    s.update(all.leftCols(1));
    s.update(all.middleCols(1, 199));
    s.update(all.rightCols(300));
    const Eigen::VectorXd mean = all.rowwise().mean();
    const Eigen::VectorXd var = (all.colwise() - mean).array().square().rowwise().mean();
    REQUIRE((s.mean() - mean).norm() < 1e-9);
    REQUIRE(((s.var() - var).array() / var.array()).abs().maxCoeff() < 1e-8);
    REQUIRE(s.count() == Approx(500.0));
    REQUIRE_THROWS_AS(s.update(MatrixD::Zero(2, 4)), ShapeError);
    MatrixD bad = MatrixD::Zero(3, 2);
    bad(1, 1) = std::numeric_limits<double>::quiet_NaN();
    REQUIRE_THROWS_AS(s.update(bad), NumericError);
    REQUIRE(s.count() == Approx(500.0));  // unchanged by the failed update
}

TEST_CASE("RunningMeanStd: a weighted mixture equals the statistics of the streams repeated to its weights",
          "[rl][normalizer]") {
    Rng rng(5);
    MatrixD a(2, 3), b(2, 6);
    rng.fill_normal(a);
    rng.fill_normal(b);
    a.row(1).array() += 3.0;  // the two streams differ in mean, so the cross term counts
    RunningMeanStd sa(2, 1e-12), sb(2, 1e-12);
    sa.update(a);
    sb.update(b);
    // Half and half: a's three samples twice against b's six once.
    RunningMeanStd repeated(2, 1e-12);
    repeated.update(a);
    repeated.update(a);
    repeated.update(b);
    const RunningMeanStd half = RunningMeanStd::mixture(sa, sb, 0.5);
    CHECK((half.mean() - repeated.mean()).norm() < 1e-9);
    CHECK((half.var() - repeated.var()).norm() < 1e-9);
    CHECK(half.count() == Approx(9.0));
    // The weights of the counts: both streams together.
    RunningMeanStd both(2, 1e-12);
    both.update(a);
    both.update(b);
    const RunningMeanStd by_count = RunningMeanStd::mixture(sa, sb, 3.0 / 9.0);
    CHECK((by_count.mean() - both.mean()).norm() < 1e-9);
    CHECK((by_count.var() - both.var()).norm() < 1e-9);
    CHECK((RunningMeanStd::mixture(sa, sb, 1.0).var() - sa.var()).norm() < 1e-12);
    CHECK_THROWS_AS(RunningMeanStd::mixture(sa, RunningMeanStd(3), 0.5), ShapeError);
    CHECK_THROWS_WITH(RunningMeanStd::mixture(sa, sb, 1.5), Catch::Contains("weight_a must lie in [0, 1]"));
    CHECK_THROWS_AS(RunningMeanStd::mixture(sa, sb, std::numeric_limits<double>::quiet_NaN()), InvalidArgument);

    // A normaliser takes such statistics even when frozen, and refuses a wrong dimension.
    ObservationNormalizer<double> norm(2);
    norm.freeze();
    norm.force_set(half);
    CHECK((norm.stats().mean() - half.mean()).norm() == 0.0);
    const MatrixD at_mean = half.mean();
    CHECK(norm.normalize(at_mean).cwiseAbs().maxCoeff() < 1e-12);
    CHECK_THROWS_AS(norm.force_set(RunningMeanStd(3)), ShapeError);
    rl::NormalizerOptions disabled;
    disabled.enabled = false;
    ObservationNormalizer<double> off(2, disabled);
    off.force_set(half);  // disabled: a no-op
    CHECK(off.stats().mean().norm() == 0.0);
}

TEST_CASE("RunningMeanStd: widened to cover another stream, each feature's variance rises only where needed",
          "[rl][normalizer]") {
    // Feature 0: the other stream sits inside base's spread (unchanged). Feature 1: far off base's centre (the
    // offset counts). Feature 2: constant in base, spread in the other (the other's variance counts).
    MatrixD base(3, 4), other(3, 2);
    base << -1, 1, -1, 1, 0, 0, 2, 2, 5, 5, 5, 5;
    other << 0.5, -0.5, 11, 13, 4, 6;
    RunningMeanStd sb(3, 1e-12), so(3, 1e-12);
    sb.update(base);
    so.update(other);
    const RunningMeanStd w = RunningMeanStd::widened_to_cover(sb, so);
    CHECK((w.mean() - sb.mean()).norm() == 0.0);  // base's centre
    CHECK(w.var()(0) == Approx(1.0));             // base's: 0.25 < 1
    CHECK(w.var()(1) == Approx(1.0 + 11.0 * 11.0));  // other's variance 1 plus (12 - 1)^2
    CHECK(w.var()(2) == Approx(1.0));                // other's variance 1 about base's mean 5, against base's ~0
    CHECK(w.count() == Approx(6.0));
    CHECK_THROWS_AS(RunningMeanStd::widened_to_cover(sb, RunningMeanStd(2)), ShapeError);
}

TEST_CASE("ObservationNormalizer: standardises, clips at 10, freezes, saves", "[rl][normalizer]") {
    ObservationNormalizer<float> norm(2);
    MatrixF data(2, 4);
    data << 1, 2, 3, 4, 10, 10, 10, 10;
    norm.update(data);
    MatrixF x(2, 2);
    x << 2.5f, 1000.f, 10.f, 11.f;
    const MatrixF y = norm.normalize(x);
    REQUIRE(y(0, 0) == Approx(0.0).margin(1e-4));
    REQUIRE(y(0, 1) == Approx(10.0));            // clipped
    // SB3's prior (count 1e-4, mean 0, var 1) keeps a constant feature's variance above zero.
    const double m1 = norm.stats().mean()(1), v1 = norm.stats().var()(1);
    REQUIRE(m1 == Approx(40.0 / 4.0001));
    REQUIRE(y(1, 0) == Approx((10.0 - m1) / std::sqrt(v1 + 1e-8)).epsilon(1e-2));  // float cancellation in x - mean
    REQUIRE(y(1, 1) == Approx(10.0));            // and clipped
    const double before = norm.stats().count();
    norm.freeze();
    norm.update(data);
    REQUIRE(norm.stats().count() == before);
    norm.force_update(data);
    REQUIRE(norm.stats().count() > before);

    const auto p = temp_path("mpirl_test_rl_norm.bin");
    {
        ArchiveWriter w;
        norm.save(w, "norm");
        w.save(p, "MPIRLTST", 1);
    }
    ObservationNormalizer<float> back(2);
    ArchiveReader r(p, "MPIRLTST", 1, 1);
    back.load(r, "norm");
    REQUIRE(back.frozen());
    REQUIRE(back.normalize(x) == norm.normalize(x));
    ObservationNormalizer<float> wrong(3);
    ArchiveReader r2(p, "MPIRLTST", 1, 1);
    REQUIRE_THROWS_AS(wrong.load(r2, "norm"), FormatError);
    std::filesystem::remove(p);

    rl::NormalizerOptions off;
    off.enabled = false;
    ObservationNormalizer<float> identity(2, off);
    identity.update(data);
    REQUIRE(identity.normalize(x) == x);
}

TEST_CASE("ReplayBuffer: FIFO overwrite, uniform sampling, checkpoints", "[rl][replay]") {
    ReplayBuffer<float> buf(1, 1, 5);
    for (int k = 0; k < 8; ++k) {
        const MatrixF o = MatrixF::Constant(1, 1, static_cast<float>(k));
        const std::uint8_t term = k == 6;
        buf.add(o, o, o, VectorF::Constant(1, static_cast<float>(k)), std::span<const std::uint8_t>(&term, 1));
    }
    REQUIRE(buf.size() == 5);
    REQUIRE(buf.total_added() == 8);
    REQUIRE(buf.at(0).obs(0, 0) == 3.f);  // 0, 1, 2 were overwritten
    REQUIRE(buf.at(4).obs(0, 0) == 7.f);
    Rng rng(1);
    const auto s = buf.sample(4000, rng);
    std::array<int, 8> hist{};
    for (Index j = 0; j < s.size(); ++j) {
        const int v = static_cast<int>(s.batch.obs(0, j));
        REQUIRE(v >= 3);
        ++hist[static_cast<std::size_t>(v)];
        REQUIRE(s.batch.env_reward(j) == static_cast<float>(v));
        REQUIRE(s.terminal(j) == (v == 6 ? 1.f : 0.f));
    }
    for (int v = 3; v < 8; ++v) REQUIRE(hist[static_cast<std::size_t>(v)] == Approx(800).margin(100));

    const auto p = temp_path("mpirl_test_rl_replay.bin");
    {
        ArchiveWriter w;
        buf.save(w, "buf");
        w.save(p, "MPIRLTST", 1);
    }
    ReplayBuffer<float> back(1, 1, 5);
    ArchiveReader r(p, "MPIRLTST", 1, 1);
    back.load(r, "buf");
    Rng r1(9), r2(9);
    REQUIRE(back.sample(50, r1).batch.obs == buf.sample(50, r2).batch.obs);
    ReplayBuffer<float> small(1, 1, 4);
    ArchiveReader r3(p, "MPIRLTST", 1, 1);
    REQUIRE_THROWS_WITH(small.load(r3, "buf"), Catch::Contains("capacity"));
    std::filesystem::remove(p);

    ReplayBuffer<float> empty(1, 1, 3);
    REQUIRE_THROWS_AS(empty.sample(2, rng), StateError);
    REQUIRE_THROWS_AS(empty.add(MatrixF::Zero(2, 1), MatrixF::Zero(1, 1), MatrixF::Zero(1, 1), VectorF::Zero(1),
                                std::vector<std::uint8_t>{0}),
                      ShapeError);
}

namespace {

// Labels each transition with 100 + its observation and counts the calls.
struct CountingReward {
    int calls = 0;
    Index last_size = 0;
    VectorF label(const TransitionBatch<float>& b, Rng&) {
        ++calls;
        last_size = b.size();
        return (b.obs.row(0).array() + 100.f).matrix().transpose();
    }
};

ReplayBuffer<float> filled(float value, Index n) {
    ReplayBuffer<float> b(1, 1, n);
    const MatrixF o = MatrixF::Constant(1, n, value);
    b.add(o, o, o, VectorF::Zero(n), std::vector<std::uint8_t>(static_cast<std::size_t>(n), 0));
    return b;
}

}  // namespace

TEST_CASE("Mixed batches: fixed proportions, constant or model rewards per source", "[rl][replay]") {
    const auto demos = filled(1.f, 10), replay = filled(2.f, 10), other = filled(3.f, 10);
    std::vector<MixSource<float>> sqil = {{&demos, 0.5, 1.f}, {&replay, 0.4, 0.f}, {&other, 0.1, 0.f}};
    const auto counts = rl::mix_counts<float>(sqil, 256);
    REQUIRE(counts == std::vector<Index>{128, 102, 26});

    CountingReward model;
    Rng rng(2);
    const auto s = rl::sample_mixed<float>(sqil, 256, model, rng);
    REQUIRE(model.calls == 0);  // every source has a constant reward
    for (Index j = 0; j < 256; ++j) {
        const float src = s.batch.obs(0, j);
        REQUIRE(src == (j < 128 ? 1.f : j < 230 ? 2.f : 3.f));
        REQUIRE(s.reward(j) == (src == 1.f ? 1.f : 0.f));
    }

    // Demos rewarded 1, the rest labelled by the model in a single call.
    std::vector<MixSource<float>> mixed = {{&demos, 1.0, 1.f}, {&replay, 3.0, std::nullopt}};
    const auto m = rl::sample_mixed<float>(mixed, 8, model, rng);
    REQUIRE(model.calls == 1);
    REQUIRE(model.last_size == 6);
    REQUIRE(m.reward.head(2) == VectorF::Ones(2));
    REQUIRE(m.reward.tail(6) == VectorF::Constant(6, 102.f));

    const ReplayBuffer<float> none(1, 1, 4);
    std::vector<MixSource<float>> bad = {{&demos, 0.5, 1.f}, {&none, 0.5, 0.f}};
    REQUIRE_THROWS_WITH(rl::sample_mixed<float>(bad, 8, model, rng), Catch::Contains("source 1 is empty"));
    bad[1] = {&replay, -1.0, 0.f};
    REQUIRE_THROWS_AS(rl::mix_counts<float>(bad, 8), InvalidArgument);
}
