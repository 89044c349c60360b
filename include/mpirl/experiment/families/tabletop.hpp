// mpirl/experiment/families/tabletop.hpp  (needs Box2D: link mpirl::box2d_envs)
// The Box2D tabletop suite, standing in for FactorWorld, as an experiment
// family: every task of the suite in one environment (tasks indexed in
// suite order), the factors the paper varies (object, goal, table and arm
// positions, distractors) all on, the paper's ten pool tasks, the scripted
// experts for demos.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/data/dataset.hpp"
#include "mpirl/envs/box2d/tabletop.hpp"
#include "mpirl/envs/box2d/tabletop_expert.hpp"
#include "mpirl/envs/cast.hpp"
#include "mpirl/experiment/family.hpp"
#include "mpirl/experiment/settings.hpp"

namespace mpirl::experiment {

struct TabletopFamily {
    using Inner = envs::TabletopEnv;
    using Env = envs::ScalarCast<Inner, float>;
    static constexpr std::string_view name = "tabletop";

    static envs::TabletopOptions options(const Settings& s) {
        envs::TabletopOptions o;
        o.factors.object_pose.enabled = true;
        o.factors.goal_position.enabled = true;
        o.factors.table_position.enabled = true;
        o.factors.arm_start.enabled = true;
        o.factors.distractors.enabled = true;
        if (s.horizon > 0) o.horizon = s.horizon;
        return o;
    }
    static Env make(const Settings& s) { return Env(Inner(options(s))); }
    static Index index_of(const Env& env, const std::string& task) {
        for (Index t = 0; t < env.num_tasks(); ++t)
            if (env.inner().task_name(t) == task) return t;
        throw InvalidArgument("tabletop: no task '" + task + "'");
    }
    static Index default_target(const Env& env) { return index_of(env, "button-press-wall"); }
    static std::string task_name(const Env& env, Index t) { return env.inner().task_name(t); }
    static std::vector<Index> default_pool(const Env& env, Index) {
        std::vector<Index> p;
        for (const auto& n : Inner::paper_pool_tasks()) p.push_back(index_of(env, n));
        return p;
    }
    /// Target demos per task. The paper uses 2 to 25 per FactorWorld task
    /// without listing them; these follow how hard each task is for BC here.
    static Index default_target_demos(const Env& env, Index target) {
        const std::string n = env.inner().task_name(target);
        if (n == "plate-slide-back" || n == "drawer-open") return 2;
        if (n == "door-open" || n == "door-unlock") return 5;
        if (n == "door-lock" || n == "button-press-wall") return 10;
        if (n == "lever-pull") return 25;
        return 10;
    }
    static Index horizon(const Env& env) { return env.inner().options().horizon; }
    static data::TaskDataset<float> demos(const Env& env, Index task, Index n, Rng& rng) {
        struct Act {
            envs::TabletopExpert expert;
            VectorD operator()(const Inner& e, const VectorD&, Rng&) { return expert.act(e); }
        } act;
        return float_demos(env.inner(), task, act, n, rng);
    }
};

}  // namespace mpirl::experiment
