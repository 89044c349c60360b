// mpirl/rl/normalizer.hpp
// The agents' observation normaliser, which lives in nn/ (the reward models
// use it too), under its rl:: names.
#pragma once

#include "mpirl/nn/normalizer.hpp"

namespace mpirl::rl {
using nn::NormalizerOptions;
using nn::ObservationNormalizer;
using nn::RunningMeanStd;
}  // namespace mpirl::rl
