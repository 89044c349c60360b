// mpirl/irl/oracle.hpp
// The reference the learned rewards are measured against: the same stage 1
// as the PPO-based IRL methods (normaliser fitted on every demo state and
// frozen, BC of the actor on the target demos), then RL on the environment's
// own reward. It is not an IRL method (it reads the true reward, which no
// IRL method may); it answers "how far can the RL fine-tuning itself go from
// this start in this budget", which separates a reward's failure from the
// RL algorithm's.
#pragma once

#include <cstdint>
#include <string_view>

#include "mpirl/irl/trainer.hpp"
#include "mpirl/rl/ppo.hpp"

namespace mpirl::irl {

struct OracleConfig {
    TrainOptions train;
    Stage1Options stage1;  ///< the IRL methods' stage 1
};

/// RL on the environment's true reward from the IRL methods' stage 1, on the
/// Trainer (Env and Agent as there; default agent PPO with 2 x 256 MLPs).
template <Environment Env, class Agent = rl::Ppo<typename Env::Scalar>>
class Oracle : public Trainer<Oracle<Env, Agent>, Env, Agent, OracleConfig> {
    using Base = Trainer<Oracle<Env, Agent>, Env, Agent, OracleConfig>;
    friend Base;

public:
    using S = typename Env::Scalar;
    using Reward = EnvironmentReward<S>;
    static constexpr std::string_view name = "oracle";

    /// demos: the target-task demos (BC) and any pool (used only to fit the normaliser, as the IRL methods do)
    using Base::Base;  // (env, demos, target_task, cfg, agent or agent config, seed)

    Reward& reward() { return reward_; }

private:
    Reward reward_{};
};

}  // namespace mpirl::irl
