// mpirl/envs/box2d/stacking_expert.hpp
// The scripted expert of Box2D Block Stacking: a closed-loop pick-and-place
// state machine on the observation, standing in for SPiRL's demonstration
// planner (Pertsch et al. 2021) that produced the paper's stacking demos.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <string>

#include "mpirl/core/error.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/envs/block_stacking.hpp"
#include "mpirl/envs/box2d/stacking.hpp"
#include "mpirl/envs/pick_and_place.hpp"

namespace mpirl::envs {

/// Settings of the Box2D stacking expert. Lengths in metres, times in steps.
struct Box2DStackingExpertOptions {
    double gain = 0.5;                ///< P gain: fraction of the remaining distance commanded per step
    double noise_std = 0.0;           ///< std of Gaussian noise added to dy, dz (then clipped to [-1, 1])
    bool disturbances = true;         ///< a random via-point on each move between blocks
    double travel_height_min = 0.30;  ///< palm height for moves between blocks, drawn per move in [min, max]
    double travel_height_max = 0.45;  ///< (raised to clear every block when needed)
    double retreat_margin_min = 0.05; ///< final hover: palm this much above the success clearance,
    double retreat_margin_max = 0.15; ///< drawn per episode in [min, max]
    double align_tolerance = 0.004;   ///< |dy| to the block before descending and before placing
    double slow_zone = 0.03;          ///< the last part of a descent onto a block, done slowly
    double slow_speed = 0.2;          ///< |dz| bound in the slow zone (fraction of max_step)
    double clearance_margin = 0.04;   ///< extra height above the tallest block when travelling
    Index grasp_timeout = 12;         ///< a grasp not made by then is retried from the lift
    Index stage_timeout = 150;        ///< any other stage stuck this long restarts from the lift
};

/// Closed-loop pick-and-place expert for Box2DBlockStacking.
///
/// Stages: Lift (to a travel height), MoveOver (above the pick block),
/// Descend (to grasp height: the block centre 0.11 below the palm, so the
/// fingertips stay 1 cm above the table), Grasp (squeeze until both fingers
/// hold the block), Carry (lift), CarryOver (the held block over the place
/// block), Place (lower until the blocks touch), Release (open), Retreat
/// (straight up clear of the stack) and Hover (hold that pose until the
/// horizon, as the episode conventions ask). A dropped block, a stack that
/// did not hold or a stuck stage sends it back to Lift. It reads only the
/// observation, so it is a policy of the observed state.
///
/// Usage: `expert.reset(env, rng)` after `env.reset(rng)`, then
/// `env.step(expert.act(env.observation(), rng))` every step.
class Box2DStackingExpert : public PickAndPlace<Box2DStackingExpert, Box2DStackingState, BlockStacking> {
public:
    using Env = Box2DBlockStacking;

    explicit Box2DStackingExpert(Box2DStackingExpertOptions opt = {}) : opt_(opt) {
        const auto need = [](bool ok, const char* msg) {
            if (!ok) throw InvalidArgument(std::string("Box2DStackingExpertOptions: ") + msg);
        };
        need(std::isfinite(opt_.gain) && opt_.gain > 0.0 && opt_.gain <= 1.0, "gain must be in (0, 1]");
        need(std::isfinite(opt_.noise_std) && opt_.noise_std >= 0.0, "noise_std must be finite and >= 0");
        need(opt_.travel_height_min > 0.0 && opt_.travel_height_min <= opt_.travel_height_max &&
                 opt_.travel_height_max <= Env::palm_z_max,
             "need 0 < travel_height_min <= travel_height_max <= 0.7");
        need(opt_.retreat_margin_min > 0.0 && opt_.retreat_margin_min <= opt_.retreat_margin_max &&
                 opt_.retreat_margin_max < 0.25,
             "need 0 < retreat_margin_min <= retreat_margin_max < 0.25");
        need(std::isfinite(opt_.align_tolerance) && opt_.align_tolerance > 0.0 && opt_.align_tolerance < 0.02,
             "align_tolerance must be in (0, 0.02)");
        need(std::isfinite(opt_.slow_zone) && opt_.slow_zone >= 0.0, "slow_zone must be finite and >= 0");
        need(std::isfinite(opt_.slow_speed) && opt_.slow_speed > 0.0 && opt_.slow_speed <= 1.0,
             "slow_speed must be in (0, 1]");
        need(std::isfinite(opt_.clearance_margin) && opt_.clearance_margin >= 0.0,
             "clearance_margin must be finite and >= 0");
        need(opt_.grasp_timeout >= 1 && opt_.stage_timeout >= 1, "timeouts must be >= 1");
    }

