// mpirl/envs/sanity.hpp
// Two analytic sanity environments with a true reward, small enough to learn
// in seconds: PointGoal (reach a goal, multi-task) and KeyDoor (touch a key first).
#pragma once

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>
#include <string_view>

#include "mpirl/core/environment.hpp"
#include "mpirl/core/error.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/core/types.hpp"

namespace mpirl::envs {

/// How a sanity environment pays its true reward.
enum class SanityReward {
    Dense,   ///< minus the remaining distance to go (arena units), every step
    Sparse,  ///< 1 on every step the success condition holds, else 0
};

namespace detail::sanity {

inline void check_positive(double v, const char* what) {
    if (!(std::isfinite(v) && v > 0.0))
        throw InvalidArgument(std::string(what) + " must be finite and > 0, got " + std::to_string(v));
}

/// Kinematic point in the arena [-1, 1]^2: a unit action moves step_size.
template <class S>
void move_point(Vector<S>& pos, const Vector<S>& action, double step_size) {
    for (Index i = 0; i < 2; ++i) {
        const S a = std::clamp(action(i), S(-1), S(1));
        pos(i) = std::clamp(static_cast<S>(pos(i) + static_cast<S>(step_size) * a), S(-1), S(1));
    }
}

/// The action a greedy expert takes towards `target` (full speed, clipped).
template <class S>
Vector<S> towards(const Vector<S>& pos, const Vector<S>& target, double step_size) {
    Vector<S> a = (target - pos) / static_cast<S>(step_size);
    return a.cwiseMax(S(-1)).cwiseMin(S(1));
}

template <class S>
Vector<S> uniform_point(Rng& rng, double lo, double hi) {
    Vector<S> p(2);
    p(0) = static_cast<S>(rng.uniform(lo, hi));
    p(1) = static_cast<S>(rng.uniform(lo, hi));
    return p;
}

/// Uniform in the disc of radius r around c, clipped to the arena.
template <class S>
Vector<S> jittered(Rng& rng, const Vector<S>& c, double r) {
    const double rho = r * std::sqrt(rng.uniform());
    const double phi = 2.0 * std::numbers::pi * rng.uniform();
    Vector<S> p = c;
    p(0) = std::clamp(static_cast<S>(c(0) + rho * std::cos(phi)), S(-1), S(1));
    p(1) = std::clamp(static_cast<S>(c(1) + rho * std::sin(phi)), S(-1), S(1));
    return p;
}

inline void check_started(Index horizon, Index t, const char* name) {
    if (t < 0) throw StateError(std::string(name) + "::step: call reset() before the first step");
    if (t >= horizon) throw StateError(std::string(name) + "::step: the episode is over; call reset()");
}

}  // namespace detail::sanity

/// PointGoal options. Lengths are in arena units; the arena is [-1, 1]^2.
struct PointGoalOptions {
    Index horizon = 50;               ///< steps per episode, then truncation
    double step_size = 0.1;           ///< displacement per step of a full (|a| = 1) action
    double goal_radius = 0.1;         ///< success: distance to the goal below this
    Index num_tasks = 4;              ///< goal regions; task i is centred at angle pi/4 + 2 pi i / num_tasks
    double task_radius = 0.6;         ///< distance of each task's goal centre from the origin
    double goal_jitter = 0.3;         ///< goal drawn uniformly in a disc of this radius around the centre
    bool observe_goal = true;         ///< observation [x, y, gx, gy] (true) or [x, y] (false)
    SanityReward reward = SanityReward::Dense;
    bool terminate_on_success = false;  ///< off by default (see the episode conventions)
};

/// A kinematic point mass reaching a random goal.
/// Observation [x, y, gx, gy] (or [x, y] with observe_goal = false), action
/// in [-1, 1]^2 moves the point by step_size * a, clipped to the arena.
/// Start uniform over the arena; goal jittered around the current task's
/// centre. Dense reward -|p - g| after the move; sparse 1 inside the goal
/// radius. Models MultiTaskEnvironment (set_task acts at the next reset).
template <class S = float>
class PointGoal {
public:
    using Scalar = S;

    explicit PointGoal(PointGoalOptions opt = {}) : opt_(opt) {
        if (opt_.horizon < 1) throw InvalidArgument("PointGoalOptions: horizon must be >= 1");
        if (opt_.num_tasks < 1) throw InvalidArgument("PointGoalOptions: num_tasks must be >= 1");
        detail::sanity::check_positive(opt_.step_size, "PointGoalOptions: step_size");
        detail::sanity::check_positive(opt_.goal_radius, "PointGoalOptions: goal_radius");
        if (!(opt_.goal_jitter >= 0.0 && std::isfinite(opt_.goal_jitter)))
            throw InvalidArgument("PointGoalOptions: goal_jitter must be finite and >= 0");
        if (!(std::isfinite(opt_.task_radius) && std::abs(opt_.task_radius) <= 1.0))
            throw InvalidArgument("PointGoalOptions: task_radius must lie in [-1, 1]");
        pos_ = Vector<S>::Zero(2);
        goal_ = task_centre(0);
    }

