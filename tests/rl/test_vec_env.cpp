// The vectorised environment: lockstep stepping, auto-reset with the final
// observation kept, episode recording, thread-count independence, errors
// naming the environment at fault, and checkpoints.
#include <catch2/catch.hpp>

#include <mpirl/envs/sanity.hpp>
#include <mpirl/rl/trajectory.hpp>
#include <mpirl/rl/vec_env.hpp>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <string>
#include <vector>

using namespace mpirl;
using envs::PointGoal;
using envs::PointGoalOptions;
using rl::VecEnv;

namespace {

PointGoalOptions short_episodes(Index horizon) {
    PointGoalOptions o;
    o.horizon = horizon;
    return o;
}

MatrixF fixed_actions(Index n, int t) {
    MatrixF a(2, n);
    for (Index i = 0; i < n; ++i) {
        a(0, i) = std::sin(0.3f * static_cast<float>(t + i));
        a(1, i) = std::cos(0.7f * static_cast<float>(t * i + 1));
    }
    return a;
}

// Returns a NaN observation from step `bad_step` on (never when bad_step < 0).
struct BrokenEnv {
    using Scalar = float;
    int bad_step = -1;
    int t = 0;
    Index obs_dim() const { return 1; }
    Index act_dim() const { return 1; }
    VectorF reset(Rng&) {
        t = 0;
        return VectorF::Zero(1);
    }
    StepResult<float> step(const VectorF&) {
        ++t;
        const float v = t == bad_step ? std::numeric_limits<float>::quiet_NaN() : 0.f;
        return {VectorF::Constant(1, v), 0.f, false, false, false};
    }
};
static_assert(Environment<BrokenEnv>);
static_assert(!rl::SaveableEnvironment<BrokenEnv>);
static_assert(rl::SaveableEnvironment<PointGoal<float>>);

}  // namespace

TEST_CASE("VecEnv: steps N copies together, each copy matches a lone env on its split Rng", "[rl][vecenv]") {
    const Index n = 3;
    VecEnv<PointGoal<float>> vec(PointGoal<float>(short_episodes(4)), n);
    Rng rng(7);
    const MatrixF obs0 = vec.reset(rng);
    REQUIRE(obs0.rows() == 4);
    REQUIRE(obs0.cols() == n);

    Rng replay(7);
    std::vector<PointGoal<float>> lone(n, PointGoal<float>(short_episodes(4)));
    std::vector<Rng> rngs;
    for (Index i = 0; i < n; ++i) {
        rngs.push_back(replay.split());
        REQUIRE(lone[static_cast<std::size_t>(i)].reset(rngs.back()) == obs0.col(i));
    }
    for (int t = 0; t < 10; ++t) {
        const MatrixF a = fixed_actions(n, t);
        const auto& s = vec.step(a);
        for (Index i = 0; i < n; ++i) {
            auto& env = lone[static_cast<std::size_t>(i)];
            const auto r = env.step(a.col(i));
            REQUIRE(s.final_obs.col(i) == r.obs);
            REQUIRE(s.reward(i) == r.reward);
            REQUIRE(static_cast<bool>(s.truncated[static_cast<std::size_t>(i)]) == r.truncated);
            if (r.truncated) {
                // auto-reset: obs is the new episode's first observation
                const VectorF o = env.reset(rngs[static_cast<std::size_t>(i)]);
                REQUIRE(s.obs.col(i) == o);
                REQUIRE(s.obs.col(i) != s.final_obs.col(i));
            } else {
                REQUIRE(s.obs.col(i) == r.obs);
            }
        }
    }
    REQUIRE(vec.total_steps() == 30);
}

