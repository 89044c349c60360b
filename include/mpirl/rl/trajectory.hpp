// mpirl/rl/trajectory.hpp
// Converts the episodes a VecEnv records into data/'s Trajectory, the form
// datasets (and the proximity dataset) keep episodes in.
#pragma once

#include <vector>

#include "mpirl/core/types.hpp"
#include "mpirl/data/trajectory.hpp"
#include "mpirl/rl/vec_env.hpp"

namespace mpirl::rl {

/// The episode as a Trajectory: same observations (s_0..s_T), actions and
/// rewards; the last step is marked terminated or truncated as it ended.
/// A task id of -1 (single-task environment) becomes 0.
template <class S>
data::Trajectory<S> to_trajectory(const Episode<S>& ep) {
    const auto steps = static_cast<std::size_t>(ep.length());
    std::vector<bool> term(steps, false), trunc(steps, false);
    if (steps > 0) {
        term.back() = ep.terminated;
        trunc.back() = !ep.terminated;
    }
    return data::Trajectory<S>(ep.obs, ep.act, ep.env_rewards, std::move(term), std::move(trunc), ep.success,
                         ep.task < 0 ? 0 : ep.task);
}

/// All episodes of a list (a Rollout's `episodes`), in order.
template <class S>
std::vector<data::Trajectory<S>> to_trajectories(const std::vector<Episode<S>>& eps) {
    std::vector<data::Trajectory<S>> out;
    out.reserve(eps.size());
    for (const auto& ep : eps) out.push_back(to_trajectory(ep));
    return out;
}

}  // namespace mpirl::rl