    const Box2DStackingExpertOptions& options() const { return opt_; }

    /// Starts an episode of `env`'s current task.
    void reset(const Env& env, Rng& rng) { reset(env.task(), env.options().max_step, rng); }
    using PickAndPlace::reset;  // reset(task, max_step, rng)

    /// The action for the environment's current scene.
    Vector<double> act(const Env& env, Rng& rng) { return act(env.state(), rng); }

    /// The action for an observation of Box2DBlockStacking.
    Vector<double> act(const Vector<double>& obs, Rng& rng) {
        check_shape(obs, Env::observation_size, 1, "Box2DStackingExpert::act: observation");
        check_finite(obs, "Box2DStackingExpert::act: observation");
        Box2DStackingState s;
        s.gripper_y = obs(0);
        s.gripper_z = obs(1);
        s.velocity_y = obs(2);
        s.velocity_z = obs(3);
        s.opening = obs(4);
        s.grip_command = obs(5) > 0.5 ? 1 : (obs(5) < -0.5 ? -1 : 0);
        for (int b = 0; b < Env::num_blocks; ++b) {
            const auto i = static_cast<std::size_t>(b);
            s.block_y[i] = obs(7 + 2 * b);
            s.block_z[i] = obs(8 + 2 * b);
            s.block_angle[i] = obs(BlockStacking::observation_size + b);
        }
        // The observation only flags that something is held; the expert
        // cares whether that is its pick block, the one between the fingers.
        s.held = obs(6) > 0.5 && near_grasp(s, pick_) ? static_cast<int>(pick_) : -1;
        return act(s, rng);
    }

    /// The action for scene `s`: [dy, dz, grip].
    Vector<double> act(const Box2DStackingState& s, Rng& rng) { return command(s, rng); }

private:
    friend PickAndPlace;
    static constexpr const char* name = "Box2DStackingExpert";

    // The last part of a descent onto a block is slow.
    std::array<double, 2> speed_limits(const Box2DStackingState& s, Target t) const {
        const bool slow = (stage_ == Stage::Descend || stage_ == Stage::Place) && s.gripper_z - t.z < opt_.slow_zone;
        return {1.0, slow ? opt_.slow_speed : 1.0};
    }

    static bool near_grasp(const Box2DStackingState& s, std::size_t k) {
        return std::abs(s.block_y[k] - s.gripper_y) < 0.02 &&
               std::abs(s.block_z[k] - (s.gripper_z - BlockStacking::grasp_offset)) < BlockStacking::grasp_tolerance;
    }

    // Grasp height: the block's centre grasp_offset below the palm.
    static double grasp_z(const Box2DStackingState& s, std::size_t k) {
        return std::max(s.block_z[k] + BlockStacking::grasp_offset, Env::palm_z_min);
    }

    // A via-point part of the way along a move between blocks, displaced
    // vertically by up to a fifth of the move's length (kept above the safe
    // height), so demonstrations do not all trace one path.
    void plan_move(double y0, double y1, const Box2DStackingState& s, Rng& rng) {
        has_via_ = false;
        if (!opt_.disturbances || std::abs(y1 - y0) < 0.05) return;
        const double along = rng.uniform(0.2, 0.8), lift = rng.uniform(-0.2, 0.2) * std::abs(y1 - y0);
        via_ = {y0 + along * (y1 - y0), std::clamp(travel_z_ + lift, safe_height(s), Env::palm_z_max - 0.01)};
        has_via_ = true;
    }

    void on_enter(Stage st, const Box2DStackingState& s, Rng& rng) {
        switch (st) {
            case Stage::MoveOver: plan_move(s.gripper_y, s.block_y[pick_], s, rng); break;
            case Stage::CarryOver:
                plan_move(s.gripper_y, s.gripper_y + s.block_y[place_] - s.block_y[pick_], s, rng);
                break;
            default: break;
        }
    }

