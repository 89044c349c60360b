// mpirl/mpirl.hpp
// Umbrella header: the whole library except the optional Box2D
// environments (mpirl/envs/box2d/...) and HDF5 files (mpirl/data/hdf5.hpp).
// Prefer including the headers you use; this one is for quick starts.
#pragma once

#include "mpirl/core/core.hpp"
#include "mpirl/data/collect.hpp"
#include "mpirl/data/dataset.hpp"
#include "mpirl/data/trajectory.hpp"
#include "mpirl/envs/cast.hpp"
#include "mpirl/envs/maze2d.hpp"
#include "mpirl/envs/maze2d_expert.hpp"
#include "mpirl/envs/maze2d_render.hpp"
#include "mpirl/nn/nn.hpp"
#include "mpirl/eval/csv.hpp"
#include "mpirl/eval/evaluate.hpp"
#include "mpirl/eval/plot.hpp"
#include "mpirl/eval/progress.hpp"
#include "mpirl/irl/irl.hpp"
#include "mpirl/reward/proximity_dataset.hpp"