    Index obs_dim() const { return opt_.observe_goal ? 4 : 2; }
    Index act_dim() const { return 2; }
    Index horizon() const { return opt_.horizon; }
    const PointGoalOptions& options() const { return opt_; }

    Index num_tasks() const { return opt_.num_tasks; }
    Index task() const { return task_; }
    void set_task(Index task) {
        if (task < 0 || task >= opt_.num_tasks)
            throw InvalidArgument("PointGoal::set_task: task " + std::to_string(task) + " outside [0, " +
                                  std::to_string(opt_.num_tasks) + ")");
        task_ = task;
    }

    /// Centre of task i's goal region.
    Vector<S> task_centre(Index i) const {
        const double phi = std::numbers::pi / 4 + 2.0 * std::numbers::pi * static_cast<double>(i) /
                                                      static_cast<double>(opt_.num_tasks);
        Vector<S> c(2);
        c << static_cast<S>(opt_.task_radius * std::cos(phi)), static_cast<S>(opt_.task_radius * std::sin(phi));
        return c;
    }

    Vector<S> reset(Rng& rng) {
        pos_ = detail::sanity::uniform_point<S>(rng, -1.0, 1.0);
        goal_ = detail::sanity::jittered<S>(rng, task_centre(task_), opt_.goal_jitter);
        t_ = 0;
        return observation();
    }

    StepResult<S> step(const Vector<S>& action) {
        check_action(action, 2, "PointGoal");
        detail::sanity::check_started(opt_.horizon, t_, "PointGoal");
        detail::sanity::move_point(pos_, action, opt_.step_size);
        ++t_;
        const S d = (pos_ - goal_).norm();
        const bool success = d < static_cast<S>(opt_.goal_radius);
        StepResult<S> r;
        r.obs = observation();
        r.reward = opt_.reward == SanityReward::Dense ? -d : (success ? S(1) : S(0));
        r.success = success;
        r.terminated = opt_.terminate_on_success && success;
        r.truncated = !r.terminated && t_ >= opt_.horizon;
        if (r.terminated) t_ = opt_.horizon;
        return r;
    }

    /// What a scripted expert does now: full speed straight at the goal.
    Vector<S> expert_action() const { return detail::sanity::towards(pos_, goal_, opt_.step_size); }

    const Vector<S>& position() const { return pos_; }
    const Vector<S>& goal() const { return goal_; }

    /// Episode state (position, goal, task, step count) for checkpoints.
    void save(ArchiveWriter& w, std::string_view prefix) const {
        const std::string b(prefix);
        w.write_array(b + ".pos", pos_);
        w.write_array(b + ".goal", goal_);
        w.write_i64(b + ".task", task_);
        w.write_i64(b + ".t", t_);
    }
    void load(ArchiveReader& r, std::string_view prefix) {
        const std::string b(prefix);
        Vector<S> pos = r.read_array<S>(b + ".pos", 2, 1);
        Vector<S> goal = r.read_array<S>(b + ".goal", 2, 1);
        const auto task = r.read_i64(b + ".task");
        if (task < 0 || task >= opt_.num_tasks) r.fail(b + ".task", "is outside this environment's task range");
        const auto t = r.read_i64(b + ".t");
        if (t < -1 || t > opt_.horizon) r.fail(b + ".t", "is outside [-1, horizon]");
        pos_ = std::move(pos);
        goal_ = std::move(goal);
        task_ = static_cast<Index>(task);
        t_ = static_cast<Index>(t);
    }

private:
    Vector<S> observation() const {
        Vector<S> o(obs_dim());
        o.head(2) = pos_;
        if (opt_.observe_goal) o.tail(2) = goal_;
        return o;
    }

    PointGoalOptions opt_;
    Vector<S> pos_, goal_;
    Index task_ = 0;
    Index t_ = -1;
};

/// KeyDoor options. Lengths are in arena units; the arena is [-1, 1]^2.
struct KeyDoorOptions {
    Index horizon = 80;              ///< steps per episode, then truncation
    double step_size = 0.1;          ///< displacement per step of a full action
    double key_radius = 0.15;        ///< the key is picked up within this distance
    double door_radius = 0.15;       ///< success: holding the key within this distance of the door
    double jitter = 0.25;            ///< key and door drawn in discs of this radius around their centres
    double key_x = -0.6, key_y = 0.6;    ///< centre of the key region
    double door_x = 0.6, door_y = -0.6;  ///< centre of the door region
    SanityReward reward = SanityReward::Dense;
    bool terminate_on_success = false;
};

/// A point that must touch a key before the door counts: credit for the
/// door is delayed behind a sub-goal the reward at the door never mentions.
/// Observation [x, y, kx, ky, dx, dy, has_key]; action as in PointGoal.
/// Start uniform over the arena. Dense reward: minus the remaining path
/// length, -(|p - k| + |k - d|) before the key, -|p - d| after (so the
/// reward does not drop at pickup); sparse: 1 on each step holding the key
/// inside the door radius. Success is that sparse condition.
template <class S = float>
class KeyDoor {
public:
    using Scalar = S;

