// mpirl/core/optimizer.hpp
// The Optimizer concept: updates a flat parameter span from a gradient span
// and can save its own state for checkpoints.
#pragma once

#include <concepts>
#include <span>
#include <string_view>

#include "mpirl/core/serialize.hpp"

namespace mpirl {

/// A first-order optimiser for parameters of type Scalar.
///   void step(std::span<Scalar> params, std::span<const Scalar> grads);
///   void save(ArchiveWriter&, std::string_view prefix) const;
///   void load(ArchiveReader&, std::string_view prefix);
/// One optimiser object serves one parameter buffer; its state (moments,
/// step count) is sized on the first step.
template <class O, class Scalar>
concept Optimizer = std::floating_point<Scalar> &&
                    requires(O& o, const O& co, std::span<Scalar> p, std::span<const Scalar> g, ArchiveWriter& w,
                             ArchiveReader& r, std::string_view prefix) {
                        o.step(p, g);
                        co.save(w, prefix);
                        o.load(r, prefix);
                    };

}  // namespace mpirl
