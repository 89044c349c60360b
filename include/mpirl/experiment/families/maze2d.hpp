// mpirl/experiment/families/maze2d.hpp
// Maze2D as an experiment family: the layout preset of Settings::layout
// (LARGE by default), tasks 0-3 the goal balls, 2 target demos, the other
// balls as the pool, the scripted planner as the expert. Its PPO default is
// the exploring preset (rl::exploring_fine_tuning_ppo_config): a ball that
// stalls against a wall needs the wide noise to learn from.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "mpirl/core/rng.hpp"
#include "mpirl/data/collect.hpp"
#include "mpirl/data/dataset.hpp"
#include "mpirl/envs/maze2d.hpp"
#include "mpirl/envs/maze2d_expert.hpp"
#include "mpirl/experiment/family.hpp"
#include "mpirl/experiment/settings.hpp"
#include "mpirl/rl/ppo.hpp"

namespace mpirl::experiment {

struct Maze2DFamily {
    using Env = envs::Maze2DF;
    static constexpr std::string_view name = "maze2d";

    static Env make(const Settings& s) {
        auto o = envs::Maze2DOptions::preset(s.layout);
        if (s.horizon > 0) o.horizon = s.horizon;
        if (s.maze_reward == "dense") o.reward = envs::Maze2DReward::Dense;
        if (s.maze_reward == "geodesic") o.reward = envs::Maze2DReward::Geodesic;
        o.shaping_per_cell = s.maze_shaping;
        return Env(o);
    }
    static Index default_target(const Env&) { return 0; }
    static std::string task_name(const Env&, Index t) { return std::to_string(t); }
    static std::vector<Index> default_pool(const Env& env, Index target) { return all_tasks_but(env, target); }
    static Index default_target_demos(const Env&, Index) { return 2; }
    static Index horizon(const Env& env) { return env.options().horizon; }
    static data::TaskDataset<float> demos(Env env, Index task, Index n, Rng& rng) {
        env.set_task(task);
        envs::Maze2DExpert expert;
        auto act = [&expert](const Env& e, const VectorF&, Rng& r) { return expert.act(e, r); };
        return data::TaskDataset<float>(data::collect(env, act, n, rng).demos);
    }
    static std::string title(const Settings& s) { return "maze2d " + s.layout; }
    static void defaults(Settings& s) { set_ppo(s, rl::exploring_fine_tuning_ppo_config()); }
};

}  // namespace mpirl::experiment
