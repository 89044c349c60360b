// mpirl/experiment/family.hpp
// An environment family: what the experiment runner needs of an environment
// to sweep methods x seeds over it. A user's own simulator joins the runner
// by implementing EnvFamily (examples/custom_sweep.cpp does, in a page):
//
//   struct MyFamily {
//       using Env = MyEnv;                                   // an Environment over float (single-task: task 0)
//       static constexpr std::string_view name = "my-env";   // Settings::env, folder titles
//       static Env make(const Settings&);                    // the environment of a run
//       static Index default_target(const Env&);             // the target task when none is given
//       static std::string task_name(const Env&, Index task);
//       static std::vector<Index> default_pool(const Env&, Index target);
//       static Index default_target_demos(const Env&, Index target);
//       static Index horizon(const Env&);                    // MPIRL's and GoalPro's per-step discount
//       static TaskDataset<float> demos(const Env&, Index task, Index n, Rng&);  // the expert's
//       static void defaults(Settings&);                     // optional: this family's defaults
//   };
//
// The runner resolves the target and pool (by index or name), seeds the
// demos from the run's seed only (every method of a seed sees the same ones)
// and builds every method on them.
#pragma once

#include <algorithm>
#include <concepts>
#include <cstdint>
#include <string>
#include <optional>
#include <string_view>
#include <tuple>
#include <type_traits>
#include <vector>

#include "mpirl/core/environment.hpp"
#include "mpirl/core/error.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/data/collect.hpp"
#include "mpirl/data/dataset.hpp"
#include "mpirl/experiment/settings.hpp"

