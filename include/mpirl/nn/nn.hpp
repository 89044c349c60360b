// mpirl/nn/nn.hpp
// Everything in nn/: dense layers, MLP, initialisers, Adam, clipping,
// Gaussian policy heads, losses and network files.
#pragma once

#include "mpirl/nn/activation.hpp"
#include "mpirl/nn/adam.hpp"
#include "mpirl/nn/clip.hpp"
#include "mpirl/nn/gaussian.hpp"
#include "mpirl/nn/gradient_penalty.hpp"
#include "mpirl/nn/init.hpp"
#include "mpirl/nn/linear.hpp"
#include "mpirl/nn/loss.hpp"
#include "mpirl/nn/lstm.hpp"
#include "mpirl/nn/mlp.hpp"
#include "mpirl/nn/serialize.hpp"
