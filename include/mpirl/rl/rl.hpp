// mpirl/rl/rl.hpp
// Everything in rl/: vectorised environments, observation normaliser,
// rollouts, GAE, PPO, replay buffers and SAC.
#pragma once

#include "mpirl/rl/algorithm.hpp"
#include "mpirl/rl/checkpoint.hpp"
#include "mpirl/rl/common.hpp"
#include "mpirl/rl/gae.hpp"
#include "mpirl/rl/normalizer.hpp"
#include "mpirl/rl/parallel.hpp"
#include "mpirl/rl/ppo.hpp"
#include "mpirl/rl/ppo_loss.hpp"
#include "mpirl/rl/replay_buffer.hpp"
#include "mpirl/rl/rollout.hpp"
#include "mpirl/rl/sac.hpp"
#include "mpirl/rl/trajectory.hpp"
#include "mpirl/rl/vec_env.hpp"
