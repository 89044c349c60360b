// mpirl/experiment/experiment.hpp
// The experiment runner as a library: settings and their one table
// (settings.hpp), environment families (family.hpp, families/), one run
// (run.hpp), a sweep of methods x seeds (sweep.hpp) and an analysis over
// one setting's values (analysis.hpp). examples/run_experiment.cpp is the
// command line over it; examples/custom_sweep.cpp a sweep over a user's own
// family. Needs nlohmann/json (Debian's nlohmann-json3-dev); POSIX.
// families/tabletop.hpp needs Box2D and is not included here.
#pragma once

#include "mpirl/experiment/analysis.hpp"
#include "mpirl/experiment/diagnostics_log.hpp"
#include "mpirl/experiment/families/block_stacking.hpp"
#include "mpirl/experiment/families/maze2d.hpp"
#include "mpirl/experiment/families/sanity.hpp"
#include "mpirl/experiment/family.hpp"
#include "mpirl/experiment/folder_lock.hpp"
#include "mpirl/experiment/gnuplot.hpp"
#include "mpirl/experiment/run.hpp"
#include "mpirl/experiment/settings.hpp"
#include "mpirl/experiment/sweep.hpp"
