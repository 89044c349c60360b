// mpirl/irl/irl.hpp
// Every IRL method: MPIRL (and its ablations, as options), BC, GAIL, AIRL,
// DVD, SQIL and GoalPro, also reachable as mpirl::Mpirl, mpirl::Gail, ...;
// the reference they are measured against, Oracle (RL on the true reward
// from the same stage 1); and their registry by name.
#pragma once

#include "mpirl/irl/airl.hpp"
#include "mpirl/irl/bc.hpp"
#include "mpirl/irl/common.hpp"
#include "mpirl/irl/dvd.hpp"
#include "mpirl/irl/gail.hpp"
#include "mpirl/irl/goalpro.hpp"
#include "mpirl/irl/mpirl.hpp"
#include "mpirl/irl/oracle.hpp"
#include "mpirl/irl/registry.hpp"
#include "mpirl/irl/sqil.hpp"
#include "mpirl/irl/trainer.hpp"

namespace mpirl {
using irl::Airl;
using irl::Bc;
using irl::Dvd;
using irl::Gail;
using irl::GoalPro;
using irl::Mpirl;
using irl::Oracle;
using irl::Sqil;
}  // namespace mpirl