    void update_stage(const Box2DStackingState& s, Rng& rng) {
        const double tol = opt_.align_tolerance;
        if (stage_ != Stage::Hover && stage_steps_ >= opt_.stage_timeout) {
            enter(Stage::Lift, s, rng);
            return;
        }
        switch (stage_) {
            case Stage::Lift:
                if (std::abs(s.gripper_z - travel_z_) < 0.01)
                    enter(holding(s) ? Stage::CarryOver : Stage::MoveOver, s, rng);
                break;
            case Stage::MoveOver:
                if (has_via_ && near(s, via_, 0.02, 0.02)) has_via_ = false;
                if (!has_via_ && std::abs(s.gripper_y - s.block_y[pick_]) < tol &&
                    s.opening > BlockStacking::max_opening - 0.01)
                    enter(Stage::Descend, s, rng);
                break;
            case Stage::Descend:
                if (std::abs(s.gripper_y - s.block_y[pick_]) > 3 * tol) enter(Stage::Lift, s, rng);
                else if (std::abs(s.gripper_z - grasp_z(s, pick_)) < 0.003) enter(Stage::Grasp, s, rng);
                break;
            case Stage::Grasp:
                if (holding(s) && stage_steps_ >= 3) enter(Stage::Carry, s, rng);
                else if (stage_steps_ >= opt_.grasp_timeout) enter(Stage::Lift, s, rng);
                break;
            case Stage::Carry:
                if (!holding(s)) enter(Stage::Lift, s, rng);
                else if (std::abs(s.gripper_z - travel_z_) < 0.01) enter(Stage::CarryOver, s, rng);
                break;
            case Stage::CarryOver:
                if (has_via_ && near(s, via_, 0.02, 0.02)) has_via_ = false;
                if (!holding(s)) enter(Stage::Lift, s, rng);
                else if (!has_via_ && std::abs(s.block_y[pick_] - s.block_y[place_]) < tol &&
                         std::abs(s.velocity_y) < 0.05)
                    enter(Stage::Place, s, rng);
                break;
            case Stage::Place:
                if (!holding(s)) enter(Stage::Lift, s, rng);
                else if (std::abs(s.block_y[pick_] - s.block_y[place_]) > 3 * tol) enter(Stage::CarryOver, s, rng);
                else if (place_gap(s) < 0.0015) enter(Stage::Release, s, rng);
                break;
            case Stage::Release:
                if (s.opening > BlockStacking::max_opening - 0.01) enter(Stage::Retreat, s, rng);
                break;
            case Stage::Retreat:
                // A just-released block may still be settling.
                if (!stacked(s) && stage_steps_ > 5) enter(Stage::Lift, s, rng);
                else if (std::abs(s.gripper_z - retreat_z(s)) < 0.01) enter(Stage::Hover, s, rng);
                break;
            case Stage::Hover:
                if (!stacked(s)) enter(Stage::Lift, s, rng);  // the block slid off: pick it again
                break;
        }
    }

    Target target(const Box2DStackingState& s) const {
        switch (stage_) {
            case Stage::Lift:
            case Stage::Carry: return {hold_.y, travel_z_};
            case Stage::MoveOver:
                if (has_via_) return via_;
                return {s.block_y[pick_], travel_z_};
            case Stage::Descend:
            case Stage::Grasp: return {s.block_y[pick_], grasp_z(s, pick_)};
            case Stage::CarryOver: {
                if (has_via_) return via_;
                // Align the held block, not the palm, with the place block.
                return {s.gripper_y + s.block_y[place_] - s.block_y[pick_], travel_z_};
            }
            case Stage::Place:
                return {s.gripper_y + s.block_y[place_] - s.block_y[pick_], s.gripper_z - place_gap(s)};
            case Stage::Release: return hold_;
            case Stage::Retreat:
            case Stage::Hover: return {hold_.y, retreat_z(s)};
        }
        return hold_;
    }

    Box2DStackingExpertOptions opt_;
    bool has_via_ = false;
    Target via_{0.0, 0.0};
};

}  // namespace mpirl::envs