TEST_CASE("VecEnv: records whole episodes with their final observation", "[rl][vecenv]") {
    VecEnv<PointGoal<float>> vec(PointGoal<float>(short_episodes(3)), 2);
    Rng rng(1);
    MatrixF first = vec.reset(rng);
    std::vector<MatrixF> acts, finals;
    for (int t = 0; t < 3; ++t) {
        acts.push_back(fixed_actions(2, t));
        finals.push_back(vec.step(acts.back()).final_obs);
    }
    auto eps = vec.take_episodes();
    REQUIRE(eps.size() == 2);
    for (Index i = 0; i < 2; ++i) {
        const auto& ep = eps[static_cast<std::size_t>(i)];
        REQUIRE(ep.env_index == i);
        REQUIRE(ep.length() == 3);
        REQUIRE(ep.obs.cols() == 4);
        REQUIRE(ep.obs.col(0) == first.col(i));
        for (int t = 0; t < 3; ++t) {
            REQUIRE(ep.act.col(t) == acts[static_cast<std::size_t>(t)].col(i));
            REQUIRE(ep.obs.col(t + 1) == finals[static_cast<std::size_t>(t)].col(i));
        }
        REQUIRE(ep.task == 0);
        REQUIRE_FALSE(ep.terminated);
    }
    const data::Trajectory<float> traj = rl::to_trajectory(eps[1]);
    REQUIRE(traj.length() == 3);
    REQUIRE(traj.observations() == eps[1].obs);
    REQUIRE(traj.actions() == eps[1].act);
    REQUIRE(traj.truncations() == std::vector<bool>{false, false, true});
    REQUIRE(traj.terminations() == std::vector<bool>{false, false, false});
    REQUIRE(vec.take_episodes().empty());
    const auto stats = vec.take_episode_stats();
    REQUIRE(stats.size() == 2);
    REQUIRE(stats[0].length == 3);
    REQUIRE(stats[0].env_return == Approx(static_cast<double>(eps[0].env_rewards.sum())));
}

TEST_CASE("VecEnv: two threads give bit-identical results to one", "[rl][vecenv]") {
    auto run = [](int threads) {
        rl::VecEnvOptions o;
        o.threads = threads;
        VecEnv<PointGoal<double>> vec(PointGoal<double>(short_episodes(5)), 5, o);
        Rng rng(42);
        vec.reset(rng);
        MatrixD acc = MatrixD::Zero(4, 5);
        for (int t = 0; t < 23; ++t) {
            MatrixD a = fixed_actions(5, t).cast<double>();
            acc += vec.step(a).final_obs;
        }
        return std::make_pair(acc, vec.take_episodes().size());
    };
    const auto one = run(1), two = run(2);
    REQUIRE(one.first == two.first);
    REQUIRE(one.second == two.second);
    REQUIRE(one.second == 20);
}

TEST_CASE("VecEnv: a wrong-shaped action or a non-finite observation raises a clear error", "[rl][vecenv]") {
    VecEnv<PointGoal<float>> vec(PointGoal<float>(), 2);
    Rng rng(0);
    REQUIRE_THROWS_AS(vec.step(MatrixF::Zero(2, 2)), StateError);  // before reset
    vec.reset(rng);
    REQUIRE_THROWS_AS(vec.step(MatrixF::Zero(3, 2)), ShapeError);
    REQUIRE_THROWS_WITH(vec.step(MatrixF::Zero(2, 3)), Catch::Contains("act_dim x num_envs") && Catch::Contains("2x2"));
    MatrixF bad = MatrixF::Zero(2, 2);
    bad(1, 1) = std::numeric_limits<float>::infinity();
    REQUIRE_THROWS_AS(vec.step(bad), NumericError);

    std::vector<BrokenEnv> envs(3);
    envs[1].bad_step = 2;
    VecEnv<BrokenEnv> broken(std::move(envs));
    broken.reset(rng);
    REQUIRE_NOTHROW(broken.step(MatrixF::Zero(1, 3)));
    REQUIRE_THROWS_WITH(broken.step(MatrixF::Zero(1, 3)),
                        Catch::Contains("environment 1") && Catch::Contains("non-finite observation"));
}

TEST_CASE("VecEnv: save mid-episode, load, and continue identically", "[rl][vecenv]") {
    const auto path = std::filesystem::temp_directory_path() / "mpirl_test_rl_vecenv.bin";
    VecEnv<PointGoal<float>> a(PointGoal<float>(short_episodes(6)), 3);
    Rng rng(5);
    a.reset(rng);
    for (int t = 0; t < 8; ++t) a.step(fixed_actions(3, t));
    {
        ArchiveWriter w;
        a.save(w, "vec");
        w.save(path, "MPIRLTST", 1);
    }
    VecEnv<PointGoal<float>> b(PointGoal<float>(short_episodes(6)), 3);
    ArchiveReader r(path, "MPIRLTST", 1, 1);
    b.load(r, "vec");
    REQUIRE(r.at_end());
    REQUIRE(b.observations() == a.observations());
    for (int t = 8; t < 30; ++t) {
        const MatrixF act = fixed_actions(3, t);
        const MatrixF fa = a.step(act).final_obs;
        REQUIRE(b.step(act).final_obs == fa);
    }
    const auto ea = a.take_episodes(), eb = b.take_episodes();
    REQUIRE(ea.size() == eb.size());
    for (std::size_t k = 0; k < ea.size(); ++k) {
        REQUIRE(ea[k].obs == eb[k].obs);
        REQUIRE(ea[k].act == eb[k].act);
    }
    VecEnv<PointGoal<float>> wrong(PointGoal<float>(), 2);
    ArchiveReader r2(path, "MPIRLTST", 1, 1);
    REQUIRE_THROWS_AS(wrong.load(r2, "vec"), FormatError);
    std::filesystem::remove(path);
}

