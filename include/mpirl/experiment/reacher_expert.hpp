// mpirl/experiment/reacher_expert.hpp
// Reacher's expert: our own SAC (rl::Sac<float>) trained on the
// environment's true dense reward, then acting with the actor's
// deterministic (mean) action. Here rather than in envs/, because envs/
// must not include rl/ (docs/architecture.md); needs no nlohmann/json.
#pragma once

#include <chrono>
#include <cmath>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/reward_model.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/envs/reacher.hpp"
#include "mpirl/eval/evaluate.hpp"
#include "mpirl/nn/mlp.hpp"
#include "mpirl/rl/sac.hpp"
#include "mpirl/rl/vec_env.hpp"

namespace mpirl::experiment {

/// How the Reacher expert is trained. The defaults train in about 11 s on
/// one core and succeed in 92-100% of episodes over seeds 0-5 (mean return
/// about -2.6; uniform random actions: 9%, -14); docs/environments/sanity.md
/// has the measurements and the smaller budgets tried.
struct ReacherSacExpertOptions {
    envs::ReacherOptions env;              ///< the environment trained on (its true dense reward)
    Index steps = 50'000;                  ///< environment steps of training (warm-up included)
    std::vector<Index> hidden = {64, 64};  ///< hidden widths of the actor and the twin critics
    Index num_envs = 1;                    ///< environments stepped together
    Index batch_size = 128;                ///< transitions per gradient step
    Index learning_starts = 1000;          ///< uniform random warm-up steps, no updates
    double learning_rate = 2e-3;           ///< Adam step of the actor, the critics and the temperature
    double gamma = 0.9;                    ///< discount per step (about 10 steps of look-ahead)
    double utd_ratio = 1.0;                ///< gradient steps per environment step
};

/// What train() measured.
struct ReacherSacExpertReport {
    Index env_steps = 0;
    Index gradient_steps = 0;
    double seconds = 0.0;  ///< wall time of training
};

/// SAC trained on Reacher's true reward, kept as its actor alone: act(obs)
/// is tanh(mean(obs)), Sac::act_deterministic of the trained agent. A
/// collect() expert (data/collect.hpp) through operator(). act() runs the
/// network's forward pass, which mutates its caches: one copy per thread
/// (a copy is a few thousand floats).
class ReacherSacExpert {
public:
    using Env = envs::Reacher<float>;

    explicit ReacherSacExpert(ReacherSacExpertOptions opt = {}) : opt_(std::move(opt)) {
        auto bad = [](const std::string& what) { throw InvalidArgument("ReacherSacExpertOptions: " + what); };
        if (opt_.steps < 1) bad("steps must be >= 1");
        if (opt_.hidden.empty()) bad("hidden must list at least one width");
        for (Index h : opt_.hidden)
            if (h < 1) bad("hidden widths must be >= 1");
        if (opt_.num_envs < 1) bad("num_envs must be >= 1");
        if (opt_.batch_size < 1) bad("batch_size must be >= 1");
        if (opt_.learning_starts < 0) bad("learning_starts must be >= 0");
        if (!(opt_.learning_rate > 0 && std::isfinite(opt_.learning_rate))) bad("learning_rate must be finite and > 0");
        if (!(opt_.gamma >= 0 && opt_.gamma <= 1)) bad("gamma must lie in [0, 1]");
        if (!(opt_.utd_ratio > 0 && std::isfinite(opt_.utd_ratio))) bad("utd_ratio must be finite and > 0");
        (void)Env(opt_.env);  // validates the environment's options now
    }

    const ReacherSacExpertOptions& options() const { return opt_; }
    bool trained() const { return actor_.num_layers() > 0; }
    /// The trained actor (obs -> [mean; log std]); StateError before train().
    const nn::Mlp<float>& actor() const {
        require_trained("actor");
        return actor_;
    }
    const ReacherSacExpertReport& report() const { return report_; }

    /// The SAC configuration train() uses.
    rl::SacConfig sac_config() const {
        rl::SacConfig c;
        c.hidden = opt_.hidden;
        c.actor_lr = c.critic_lr = c.alpha_lr = opt_.learning_rate;
        c.gamma = opt_.gamma;
        c.batch_size = opt_.batch_size;
        c.buffer_capacity = opt_.steps + opt_.num_envs;
        c.learning_starts = opt_.learning_starts;
        c.utd_ratio = opt_.utd_ratio;
        return c;
    }

    /// Trains SAC for options().steps environment steps on the true reward;
    /// every random draw (networks, exploration, batches, resets) comes from
    /// `rng`, so one seed gives one expert. Trains once: StateError after.
    const ReacherSacExpertReport& train(Rng& rng) {
        if (trained()) throw StateError("ReacherSacExpert::train: already trained");
        const auto t0 = std::chrono::steady_clock::now();
        const Env env(opt_.env);
        rl::Sac<float> sac(env.obs_dim(), env.act_dim(), sac_config(), rng);
        rl::VecEnv<Env> vec(env, opt_.num_envs);
        vec.set_record_episodes(false);
        EnvironmentReward<float> reward;
        sac.learn(vec, opt_.steps, reward, rng);
        actor_ = sac.actor();
        report_.env_steps = sac.total_steps();
        report_.gradient_steps = sac.gradient_steps();
        report_.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        return report_;
    }

    /// The deterministic action tanh(mean(obs)) for one observation.
    VectorF act(const VectorF& obs) {
        require_trained("act");
        const MatrixF& out = actor_.forward(obs);
        return out.topRows(Env::kActDim).col(0).array().tanh().matrix();
    }
    /// collect()'s expert interface.
    VectorF operator()(const Env&, const VectorF& obs, Rng&) { return act(obs); }

    /// Success rate and mean return of act() over `episodes` fresh episodes of `env`.
    eval::EvalResult evaluate(Env env, Index episodes, Rng& rng) {
        eval::EvalOptions o;
        o.episodes = episodes;
        return eval::evaluate(env, [this](const VectorF& obs) { return act(obs); }, rng, o);
    }

private:
    void require_trained(const char* what) const {
        if (!trained()) throw StateError(std::string("ReacherSacExpert::") + what + ": call train() first");
    }

    ReacherSacExpertOptions opt_;
    nn::Mlp<float> actor_;
    ReacherSacExpertReport report_;
};

/// A uniform random policy's success rate and mean return on `env`: the
/// floor an expert must clear. Resets draw from `starts` alone (so
/// Rng(seed) gives the episodes an expert's evaluate() sees from Rng(seed)),
/// the actions from `actions`.
inline eval::EvalResult reacher_random_floor(envs::Reacher<float> env, Index episodes, Rng& starts, Rng& actions) {
    eval::EvalOptions o;
    o.episodes = episodes;
    return eval::evaluate(
        env,
        [&actions](const VectorF&) {
            VectorF a(2);
            a << static_cast<float>(actions.uniform(-1, 1)), static_cast<float>(actions.uniform(-1, 1));
            return a;
        },
        starts, o);
}

}  // namespace mpirl::experiment
