// mpirl/experiment/families/block_stacking.hpp
// Block Stacking as an experiment family: purple_on_blue the target (25
// demos), the paper's three multi-task stacks as the pool, the scripted
// pick-and-place expert. Settings::block_reward picks the true reward the
// Oracle trains on (sparse, or SPiRL's staged values).
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "mpirl/core/rng.hpp"
#include "mpirl/data/dataset.hpp"
#include "mpirl/envs/block_stacking.hpp"
#include "mpirl/envs/block_stacking_expert.hpp"
#include "mpirl/envs/cast.hpp"
#include "mpirl/experiment/family.hpp"
#include "mpirl/experiment/settings.hpp"

namespace mpirl::experiment {

struct BlockStackingFamily {
    using Inner = envs::BlockStacking;
    using Env = envs::ScalarCast<Inner, float>;
    static constexpr std::string_view name = "block-stacking";

    static Env make(const Settings& s) {
        envs::BlockStackingOptions o;
        if (s.horizon > 0) o.horizon = s.horizon;
        if (s.block_reward == "staged") o.reward = envs::BlockStackingReward::Staged;
        return Env(Inner(o));
    }
    static Index default_target(const Env&) { return Inner::target_task; }
    static std::string task_name(const Env&, Index t) { return Inner::task_name(t); }
    static std::vector<Index> default_pool(const Env&, Index) {
        return {Inner::multi_tasks.begin(), Inner::multi_tasks.end()};
    }
    static Index default_target_demos(const Env&, Index) { return 25; }
    static Index horizon(const Env& env) { return env.inner().options().horizon; }
    static data::TaskDataset<float> demos(const Env& env, Index task, Index n, Rng& rng) {
        // The expert keeps per-episode state; collect() calls reset() after each env.reset.
        struct Act {
            envs::BlockStackingExpert expert;
            void reset(const Inner& e, Rng& r) { expert.reset(e, r); }
            VectorD operator()(const Inner& e, const VectorD&, Rng& r) { return expert.act(e, r); }
        } act;
        return float_demos(env.inner(), task, act, n, rng);
    }
};

}  // namespace mpirl::experiment