namespace mpirl::experiment {

template <class F>
concept EnvFamily = Environment<typename F::Env> &&
                    requires(const Settings& s, const typename F::Env& env, Index t, Rng& rng) {
                        { F::name } -> std::convertible_to<std::string_view>;
                        { F::make(s) } -> std::same_as<typename F::Env>;
                        { F::default_target(env) } -> std::convertible_to<Index>;
                        { F::task_name(env, t) } -> std::convertible_to<std::string>;
                        { F::default_pool(env, t) } -> std::convertible_to<std::vector<Index>>;
                        { F::default_target_demos(env, t) } -> std::convertible_to<Index>;
                        { F::horizon(env) } -> std::convertible_to<Index>;
                        { F::demos(env, t, t, rng) } -> std::same_as<data::TaskDataset<float>>;
                    };

/// The settings a family starts from: Settings{} with `env` set to the
/// family's name and the family's own defaults (EnvFamily::defaults) applied.
template <EnvFamily F>
Settings family_defaults() {
    Settings s;
    s.env = std::string(F::name);
    if constexpr (requires { F::defaults(s); }) F::defaults(s);
    return s;
}

/// A task given by index or by name (names as the family spells them).
template <class NameOf>
Index resolve_task(const std::string& text, Index num_tasks, NameOf name_of, const char* what) {
    std::size_t used = 0;
    long v = -1;
    try {
        v = std::stol(text, &used);
    } catch (const std::exception&) {
        used = 0;
    }
    if (!text.empty() && used == text.size()) {
        if (v < 0 || v >= num_tasks)
            throw InvalidArgument(std::string(what) + ": task " + text + " outside [0, " + std::to_string(num_tasks) +
                                  ")");
        return static_cast<Index>(v);
    }
    std::string names;
    for (Index t = 0; t < num_tasks; ++t) {
        if (name_of(t) == text) return t;
        names += (t ? ", " : "") + name_of(t);
    }
    throw InvalidArgument(std::string(what) + ": unknown task '" + text + "' (tasks: " + names + ")");
}

/// The tasks of a family's environment: num_tasks() of a
/// MultiTaskEnvironment; a single-task Environment has one, task 0.
template <Environment Env>
Index task_count(const Env& env) {
    if constexpr (MultiTaskEnvironment<Env>)
        return env.num_tasks();
    else
        return 1;
}

/// Every task of a multi-task environment but `target`: the usual default pool.
template <MultiTaskEnvironment Env>
std::vector<Index> all_tasks_but(const Env& env, Index target) {
    std::vector<Index> p;
    for (Index t = 0; t < env.num_tasks(); ++t)
        if (t != target) p.push_back(t);
    return p;
}

/// The sweep's tasks resolved against the environment.
struct Tasks {
    Index target = 0;
    Index target_demos = 0;
    std::vector<Index> pool;
    std::string describe;  // "target (n demos), pool: a, b, c (m demos each)" for the log
};

/// The target and pool of the settings (InvalidArgument naming the flag on
/// a bad task, a duplicate, a pool count too large or the target in the pool).
template <EnvFamily F>
Tasks resolve_tasks(const Settings& s, const typename F::Env& env) {
    auto name_of = [&env](Index t) { return std::string(F::task_name(env, t)); };
    Tasks k;
    k.target = s.target.empty() ? F::default_target(env) : resolve_task(s.target, task_count(env), name_of, "--target");
    k.target_demos = s.target_demos > 0 ? s.target_demos : F::default_target_demos(env, k.target);
    for (const auto& p : s.pool_tasks) {
        const Index t = resolve_task(p, task_count(env), name_of, "--pool-tasks");
        if (std::find(k.pool.begin(), k.pool.end(), t) != k.pool.end())
            throw InvalidArgument("--pool-tasks: task " + name_of(t) + " is listed twice");
        k.pool.push_back(t);
    }
    if (!s.no_pool && k.pool.empty()) k.pool = F::default_pool(env, k.target);
    if (s.pool_count > 0) {
        if (s.pool_count > static_cast<Index>(k.pool.size()))
            throw InvalidArgument("pool count " + std::to_string(s.pool_count) + " exceeds the pool's " +
                                  std::to_string(k.pool.size()) + " tasks");
        k.pool.resize(static_cast<std::size_t>(s.pool_count));
    }
    if (std::find(k.pool.begin(), k.pool.end(), k.target) != k.pool.end())
        throw InvalidArgument("--pool-tasks must not contain the target task " + std::to_string(k.target));
    k.describe = name_of(k.target) + " (" + std::to_string(k.target_demos) + " demos), pool:";
    for (std::size_t i = 0; i < k.pool.size(); ++i) k.describe += (i ? ", " : " ") + name_of(k.pool[i]);
    if (k.pool.empty()) k.describe += " none";
    k.describe += " (" + std::to_string(s.pool_demos) + " demos each)";
    return k;
}

/// The demos of one run: the target's first, then each pool task's. They
/// depend on the seed only (each task its own stream), so every method of a
/// seed sees the same ones, whichever methods the sweep holds.
template <EnvFamily F>
data::MultiTaskDataset<float> seed_demos(const Settings& s, const typename F::Env& env, const Tasks& tasks,
                                   std::uint64_t seed) {
    data::MultiTaskDataset<float> demos;
    Rng rng(1'000'003ULL * seed + 17);
    demos.add(F::demos(env, tasks.target, tasks.target_demos, rng));
    for (Index t : tasks.pool) {
        Rng r(1'000'003ULL * seed + 101 + static_cast<std::uint64_t>(t));
        demos.add(F::demos(env, t, s.pool_demos, r));
    }
    return demos;
}

/// An expert's demos of one task of a double-precision environment (a
/// family's ScalarCast inner environment), cast to float. `act` is a
/// collect() actor (data/collect.hpp).
template <class Inner, class Act>
data::TaskDataset<float> float_demos(Inner env, Index task, Act&& act, Index n, Rng& rng) {
    env.set_task(task);
    data::TaskDataset<float> out;
    for (const auto& d : data::collect(env, act, n, rng).demos) out.add(d.template cast<float>());
    return out;
}

/// A list of families, for a runner that picks one by name at run time.
template <EnvFamily... Fs>
struct FamilyList {
    static std::vector<std::string> names() { return {std::string(Fs::name)...}; }
    static bool contains(const std::string& name) { return ((name == Fs::name) || ...); }
};

/// Calls `f.template operator()<F>()` with the family named `name` and
/// returns what it returns; InvalidArgument listing the known names otherwise.
template <EnvFamily... Fs, class Visitor>
decltype(auto) visit_family(const std::string& name, Visitor&& f, FamilyList<Fs...> list) {
    using First = std::tuple_element_t<0, std::tuple<Fs...>>;
    using R = decltype(f.template operator()<First>());
    if (!list.contains(name)) {
        std::string known;
        for (const auto& n : list.names()) known += (known.empty() ? "" : ", ") + n;
        throw InvalidArgument("--env: unknown environment family '" + name + "' (known: " + known + ")");
    }
    if constexpr (std::is_void_v<R>) {
        (void)((name == Fs::name ? (f.template operator()<Fs>(), true) : false) || ...);
    } else {
        std::optional<R> out;
        (void)((name == Fs::name ? (out.emplace(f.template operator()<Fs>()), true) : false) || ...);
        return R(std::move(*out));
    }
}

}  // namespace mpirl::experiment
