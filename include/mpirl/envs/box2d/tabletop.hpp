// mpirl/envs/box2d/tabletop.hpp
// The Box2D tabletop manipulation suite: 19 Meta-World-like tasks on a
// top-down table with FactorWorld's factors of variation (MPIRL appendix B.3
// stand-in). One environment type serves every task (MultiTaskEnvironment).
//
// Physics: a top-down table without gravity; free objects feel table friction
// through friction joints to the ground (mu m g), articulated parts through
// their joint motors. The effector is a dynamic disc driven like Meta-World's
// mocap: each step its target moves by action * max_step, and its velocity is
// set at every Box2D substep to reach the target by the end of the step, so it
// pushes objects through real contacts and is stopped by walls. The grip
// closes over two steps; when it becomes closed with a graspable body within
// grasp_range (1 cm) of the effector, a pin joint at the effector centre holds
// that body (it may still turn about the pin) until the grip opens. A held object passes over
// low walls (the 2-D stand-in for lifting).
//
// Copies and checkpoints. A b2World cannot be copied, but it is deterministic:
// the same bodies built in the same order and stepped with the same inputs
// give bit-identical states. So the environment records the actions of the
// current episode, and a copy (or a load) rebuilds the episode's world from
// its factor values and replays them. This makes TabletopEnv copyable (the
// IRL methods keep one copy per vectorised environment) and checkpointable
// mid-episode (save/load: a few kilobytes, the replay costs about 2 us per
// elapsed step). A scene edited through mutable_scene() cannot be replayed:
// copying or saving it throws StateError.
#pragma once

#include <box2d/box2d.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "mpirl/core/environment.hpp"
#include "mpirl/core/error.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/envs/box2d/tabletop_factors.hpp"
#include "mpirl/envs/box2d/tabletop_scene.hpp"
#include "mpirl/envs/box2d/world.hpp"

namespace mpirl::envs {

/// Options of the tabletop suite. Lengths in metres, times in seconds.
struct TabletopOptions {
    /// Names of the tasks this environment indexes, in task-index order;
    /// empty = every task of the suite (TabletopEnv::all_task_names()).
    std::vector<std::string> tasks{};
    Index horizon = 500;                ///< steps per episode, then truncated = true
    bool terminate_on_success = false;  ///< end the episode (terminated = true) on success
    /// True reward: 1 at success, else 0 (false); task progress in [0, 1]
    /// (true). Evaluation only.
    bool dense_reward = false;
    Split split = Split::Train;         ///< which factor value sets to draw from
    FactorConfig factors{};
    double max_step = 0.02;             ///< effector target displacement per step at |action| = 1, per axis
    double step_seconds = 0.05;         ///< simulated time per environment step
    int substeps = 2;                   ///< Box2D steps per environment step
    int velocity_iterations = 8;        ///< Box2D solver iterations
    int position_iterations = 3;
    double grip_rate = 0.5;             ///< change of grip closure per step (closes in 1 / rate steps)
    double grasp_range = 0.01;          ///< m: the grip holds a graspable body within this gap of the effector
};

/// The tabletop suite as one environment (models MultiTaskEnvironment).
///
/// Observation (24 numbers, Meta-World's layout in 2-D), world frame, metres:
///   [0..10]  current frame: effector x, y; grip closure in [0, 1] (1 closed);
///            object 1 x, y, cos a, sin a; object 2 x, y, cos a, sin a
///   [11..21] the same frame at the previous step (at reset: the reset frame)
///   [22..23] goal x, y: always zero (Meta-World's hidden goal)
/// Unused object slots are zero. Which bodies fill the slots is listed per
/// task in docs/environments/tabletop.md (e.g. push: puck, goal marker).
/// Action (3 numbers in [-1, 1], clipped): dx, dy (times max_step) and grip
/// (> 0 closes). StepResult::success is the task's condition in the new state
/// (per step; an episode succeeds if any step had it; episode_success()
/// latches it). set_task takes effect at the next reset. Stepping before the
/// first reset or after the episode ended throws StateError.
class TabletopEnv {
public:
    using Scalar = double;
    static constexpr Index kFrameDim = 11;
    static constexpr Index kObsDim = 2 * kFrameDim + 2;
    static constexpr Index kActDim = 3;

