// mpirl/envs/block_stacking_expert.hpp
// The scripted Block Stacking expert: a closed-loop pick-and-place state machine in the
// spirit of SPiRL's ClosedLoopBlockStackDemoPolicy (block_demo_policy.py), with its
// randomly disturbed subgoals, P-control towards each subgoal and optional action noise.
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
#include "mpirl/envs/pick_and_place.hpp"

namespace mpirl::envs {

/// Expert options. Lengths in metres, times in environment steps.
struct BlockStackingExpertOptions {
    double gain = 0.5;          ///< P gain: fraction of the remaining distance commanded per step
    double max_action = 1.0;    ///< bound on |dy|, |dz| of the commanded motion (before noise)
    double noise_std = 0.0;     ///< std of Gaussian noise added to dy, dz (then clipped to [-1, 1])
    bool disturbances = true;   ///< SPiRL's disturbed subgoals on the lift and travel segments
    double max_displacement_ratio = 0.2;  ///< SPiRL: subgoal offset up to this times the segment length
    double travel_height_min = 0.30;      ///< palm height for travel, drawn per segment in [min, max]
    double travel_height_max = 0.45;      ///< (raised to clear every block when needed)
    double retreat_margin_min = 0.05;     ///< final hover: palm this much above the success clearance,
    double retreat_margin_max = 0.15;     ///< drawn per episode in [min, max]
    double waypoint_tolerance = 0.01;     ///< SPiRL EPS: an intermediate subgoal counts as reached
    double align_tolerance = 0.004;       ///< |dy| to the block before descending, and at grasp/place
    double clearance_margin = 0.04;       ///< extra height above the tallest block when travelling
    Index grasp_wait = 2;       ///< steps to keep squeezing after the grasp (SPiRL waits 3 no-ops)
    Index grasp_timeout = 10;   ///< a grasp not made by then is retried from the lift
    Index stage_timeout = 150;  ///< any other stage stuck this long restarts from the lift
};

/// Closed-loop pick-and-place expert for BlockStacking.
///
/// Stages: Lift (to a random travel height), MoveOver (above the pick block,
/// via a disturbed subgoal), Descend (to grasp height, tracking the block),
/// Grasp (close until held, then squeeze a little longer), Carry (lift to a
/// random travel height), CarryOver (above the place block, via a disturbed
/// subgoal), Place (lower until the block rests on its support), Release
/// (open), Retreat (straight up clear of the stack) and Hover (hold that
/// pose until the horizon, as the episode conventions ask). A dropped block,
/// a broken stack or a stuck stage sends it back to Lift.
///
/// Usage: `expert.reset(env, rng)` after `env.reset(rng)`, then
/// `env.step(expert.act(env, rng))` every step. All randomness comes from
/// the Rng passed in.
class BlockStackingExpert : public PickAndPlace<BlockStackingExpert, BlockStackingState, BlockStacking> {
public:
    explicit BlockStackingExpert(BlockStackingExpertOptions opt = {}) : opt_(opt) {
        const auto positive = [](double v, const char* what) {
            if (!(std::isfinite(v) && v > 0.0))
                throw InvalidArgument(std::string("BlockStackingExpertOptions: ") + what + " must be finite and > 0");
        };
        positive(opt_.gain, "gain");
        positive(opt_.max_action, "max_action");
        positive(opt_.waypoint_tolerance, "waypoint_tolerance");
        positive(opt_.align_tolerance, "align_tolerance");
        if (opt_.gain > 1.0) throw InvalidArgument("BlockStackingExpertOptions: gain must be <= 1 (no overshoot)");
        if (opt_.max_action > 1.0) throw InvalidArgument("BlockStackingExpertOptions: max_action must be <= 1");
        if (!(opt_.noise_std >= 0.0 && std::isfinite(opt_.noise_std)))
            throw InvalidArgument("BlockStackingExpertOptions: noise_std must be finite and >= 0");
        if (!(opt_.max_displacement_ratio >= 0.0 && std::isfinite(opt_.max_displacement_ratio)))
            throw InvalidArgument("BlockStackingExpertOptions: max_displacement_ratio must be finite and >= 0");
        if (!(opt_.travel_height_min <= opt_.travel_height_max && opt_.travel_height_min > 0.0 &&
              opt_.travel_height_max <= BlockStacking::ceiling))
            throw InvalidArgument("BlockStackingExpertOptions: need 0 < travel_height_min <= travel_height_max <= 0.7");
        if (!(opt_.retreat_margin_min <= opt_.retreat_margin_max && opt_.retreat_margin_min > 0.0 &&
              opt_.retreat_margin_max < 0.25))
            throw InvalidArgument("BlockStackingExpertOptions: need 0 < retreat_margin_min <= retreat_margin_max < 0.25");
        if (!(opt_.clearance_margin >= 0.0 && std::isfinite(opt_.clearance_margin)))
            throw InvalidArgument("BlockStackingExpertOptions: clearance_margin must be finite and >= 0");
        if (opt_.grasp_wait < 0 || opt_.grasp_timeout < 1 || opt_.stage_timeout < 1)
            throw InvalidArgument("BlockStackingExpertOptions: grasp_wait >= 0, grasp_timeout >= 1, stage_timeout >= 1");
    }

