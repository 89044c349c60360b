// mpirl/rl/common.hpp
// Small pieces the agents share: the backward call that skips dL/dx when a
// network offers it, and optional training callbacks.
#pragma once

#include <string>
#include <type_traits>

#include "mpirl/core/error.hpp"
#include "mpirl/core/types.hpp"

namespace mpirl::rl {

namespace detail {

/// Adds a network's parameter gradients for dL/dy = dy. Uses
/// accumulate_gradients (no dL/dx) when the network has it.
template <class N, class M>
void network_backward(N& net, const M& dy) {
    if constexpr (requires { net.accumulate_gradients(dy); })
        net.accumulate_gradients(dy);
    else
        (void)net.backward(dy);
}

/// Calls a training callback; a callback may return void (never stops) or
/// something convertible to bool (true stops training).
template <class C, class... Args>
bool invoke_callback(C& cb, Args&... args) {
    if constexpr (std::is_void_v<std::invoke_result_t<C&, Args&...>>) {
        cb(args...);
        return false;
    } else {
        return static_cast<bool>(cb(args...));
    }
}

/// The default callback: does nothing.
struct NoCallback {
    template <class... Args>
    void operator()(Args&...) const {}
};

}  // namespace detail

/// The length of Ppo::learn's loop: `total` more environment steps, in
/// rollouts of `rollout` steps over all envs (rounded up to a multiple of
/// their number), one update each. The IRL methods drive their own loop
/// with irl::TrainOptions instead; the agent's configuration holds no length.
struct LearnSteps {
    Index total = 0;
    Index rollout = 2048;  ///< SB3's n_steps x n_envs default

    /// learn(vec, n, ...) reads as n steps in rollouts of 2048; learn(vec, {n, r}, ...) sets both.
    LearnSteps(Index total_steps, Index rollout_steps = 2048) : total(total_steps), rollout(rollout_steps) {}

    void validate() const {
        if (total < 0) throw InvalidArgument("LearnSteps: total must be >= 0, got " + std::to_string(total));
        if (rollout < 1) throw InvalidArgument("LearnSteps: rollout must be >= 1, got " + std::to_string(rollout));
    }
};

}  // namespace mpirl::rl