    explicit TabletopEnv(TabletopOptions options = {}) : opt_(std::move(options)) {
        if (opt_.horizon < 1) throw InvalidArgument("TabletopEnv: horizon must be >= 1, got " + std::to_string(opt_.horizon));
        check_positive(opt_.max_step, "max_step");
        check_positive(opt_.step_seconds, "step_seconds");
        check_positive(opt_.grip_rate, "grip_rate");
        check_positive(opt_.grasp_range, "grasp_range");
        if (opt_.max_step > 0.1) throw InvalidArgument("TabletopEnv: max_step must be <= 0.1 m, got " + std::to_string(opt_.max_step));
        if (opt_.substeps < 1 || opt_.velocity_iterations < 1 || opt_.position_iterations < 1)
            throw InvalidArgument("TabletopEnv: substeps and solver iterations must be >= 1");
        if (opt_.substeps > 1000)
            throw InvalidArgument("TabletopEnv: substeps must be <= 1000, got " + std::to_string(opt_.substeps));
        // What reaches Box2D as floats, derived from the options above.
        check_positive(opt_.step_seconds / opt_.substeps, "step_seconds / substeps");
        check_positive(opt_.grasp_range * detail::tabletop::kScale, "grasp_range (in Box2D units)");
        if (opt_.tasks.empty())
            for (const auto& t : detail::tabletop::kTasks) tasks_.push_back(t.id);
        else
            for (const auto& name : opt_.tasks) tasks_.push_back(task_id(name));
        sampling_ = detail::tabletop::FactorSampling(opt_.factors, opt_.split);
        actions_.reserve(static_cast<std::size_t>(std::min<Index>(opt_.horizon, 100'000)) * kActDim);
    }

    /// A copy in the same state: rebuilds the episode's world and replays its
    /// actions (see the file comment). StateError if `other`'s scene was
    /// edited by hand.
    TabletopEnv(const TabletopEnv& other)
        : opt_(other.opt_), tasks_(other.tasks_), task_(other.task_), sampling_(other.sampling_) {
        if (other.edited_)
            throw StateError("TabletopEnv: a scene edited through mutable_scene() cannot be copied (its episode "
                             "cannot be replayed)");
        actions_.reserve(other.actions_.capacity());
        if (other.t_ >= 0) replay(other.values_, other.actions_);
    }
    TabletopEnv& operator=(const TabletopEnv& other) {
        if (this != &other) {
            TabletopEnv copy(other);
            *this = std::move(copy);
        }
        return *this;
    }
    TabletopEnv(TabletopEnv&&) noexcept = default;
    TabletopEnv& operator=(TabletopEnv&&) noexcept = default;

    /// A single-task environment.
    explicit TabletopEnv(std::string_view task, TabletopOptions options = {})
        : TabletopEnv(with_task(std::string(task), std::move(options))) {}

    Index obs_dim() const { return kObsDim; }
    Index act_dim() const { return kActDim; }
    Index num_tasks() const { return static_cast<Index>(tasks_.size()); }
    Index task() const { return task_; }
    void set_task(Index task) {
        if (task < 0 || task >= num_tasks())
            throw InvalidArgument("TabletopEnv::set_task: task " + std::to_string(task) + " is out of range [0, " +
                                  std::to_string(num_tasks()) + ")");
        task_ = task;
    }
    /// Selects a task of this environment by name.
    void set_task(std::string_view name) {
        const detail::tabletop::TaskId id = task_id(name);
        for (std::size_t k = 0; k < tasks_.size(); ++k)
            if (tasks_[k] == id) {
                task_ = static_cast<Index>(k);
                return;
            }
        throw InvalidArgument("TabletopEnv::set_task: task '" + std::string(name) +
                              "' is not one of this environment's tasks (" + join(task_names()) + ")");
    }
    std::string task_name() const { return task_name(task_); }
    std::string task_name(Index task) const {
        if (task < 0 || task >= num_tasks())
            throw InvalidArgument("TabletopEnv::task_name: task " + std::to_string(task) + " is out of range");
        return std::string(detail::tabletop::task_spec(tasks_[static_cast<std::size_t>(task)]).name);
    }
    std::vector<std::string> task_names() const {
        std::vector<std::string> names;
        for (Index k = 0; k < num_tasks(); ++k) names.push_back(task_name(k));
        return names;
    }
    /// The paper's FactorWorld target tasks (MPIRL appendix B.3), all in this suite.
    static std::vector<std::string> paper_target_tasks() {
        return {"plate-slide-back", "door-lock", "door-unlock", "door-open", "drawer-open", "lever-pull",
                "button-press-wall"};
    }
    /// Ten tasks of the paper's multi-task pool that this suite has.
    static std::vector<std::string> paper_pool_tasks() {
        return {"reach", "push", "pick-place", "dial-turn", "drawer-close", "button-press", "window-open",
                "sweep-into", "faucet-open", "plate-slide"};
    }
    /// Every task of the suite, in suite order.
    static std::vector<std::string> all_task_names() {
        std::vector<std::string> names;
        for (const auto& t : detail::tabletop::kTasks) names.emplace_back(t.name);
        return names;
    }

    /// Starts an episode of the current task: draws the factor values that
    /// are due (see FactorConfig), rebuilds the world from scratch (so that a
    /// replay of one seed is bit-identical) and returns the first observation.
    Vector<double> reset(Rng& rng) {
        values_ = sampling_.next(rng);
        start_episode();
        Vector<double> obs(kObsDim);
        write_observation(obs);
        return obs;
    }

    StepResult<double> step(const Vector<double>& action) {
        StepResult<double> r;
        r.obs.resize(kObsDim);
        advance(action, r);
        write_observation(r.obs);
        return r;
    }

    /// As step, but writes the observation into `obs` (resized only if its
    /// size is wrong) and leaves StepResult::obs empty: no allocation.
    StepResult<double> step_into(const Vector<double>& action, Vector<double>& obs) {
        StepResult<double> r;
        advance(action, r);
        if (obs.size() != kObsDim) obs.resize(kObsDim);
        write_observation(obs);
        return r;
    }

    // ---- state access for experts, tests, rendering ----

    /// The current observation.
    Vector<double> observation() const {
        Vector<double> o(kObsDim);
        write_observation(o);
        return o;
    }
    /// The success condition now (per state, no latch).
    bool success() const { return t_ >= 0 && detail::tabletop::success(scene_); }
    /// True if the success condition held at any step of this episode.
    bool episode_success() const { return latched_; }
    /// Task progress in [0, 1] (the dense reward).
    double progress() const { return t_ >= 0 ? detail::tabletop::progress(scene_, start_distance_) : 0.0; }
    /// Grip closure in [0, 1] and whether a body is held.
    double grip() const { return grip_; }
    bool holding() const { return scene_.held != nullptr; }
    Index elapsed_steps() const { return t_; }
    bool episode_over() const { return done_; }
    const FactorValues& factor_values() const { return values_; }
    const TabletopOptions& options() const { return opt_; }
    /// A hash of the full physical state (every body's pose and velocity, and
    /// the grip): equal for two replays of one seed.
    std::uint64_t state_hash() const {
        std::uint64_t h = scene_.world.state_hash();
        std::uint64_t g;
        static_assert(sizeof(g) == sizeof(grip_));
        std::memcpy(&g, &grip_, sizeof(g));
        return (h ^ g) * 0x100000001b3ULL + (scene_.held != nullptr ? 1 : 0);
    }
    /// The scene itself (privileged state for scripted experts and renders;
    /// valid until the next reset).
    const detail::tabletop::Scene& scene() const { return scene_; }
    /// The scene for tools and tests that put it in a chosen state (moving
    /// bodies by hand). A replay stays bit-identical only if the same edits
    /// are made at the same steps. Until the next reset, the environment
    /// cannot be copied or saved (StateError): the edits are not recorded.
    detail::tabletop::Scene& mutable_scene() {
        edited_ = true;
        return scene_;
    }

    /// The episode under `prefix` for checkpoints: the task, the factor
    /// sampling state, the episode's factor values and its actions so far,
    /// and a hash of the physical state that load checks after replaying.
    /// The options are not saved: load into an environment built with the
    /// same TabletopOptions (a mismatch is caught by the horizon, task-list
    /// and state-hash checks). StateError if the scene was edited by hand.
    void save(ArchiveWriter& w, std::string_view prefix) const {
        if (edited_)
            throw StateError("TabletopEnv::save: a scene edited through mutable_scene() cannot be saved (its episode "
                             "cannot be replayed)");
        const std::string b(prefix);
        w.write_i64(b + ".horizon", opt_.horizon);
        w.write_string(b + ".tasks", join(task_names()));
        w.write_i64(b + ".task", task_);
        sampling_.save(w, b + ".sampling");
        const FactorValues& v = values_;
        const double values[] = {v.object_dx, v.object_dy, v.object_dtheta, v.goal_dx,   v.goal_dy,
                                 v.table_dx,  v.table_dy,  v.arm_dx,        v.arm_dy,    v.size_scale,
                                 v.mass_scale, v.friction_scale};
        w.write_span(b + ".values", values, std::size(values));
        w.write_bool(b + ".distractors_on", v.distractors_on);
        w.write_u64(b + ".distractor_seed", v.distractor_seed);
        w.write_i64(b + ".t", t_);
        w.write_span(b + ".actions", actions_.data(), actions_.size());
        w.write_u64(b + ".state_hash", t_ >= 0 ? state_hash() : 0);
    }
    /// Restores what save wrote (FormatError naming the field on a mismatch;
    /// the environment is unchanged when load throws).
    void load(ArchiveReader& r, std::string_view prefix) {
        const std::string b(prefix);
        if (r.read_i64(b + ".horizon") != opt_.horizon) r.fail(b + ".horizon", "differs from this environment's");
        if (r.read_string(b + ".tasks") != join(task_names())) r.fail(b + ".tasks", "differ from this environment's");
        const auto task = r.read_i64(b + ".task");
        if (task < 0 || task >= num_tasks()) r.fail(b + ".task", "is outside this environment's task range");
        detail::tabletop::FactorSampling sampling = sampling_;
        sampling.load(r, b + ".sampling");
        double values[12];
        r.read_span(b + ".values", values, std::size(values));
        for (double x : values)
            if (!std::isfinite(x)) r.fail(b + ".values", "holds a non-finite value");
        FactorValues v;
        v.object_dx = values[0], v.object_dy = values[1], v.object_dtheta = values[2];
        v.goal_dx = values[3], v.goal_dy = values[4], v.table_dx = values[5], v.table_dy = values[6];
        v.arm_dx = values[7], v.arm_dy = values[8];
        v.size_scale = values[9], v.mass_scale = values[10], v.friction_scale = values[11];
        v.distractors_on = r.read_bool(b + ".distractors_on");
        v.distractor_seed = r.read_u64(b + ".distractor_seed");
        const auto t = r.read_i64(b + ".t");
        if (t < -1 || t > opt_.horizon) r.fail(b + ".t", "is outside [-1, horizon]");
        std::vector<double> actions(t > 0 ? static_cast<std::size_t>(t) * kActDim : 0);
        r.read_span(b + ".actions", actions.data(), actions.size());
        const auto hash = r.read_u64(b + ".state_hash");

        TabletopEnv next(opt_);
        next.task_ = static_cast<Index>(task);
        next.sampling_ = std::move(sampling);
        if (t >= 0) {
            try {
                next.replay(v, actions);
            } catch (const Error& e) {
                r.fail(b + ".actions", std::string("do not replay in this environment: ") + e.what());
            }
            if (next.state_hash() != hash)
                r.fail(b + ".state_hash", "does not match the replayed episode (other options or another build?)");
        }
        *this = std::move(next);
    }

    /// The task id behind a name; InvalidArgument listing the valid names.
    static detail::tabletop::TaskId task_id(std::string_view name) {
        for (const auto& t : detail::tabletop::kTasks)
            if (t.name == name) return t.id;
        throw InvalidArgument("TabletopEnv: unknown task '" + std::string(name) + "'; valid names: " +
                              join(all_task_names()));
    }

private:
    static TabletopOptions with_task(std::string task, TabletopOptions o) {
        o.tasks = {std::move(task)};
        return o;
    }
    // Every option here ends up in float arithmetic (Box2D's or the step's):
    // checked finite and positive as a float, not only as a double.
    static void check_positive(double v, const char* what) {
        if (!mpirl::detail::positive_as_float(v))
            throw InvalidArgument(std::string("TabletopEnv: ") + what +
                                  " must be finite and > 0 as a float (in [1.2e-38, 3.4e38]), got " + number(v));
    }
    static std::string number(double v) {
        char buf[32];
        std::snprintf(buf, sizeof buf, "%g", v);
        return buf;
    }
    static std::string join(const std::vector<std::string>& names) {
        std::string s;
        for (std::size_t k = 0; k < names.size(); ++k) s += (k ? ", " : "") + names[k];
        return s;
    }

    /// Builds the episode's world from values_ (the rest of reset).
    void start_episode() {
        const auto id = tasks_[static_cast<std::size_t>(task_)];
        scene_ = detail::tabletop::build_scene(id, values_, sampling_.distractor_ranges(),
                                               opt_.factors.distractors.max_tries);
        grip_ = 0.0;
        t_ = 0;
        done_ = false;
        edited_ = false;
        actions_.clear();
        latched_ = detail::tabletop::success(scene_);
        start_distance_ = task_distance();
        write_frame(cur_);
        prev_ = cur_;
    }

    /// Rebuilds an episode from its factor values and replays its actions.
    void replay(const FactorValues& values, const std::vector<double>& actions) {
        values_ = values;
        start_episode();
        Vector<double> a(kActDim);
        StepResult<double> r;
        for (std::size_t k = 0; k + kActDim <= actions.size(); k += kActDim) {
            for (Index j = 0; j < kActDim; ++j) a(j) = actions[k + static_cast<std::size_t>(j)];
            advance(a, r);
        }
    }

    double task_distance() const {
        using detail::tabletop::TaskId;
        const auto& sc = scene_;
        if (sc.task == TaskId::Reach) return detail::tabletop::distance_m(sc.effector->GetPosition(), sc.goal);
        if (sc.object != nullptr) return detail::tabletop::distance_m(sc.object->GetPosition(), sc.goal);
        return 1.0;
    }

    void release() {
        auto& sc = scene_;
        if (sc.grasp == nullptr) return;
        sc.world.destroy_joint(sc.grasp);
        for (b2Fixture* f = sc.held->GetFixtureList(); f != nullptr; f = f->GetNext()) {
            b2Filter filter = f->GetFilterData();
            filter.maskBits = detail::tabletop::kMaskObject;
            f->SetFilterData(filter);
        }
        sc.grasp = nullptr;
        sc.held = nullptr;
    }

    void try_grasp() {
        auto& sc = scene_;
        b2Body* best = nullptr;
        float best_gap = detail::tabletop::U(opt_.grasp_range);
        for (b2Body* b : sc.graspable) {  // the nearest graspable body in range
            if (b == nullptr || !b->IsEnabled()) continue;
            const float gap = detail::tabletop::World::distance(sc.effector, b);
            if (gap <= best_gap) {
                best = b;
                best_gap = gap;
            }
        }
        if (best == nullptr) return;
        sc.grasp = sc.world.add_revolute(sc.effector, best, sc.effector->GetPosition(), 0.0f, 0.0f);
        sc.held = best;
        // a held object is lifted over low walls
        for (b2Fixture* f = best->GetFixtureList(); f != nullptr; f = f->GetNext()) {
            b2Filter filter = f->GetFilterData();
            filter.maskBits = static_cast<std::uint16_t>(detail::tabletop::kMaskObject & ~detail::tabletop::kCatLow);
            f->SetFilterData(filter);
        }
    }

    void advance(const Vector<double>& action, StepResult<double>& r) {
        check_action(action, kActDim, "TabletopEnv");
        if (t_ < 0) throw StateError("TabletopEnv::step: call reset() before the first step");
        if (done_) throw StateError("TabletopEnv::step: the episode is over; call reset()");
        for (Index j = 0; j < kActDim; ++j) actions_.push_back(action(j));
        namespace tt = detail::tabletop;
        auto& sc = scene_;
        const double ax = std::clamp(action(0), -1.0, 1.0), ay = std::clamp(action(1), -1.0, 1.0);
        const bool close = action(2) > 0.0;

        // grip: release as soon as it starts opening; grasp when it becomes closed
        const double before = grip_;
        grip_ = std::clamp(grip_ + (close ? opt_.grip_rate : -opt_.grip_rate), 0.0, 1.0);
        if (grip_ < 1.0) release();
        if (grip_ >= 1.0 && before < 1.0 && sc.grasp == nullptr) try_grasp();

        // mocap target, clamped to the table
        const b2Vec2 p0 = sc.effector->GetPosition();
        b2Vec2 target(p0.x + tt::U(ax * opt_.max_step), p0.y + tt::U(ay * opt_.max_step));
        target.x = std::clamp(target.x, sc.lo.x, sc.hi.x);
        target.y = std::clamp(target.y, sc.lo.y, sc.hi.y);
        const float h = static_cast<float>(opt_.step_seconds / opt_.substeps);
        const float vmax = 1.5f * tt::U(opt_.max_step) / static_cast<float>(opt_.step_seconds);
        for (int k = 0; k < opt_.substeps; ++k) {
            const float remaining = h * static_cast<float>(opt_.substeps - k);
            b2Vec2 v = (1.0f / remaining) * (target - sc.effector->GetPosition());
            const float speed = v.Length();
            if (speed > vmax) v *= vmax / speed;
            sc.effector->SetLinearVelocity(v);
            if (sc.spring_rate > 0.0f) sc.slider->SetMotorSpeed(-sc.spring_rate * sc.slider->GetJointTranslation());
            sc.world.step(h, opt_.velocity_iterations, opt_.position_iterations);
        }
        // sweep-into: a puck whose centre reaches the hole falls in and stays
        if (sc.task == tt::TaskId::SweepInto && !sc.captured &&
            tt::distance_m(sc.object->GetPosition(), sc.goal) < tt::kHoleRadius - 0.01) {
            if (sc.held == sc.object) release();
            sc.captured = true;
            sc.object->SetLinearVelocity(b2Vec2(0, 0));
            sc.object->SetEnabled(false);
        }

        ++t_;
        prev_ = cur_;
        write_frame(cur_);
        r.success = tt::success(sc);
        latched_ = latched_ || r.success;
        r.reward = opt_.dense_reward ? progress() : (r.success ? 1.0 : 0.0);
        r.terminated = opt_.terminate_on_success && r.success;
        r.truncated = !r.terminated && t_ >= opt_.horizon;
        done_ = r.terminated || r.truncated;
    }

    void write_frame(Eigen::Matrix<double, kFrameDim, 1>& f) const {
        namespace tt = detail::tabletop;
        const auto& sc = scene_;
        const b2Vec2 e = sc.effector->GetPosition();
        f(0) = tt::M(e.x);
        f(1) = tt::M(e.y);
        f(2) = grip_;
        for (int k = 0; k < 2; ++k) {
            const b2Body* b = sc.slot[static_cast<std::size_t>(k)];
            const Index o = 3 + 4 * k;
            if (b == nullptr) {
                f.segment<4>(o).setZero();
                continue;
            }
            const b2Vec2 p = b->GetPosition();
            const double a = b->GetAngle();
            f(o) = tt::M(p.x);
            f(o + 1) = tt::M(p.y);
            f(o + 2) = std::cos(a);
            f(o + 3) = std::sin(a);
        }
    }

    void write_observation(Vector<double>& o) const {
        o.segment<kFrameDim>(0) = cur_;
        o.segment<kFrameDim>(kFrameDim) = prev_;
        o.segment<2>(2 * kFrameDim).setZero();
    }

    TabletopOptions opt_;
    std::vector<detail::tabletop::TaskId> tasks_;
    Index task_ = 0;
    detail::tabletop::FactorSampling sampling_;
    FactorValues values_{};
    detail::tabletop::Scene scene_;
    Eigen::Matrix<double, kFrameDim, 1> cur_ = Eigen::Matrix<double, kFrameDim, 1>::Zero();
    Eigen::Matrix<double, kFrameDim, 1> prev_ = Eigen::Matrix<double, kFrameDim, 1>::Zero();
    double grip_ = 0.0;
    Index t_ = -1;
    bool done_ = false;
    bool edited_ = false;               // mutable_scene() was called this episode
    std::vector<double> actions_;       // this episode's actions, kActDim per step (for copies and load)
    bool latched_ = false;
    double start_distance_ = 1.0;
};

static_assert(MultiTaskEnvironment<TabletopEnv>);

}  // namespace mpirl::envs