    const BlockStackingExpertOptions& options() const { return opt_; }

    /// Starts an episode of `env`'s current task from its current state.
    void reset(const BlockStacking& env, Rng& rng) { reset(env.task(), env.options().max_step, rng); }
    using PickAndPlace::reset;  // reset(task, max_step, rng)

    /// The action for `env`'s current state.
    Vector<double> act(const BlockStacking& env, Rng& rng) { return act(env.state(), rng); }

    /// The action for an observation (decoded with BlockStacking::decode).
    Vector<double> act(const Vector<double>& obs, Rng& rng) { return act(BlockStacking::decode(obs), rng); }

    /// The action for state `s`: [dy, dz, grip].
    Vector<double> act(const BlockStackingState& s, Rng& rng) { return command(s, rng); }

private:
    friend PickAndPlace;
    static constexpr const char* name = "BlockStackingExpert";

    std::array<double, 2> speed_limits(const BlockStackingState&, Target) const {
        return {opt_.max_action, opt_.max_action};
    }

    // SPiRL's disturbed subgoal: a random point along start -> goal (20% to
    // 80% of the way) pushed sideways by up to max_displacement_ratio of the
    // segment length, kept above the safe height and inside the workspace.
    void add_subgoal(double y0, double z0, double y1, double z1, const BlockStackingState& s, Rng& rng) {
        n_sub_ = 0;
        sub_i_ = 0;
        if (!opt_.disturbances) return;
        const double dy = y1 - y0, dz = z1 - z0, len = std::hypot(dy, dz);
        if (len < 0.02) return;
        const double along = rng.uniform(0.2, 0.8);
        const double side = rng.uniform(-opt_.max_displacement_ratio, opt_.max_displacement_ratio) * len;
        const double lim = BlockStacking::spawn_half_range;
        sub_[0] = {std::clamp(y0 + along * dy - side * dz / len, -lim, lim),
                   std::clamp(z0 + along * dz + side * dy / len, safe_height(s), BlockStacking::ceiling - 0.01)};
        n_sub_ = 1;
    }

    void on_enter(Stage st, const BlockStackingState& s, Rng& rng) {
        n_sub_ = 0;
        sub_i_ = 0;
        switch (st) {
            case Stage::Lift:
            case Stage::Carry:
                // Only above the blocks is a sideways detour harmless.
                if (s.gripper_z >= safe_height(s)) add_subgoal(s.gripper_y, s.gripper_z, s.gripper_y, travel_z_, s, rng);
                break;
            case Stage::MoveOver:
                add_subgoal(s.gripper_y, s.gripper_z, s.block_y[pick_], travel_z_, s, rng);
                break;
            case Stage::CarryOver:
                add_subgoal(s.gripper_y, s.gripper_z, s.block_y[place_], travel_z_, s, rng);
                break;
            case Stage::Retreat: hold_.z = retreat_z(s); break;
            default: break;
        }
    }

