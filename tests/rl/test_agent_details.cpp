// Details of the agents that the other RL tests leave out: PPO and SAC over networks that are
// not nn::Mlp, PPO's default networks and initialisation, the learning-rate
// schedule, bootstrapping at truncation as collected, SAC's Polyak targets
// and its random warm-up.
#include <catch2/catch.hpp>

#include <mpirl/envs/sanity.hpp>
#include <mpirl/nn/mlp.hpp>
#include <mpirl/rl/gae.hpp>
#include <mpirl/rl/ppo.hpp>
#include <mpirl/rl/sac.hpp>

#include <cmath>
#include <filesystem>
#include <vector>

using namespace mpirl;
using envs::PointGoal;
using envs::PointGoalOptions;
using rl::Ppo;
using rl::PpoConfig;
using rl::Sac;
using rl::SacConfig;
using rl::VecEnv;

namespace {

/// A network offering only what the Network concept asks for: no save/load
/// (checkpoints fall back to the flat parameters) and no accumulate_gradients
/// (training falls back to backward). It wraps an Mlp so results can be
/// compared with the default networks.
template <class S>
class PlainNet {
public:
    using Scalar = S;
    explicit PlainNet(nn::Mlp<S> net) : net_(std::move(net)) {}
    Index in_dim() const { return net_.in_dim(); }
    Index out_dim() const { return net_.out_dim(); }
    const Matrix<S>& forward(const Matrix<S>& x) { return net_.forward(x); }
    Matrix<S> backward(const Matrix<S>& dy) { return net_.backward(dy); }
    std::span<S> parameters() { return net_.parameters(); }
    std::span<S> gradients() { return net_.gradients(); }
    void zero_grad() { net_.zero_grad(); }

private:
    nn::Mlp<S> net_;
};
static_assert(Network<PlainNet<float>>);

bool same(std::span<const float> a, std::span<const float> b) {
    return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin());
}

std::vector<float> copy_of(std::span<const float> s) { return {s.begin(), s.end()}; }

PpoConfig tiny_ppo() {
    PpoConfig c;
    c.hidden = {16, 16};
    c.minibatch_size = 64;
    c.epochs = 2;
    return c;
}

SacConfig tiny_sac() {
    SacConfig c;
    c.hidden = {16, 16};
    c.batch_size = 32;
    c.learning_starts = 60;
    return c;
}

}  // namespace

