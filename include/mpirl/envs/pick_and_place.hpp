// mpirl/envs/pick_and_place.hpp
// The skeleton the scripted block-stacking experts share: the stages of a
// pick-and-place episode, the episode and stage bookkeeping, the grip
// schedule, P-control of the palm towards a target, and the heights the
// experts plan with. Each expert adds its own stage transitions and targets.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <string>

#include "mpirl/core/error.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/types.hpp"

namespace mpirl::envs {

/// The stages of one pick-and-place, in the order a clean episode runs them.
enum class PickPlaceStage { Lift, MoveOver, Descend, Grasp, Carry, CarryOver, Place, Release, Retreat, Hover };

/// A palm position to steer to, m.
struct PickPlaceTarget {
    double y, z;
};

/// Base of a closed-loop pick-and-place expert (CRTP).
///
/// `Expert` derives from it and, as a friend, provides: `name` (for
/// messages), `options()` (with gain, noise_std, clearance_margin,
/// travel_height_min/max, retreat_margin_min/max), `on_enter(stage, s, rng)`
/// (its own work on entering a stage), `update_stage(s, rng)`, `target(s)`
/// and `speed_limits(s, target)` (bounds on |dy|, |dz|). `State` has
/// gripper_y, gripper_z, held, block_y and block_z; `Scene` gives
/// task_pick, task_place and the constants num_blocks, block_half,
/// block_width, finger_length, ceiling, lift_clearance, stack_tolerance_y
/// and stack_tolerance_z (BlockStacking does).
template <class Expert, class State, class Scene>
class PickAndPlace {
public:
    using Stage = PickPlaceStage;

    Stage stage() const { return stage_; }
    bool started() const { return started_; }

    /// Starts an episode of `task` (max_step: the environment's option).
    void reset(Index task, double max_step, Rng& rng) {
        pick_ = static_cast<std::size_t>(Scene::task_pick(task));
        place_ = static_cast<std::size_t>(Scene::task_place(task));
        if (!(std::isfinite(max_step) && max_step > 0.0))
            throw InvalidArgument(std::string(Expert::name) + "::reset: max_step must be finite and > 0");
        max_step_ = max_step;
        retreat_margin_ = rng.uniform(opt().retreat_margin_min, opt().retreat_margin_max);
        started_ = true;
        pending_restart_ = true;
    }

protected:
    using Target = PickPlaceTarget;

    /// One step of the machine for state `s`: the action [dy, dz, grip].
    Vector<double> command(const State& s, Rng& rng) {
        if (!started_) throw StateError(std::string(Expert::name) + "::act: call reset() at the start of each episode");
        if (pending_restart_) {
            pending_restart_ = false;
            enter(Stage::Lift, s, rng);
        }
        self().update_stage(s, rng);
        ++stage_steps_;

        double grip = 1.0;  // open
        switch (stage_) {
            case Stage::Grasp:
            case Stage::Carry:
            case Stage::CarryOver:
            case Stage::Place: grip = -1.0; break;  // squeeze
            case Stage::Lift: grip = holding(s) ? -1.0 : 1.0; break;
            default: break;
        }
        const Target t = self().target(s);
        const std::array<double, 2> limit = self().speed_limits(s, t);
        Vector<double> a(3);
        a(0) = p_control(t.y - s.gripper_y, limit[0]);
        a(1) = p_control(t.z - s.gripper_z, limit[1]);
        if (opt().noise_std > 0.0) {
            a(0) += opt().noise_std * rng.normal();
            a(1) += opt().noise_std * rng.normal();
        }
        a(0) = std::clamp(a(0), -1.0, 1.0);
        a(1) = std::clamp(a(1), -1.0, 1.0);
        a(2) = grip;
        return a;
    }

    /// Enters stage `st` from `s`: resets the stage clock, holds the current
    /// palm position, draws a travel height for Lift and Carry, then lets the
    /// expert do its part.
    void enter(Stage st, const State& s, Rng& rng) {
        stage_ = st;
        stage_steps_ = 0;
        hold_ = {s.gripper_y, s.gripper_z};
        if (st == Stage::Lift || st == Stage::Carry)
            travel_z_ = std::max(rng.uniform(opt().travel_height_min, opt().travel_height_max), safe_height(s));
        self().on_enter(st, s, rng);
    }

    bool holding(const State& s) const { return s.held == static_cast<int>(pick_); }

    bool near(const State& s, Target t, double tol_y, double tol_z) const {
        return std::abs(s.gripper_y - t.y) < tol_y && std::abs(s.gripper_z - t.z) < tol_z;
    }

    /// The gain's share of `error` per step, as an action within +-limit.
    double p_control(double error, double limit) const {
        return std::clamp(opt().gain * error / max_step_, -limit, limit);
    }

    /// Lowest palm height at which the gripper (and what it holds) passes
    /// over every other block with clearance_margin to spare.
    double safe_height(const State& s) const {
        double top = 0.0;
        for (int k = 0; k < Scene::num_blocks; ++k)
            if (k != s.held) top = std::max(top, s.block_z[static_cast<std::size_t>(k)] + Scene::block_half);
        double reach = Scene::finger_length;
        if (s.held >= 0)
            reach = std::max(reach, s.gripper_z - s.block_z[static_cast<std::size_t>(s.held)] + Scene::block_half);
        return std::min(top + reach + opt().clearance_margin, Scene::ceiling);
    }

    /// The final hover height: the episode's margin above the success clearance.
    double retreat_z(const State& s) const {
        return std::min(s.block_z[pick_] + Scene::lift_clearance + retreat_margin_, Scene::ceiling);
    }

    /// The gap between the pick block's bottom and the place block's top.
    double place_gap(const State& s) const { return s.block_z[pick_] - s.block_z[place_] - Scene::block_width; }

    /// Whether the pick block rests on the place block (the success tolerances).
    bool stacked(const State& s) const {
        return std::abs(s.block_y[pick_] - s.block_y[place_]) < Scene::stack_tolerance_y &&
               std::abs(s.block_z[pick_] - s.block_z[place_] - Scene::block_width) < Scene::stack_tolerance_z;
    }

    std::size_t pick_ = 0, place_ = 1;
    double max_step_ = 0.05, retreat_margin_ = 0.1;
    bool started_ = false, pending_restart_ = false;
    Stage stage_ = Stage::Lift;
    Index stage_steps_ = 0;
    double travel_z_ = 0.4;  ///< palm height of the current Lift or Carry
    Target hold_{0.0, 0.4};  ///< palm position on entering the current stage

private:
    Expert& self() { return static_cast<Expert&>(*this); }
    const auto& opt() const { return static_cast<const Expert&>(*this).options(); }
};

}  // namespace mpirl::envs