    // The final target of the current stage (before any pending subgoal).
    Target final_target(const BlockStackingState& s) const {
        const double h = BlockStacking::block_half;
        switch (stage_) {
            case Stage::Lift:
            case Stage::Carry: return {hold_.y, travel_z_};
            case Stage::MoveOver: return {s.block_y[pick_], travel_z_};
            case Stage::Descend: return {s.block_y[pick_], s.block_z[pick_] + BlockStacking::grasp_offset};
            case Stage::CarryOver: return {s.block_y[place_], travel_z_};
            case Stage::Place: {
                // Aim a centimetre below contact: the contact itself stops the
                // motion with the block exactly on its support.
                const double offset = s.held >= 0 ? s.gripper_z - s.block_z[static_cast<std::size_t>(s.held)]
                                                  : BlockStacking::grasp_offset;
                return {s.block_y[place_], s.block_z[place_] + 2 * h + offset - 0.01};
            }
            case Stage::Retreat: return {hold_.y, hold_.z};
            default: return hold_;
        }
    }

    Target target(const BlockStackingState& s) const {
        if (sub_i_ < n_sub_) return sub_[static_cast<std::size_t>(sub_i_)];
        return final_target(s);
    }

    void update_stage(const BlockStackingState& s, Rng& rng) {
        const bool hold = holding(s);
        const bool carrying_stage = stage_ == Stage::Carry || stage_ == Stage::CarryOver || stage_ == Stage::Place;
        if (carrying_stage && !hold) return enter(Stage::Lift, s, rng);
        if ((stage_ == Stage::Retreat || stage_ == Stage::Hover) && !stacked(s))
            return enter(Stage::Lift, s, rng);
        if (stage_ != Stage::Hover && stage_steps_ > opt_.stage_timeout) return enter(Stage::Lift, s, rng);

        // Pass intermediate subgoals as they are reached.
        while (sub_i_ < n_sub_ && near(s, sub_[static_cast<std::size_t>(sub_i_)], opt_.waypoint_tolerance,
                                       opt_.waypoint_tolerance))
            ++sub_i_;
        if (sub_i_ < n_sub_) return;

        const Target f = final_target(s);
        const double tol = opt_.waypoint_tolerance, align = opt_.align_tolerance;
        switch (stage_) {
            case Stage::Lift:
                if (near(s, f, tol, tol)) enter(hold ? Stage::CarryOver : Stage::MoveOver, s, rng);
                break;
            case Stage::MoveOver:
                if (near(s, f, align, tol)) enter(Stage::Descend, s, rng);
                break;
            case Stage::Descend:
                if (near(s, f, align, align) && s.opening > BlockStacking::block_width + 2 * align)
                    enter(Stage::Grasp, s, rng);
                break;
            case Stage::Grasp:
                if (hold) {
                    if (++grasped_for_ > opt_.grasp_wait) enter(Stage::Carry, s, rng);
                } else {
                    grasped_for_ = 0;
                    if (stage_steps_ > opt_.grasp_timeout) enter(Stage::Lift, s, rng);
                }
                break;
            case Stage::Carry:
                if (near(s, f, tol, tol)) enter(Stage::CarryOver, s, rng);
                break;
            case Stage::CarryOver:
                if (near(s, f, align, tol)) enter(Stage::Place, s, rng);
                break;
            case Stage::Place:
                if (place_gap(s) < 1e-6 && std::abs(s.block_y[pick_] - s.block_y[place_]) < align)
                    enter(Stage::Release, s, rng);
                break;
            case Stage::Release:
                if (s.held < 0 && s.opening > BlockStacking::open_threshold) enter(Stage::Retreat, s, rng);
                break;
            case Stage::Retreat:
                if (near(s, f, tol, tol)) enter(Stage::Hover, s, rng);
                break;
            case Stage::Hover: break;
        }
        if (stage_ != Stage::Grasp) grasped_for_ = 0;
    }

    BlockStackingExpertOptions opt_;
    Index grasped_for_ = 0;
    std::array<Target, 1> sub_{};
    int n_sub_ = 0, sub_i_ = 0;
};

}  // namespace mpirl::envs