TEST_CASE("PPO over user networks: same training as the default Mlp networks, flat-parameter checkpoints",
          "[rl][ppo][networks]") {
    const PpoConfig c = tiny_ppo();
    const PointGoal<float> env;
    EnvironmentReward<float> reward;

    Rng ra(5);
    Ppo<float> a(4, 2, c, ra);
    // The same networks drawn in the same order as the default constructor does.
    Rng rb(5);
    nn::Mlp<float> p(4, c.hidden, 2, c.activation, nn::Activation::Identity, rb);
    p.init_orthogonal(std::sqrt(2.0), c.policy_head_gain, rb);
    nn::Mlp<float> v(4, c.hidden, 1, c.activation, nn::Activation::Identity, rb);
    v.init_orthogonal(std::sqrt(2.0), c.value_head_gain, rb);
    using Custom = Ppo<float, PlainNet<float>, PlainNet<float>>;
    Custom b(4, 2, PlainNet<float>(p), PlainNet<float>(v), c);
    REQUIRE(ra == rb);

    VecEnv<PointGoal<float>> vec_a(env, 4), vec_b(env, 4);
    a.learn(vec_a, {768, 256}, reward, ra);
    b.learn(vec_b, {768, 256}, reward, rb);
    REQUIRE(b.updates() == 3);
    REQUIRE_FALSE(same(copy_of(b.policy_net().parameters()), copy_of(p.parameters())));  // it trained
    REQUIRE(same(a.policy_net().parameters(), b.policy_net().parameters()));
    REQUIRE(same(a.value_net().parameters(), b.value_net().parameters()));
    REQUIRE(same(a.head().parameters(), b.head().parameters()));

    // Networks without save/load are checkpointed by their flat parameters.
    const auto path = std::filesystem::temp_directory_path() / "mpirl_test_rl_custom_ppo.bin";
    b.save(path);
    Rng other(99);
    nn::Mlp<float> p2(4, c.hidden, 2, c.activation, nn::Activation::Identity, other);
    nn::Mlp<float> v2(4, c.hidden, 1, c.activation, nn::Activation::Identity, other);
    Custom d(4, 2, PlainNet<float>(p2), PlainNet<float>(v2), c);
    REQUIRE_FALSE(same(d.policy_net().parameters(), b.policy_net().parameters()));
    d.load(path);
    REQUIRE(same(d.policy_net().parameters(), b.policy_net().parameters()));
    REQUIRE(same(d.value_net().parameters(), b.value_net().parameters()));
    MatrixF probe(4, 5);
    other.fill_uniform(probe, -1, 1);
    REQUIRE(d.act_deterministic(probe) == b.act_deterministic(probe));
    // A network of another size does not fit the stored parameters.
    nn::Mlp<float> p3(4, {8}, 2, c.activation, nn::Activation::Identity, other);
    nn::Mlp<float> v3(4, {8}, 1, c.activation, nn::Activation::Identity, other);
    Custom small(4, 2, PlainNet<float>(p3), PlainNet<float>(v3), c);
    REQUIRE_THROWS_AS(small.load(path), FormatError);
    std::filesystem::remove(path);

    // A network of the wrong shape is refused at construction.
    nn::Mlp<float> wide(4, {8}, 3, c.activation, nn::Activation::Identity, other);
    REQUIRE_THROWS_WITH(Custom(4, 2, PlainNet<float>(wide), PlainNet<float>(v3), c),
                        Catch::Contains("policy network"));
}

TEST_CASE("SAC over user networks: same training as the default Mlp networks, flat-parameter checkpoints",
          "[rl][sac][networks]") {
    const SacConfig c = tiny_sac();
    const PointGoal<float> env;
    EnvironmentReward<float> reward;

    Rng ra(6);
    Sac<float> a(4, 2, c, ra);
    Rng rb(6);
    const auto mlp = [&](Index in, Index out, Rng& rng) {
        return nn::Mlp<float>(in, c.hidden, out, c.activation, nn::Activation::Identity, rng);
    };
    nn::Mlp<float> actor = mlp(4, 4, rb);
    nn::Mlp<float> q1 = mlp(6, 1, rb);
    nn::Mlp<float> q2 = mlp(6, 1, rb);
    using Custom = Sac<float, PlainNet<float>, PlainNet<float>>;
    Custom b(4, 2, PlainNet<float>(actor), PlainNet<float>(q1), PlainNet<float>(q2), c);
    REQUIRE(ra == rb);

    VecEnv<PointGoal<float>> vec_a(env, 2), vec_b(env, 2);
    a.learn(vec_a, 120, reward, ra);
    b.learn(vec_b, 120, reward, rb);
    REQUIRE(b.gradient_steps() == 60);
    REQUIRE(same(a.actor().parameters(), b.actor().parameters()));
    REQUIRE(same(a.q1().parameters(), b.q1().parameters()));
    REQUIRE(same(a.q2().parameters(), b.q2().parameters()));
    REQUIRE(same(a.q1_target().parameters(), b.q1_target().parameters()));
    REQUIRE(a.alpha() == b.alpha());

    const auto path = std::filesystem::temp_directory_path() / "mpirl_test_rl_custom_sac.bin";
    b.save(path);
    Rng other(98);
    Custom d(4, 2, PlainNet<float>(mlp(4, 4, other)), PlainNet<float>(mlp(6, 1, other)),
             PlainNet<float>(mlp(6, 1, other)), c);
    d.load(path);
    REQUIRE(same(d.actor().parameters(), b.actor().parameters()));
    REQUIRE(same(d.q2_target().parameters(), b.q2_target().parameters()));
    REQUIRE(d.replay_buffer().size() == 120);
    std::filesystem::remove(path);
}

