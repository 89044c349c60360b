// TaskDataset and MultiTaskDataset: dims checks, seeded sampling, take/split,
// multi-task construction and its errors; the pair FIFO.
#include <catch2/catch.hpp>

#include <mpirl/data/dataset.hpp>
#include <mpirl/data/pair_buffer.hpp>

#include <cmath>
#include <filesystem>
#include <map>

#include "point_env.hpp"

using namespace mpirl;
using mpirl_test::make_trajectory;

namespace {

// Demos whose observations encode (demo, step) so samples can be traced back.
data::Trajectory<double> tagged_demo(Index demo, Index steps, Index task = 0) {
    MatrixD obs(2, steps + 1);
    for (Index t = 0; t <= steps; ++t) obs.col(t) << static_cast<double>(demo), static_cast<double>(t);
    MatrixD act(1, steps);
    for (Index t = 0; t < steps; ++t) act(0, t) = static_cast<double>(100 * demo + t);
    std::vector<bool> flags(static_cast<std::size_t>(steps), false);
    return data::Trajectory<double>(obs, act, VectorD::Zero(steps), flags, flags, demo % 2 == 0, task, 0);
}

}  // namespace

TEST_CASE("TaskDataset: counts demos and transitions, checks dims on insertion", "[data][dataset]") {
    data::TaskDataset<float> d;
    REQUIRE(d.empty());
    REQUIRE(d.task_id() == -1);
    d.add(make_trajectory<float>(5, 1, 1));
    d.add(make_trajectory<float>(7, 1, 2));
    REQUIRE(d.size() == 2);
    REQUIRE(d.num_transitions() == 12);
    REQUIRE(d.obs_dim() == 4);
    REQUIRE(d.act_dim() == 2);
    REQUIRE(d.task_id() == 1);

    REQUIRE_THROWS_AS(d.add(make_trajectory<float>(5, 1, 3, 3, 2)), ShapeError);
    REQUIRE_THROWS_WITH(d.add(make_trajectory<float>(5, 1, 3, 3, 2)),
                        Catch::Contains("demo 2") && Catch::Contains("obs_dim 3") && Catch::Contains("has 4"));
    REQUIRE_THROWS_WITH(d.add(make_trajectory<float>(5, 1, 3, 4, 5)),
                        Catch::Contains("demo 2") && Catch::Contains("act_dim 5") && Catch::Contains("has 2"));
    REQUIRE_THROWS_WITH(d.add(make_trajectory<float>(5, 0, 3)), Catch::Contains("task 0") && Catch::Contains("task 1"));
    REQUIRE_THROWS_WITH(d.add(make_trajectory<float>(0, 1, 3)), Catch::Contains("no steps"));
    REQUIRE(d.size() == 2);  // rejected demos leave the dataset unchanged

    data::TaskDataset<float> fixed(3);
    REQUIRE_THROWS_AS(fixed.add(make_trajectory<float>(5, 1, 3)), InvalidArgument);
    REQUIRE_THROWS_AS(data::TaskDataset<float>(-2), InvalidArgument);
}

TEST_CASE("TaskDataset: sampling from an empty dataset is a StateError", "[data][dataset]") {
    const data::TaskDataset<float> d(4);
    Rng rng(1);
    REQUIRE_THROWS_AS(d.sample_demo(rng), StateError);
    REQUIRE_THROWS_WITH(d.sample_pairs(3, rng), Catch::Contains("task 4") && Catch::Contains("no demos"));
    REQUIRE_THROWS_AS(d.sample_transitions(3, rng), StateError);
    REQUIRE_THROWS_AS(d.all_pairs(), StateError);
}

TEST_CASE("TaskDataset: sampling is deterministic for a seed", "[data][dataset]") {
    data::TaskDataset<double> d;
    for (Index i = 0; i < 5; ++i) d.add(tagged_demo(i, 3 + i));
    Rng a(42), b(42), c(43);
    const auto pa = d.sample_pairs(64, a);
    const auto pb = d.sample_pairs(64, b);
    const auto pc = d.sample_pairs(64, c);
    REQUIRE(pa.obs == pb.obs);
    REQUIRE(pa.act == pb.act);
    REQUIRE(pa.obs != pc.obs);
    REQUIRE(&d.sample_demo(a) == &d.sample_demo(b));
    REQUIRE(a == b);
}

TEST_CASE("TaskDataset: pairs and transitions are consistent samples of the demos", "[data][dataset]") {
    data::TaskDataset<double> d;
    for (Index i = 0; i < 4; ++i) d.add(tagged_demo(i, 2 + 3 * i));
    Rng rng(7);
    const auto b = d.sample_transitions(500, rng);
    REQUIRE(b.obs.rows() == 2);
    REQUIRE(b.obs.cols() == 500);
    REQUIRE(b.act.rows() == 1);
    REQUIRE(b.next_obs.cols() == 500);
    for (Index k = 0; k < 500; ++k) {
        const auto demo = static_cast<Index>(b.obs(0, k));
        const auto t = static_cast<Index>(b.obs(1, k));
        REQUIRE(t < d.demo(demo).length());  // never the final observation as s
        REQUIRE(b.act(0, k) == static_cast<double>(100 * demo + t));
        REQUIRE(b.next_obs(0, k) == static_cast<double>(demo));
        REQUIRE(b.next_obs(1, k) == static_cast<double>(t + 1));
    }
}

