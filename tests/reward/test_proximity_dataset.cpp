// Proximity dataset: initial labels, backward relabelling (paper Eq. 3) on
// hand-built trajectories, both relabel modes, expert flags, sampling, FIFO
// bound, checkpoint round trip and bad input.
#include <catch2/catch.hpp>

#include <mpirl/reward/proximity_dataset.hpp>

#include <cmath>
#include <filesystem>

using namespace mpirl;
using Dataset = reward::ProximityDataset<double>;

namespace {

// A 1-D "corridor" trajectory: state t holds the value t.
MatrixD corridor(Index n, double offset = 0.0) {
    MatrixD s(1, n);
    for (Index t = 0; t < n; ++t) s(0, t) = offset + static_cast<double>(t);
    return s;
}
MatrixD zeros_act(Index n) { return MatrixD::Zero(1, n); }

reward::ProximityOptions opts(double gamma, reward::RelabelMode mode = reward::RelabelMode::Overwrite) {
    reward::ProximityOptions o;
    o.gamma = gamma;
    o.mode = mode;
    o.relabel_batch = 1;
    return o;
}

}  // namespace

TEST_CASE("Proximity: initial labels are 0 for target demos and -1 for multi-task demos", "[reward][proximity]") {
    Dataset d(1, 1, opts(0.1));
    d.add_target(corridor(3), zeros_act(3));
    d.add_multitask(corridor(4), zeros_act(4));
    REQUIRE(d.num_states() == 7);
    REQUIRE(d.num_target_states() == 3);
    REQUIRE(d.trajectory(0).labels.isZero());
    REQUIRE(d.trajectory(1).labels.isApproxToConstant(-1.0));
    REQUIRE(d.trajectory(0).expert == std::vector<std::uint8_t>{1, 1, 1});
    REQUIRE(d.trajectory(1).expert == std::vector<std::uint8_t>{0, 0, 0, 0});
}

TEST_CASE("Proximity: an expert anchor labels earlier states -gamma*k and is flagged for good",
          "[reward][proximity]") {
    Dataset d(1, 1, opts(0.25));
    d.add_multitask(corridor(6), zeros_act(6));
    d.relabel_from(0, 3, /*expert*/ true, -0.9);
    const auto& tr = d.trajectory(0);
    // states 0..3: -0.75, -0.5, -0.25, 0; states 4, 5 untouched at -1
    REQUIRE(tr.labels(3) == 0.0);
    REQUIRE(tr.labels(2) == Approx(-0.25));
    REQUIRE(tr.labels(1) == Approx(-0.5));
    REQUIRE(tr.labels(0) == Approx(-0.75));
    REQUIRE(tr.labels(4) == -1.0);
    REQUIRE(tr.labels(5) == -1.0);
    REQUIRE(tr.expert[3] == 1);
    // a later non-expert prediction at the flagged state does not move it
    d.relabel_from(0, 3, false, -0.6);
    REQUIRE(tr.labels(3) == 0.0);
    REQUIRE(tr.labels(0) == Approx(-0.75));
}

TEST_CASE("Proximity: a predicted anchor propagates backwards and clips at -1", "[reward][proximity]") {
    Dataset d(1, 1, opts(0.3));
    d.add_multitask(corridor(6), zeros_act(6));
    d.relabel_from(0, 5, false, -0.2);
    const auto& tr = d.trajectory(0);
    REQUIRE(tr.labels(5) == Approx(-0.2));
    REQUIRE(tr.labels(4) == Approx(-0.5));
    REQUIRE(tr.labels(3) == Approx(-0.8));
    REQUIRE(tr.labels(2) == -1.0);  // -1.1 clipped
    REQUIRE(tr.labels(1) == -1.0);
    REQUIRE(tr.labels(0) == -1.0);
    REQUIRE(tr.expert[5] == 0);
    // predictions outside [-1, 0] are clamped before use
    d.relabel_from(0, 1, false, 0.7);
    REQUIRE(tr.labels(1) == 0.0);
    REQUIRE(tr.labels(0) == Approx(-0.3));
}

TEST_CASE("Proximity: overwrite mode replaces, keep-max mode keeps the better label", "[reward][proximity]") {
    for (auto mode : {reward::RelabelMode::Overwrite, reward::RelabelMode::KeepMax}) {
        Dataset d(1, 1, opts(0.1, mode));
        d.add_multitask(corridor(5), zeros_act(5));
        d.relabel_from(0, 4, true, 0.0);  // labels -0.4 .. 0
        d.relabel_from(0, 2, false, -0.9);  // a worse estimate at state 2
        const auto& tr = d.trajectory(0);
        if (mode == reward::RelabelMode::Overwrite) {
            REQUIRE(tr.labels(2) == Approx(-0.9));
            REQUIRE(tr.labels(1) == Approx(-1.0));
            REQUIRE(tr.labels(0) == Approx(-1.0));
        } else {
            REQUIRE(tr.labels(2) == Approx(-0.2));
            REQUIRE(tr.labels(1) == Approx(-0.3));
            REQUIRE(tr.labels(0) == Approx(-0.4));
        }
        REQUIRE(tr.labels(4) == 0.0);
    }
}