TEST_CASE("PPO: default networks are 2x256 ReLU MLPs with orthogonal gains sqrt 2, 0.01 and 1", "[rl][ppo]") {
    const PpoConfig c;
    REQUIRE(c.hidden == std::vector<Index>{256, 256});
    REQUIRE(c.activation == nn::Activation::Relu);
    REQUIRE(c.max_grad_norm == 0.5);
    REQUIRE(c.adam_eps == 1e-5);
    REQUIRE(c.normalizer.clip == 10.0);
    Rng rng(3);
    Ppo<double> ppo(4, 2, c, rng);
    const nn::Mlp<double>& pi = ppo.policy_net();
    const nn::Mlp<double>& vf = ppo.value_net();
    REQUIRE(pi.widths() == std::vector<Index>{4, 256, 256, 2});
    REQUIRE(vf.widths() == std::vector<Index>{4, 256, 256, 1});
    for (const nn::Mlp<double>* net : {&pi, &vf}) {
        REQUIRE(net->activation(0) == nn::Activation::Relu);
        REQUIRE(net->activation(1) == nn::Activation::Relu);
        REQUIRE(net->activation(2) == nn::Activation::Identity);
        for (Index l = 0; l < 3; ++l) REQUIRE(net->bias(l).isZero());
        // hidden layers: orthogonal columns of norm sqrt 2
        const MatrixD w0 = net->weight(0), w1 = net->weight(1);
        REQUIRE((w0.transpose() * w0 - 2.0 * MatrixD::Identity(4, 4)).cwiseAbs().maxCoeff() < 1e-10);
        REQUIRE((w1.transpose() * w1 - 2.0 * MatrixD::Identity(256, 256)).cwiseAbs().maxCoeff() < 1e-10);
    }
    // output layers: orthogonal rows of norm 0.01 (policy) and 1 (value)
    const MatrixD wp = pi.weight(2), wv = vf.weight(2);
    REQUIRE((wp * wp.transpose() - 1e-4 * MatrixD::Identity(2, 2)).cwiseAbs().maxCoeff() < 1e-14);
    REQUIRE(wv.norm() == Approx(1.0).epsilon(1e-12));
    // the log-std starts at init_log_std
    REQUIRE(ppo.head().log_std().isZero());
}

TEST_CASE("PPO: the learning rate anneals linearly over environment steps", "[rl][ppo]") {
    PpoConfig c = tiny_ppo();
    c.lr_anneal_steps = 1024;
    const PointGoal<float> env;
    EnvironmentReward<float> reward;
    Rng rng(2);
    Ppo<float> ppo(4, 2, c, rng);
    VecEnv<PointGoal<float>> vec(env, 4);
    std::vector<double> lrs;
    ppo.learn(vec, {1024, 256}, reward, rng,
              [&](Ppo<float>&, const rl::Rollout<float>&, const rl::PpoStats& st) { lrs.push_back(st.learning_rate); });
    // progress counts the steps before each rollout of 256
    REQUIRE(lrs.size() == 4);
    REQUIRE(lrs[0] == Approx(3e-4));
    REQUIRE(lrs[1] == Approx(2.25e-4));
    REQUIRE(lrs[2] == Approx(1.5e-4));
    REQUIRE(lrs[3] == Approx(0.75e-4));

    // The rate reaches the optimisers: once the schedule has run out, an
    // update leaves the parameters where they were (to float precision).
    c.lr_anneal_steps = 256;
    Rng rng2(2);
    Ppo<float> spent(4, 2, c, rng2);
    VecEnv<PointGoal<float>> vec2(env, 4);
    const std::vector<float> p0 = copy_of(spent.policy_net().parameters());
    spent.learn(vec2, {256, 256}, reward, rng2);
    const std::vector<float> p1 = copy_of(spent.policy_net().parameters());
    auto max_change = [](const std::vector<float>& x, const std::vector<float>& y) {
        double m = 0;
        for (std::size_t k = 0; k < x.size(); ++k) m = std::max(m, std::abs(static_cast<double>(x[k]) - y[k]));
        return m;
    };
    REQUIRE(max_change(p0, p1) > 1e-5);  // the first update ran at the full rate
    rl::PpoStats last;
    spent.learn(vec2, {256, 256}, reward, rng2, [&](Ppo<float>&, const rl::Rollout<float>&, const rl::PpoStats& st) { last = st; });
    REQUIRE(last.learning_rate < 1e-9);
    REQUIRE(max_change(p1, copy_of(spent.policy_net().parameters())) < 1e-6);
}

