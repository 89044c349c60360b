// mpirl/experiment/families/sanity.hpp
// Three small continuous-control families that need no multi-task pool:
// point-goal (PointGoal, its other goal regions as an optional pool),
// key-door (KeyDoor, one task) and reacher (the two-link arm, one task, demos
// from our own SAC trained once per process). Each pays the environment's
// dense reward; docs/environments/sanity.md has the details and the experts'
// measured quality.
#pragma once

#include <cstdint>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

#include "mpirl/core/rng.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/data/collect.hpp"
#include "mpirl/data/dataset.hpp"
#include "mpirl/envs/reacher.hpp"
#include "mpirl/envs/sanity.hpp"
#include "mpirl/experiment/family.hpp"
#include "mpirl/experiment/reacher_expert.hpp"
#include "mpirl/experiment/settings.hpp"

namespace mpirl::experiment {

/// The target-task demos of every sanity family unless --target-demos says otherwise.
inline constexpr Index kSanityTargetDemos = 5;

/// PointGoal (4 goal regions around the origin, dense reward -|p - g|):
/// task 0 the target, the other three the default pool (--no-pool drops
/// it), the greedy scripted expert.
struct PointGoalFamily {
    using Env = envs::PointGoal<float>;
    static constexpr std::string_view name = "point-goal";

    static Env make(const Settings& s) {
        envs::PointGoalOptions o;
        if (s.horizon > 0) o.horizon = s.horizon;
        return Env(o);
    }
    static Index default_target(const Env&) { return 0; }
    static std::string task_name(const Env&, Index t) { return std::to_string(t); }
    static std::vector<Index> default_pool(const Env& env, Index target) { return all_tasks_but(env, target); }
    static Index default_target_demos(const Env&, Index) { return kSanityTargetDemos; }
    static Index horizon(const Env& env) { return env.horizon(); }
    static data::TaskDataset<float> demos(Env env, Index task, Index n, Rng& rng) {
        env.set_task(task);
        auto act = [](const Env& e, const VectorF&, Rng&) { return e.expert_action(); };
        return data::TaskDataset<float>(data::collect(env, act, n, rng).demos);
    }
};

/// KeyDoor (touch the key, then the door; dense reward minus the remaining
/// path): one task, no pool, the scripted key-then-door expert.
struct KeyDoorFamily {
    using Env = envs::KeyDoor<float>;
    static constexpr std::string_view name = "key-door";

    static Env make(const Settings& s) {
        envs::KeyDoorOptions o;
        if (s.horizon > 0) o.horizon = s.horizon;
        return Env(o);
    }
    static Index default_target(const Env&) { return 0; }
    static std::string task_name(const Env&, Index) { return "key-door"; }
    static std::vector<Index> default_pool(const Env&, Index) { return {}; }
    static Index default_target_demos(const Env&, Index) { return kSanityTargetDemos; }
    static Index horizon(const Env& env) { return env.horizon(); }
    static data::TaskDataset<float> demos(Env env, Index, Index n, Rng& rng) {
        auto act = [](const Env& e, const VectorF&, Rng&) { return e.expert_action(); };
        return data::TaskDataset<float>(data::collect(env, act, n, rng).demos);
    }
};

/// Reacher (two-link arm, dense reward -|tip - target| - 0.1 |a|^2): one
/// task, no pool. Its expert is SAC trained on the true reward of the
/// default Reacher, once per process with a fixed seed (the first run to
/// need demos trains it, the others wait), so every run of a process, and
/// every process, records demos from the same expert.
struct ReacherFamily {
    using Env = envs::Reacher<float>;
    static constexpr std::string_view name = "reacher";
    /// The seed of the shared expert's training.
    static constexpr std::uint64_t kExpertSeed = 20261222;

    static Env make(const Settings& s) {
        envs::ReacherOptions o;
        if (s.horizon > 0) o.horizon = s.horizon;
        return Env(o);
    }
    static Index default_target(const Env&) { return 0; }
    static std::string task_name(const Env&, Index) { return "reacher"; }
    static std::vector<Index> default_pool(const Env&, Index) { return {}; }
    static Index default_target_demos(const Env&, Index) { return kSanityTargetDemos; }
    static Index horizon(const Env& env) { return env.horizon(); }

    /// The process's expert: ReacherSacExpertOptions{} trained from
    /// Rng(kExpertSeed) on the first call (thread-safe); read-only after.
    static const ReacherSacExpert& expert() {
        static std::once_flag once;
        static ReacherSacExpert trained;
        std::call_once(once, [] {
            ReacherSacExpert e;
            Rng rng(kExpertSeed);
            e.train(rng);
            trained = std::move(e);
        });
        return trained;
    }

    /// n demos of `expert`'s deterministic action in `env` (the expert is
    /// copied: acting mutates its network's caches).
    static data::TaskDataset<float> demos_of(const ReacherSacExpert& expert, Env env, Index n, Rng& rng) {
        ReacherSacExpert act = expert;
        return data::TaskDataset<float>(data::collect(env, act, n, rng).demos);
    }
    static data::TaskDataset<float> demos(const Env& env, Index, Index n, Rng& rng) {
        return demos_of(expert(), env, n, rng);
    }
};

static_assert(EnvFamily<PointGoalFamily>);
static_assert(EnvFamily<KeyDoorFamily>);
static_assert(EnvFamily<ReacherFamily>);

}  // namespace mpirl::experiment