TEST_CASE("Proximity: frozen expert states keep 0 and restart the count", "[reward][proximity]") {
    for (bool restart : {true, false}) {
        reward::ProximityOptions o = opts(0.1);
        o.restart_at_expert = restart;
        Dataset d(1, 1, o);
        d.add_multitask(corridor(6), zeros_act(6));
        d.relabel_from(0, 2, true, 0.0);    // state 2 expert
        d.relabel_from(0, 5, false, -0.5);  // anchor at 5 with P = -0.5
        const auto& tr = d.trajectory(0);
        REQUIRE(tr.labels(4) == Approx(-0.6));
        REQUIRE(tr.labels(3) == Approx(-0.7));
        REQUIRE(tr.labels(2) == 0.0);
        if (restart) {
            REQUIRE(tr.labels(1) == Approx(-0.1));
            REQUIRE(tr.labels(0) == Approx(-0.2));
        } else {
            REQUIRE(tr.labels(1) == Approx(-0.9));
            REQUIRE(tr.labels(0) == Approx(-1.0));
        }
    }
}

TEST_CASE("Proximity: target demos are never relabelled", "[reward][proximity]") {
    Dataset d(1, 1, opts(0.1));
    d.add_target(corridor(4), zeros_act(4));
    d.relabel_from(0, 3, false, -1.0);
    REQUIRE(d.trajectory(0).labels.isZero());
    Rng rng(1);
    // relabel() draws only non-target trajectories: with none, nothing happens
    REQUIRE(d.relabel([](const MatrixD& s) { return VectorD::Constant(s.cols(), -1.0); }, rng) == 0);
    REQUIRE(d.trajectory(0).labels.isZero());
}

TEST_CASE("Proximity: retested flags are dropped when D no longer calls the anchor expert", "[reward][proximity]") {
    Dataset d(1, 1, opts(0.25));
    d.add_multitask(corridor(6), zeros_act(6));
    d.relabel_from(0, 3, true, -0.9, /*retest*/ true);
    const auto& tr = d.trajectory(0);
    REQUIRE(tr.expert[3] == 1);
    d.relabel_from(0, 3, true, -0.9, true);  // still expert: kept
    REQUIRE(tr.expert[3] == 1);
    REQUIRE(tr.labels(3) == 0.0);
    d.relabel_from(0, 3, false, -0.6, true);  // D says no: unflagged, anchored at P's prediction
    REQUIRE(tr.expert[3] == 0);
    REQUIRE(tr.labels(3) == Approx(-0.6));
    REQUIRE(tr.labels(2) == Approx(-0.85));
    REQUIRE(tr.labels(0) == -1.0);
    REQUIRE(d.num_flagged() == 0);
    d.relabel_from(0, 3, true, -0.5, true);
    REQUIRE_THROWS_AS(d.relabel_from(0, 3, false, std::nan(""), true), NumericError);

    // through relabel(): with retest_flags a pass whose D flags nothing clears
    // the flags it draws; without, and in relabelling without D, flags stay
    for (bool retest : {false, true}) {
        reward::ProximityOptions o = opts(0.25);
        o.relabel_batch = 64;
        o.retest_flags = retest;
        Dataset e(1, 1, o);
        e.add_multitask(corridor(4), zeros_act(4));
        Rng rng(5);
        auto p = [](const MatrixD& s) { return VectorD::Constant(s.cols(), -0.5); };
        auto all = [](const MatrixD& s, const MatrixD&) { return std::vector<std::uint8_t>(static_cast<std::size_t>(s.cols()), 1); };
        auto none = [](const MatrixD& s, const MatrixD&) { return std::vector<std::uint8_t>(static_cast<std::size_t>(s.cols()), 0); };
        REQUIRE(e.relabel(p, all, rng) == 4);
        REQUIRE(e.num_flagged() == 4);
        e.relabel(p, rng);  // no D: the flags are not tested
        REQUIRE(e.num_flagged() == 4);
        REQUIRE(e.relabel(p, none, rng) == 0);
        REQUIRE(e.num_flagged() == (retest ? 0 : 4));
        if (retest) REQUIRE(e.trajectory(0).labels(3) == Approx(-0.5));
    }
}