TEST_CASE("PPO: collect bootstraps each truncated step from V of its final observation", "[rl][ppo]") {
    PointGoalOptions o;
    o.horizon = 10;  // 32 steps per env: three truncations each
    const PointGoal<float> env(o);
    PpoConfig c = tiny_ppo();
    Rng rng(4);
    Ppo<float> ppo(4, 2, c, rng);
    ppo.normalizer().freeze();  // so V(s) below sees what collect saw
    VecEnv<PointGoal<float>> vec(env, 4);
    rl::Rollout<float> r = ppo.collect(vec, 128, rng);
    REQUIRE(r.truncated_index.size() == 12);
    const Index n = r.num_envs;
    for (Index i = 0; i < r.size(); ++i) {
        const bool trunc = r.truncated[static_cast<std::size_t>(i)];
        if (!trunc) {
            REQUIRE(r.bootstrap_values(i) == 0.0f);
            continue;
        }
        // the stored s' is the final observation, not the reset one acted on next
        if (i + n < r.size()) REQUIRE(r.next_obs.col(i) != r.obs.col(i + n));
        const float v_final = ppo.value(MatrixF(r.next_obs.col(i)))(0, 0);
        REQUIRE(r.bootstrap_values(i) == Approx(v_final).epsilon(1e-5).margin(1e-6));
    }
    const MatrixF v_last = ppo.value(vec.observations());
    for (Index e = 0; e < n; ++e) REQUIRE(r.last_values(e) == Approx(v_last(0, e)).epsilon(1e-5).margin(1e-6));

    // GAE cuts the sum there and bootstraps with that value.
    EnvironmentReward<float> reward;
    ppo.label(r, reward, rng);
    const auto g = rl::compute_gae(r, c.gamma, c.gae_lambda);
    for (const Index i : r.truncated_index) {
        const double expected = static_cast<double>(r.rewards(i)) + c.gamma * r.bootstrap_values(i) - r.values(i);
        REQUIRE(g.advantages(i) == Approx(expected).epsilon(1e-5).margin(1e-5));
    }
}

TEST_CASE("SAC: targets start as copies and follow the critics by Polyak averaging", "[rl][sac]") {
    SacConfig c = tiny_sac();
    c.tau = 0.1;
    c.target_update_interval = 2;
    Rng rng(7);
    Sac<float> sac(4, 2, c, rng);
    REQUIRE(same(sac.q1_target().parameters(), sac.q1().parameters()));
    REQUIRE(same(sac.q2_target().parameters(), sac.q2().parameters()));
    VecEnv<PointGoal<float>> vec(PointGoal<float>(), 2);
    sac.collect(vec, 64, rng);
    EnvironmentReward<float> reward;

    const std::vector<float> t1 = copy_of(sac.q1_target().parameters()), t2 = copy_of(sac.q2_target().parameters());
    sac.update(reward, rng, 1);  // gradient step 1: critics move, targets wait (interval 2)
    REQUIRE_FALSE(same(sac.q1().parameters(), t1));
    REQUIRE(same(sac.q1_target().parameters(), t1));
    REQUIRE(same(sac.q2_target().parameters(), t2));
    sac.update(reward, rng, 1);  // gradient step 2: target <- tau * online + (1 - tau) * target
    auto check = [&](std::span<const float> target, std::span<const float> online, const std::vector<float>& old) {
        for (std::size_t k = 0; k < old.size(); ++k)
            REQUIRE(target[k] == Approx(0.1 * online[k] + 0.9 * old[k]).margin(1e-6));
    };
    check(sac.q1_target().parameters(), sac.q1().parameters(), t1);
    check(sac.q2_target().parameters(), sac.q2().parameters(), t2);
    REQUIRE_FALSE(same(sac.q1_target().parameters(), sac.q1().parameters()));
}

