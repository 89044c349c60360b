// mpirl/irl/bc.hpp
// Behaviour cloning, the paper's offline baseline: the actor mean is fitted
// to the target demos D alone (MSE, paper Eq. 5), with no environment
// interaction and no D_multi. It is a method of the trainer without a stage
// 2 (`offline`), so an experiment runner treats it as the others: train()
// clones once and evaluates the deterministic policy, and the history holds
// that one point at env step 0, to be drawn as a flat line over the other
// methods' curves.
#pragma once

#include <chrono>
#include <limits>
#include <string>
#include <string_view>
#include <tuple>

#include "mpirl/irl/trainer.hpp"
#include "mpirl/rl/ppo.hpp"

namespace mpirl::irl {

/// BC's defaults: 300 passes over the demos, enough for 2 Maze2D demos of
/// 1500 steps to converge (what examples/maze2d_fewshot_bc.cpp uses).
inline rl::BcOptions default_bc_options() {
    rl::BcOptions o;
    o.epochs = 300;
    return o;
}

struct BcConfig {
    /// Of these only eval_episodes, eval_seed, the final evaluation's and the
    /// checkpoint settings are used (BC takes no environment steps); all are
    /// validated.
    TrainOptions train;
    /// Epochs, minibatch and learning rate of the cloning. With
    /// update_normalizer on (the default) the observation normaliser is fitted
    /// on the target demo states alone; off, the agent's is kept as given.
    /// Either way it is frozen before cloning.
    rl::BcOptions bc = default_bc_options();

    void validate() const {
        ConfigCheck("BcConfig")
            .at_least(1, {{"bc.epochs", bc.epochs}, {"bc.minibatch_size", bc.minibatch_size}})
            .require(bc.learning_rate > 0.0, "bc.learning_rate must be > 0", bc.learning_rate);
    }
};

/// Behaviour cloning on the Trainer (Env as there; the agent an rl::ClonableAgent, default PPO
/// with 2 x 256 MLPs, the paper's); evaluation runs on the target task.
template <Environment Env, class Agent = rl::Ppo<typename Env::Scalar>>
class Bc : public Trainer<Bc<Env, Agent>, Env, Agent, BcConfig> {
    using Base = Trainer<Bc<Env, Agent>, Env, Agent, BcConfig>;
    friend Base;
    static_assert(rl::ClonableAgent<Agent>, "Bc: the agent must offer bc_pretrain and an observation normaliser");

public:
    using S = typename Env::Scalar;
    static constexpr std::string_view name = "bc";
    static constexpr bool offline = true;  // train(): stage 1 and one evaluation, no environment steps

    /// (env, demos, target_task, cfg, agent or agent config, seed); of the
    /// demos only the target task's are used.
    using Base::Base;

    /// The last epoch's mean loss of the cloning (NaN before it).
    double bc_loss() const { return state_.loss; }

    /// Mean squared error between the deterministic actions on the target
    /// demo states and the demo actions (clipped to [-1, 1], as cloned).
    double demo_mse() {
        const data::PairBatch<S> p = this->demos_.task(this->target_).all_pairs();
        const Matrix<S> target = p.act.cwiseMax(S(-1)).cwiseMin(S(1));
        const Matrix<S> diff = this->agent_.act_deterministic(p.obs) - target;
        return static_cast<double>(diff.template cast<double>().squaredNorm()) / static_cast<double>(diff.size());
    }

private:
    /// The cloning, on the target demos alone; its losses ("bc/loss",
    /// "bc/mse_before", "bc/mse_after") go to the step-0 callbacks.
    void pretrain() {
        const auto t0 = std::chrono::steady_clock::now();
        auto& d = this->stage1_diagnostics_;
        d["bc/mse_before"] = demo_mse();
        const data::PairBatch<S> p = this->demos_.task(this->target_).all_pairs();
        rl::BcOptions o = this->cfg_.bc;
        if (o.update_normalizer) this->agent_.normalizer().update(p.obs);  // a no-op if already frozen
        this->agent_.normalizer().freeze();
        o.update_normalizer = false;
        state_.loss = this->agent_.bc_pretrain(p.obs, p.act, o, this->rng_);
        d["bc/mse_after"] = demo_mse();
        d["bc/loss"] = state_.loss;
        d["time/bc"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    }

    /// The cloning's loss, and the target demos' size (a checkpoint of other demos is refused).
    struct State {
        Index demo_transitions = 0;
        double loss = std::numeric_limits<double>::quiet_NaN();

        void save(ArchiveWriter& w, std::string_view key) const {
            w.write_i64(std::string(key) + ".demo_transitions", demo_transitions);
            w.write_f64(std::string(key) + ".loss", loss);
        }
        void load(ArchiveReader& r, std::string_view key) {
            const std::string k(key);
            if (r.read_i64(k + ".demo_transitions") != demo_transitions)
                r.fail(k + ".demo_transitions", "differs from this object's target demos");
            loss = r.read_f64(k + ".loss");
        }
    };

    static auto parts(auto& m) { return std::tuple{Part{"bc", m.state_}}; }

    State state_{this->demos_.task(this->target_).num_transitions()};
};

}  // namespace mpirl::irl