TEST_CASE("Proximity: relabel() anchors at a drawn state using batched predictions", "[reward][proximity]") {
    reward::ProximityOptions o = opts(0.05);
    o.relabel_batch = 16;
    Dataset d(1, 1, o);
    d.add_multitask(corridor(20), zeros_act(20));
    d.add_multitask(corridor(20, 100.0), zeros_act(20));
    Rng rng(3);
    Index calls = 0;
    // P predicts -0.5 everywhere; D calls states >= 115 expert
    const Index flagged = d.relabel(
        [&](const MatrixD& s) {
            ++calls;
            REQUIRE(s.cols() == 16);
            return VectorD::Constant(s.cols(), -0.5);
        },
        [](const MatrixD& s, const MatrixD&) {
            std::vector<std::uint8_t> f(static_cast<std::size_t>(s.cols()));
            for (Index j = 0; j < s.cols(); ++j) f[static_cast<std::size_t>(j)] = s(0, j) >= 115.0;
            return f;
        },
        rng);
    REQUIRE(calls == 1);
    // every label is either untouched (-1), or on a -0.5 - 0.05k chain, or on a 0 - 0.05k chain
    Index expert_count = 0;
    for (Index i = 0; i < 2; ++i) {
        const auto& tr = d.trajectory(i);
        for (Index t = 0; t < 20; ++t) {
            const double l = tr.labels(t);
            REQUIRE(l <= 0.0);
            REQUIRE(l >= -1.0);
            if (tr.expert[static_cast<std::size_t>(t)]) {
                ++expert_count;
                REQUIRE(l == 0.0);
                REQUIRE(tr.states(0, t) >= 115.0);
            }
        }
    }
    REQUIRE(expert_count == flagged);
    REQUIRE(flagged > 0);
}

TEST_CASE("Proximity: sampling mixes target states at the set fraction", "[reward][proximity]") {
    reward::ProximityOptions o = opts(0.1);
    o.target_fraction = 0.25;
    Dataset d(1, 1, o);
    d.add_target(corridor(10, 1000.0), zeros_act(10));
    d.add_multitask(corridor(500), zeros_act(500));
    Rng rng(9);
    MatrixD s;
    VectorD l;
    d.sample(4000, rng, s, l);
    const double frac = (s.array() >= 1000.0).cast<double>().mean();
    REQUIRE(frac == Approx(0.25).margin(0.03));
    for (Index j = 0; j < s.cols(); ++j) REQUIRE(l(j) == (s(0, j) >= 1000.0 ? 0.0 : -1.0));
    // same seed, same batch
    Rng rng2(9);
    MatrixD s2;
    VectorD l2;
    d.sample(4000, rng2, s2, l2);
    REQUIRE(s == s2);
}

TEST_CASE("Proximity: the policy FIFO drops the oldest segments beyond capacity", "[reward][proximity]") {
    reward::ProximityOptions o = opts(0.1);
    o.policy_capacity = 25;
    Dataset d(1, 1, o);
    d.add_multitask(corridor(5), zeros_act(5));
    for (int k = 0; k < 4; ++k) d.add_policy(corridor(10, 10.0 * k), zeros_act(10), VectorD::Constant(10, -0.3));
    REQUIRE(d.num_policy_states() == 20);
    REQUIRE(d.num_trajectories() == 3);
    REQUIRE(d.trajectory(0).source == reward::ProximitySource::MultiTask);
    REQUIRE(d.trajectory(1).states(0, 0) == 20.0);  // segments 0 and 1 dropped
    REQUIRE(d.trajectory(2).labels.isApproxToConstant(-0.3));
}

TEST_CASE("Proximity: policy states start at P's prediction, or at -1 with the minimum label",
          "[reward][proximity]") {
    Dataset paper(1, 1, opts(0.1));
    paper.add_policy(corridor(4), zeros_act(4), VectorD::Constant(4, -0.3));
    REQUIRE(paper.trajectory(0).labels.isApproxToConstant(-0.3));
    reward::ProximityOptions o = opts(0.1);
    o.policy_label = reward::PolicyLabel::Minimum;
    Dataset d(1, 1, o);
    d.add_policy(corridor(4), zeros_act(4), VectorD::Constant(4, -0.3));
    REQUIRE(d.trajectory(0).labels.isApproxToConstant(-1.0));
    // relabelling still raises them from an expert anchor, one gamma per step back
    d.relabel_from(0, 2, /*expert*/ true, -1.0);
    REQUIRE(d.trajectory(0).labels(2) == 0.0);
    REQUIRE(d.trajectory(0).labels(0) == Approx(-0.2));
    REQUIRE(d.trajectory(0).labels(3) == -1.0);
    // the labels' shape is still checked
    REQUIRE_THROWS_AS(d.add_policy(corridor(4), zeros_act(4), VectorD::Constant(3, -0.3)), ShapeError);
}