TEST_CASE("SAC: warm-up actions are uniform random whatever the actor, and no gradient steps run", "[rl][sac]") {
    SacConfig c = tiny_sac();
    c.learning_starts = 400;
    Rng init_a(1), init_b(2);
    Sac<float> a(4, 2, c, init_a), b(4, 2, c, init_b);  // different actors
    REQUIRE_FALSE(same(a.actor().parameters(), b.actor().parameters()));
    VecEnv<PointGoal<float>> vec_a(PointGoal<float>(), 2), vec_b(PointGoal<float>(), 2);
    EnvironmentReward<float> reward;
    Rng ra(3), rb(3);
    const rl::Rollout<float> wa = a.collect(vec_a, 400, ra), wb = b.collect(vec_b, 400, rb);
    REQUIRE(wa.env_actions == wb.env_actions);  // the actor played no part
    REQUIRE(wa.env_actions.cwiseAbs().maxCoeff() <= 1.0f);
    const double mean = static_cast<double>(wa.env_actions.mean());
    const double var = static_cast<double>((wa.env_actions.array() - static_cast<float>(mean)).square().mean());
    REQUIRE(mean == Approx(0.0).margin(0.06));  // U(-1, 1): mean 0, variance 1/3; 800 draws
    REQUIRE(var == Approx(1.0 / 3.0).margin(0.04));
    REQUIRE(a.train(wa, reward, ra).gradient_steps == 0);
    REQUIRE(a.gradient_steps() == 0);

    // Past the warm-up the actors act, and differ.
    REQUIRE(b.train(wb, reward, rb).gradient_steps == 0);
    const rl::Rollout<float> pa = a.collect(vec_a, 20, ra), pb = b.collect(vec_b, 20, rb);
    REQUIRE(pa.env_actions != pb.env_actions);
    REQUIRE(a.train(pa, reward, ra).gradient_steps == 20);
}

TEST_CASE("SAC: replay stores terminations as terminal and truncations as bootstrapping", "[rl][sac]") {
    PointGoalOptions o;
    o.horizon = 6;
    o.goal_radius = 0.4;  // random actions often end an episode at the goal...
    o.terminate_on_success = true;
    const PointGoal<float> env(o);
    SacConfig c = tiny_sac();
    c.learning_starts = 1000;  // uniform random actions throughout
    Rng rng(8);
    Sac<float> sac(4, 2, c, rng);
    VecEnv<PointGoal<float>> vec(env, 2);
    const rl::Rollout<float> r = sac.collect(vec, 600, rng);
    Index terminated = 0, truncated = 0;
    for (Index i = 0; i < r.size(); ++i) {
        terminated += r.terminated[static_cast<std::size_t>(i)];
        truncated += r.truncated[static_cast<std::size_t>(i)];
    }
    INFO(terminated << " terminations, " << truncated << " truncations");
    REQUIRE(terminated >= 10);  // ...and others run out of time
    REQUIRE(truncated >= 10);
    // terminal = 1 exactly where s' is at the goal (a termination), 0 elsewhere,
    // in particular at truncations
    const rl::ReplaySample<float> s = sac.replay_buffer().sample(2000, rng);
    Index ones = 0;
    for (Index j = 0; j < s.size(); ++j) {
        const auto next = s.batch.next_obs.col(j);
        const bool at_goal = (next.head(2) - next.tail(2)).norm() < 0.4f;
        REQUIRE(s.terminal(j) == (at_goal ? 1.0f : 0.0f));
        ones += at_goal;
    }
    REQUIRE(ones > 0);
    REQUIRE(ones < s.size());
}
