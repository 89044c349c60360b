// mpirl/rl/common.hpp
// Small pieces the agents share: the backward call that skips dL/dx when a
// network offers it, and optional training callbacks.
#pragma once

#include <type_traits>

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

}  // namespace mpirl::rl