TEST_CASE("VecEnv: stagger_period cuts the first episodes so the copies run out of phase", "[rl][vecenv]") {
    // horizon 8, 4 copies: first episodes of 8, 2, 4 and 6 steps, then 8 each
    rl::VecEnvOptions opt;
    opt.stagger_period = 8;
    VecEnv<PointGoal<float>> v(PointGoal<float>(short_episodes(8)), 4, opt);
    Rng rng(3);
    v.reset(rng);
    std::vector<std::vector<Index>> lengths(4);
    std::vector<std::vector<std::uint8_t>> truncated_at(4);
    for (int t = 0; t < 24; ++t) {
        const auto& s = v.step(fixed_actions(4, t));
        for (Index i = 0; i < 4; ++i) truncated_at[static_cast<std::size_t>(i)].push_back(s.truncated[static_cast<std::size_t>(i)]);
    }
    for (const auto& st : v.take_episode_stats()) {
        REQUIRE_FALSE(st.terminated);
        lengths[static_cast<std::size_t>(st.env_index)].push_back(st.length);
    }
    REQUIRE(lengths[0] == std::vector<Index>{8, 8, 8});
    REQUIRE(lengths[1] == std::vector<Index>{2, 8, 8});
    REQUIRE(lengths[2] == std::vector<Index>{4, 8, 8});
    REQUIRE(lengths[3] == std::vector<Index>{6, 8, 8});
    // out of phase for good: no step after the first episodes ends two copies' episodes together
    for (int t = 8; t < 24; ++t) {
        int ends = 0;
        for (Index i = 0; i < 4; ++i) ends += truncated_at[static_cast<std::size_t>(i)][static_cast<std::size_t>(t)];
        REQUIRE(ends <= 1);
    }
    // a checkpoint taken before a cut keeps it
    VecEnv<PointGoal<float>> a(PointGoal<float>(short_episodes(8)), 4, opt);
    Rng r1(3);
    a.reset(r1);
    a.step(fixed_actions(4, 0));
    ArchiveWriter w;
    a.save(w, "vec");
    const auto path = std::filesystem::temp_directory_path() / "mpirl_test_rl_vecenv_stagger.bin";
    w.save(path, "MPIRLTST", 1);
    VecEnv<PointGoal<float>> b(PointGoal<float>(short_episodes(8)), 4);  // no stagger: the cut comes from the file
    ArchiveReader r(path, "MPIRLTST", 1, 1);
    b.load(r, "vec");
    std::filesystem::remove(path);
    for (int t = 1; t < 10; ++t) {
        const MatrixF act = fixed_actions(4, t);
        const auto ta = a.step(act).truncated;
        REQUIRE(b.step(act).truncated == ta);
    }
    REQUIRE_THROWS_AS(a.set_stagger_period(-1), InvalidArgument);
    rl::VecEnvOptions bad;
    bad.stagger_period = -2;
    REQUIRE_THROWS_AS(VecEnv<PointGoal<float>>(PointGoal<float>(), 2, bad), InvalidArgument);
}

namespace {

// Rewrites the i64 value of record `name` in an archive file and re-signs
// it, as a crafted checkpoint would be.
void patch_i64(const std::filesystem::path& p, const std::string& name, std::int64_t value) {
    std::vector<unsigned char> bytes;
    {
        std::ifstream in(p, std::ios::binary);
        bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    }
    // A record starts with its name's length (u32) and the name.
    const auto len = static_cast<std::uint32_t>(name.size());
    std::vector<unsigned char> key(reinterpret_cast<const unsigned char*>(&len),
                                   reinterpret_cast<const unsigned char*>(&len) + 4);
    key.insert(key.end(), name.begin(), name.end());
    REQUIRE(bytes.size() > 28);
    const auto at = std::search(bytes.begin() + 20, bytes.end() - 8, key.begin(), key.end());
    REQUIRE(at != bytes.end() - 8);
    std::memcpy(&*(at + static_cast<std::ptrdiff_t>(key.size()) + 1), &value, 8);
    const std::uint64_t sum = detail::fnv1a(bytes.data() + 20, bytes.size() - 28);
    std::memcpy(bytes.data() + bytes.size() - 8, &sum, 8);
    std::ofstream(p, std::ios::binary | std::ios::trunc)
        .write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
}

}  // namespace