TEST_CASE("Proximity: the probes sample policy states with their labels and count the flagged states",
          "[reward][proximity]") {
    Dataset d(1, 1, opts(0.1));
    d.add_target(corridor(3), zeros_act(3));
    d.add_multitask(corridor(5, 100.0), zeros_act(5));
    Rng rng(3);
    MatrixD s;
    VectorD l;
    REQUIRE_THROWS_AS(d.sample_policy(8, rng, s, l), StateError);
    d.add_policy(corridor(4, 200.0), zeros_act(4), VectorD::Constant(4, -0.5));
    d.add_policy(corridor(2, 300.0), zeros_act(2), VectorD::Constant(2, -0.25));
    REQUIRE(d.num_flagged() == 0);  // target states are not counted
    d.relabel_from(1, 2, /*expert*/ true, -1.0);
    d.relabel_from(2, 3, /*expert*/ true, -1.0);
    REQUIRE(d.num_flagged() == 2);
    d.sample_policy(400, rng, s, l);
    REQUIRE(s.cols() == 400);
    bool seen_second = false;
    for (Index j = 0; j < s.cols(); ++j) {
        REQUIRE(s(0, j) >= 200.0);  // never a target or pool state
        if (s(0, j) >= 300.0) {
            seen_second = true;
            REQUIRE(l(j) == -0.25);
        } else {
            const Index t = static_cast<Index>(s(0, j) - 200.0);
            REQUIRE(l(j) == Approx(d.trajectory(2).labels(t)));
        }
    }
    REQUIRE(seen_second);
    REQUIRE_THROWS_AS(d.sample_policy(0, rng, s, l), InvalidArgument);
}

TEST_CASE("Proximity: checkpoint round trip restores labels and flags", "[reward][proximity]") {
    Dataset d(1, 1, opts(0.1));
    d.add_target(corridor(3), zeros_act(3));
    d.add_multitask(corridor(6), zeros_act(6));
    d.relabel_from(1, 4, true, 0.0);
    const auto path = std::filesystem::temp_directory_path() / "mpirl_test_prox.bin";
    ArchiveWriter w;
    d.save(w, "prox");
    w.save(path, "MPIRLTST", 1);
    Dataset e(1, 1, opts(0.1));
    ArchiveReader r(path, "MPIRLTST", 1, 1);
    e.load(r, "prox");
    REQUIRE(e.num_states() == 9);
    REQUIRE(e.num_target_states() == 3);
    REQUIRE(e.trajectory(1).labels == d.trajectory(1).labels);
    REQUIRE(e.trajectory(1).expert == d.trajectory(1).expert);
    Dataset wrong(2, 1, opts(0.1));
    ArchiveReader r2(path, "MPIRLTST", 1, 1);
    REQUIRE_THROWS_AS(wrong.load(r2, "prox"), FormatError);
}

TEST_CASE("Proximity: bad input raises clear errors", "[reward][proximity]") {
    REQUIRE_THROWS_AS(Dataset(0, 1), InvalidArgument);
    reward::ProximityOptions bad;
    bad.gamma = 0.0;
    REQUIRE_THROWS_WITH(Dataset(1, 1, bad), Catch::Contains("gamma"));
    Dataset d(2, 1, opts(0.1));
    REQUIRE_THROWS_AS(d.add_multitask(MatrixD::Zero(3, 4), zeros_act(4)), ShapeError);
    REQUIRE_THROWS_AS(d.add_multitask(MatrixD::Zero(2, 4), zeros_act(3)), ShapeError);
    REQUIRE_THROWS_AS(d.add_multitask(MatrixD::Zero(2, 0), zeros_act(0)), InvalidArgument);
    MatrixD nan = MatrixD::Zero(2, 2);
    nan(1, 1) = std::numeric_limits<double>::quiet_NaN();
    REQUIRE_THROWS_AS(d.add_multitask(nan, zeros_act(2)), NumericError);
    Rng rng(1);
    MatrixD s;
    VectorD l;
    REQUIRE_THROWS_AS(d.sample(4, rng, s, l), StateError);
    d.add_multitask(MatrixD::Zero(2, 3), zeros_act(3));
    REQUIRE_THROWS_AS(d.relabel_from(0, 3, false, -0.5), InvalidArgument);
    REQUIRE_THROWS_AS(d.relabel_from(0, 1, false, std::nan("")), NumericError);
}
