// mpirl/rl/bc_options.hpp
// The options of behaviour cloning (an on-policy agent's bc_pretrain),
// on their own so that code which only configures cloning (the IRL methods'
// stage 1) does not pull in PPO.
#pragma once

#include "mpirl/core/types.hpp"

namespace mpirl::rl {

/// Behaviour-cloning options for Ppo::bc_pretrain.
struct BcOptions {
    Index epochs = 100;             ///< passes over the demonstrations
    Index minibatch_size = 64;
    double learning_rate = 1e-3;    ///< a fresh Adam for the policy mean network (PPO's own is untouched)
    bool update_normalizer = true;  ///< add the demo observations to the normaliser first (unless frozen)
};

}  // namespace mpirl::rl
