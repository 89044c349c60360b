// Reacher's SAC expert: a tiny budget already beats a random and a
// motionless arm by a clear margin, the same seed trains the same expert,
// and its options and state are checked.
#include <catch2/catch.hpp>

#include <mpirl/data/collect.hpp>
#include <mpirl/experiment/reacher_expert.hpp>

#include <vector>

using namespace mpirl;
using experiment::ReacherSacExpert;
using experiment::ReacherSacExpertOptions;

namespace {

/// A budget that trains in about a second (Release).
ReacherSacExpertOptions tiny(Index steps) {
    ReacherSacExpertOptions o;
    o.steps = steps;
    o.hidden = {32, 32};
    o.learning_starts = 500;
    return o;
}

constexpr std::uint64_t kEvalSeed = 12345;

}  // namespace

TEST_CASE("Reacher SAC expert: 3k steps beat a random and a motionless arm by a clear margin",
          "[experiment][reacher][learning]") {
    // Measured while developing (seeds 0-2, 200 episodes): this budget's
    // expert returns -6.1 to -6.4, a uniform random policy -13.8, the arm
    // held still about -10; the checks leave half of each gap as margin.
    ReacherSacExpert expert(tiny(3000));
    Rng rng(0);
    const auto& rep = expert.train(rng);
    CHECK(rep.env_steps == 3000);
    CHECK(rep.gradient_steps == 2500);
    const envs::Reacher<float> env;
    const Index episodes = 100;
    Rng starts(kEvalSeed), noise(kEvalSeed + 1), still_starts(kEvalSeed), expert_starts(kEvalSeed);
    const auto random = experiment::reacher_random_floor(env, episodes, starts, noise);
    envs::Reacher<float> still_env = env;
    eval::EvalOptions eo;
    eo.episodes = episodes;
    const auto still = eval::evaluate(still_env, [](const VectorF&) { return VectorF::Zero(2).eval(); }, still_starts, eo);
    const auto learned = expert.evaluate(env, episodes, expert_starts);
    INFO("expert " << learned.mean_return << ", random " << random.mean_return << ", still " << still.mean_return);
    CHECK(learned.mean_return > random.mean_return + 3.5);
    CHECK(learned.mean_return > still.mean_return + 1.5);
}

TEST_CASE("Reacher SAC expert: the same seed trains the same expert, another seed another", "[experiment][reacher]") {
    auto actions = [](std::uint64_t seed) {
        ReacherSacExpert expert(tiny(1200));
        Rng rng(seed);
        expert.train(rng);
        envs::Reacher<float> env;
        Rng demo_rng(3);
        std::vector<float> out;
        for (const auto& d : data::collect(env, expert, 2, demo_rng).demos)
            out.insert(out.end(), d.actions().data(), d.actions().data() + d.actions().size());
        return out;
    };
    const auto a = actions(7);
    CHECK(a.size() == 2 * 2 * 50);
    CHECK(a == actions(7));
    CHECK(a != actions(8));
}

TEST_CASE("Reacher SAC expert: acts with the trained actor's mean, refuses bad options and use before training",
          "[experiment][reacher]") {
    ReacherSacExpert expert(tiny(600));
    CHECK_FALSE(expert.trained());
    CHECK_THROWS_WITH(expert.act(VectorF::Zero(10)), Catch::Contains("call train() first"));
    CHECK_THROWS_AS(expert.actor(), StateError);
    Rng rng(1);
    expert.train(rng);
    REQUIRE(expert.trained());
    CHECK_THROWS_WITH(expert.train(rng), Catch::Contains("already trained"));
    envs::Reacher<float> env;
    const VectorF obs = env.reset(rng);
    nn::Mlp<float> net = expert.actor();
    const VectorF mean = net.forward(obs).topRows(2).col(0).array().tanh().matrix();
    CHECK(expert.act(obs) == mean);
    CHECK(expert.act(obs).cwiseAbs().maxCoeff() <= 1.0f);

    auto refuses = [](auto change, const char* field) {
        ReacherSacExpertOptions o;
        change(o);
        CHECK_THROWS_WITH(ReacherSacExpert(o), Catch::Contains(field));
    };
    refuses([](ReacherSacExpertOptions& o) { o.steps = 0; }, "steps");
    refuses([](ReacherSacExpertOptions& o) { o.hidden = {}; }, "hidden");
    refuses([](ReacherSacExpertOptions& o) { o.hidden = {8, 0}; }, "hidden");
    refuses([](ReacherSacExpertOptions& o) { o.num_envs = 0; }, "num_envs");
    refuses([](ReacherSacExpertOptions& o) { o.batch_size = 0; }, "batch_size");
    refuses([](ReacherSacExpertOptions& o) { o.learning_rate = 0; }, "learning_rate");
    refuses([](ReacherSacExpertOptions& o) { o.gamma = 1.5; }, "gamma");
    refuses([](ReacherSacExpertOptions& o) { o.env.success_radius = -1; }, "success_radius");
}