TEST_CASE("VecEnv: a checkpoint claiming 2e7 pending episodes is refused before anything is allocated",
          "[rl][vecenv]") {
    // The claim used to size a vector of 2e7 episodes (1.7 GB) before the
    // first missing record was noticed; larger claims ended in bad_alloc.
    const auto path = std::filesystem::temp_directory_path() / "mpirl_test_rl_vecenv_crafted.bin";
    VecEnv<PointGoal<float>> a(PointGoal<float>(short_episodes(6)), 2);
    Rng rng(5);
    a.reset(rng);
    for (int t = 0; t < 8; ++t) a.step(fixed_actions(2, t));
    for (const std::int64_t claim : {std::int64_t{20'000'000}, std::int64_t{1} << 62, std::int64_t{-3}}) {
        for (const char* field : {"vec.pending_episodes", "vec.pending_stats"}) {
            {
                ArchiveWriter w;
                a.save(w, "vec");
                w.save(path, "MPIRLTST", 1);
            }
            patch_i64(path, field, claim);
            VecEnv<PointGoal<float>> b(PointGoal<float>(short_episodes(6)), 2);
            ArchiveReader r(path, "MPIRLTST", 1, 1);
            INFO(field << " = " << claim);
            REQUIRE_THROWS_MATCHES(b.load(r, "vec"), FormatError,
                                   Catch::Matchers::Predicate<FormatError>([&](const FormatError& e) {
                                       const std::string m = e.what();
                                       return m.find(path.string()) != std::string::npos &&
                                              m.find(std::string("'") + field + "'") != std::string::npos;
                                   }, "names the file and the field"));
        }
    }
    std::filesystem::remove(path);
}

TEST_CASE("VecEnv: a pending episode without observations is refused", "[rl][vecenv]") {
    // Its obs record rewritten as obs_dim x 0: the actions' expected length
    // (obs columns - 1) became -1, "any", so the episode loaded with T
    // actions and no observation, and code indexing obs by step read past it.
    const auto path = std::filesystem::temp_directory_path() / "mpirl_test_rl_vecenv_no_obs.bin";
    VecEnv<PointGoal<float>> a(PointGoal<float>(short_episodes(6)), 2);
    Rng rng(5);
    a.reset(rng);
    for (int t = 0; t < 8; ++t) a.step(fixed_actions(2, t));
    {
        ArchiveWriter w;
        a.save(w, "vec");
        w.save(path, "MPIRLTST", 1);
    }
    std::vector<unsigned char> bytes;
    {
        std::ifstream in(path, std::ios::binary);
        bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    }
    const std::string name = "vec.episode0.obs";
    const auto len = static_cast<std::uint32_t>(name.size());
    std::vector<unsigned char> key(reinterpret_cast<const unsigned char*>(&len),
                                   reinterpret_cast<const unsigned char*>(&len) + 4);
    key.insert(key.end(), name.begin(), name.end());
    const auto at = std::search(bytes.begin() + 20, bytes.end() - 8, key.begin(), key.end());
    REQUIRE(at != bytes.end() - 8);
    const auto shape = static_cast<std::size_t>(at - bytes.begin()) + key.size() + 1;  // after the type byte
    std::uint64_t rows = 0, cols = 0;
    std::memcpy(&rows, bytes.data() + shape, 8);
    std::memcpy(&cols, bytes.data() + shape + 8, 8);
    REQUIRE(cols > 1);
    const std::uint64_t none = 0;
    std::memcpy(bytes.data() + shape + 8, &none, 8);
    const auto values = bytes.begin() + static_cast<std::ptrdiff_t>(shape + 16);
    bytes.erase(values, values + static_cast<std::ptrdiff_t>(rows * cols * sizeof(float)));
    const std::uint64_t payload = bytes.size() - 28;
    std::memcpy(bytes.data() + 12, &payload, 8);
    const std::uint64_t sum = detail::fnv1a(bytes.data() + 20, payload);
    std::memcpy(bytes.data() + bytes.size() - 8, &sum, 8);

    VecEnv<PointGoal<float>> b(PointGoal<float>(short_episodes(6)), 2);
    ArchiveReader r(bytes, "crafted", "MPIRLTST", 1, 1);
    REQUIRE_THROWS_MATCHES(b.load(r, "vec"), FormatError,
                           Catch::Matchers::Message("crafted: field 'vec.episode0.obs' holds no observation"));
    std::filesystem::remove(path);
}
