// mpirl/rl/gae.hpp
// Generalised advantage estimation, GAE(lambda) (Schulman et al. 2016), over
// N interleaved environments, with time-limit truncation bootstrapped.
#pragma once

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/types.hpp"

namespace mpirl::rl {

template <class S>
struct GaeResult {
    Vector<S> advantages;  ///< A_t
    Vector<S> returns;     ///< A_t + V(s_t), the value targets (lambda-returns)
};

/// GAE over a rollout of T steps of N environments stored step-major: entry
/// t*N + e is step t of environment e. For each entry:
///   next value = 0                       if terminated (true terminal state),
///              = bootstrap_values[i]     if truncated (V of the final observation),
///              = values[i + N]           otherwise, or last_values[e] at t = T-1;
///   delta      = r + gamma * next value - V(s_t)
///   A_t        = delta + gamma * lambda * A_{t+1}, the sum cut where the episode ended.
/// `bootstrap_values` is read only where truncated and not terminated.
/// Sums are taken in double. ShapeError on inconsistent sizes,
/// InvalidArgument for gamma or lambda outside [0, 1].
template <class S>
GaeResult<S> compute_gae(const Vector<S>& rewards, const Vector<S>& values, const Vector<S>& bootstrap_values,
                         const Vector<S>& last_values, const std::vector<std::uint8_t>& terminated,
                         const std::vector<std::uint8_t>& truncated, Index num_envs, double gamma, double lambda) {
    if (num_envs < 1) throw InvalidArgument("compute_gae: num_envs must be >= 1");
    if (!(gamma >= 0.0 && gamma <= 1.0)) throw InvalidArgument("compute_gae: gamma must lie in [0, 1]");
    if (!(lambda >= 0.0 && lambda <= 1.0)) throw InvalidArgument("compute_gae: lambda must lie in [0, 1]");
    const Index n = rewards.size();
    if (n % num_envs != 0)
        throw ShapeError("compute_gae: " + std::to_string(n) + " rewards is not a multiple of num_envs = " +
                         std::to_string(num_envs));
    check_shape(values, n, 1, "compute_gae: values");
    check_shape(bootstrap_values, n, 1, "compute_gae: bootstrap_values");
    check_shape(last_values, num_envs, 1, "compute_gae: last_values");
    if (static_cast<Index>(terminated.size()) != n || static_cast<Index>(truncated.size()) != n)
        throw ShapeError("compute_gae: terminated and truncated need one flag per reward");
    const Index steps = n / num_envs;
    GaeResult<S> out{Vector<S>(n), Vector<S>(n)};
    for (Index e = 0; e < num_envs; ++e) {
        double next_adv = 0.0;
        for (Index t = steps - 1; t >= 0; --t) {
            const Index i = t * num_envs + e;
            const auto k = static_cast<std::size_t>(i);
            const bool ended = terminated[k] || truncated[k];
            double next_value;
            if (terminated[k])
                next_value = 0.0;
            else if (truncated[k])
                next_value = static_cast<double>(bootstrap_values(i));
            else if (t == steps - 1)
                next_value = static_cast<double>(last_values(e));
            else
                next_value = static_cast<double>(values(i + num_envs));
            const double v = static_cast<double>(values(i));
            const double delta = static_cast<double>(rewards(i)) + gamma * next_value - v;
            const double adv = delta + (ended ? 0.0 : gamma * lambda * next_adv);
            out.advantages(i) = static_cast<S>(adv);
            out.returns(i) = static_cast<S>(adv + v);
            next_adv = adv;
        }
    }
    if (!out.advantages.allFinite()) throw NumericError("compute_gae: non-finite advantage (check rewards and values)");
    return out;
}

}  // namespace mpirl::rl
