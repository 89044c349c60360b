// mpirl/irl/irl.hpp
// Every IRL method: MPIRL (and its ablations, as options), BC, GAIL, DVD,
// SQIL and GoalPro; also reachable as mpirl::Mpirl, mpirl::Gail, ... And the
// reference they are measured against: Oracle, RL on the true reward from the
// same stage 1.
#pragma once

#include "mpirl/irl/bc.hpp"
#include "mpirl/irl/common.hpp"
#include "mpirl/irl/dvd.hpp"
#include "mpirl/irl/gail.hpp"
#include "mpirl/irl/goalpro.hpp"
#include "mpirl/irl/mpirl.hpp"
#include "mpirl/irl/oracle.hpp"
#include "mpirl/irl/sqil.hpp"

namespace mpirl {
using irl::Bc;
using irl::Dvd;
using irl::Gail;
using irl::GoalPro;
using irl::Mpirl;
using irl::Oracle;
using irl::Sqil;
}  // namespace mpirl
