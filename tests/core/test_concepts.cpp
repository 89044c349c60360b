// Concepts checked both ways at compile time: minimal models pass, types
// with a missing member or a wrong signature fail.
#include <catch2/catch.hpp>

#include <mpirl/core/core.hpp>

#include <span>
#include <vector>

using namespace mpirl;

namespace {

// ---- Environment ----
struct MinimalEnv {
    using Scalar = float;
    Index obs_dim() const { return 2; }
    Index act_dim() const { return 1; }
    VectorF reset(Rng&) { return VectorF::Zero(2); }
    StepResult<float> step(const VectorF&) { return {VectorF::Zero(2), 0.f, false, false, false}; }
};
struct EnvNoScalar {
    Index obs_dim() const { return 2; }
    Index act_dim() const { return 1; }
    VectorF reset(Rng&) { return VectorF::Zero(2); }
    StepResult<float> step(const VectorF&) { return {}; }
};
struct EnvNoStep {
    using Scalar = float;
    Index obs_dim() const { return 2; }
    Index act_dim() const { return 1; }
    VectorF reset(Rng&) { return VectorF::Zero(2); }
};
struct EnvResetWithoutRng {  // hidden randomness is not allowed
    using Scalar = float;
    Index obs_dim() const { return 2; }
    Index act_dim() const { return 1; }
    VectorF reset() { return VectorF::Zero(2); }
    StepResult<float> step(const VectorF&) { return {}; }
};
struct EnvStepReturnsTuple {
    using Scalar = float;
    Index obs_dim() const { return 2; }
    Index act_dim() const { return 1; }
    VectorF reset(Rng&) { return VectorF::Zero(2); }
    std::pair<VectorF, float> step(const VectorF&) { return {}; }
};
struct EnvIntScalar {
    using Scalar = int;
    Index obs_dim() const { return 2; }
    Index act_dim() const { return 1; }
};
struct MinimalMultiTask : MinimalEnv {
    Index task_ = 0;
    Index num_tasks() const { return 4; }
    Index task() const { return task_; }
    void set_task(Index t) { task_ = t; }
};

static_assert(Environment<MinimalEnv>);
static_assert(!Environment<EnvNoScalar>);
static_assert(!Environment<EnvNoStep>);
static_assert(!Environment<EnvResetWithoutRng>);
static_assert(!Environment<EnvStepReturnsTuple>);
static_assert(!Environment<EnvIntScalar>);
static_assert(MultiTaskEnvironment<MinimalMultiTask>);
static_assert(!MultiTaskEnvironment<MinimalEnv>);

// ---- Network ----
struct MinimalNet {
    using Scalar = double;
    std::vector<double> p = std::vector<double>(2), g = std::vector<double>(2);
    MatrixD y;
    Index in_dim() const { return 1; }
    Index out_dim() const { return 1; }
    const MatrixD& forward(const MatrixD& x) { return y = p[0] * x.array() + p[1]; }
    MatrixD backward(const MatrixD& dy) { return p[0] * dy; }
    std::span<double> parameters() { return p; }
    std::span<double> gradients() { return g; }
    void zero_grad() { g.assign(2, 0.0); }
};
struct NetNoBackward {
    using Scalar = double;
    std::vector<double> p;
    Index in_dim() const { return 1; }
    Index out_dim() const { return 1; }
    MatrixD forward(const MatrixD& x) { return x; }
    std::span<double> parameters() { return p; }
    std::span<double> gradients() { return p; }
    void zero_grad() {}
};
struct NetVectorParams : MinimalNet {  // parameters must be a span, not a copy
    std::vector<double> parameters() { return p; }
};
static_assert(Network<MinimalNet>);
static_assert(!Network<NetNoBackward>);
static_assert(!Network<NetVectorParams>);

// ---- RewardModel ----
struct ConstantReward {
    VectorF label(const TransitionBatch<float>& b, Rng&) const { return VectorF::Ones(b.size()); }
};
struct RewardWrongArgs {
    VectorF label(const MatrixF& obs) const { return VectorF::Ones(obs.cols()); }
};
static_assert(RewardModel<ConstantReward, float>);
static_assert(RewardModel<EnvironmentReward<float>, float>);
static_assert(!RewardModel<RewardWrongArgs, float>);

// ---- Policy / RLAlgorithm ----
struct ZeroPolicy {
    using Scalar = float;
    MatrixF act(const MatrixF& o, Rng&) { return MatrixF::Zero(1, o.cols()); }
    MatrixF act_deterministic(const MatrixF& o) { return MatrixF::Zero(1, o.cols()); }
    Index total_steps() const { return 0; }
};
struct PolicyNoDeterministic {
    using Scalar = float;
    MatrixF act(const MatrixF& o, Rng&) { return MatrixF::Zero(1, o.cols()); }
};
static_assert(Policy<ZeroPolicy>);
static_assert(RLAlgorithm<ZeroPolicy>);
static_assert(!Policy<PolicyNoDeterministic>);

}  // namespace

TEST_CASE("Concepts: minimal models behave as documented", "[core][concepts]") {
    Rng rng(1);
    MinimalEnv env;
    const VectorF obs = env.reset(rng);
    REQUIRE(obs.size() == env.obs_dim());
    MinimalNet net;
    net.p = {2.0, 1.0};
    MatrixD x(1, 2);
    x << 1.0, 3.0;
    REQUIRE(net.forward(x)(0, 1) == Approx(7.0));
    // parameters() is a writable view of the network's own storage
    const std::vector<double> g = {1.0, -1.0};
    std::span<double> p = net.parameters();
    for (std::size_t i = 0; i < p.size(); ++i) p[i] -= 0.1 * g[i];
    REQUIRE(net.p[0] == Approx(1.9));
}

TEST_CASE("check_action rejects wrong sizes and non-finite actions", "[core][concepts]") {
    VectorF a(3);
    a << 0, 1, 0;
    REQUIRE_NOTHROW(check_action(a, 3, "Test"));
    REQUIRE_THROWS_WITH(check_action(a, 2, "Test"), Catch::Contains("Test::step") && Catch::Contains("2 entries"));
    a(1) = std::numeric_limits<float>::infinity();
    REQUIRE_THROWS_AS(check_action(a, 3, "Test"), NumericError);
}