TEST_CASE("TaskDataset: pairs are uniform over transitions, demos uniform over demos", "[data][dataset]") {
    // Demo 0 has 1 step, demo 1 has 3: pairs come from demo 0 a quarter of the
    // time; whole demos are drawn half and half.
    data::TaskDataset<double> d;
    d.add(tagged_demo(0, 1));
    d.add(tagged_demo(1, 3));
    Rng rng(2024);
    const Index n = 40000;
    const auto p = d.sample_pairs(n, rng);
    std::map<std::pair<int, int>, Index> counts;
    for (Index k = 0; k < n; ++k) ++counts[{static_cast<int>(p.obs(0, k)), static_cast<int>(p.obs(1, k))}];
    REQUIRE(counts.size() == 4);
    // Each of the 4 transitions: expected n/4 = 10000, binomial sd ~ 87.
    for (const auto& [key, c] : counts) REQUIRE(std::abs(static_cast<double>(c) - n / 4.0) < 500.0);

    Index first = 0;
    for (Index k = 0; k < n; ++k) first += d.sample_demo_index(rng) == 0 ? 1 : 0;
    REQUIRE(std::abs(static_cast<double>(first) - n / 2.0) < 600.0);  // sd = 100
}

TEST_CASE("TaskDataset: all pairs and transitions list every step in demo order", "[data][dataset]") {
    data::TaskDataset<double> d;
    d.add(tagged_demo(0, 2));
    d.add(tagged_demo(1, 3));
    const auto p = d.all_pairs();
    REQUIRE(p.obs.cols() == 5);
    MatrixD expected(2, 5);
    expected << 0, 0, 1, 1, 1, 0, 1, 0, 1, 2;
    REQUIRE(p.obs == expected);
    REQUIRE(p.act(0, 4) == 102.0);
    const auto t = d.all_transitions();
    REQUIRE(t.obs == expected);
    REQUIRE(t.next_obs(1, 1) == 2.0);
    REQUIRE(t.next_obs(1, 4) == 3.0);
}

TEST_CASE("TaskDataset: take and split keep file order", "[data][dataset]") {
    data::TaskDataset<double> d;
    for (Index i = 0; i < 5; ++i) d.add(tagged_demo(i, 2));
    const auto few = d.take(2);
    REQUIRE(few.size() == 2);
    REQUIRE(few.demo(0) == d.demo(0));
    REQUIRE(few.demo(1) == d.demo(1));
    REQUIRE(few.num_transitions() == 4);
    const auto [head, tail] = d.split(3);
    REQUIRE(head.size() == 3);
    REQUIRE(tail.size() == 2);
    REQUIRE(tail.demo(0) == d.demo(3));
    REQUIRE(d.take(0).empty());
    REQUIRE(d.take(5).size() == 5);
    REQUIRE_THROWS_WITH(d.take(6), Catch::Contains("asked for 6") && Catch::Contains("has 5"));
    REQUIRE_THROWS_AS(d.split(-1), InvalidArgument);
    REQUIRE(d.success_rate() == Approx(3.0 / 5.0));
}

TEST_CASE("MultiTaskDataset: routes demos by task and samples per task", "[data][dataset]") {
    data::MultiTaskDataset<double> m;
    m.add(tagged_demo(0, 3, 2));
    m.add(tagged_demo(1, 4, 0));
    m.add(tagged_demo(2, 5, 2));
    REQUIRE(m.num_tasks() == 2);
    REQUIRE(m.task_ids() == std::vector<Index>{0, 2});
    REQUIRE(m.task(2).size() == 2);
    REQUIRE(m.num_demos() == 3);
    REQUIRE(m.num_transitions() == 12);
    REQUIRE(m.obs_dim() == 2);
    REQUIRE(m.act_dim() == 1);

    Rng rng(3);
    const auto p = m.sample_pairs(2, 200, rng);
    for (Index k = 0; k < 200; ++k) REQUIRE((p.obs(0, k) == 0.0 || p.obs(0, k) == 2.0));
    REQUIRE(m.sample_demo(0, rng) == m.task(0).demo(0));
    const auto tr = m.sample_transitions(0, 10, rng);
    REQUIRE(tr.obs.row(0).isZero() == false);  // demo tag 1 for task 0
    bool saw[3] = {false, false, false};
    for (int i = 0; i < 100; ++i) saw[m.sample_task(rng)] = true;
    REQUIRE(saw[0]);
    REQUIRE_FALSE(saw[1]);
    REQUIRE(saw[2]);

    const auto others = m.without(2);
    REQUIRE(others.task_ids() == std::vector<Index>{0});
    REQUIRE(m.select({2}).num_demos() == 2);

    data::MultiTaskDataset<double> merged;
    merged.merge(m);
    merged.merge(m);
    REQUIRE(merged.task(2).size() == 4);
}

