// mpirl/core/core.hpp
// Everything in core/: errors, Eigen aliases, the RNG, the archive format and
// the concepts users implement.
#pragma once

#include "mpirl/core/environment.hpp"
#include "mpirl/core/error.hpp"
#include "mpirl/core/network.hpp"
#include "mpirl/core/reward_model.hpp"
#include "mpirl/core/rl_algorithm.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/core/types.hpp"