    explicit KeyDoor(KeyDoorOptions opt = {}) : opt_(opt) {
        if (opt_.horizon < 1) throw InvalidArgument("KeyDoorOptions: horizon must be >= 1");
        detail::sanity::check_positive(opt_.step_size, "KeyDoorOptions: step_size");
        detail::sanity::check_positive(opt_.key_radius, "KeyDoorOptions: key_radius");
        detail::sanity::check_positive(opt_.door_radius, "KeyDoorOptions: door_radius");
        if (!(opt_.jitter >= 0.0 && std::isfinite(opt_.jitter)))
            throw InvalidArgument("KeyDoorOptions: jitter must be finite and >= 0");
        pos_ = key_ = door_ = Vector<S>::Zero(2);
    }

    Index obs_dim() const { return 7; }
    Index act_dim() const { return 2; }
    Index horizon() const { return opt_.horizon; }
    const KeyDoorOptions& options() const { return opt_; }

    Vector<S> reset(Rng& rng) {
        Vector<S> kc(2), dc(2);
        kc << static_cast<S>(opt_.key_x), static_cast<S>(opt_.key_y);
        dc << static_cast<S>(opt_.door_x), static_cast<S>(opt_.door_y);
        pos_ = detail::sanity::uniform_point<S>(rng, -1.0, 1.0);
        key_ = detail::sanity::jittered<S>(rng, kc, opt_.jitter);
        door_ = detail::sanity::jittered<S>(rng, dc, opt_.jitter);
        has_key_ = (pos_ - key_).norm() < static_cast<S>(opt_.key_radius);
        t_ = 0;
        return observation();
    }

    StepResult<S> step(const Vector<S>& action) {
        check_action(action, 2, "KeyDoor");
        detail::sanity::check_started(opt_.horizon, t_, "KeyDoor");
        detail::sanity::move_point(pos_, action, opt_.step_size);
        ++t_;
        if ((pos_ - key_).norm() < static_cast<S>(opt_.key_radius)) has_key_ = true;
        const S to_door = (pos_ - door_).norm();
        const bool success = has_key_ && to_door < static_cast<S>(opt_.door_radius);
        StepResult<S> r;
        r.obs = observation();
        if (opt_.reward == SanityReward::Dense)
            r.reward = has_key_ ? -to_door : -((pos_ - key_).norm() + (key_ - door_).norm());
        else
            r.reward = success ? S(1) : S(0);
        r.success = success;
        r.terminated = opt_.terminate_on_success && success;
        r.truncated = !r.terminated && t_ >= opt_.horizon;
        if (r.terminated) t_ = opt_.horizon;
        return r;
    }

    /// Scripted expert: straight to the key, then straight to the door.
    Vector<S> expert_action() const { return detail::sanity::towards(pos_, has_key_ ? door_ : key_, opt_.step_size); }

    bool has_key() const { return has_key_; }
    const Vector<S>& position() const { return pos_; }
    const Vector<S>& key() const { return key_; }
    const Vector<S>& door() const { return door_; }

    void save(ArchiveWriter& w, std::string_view prefix) const {
        const std::string b(prefix);
        w.write_array(b + ".pos", pos_);
        w.write_array(b + ".key", key_);
        w.write_array(b + ".door", door_);
        w.write_bool(b + ".has_key", has_key_);
        w.write_i64(b + ".t", t_);
    }
    void load(ArchiveReader& r, std::string_view prefix) {
        const std::string b(prefix);
        Vector<S> pos = r.read_array<S>(b + ".pos", 2, 1);
        Vector<S> key = r.read_array<S>(b + ".key", 2, 1);
        Vector<S> door = r.read_array<S>(b + ".door", 2, 1);
        const bool has_key = r.read_bool(b + ".has_key");
        const auto t = r.read_i64(b + ".t");
        if (t < -1 || t > opt_.horizon) r.fail(b + ".t", "is outside [-1, horizon]");
        pos_ = std::move(pos);
        key_ = std::move(key);
        door_ = std::move(door);
        has_key_ = has_key;
        t_ = static_cast<Index>(t);
    }

private:
    Vector<S> observation() const {
        Vector<S> o(7);
        o << pos_(0), pos_(1), key_(0), key_(1), door_(0), door_(1), has_key_ ? S(1) : S(0);
        return o;
    }

    KeyDoorOptions opt_;
    Vector<S> pos_, key_, door_;
    bool has_key_ = false;
    Index t_ = -1;
};

static_assert(MultiTaskEnvironment<PointGoal<float>>);
static_assert(Environment<KeyDoor<float>>);

}  // namespace mpirl::envs