TEST_CASE("sample_pairs_over: tasks weigh the same whatever their size, other tasks never", "[data][dataset]") {
    data::MultiTaskDataset<double> m;
    m.add(tagged_demo(0, 3, 0));  // task 0: 3 pairs
    for (Index d = 1; d <= 3; ++d) m.add(tagged_demo(d, 10, 2));  // task 2: 30 pairs
    m.add(tagged_demo(4, 10, 5));  // task 5: not listed
    Rng rng(11);
    MatrixD obs, act;
    const Index n = 4000;
    data::sample_pairs_over(m, {0, 2}, n, rng, obs, act);
    REQUIRE(obs.rows() == 2);
    REQUIRE(obs.cols() == n);
    REQUIRE(act.cols() == n);
    Index from_task0 = 0;
    for (Index k = 0; k < n; ++k) {
        const double demo = obs(0, k);
        REQUIRE(demo != 4.0);                                       // task 5 is never drawn
        REQUIRE(act(0, k) == 100.0 * demo + obs(1, k));             // a pair of one step of one demo
        from_task0 += demo == 0.0 ? 1 : 0;
    }
    // Uniform over tasks (1/2 each), not over pairs (3/33 for task 0).
    CHECK(static_cast<double>(from_task0) / n == Approx(0.5).margin(0.05));

    Rng again(11);
    MatrixD obs2, act2;
    data::sample_pairs_over(m, {0, 2}, n, again, obs2, act2);
    REQUIRE(obs2 == obs);
    REQUIRE_THROWS_AS(data::sample_pairs_over(m, {}, 3, again, obs2, act2), StateError);
}

TEST_CASE("MultiTaskDataset: errors name the task and the mismatch", "[data][dataset]") {
    data::MultiTaskDataset<float> m;
    Rng rng(1);
    REQUIRE_THROWS_AS(m.sample_task(rng), StateError);
    REQUIRE_THROWS_WITH(m.task(0), Catch::Contains("no demos of task 0") && Catch::Contains("none"));
    m.add(make_trajectory<float>(4, 1, 1));
    REQUIRE_THROWS_WITH(m.sample_pairs(3, 8, rng), Catch::Contains("task 3") && Catch::Contains("tasks present: 1"));
    REQUIRE_THROWS_WITH(m.add(make_trajectory<float>(4, 2, 1, 5, 2)),
                        Catch::Contains("task 2") && Catch::Contains("obs_dim 5") && Catch::Contains("has 4"));
    REQUIRE_THROWS_AS(m.add(make_trajectory<float>(4, 1, 1, 4, 3)), ShapeError);
    REQUIRE_THROWS_WITH(m.add(data::TaskDataset<float>(5)), Catch::Contains("task 5") && Catch::Contains("empty"));
    REQUIRE_THROWS_AS(m.without(7), InvalidArgument);
    REQUIRE(m.num_tasks() == 1);
}

TEST_CASE("PairBuffer: a FIFO of pairs, or the latest batch only with replace()", "[data][pairs]") {
    auto batch = [](Index n, double tag) {
        MatrixD o = MatrixD::Constant(2, n, tag), a = MatrixD::Constant(1, n, -tag);
        for (Index j = 0; j < n; ++j) o(1, j) = static_cast<double>(j);
        return std::pair{o, a};
    };
    data::PairBuffer<double> b(2, 1, 5);
    const auto [o1, a1] = batch(4, 1.0);
    const auto [o2, a2] = batch(3, 2.0);
    b.add(o1, a1);
    b.add(o2, a2);
    REQUIRE(b.size() == 5);  // the two oldest pairs of the first batch were dropped
    REQUIRE((b.observations().row(0).array() == 1.0).count() == 2);
    b.replace(o2, a2);
    REQUIRE(b.size() == 3);
    REQUIRE(b.observations() == o2);
    REQUIRE(b.actions() == a2);
    Rng rng(1);
    MatrixD so, sa;
    b.sample(50, rng, so, sa);
    REQUIRE((so.row(0).array() == 2.0).all());
    // a batch larger than the capacity grows it, and a checkpoint keeps it whole
    const auto [o3, a3] = batch(8, 3.0);
    b.replace(o3, a3);
    REQUIRE(b.capacity() == 8);
    REQUIRE(b.observations() == o3);
    const auto path = std::filesystem::temp_directory_path() / "mpirl_test_pairs.bin";
    ArchiveWriter w;
    b.save(w, "b");
    w.save(path, "MPIRLTST", 1);
    data::PairBuffer<double> back(2, 1, 5);
    ArchiveReader r(path, "MPIRLTST", 1, 1);
    back.load(r, "b");
    REQUIRE(back.observations() == o3);
    REQUIRE(back.actions() == a3);
    std::filesystem::remove(path);
    REQUIRE_THROWS_AS(b.replace(MatrixD::Zero(3, 2), MatrixD::Zero(1, 2)), ShapeError);
    REQUIRE_THROWS_AS(b.replace(MatrixD::Zero(2, 2), MatrixD::Zero(1, 3)), ShapeError);
}
