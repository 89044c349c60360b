// mpirl/envs/reacher.hpp
// Reacher: a two-link planar arm that brings its fingertip to a random
// target, in the spirit of MuJoCo's Reacher but analytic (joint
// accelerations with viscous damping, no contacts) and small enough for SAC
// to learn in seconds.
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
#include "mpirl/envs/sanity.hpp"

namespace mpirl::envs {

/// Reacher options. Lengths in metres, angles in radians, time in seconds.
struct ReacherOptions {
    Index horizon = 50;               ///< steps per episode, then truncation
    double link1 = 0.1;               ///< length of the first link (base to elbow)
    double link2 = 0.11;              ///< length of the second link (elbow to fingertip)
    double dt = 0.05;                 ///< integration step per environment step
    double max_accel = 40.0;          ///< joint acceleration of a full (|a_i| = 1) action, rad/s^2
    double damping = 8.0;             ///< viscous damping of the joint velocities, 1/s
    double ctrl_cost = 0.1;           ///< reward weight of |a|^2 (a after clipping)
    double success_radius = 0.02;     ///< success: fingertip within this distance of the target
    double target_min_radius = 0.02;  ///< target drawn in the annulus [min, max] around the base
    double target_max_radius = 0.2;   ///< (must lie in the reachable [|link1 - link2|, link1 + link2])
    double start_noise = 0.1;         ///< start angles uniform in [-start_noise, start_noise], velocities 0
    bool terminate_on_success = false;  ///< off by default (see the episode conventions)
};

/// A two-link planar arm with its base at the origin.
///
/// State: joint angles q = (q1, q2) (q2 relative to the first link) and
/// joint velocities w = (w1, w2). Forward kinematics:
///   elbow     = link1 (cos q1, sin q1)
///   fingertip = elbow + link2 (cos(q1 + q2), sin(q1 + q2))
/// Dynamics per step, u = clip(a, -1, 1) the joint-acceleration command,
/// damping implicit (stable for any dt) and positions semi-implicit Euler:
///   w' = (w + dt max_accel u) / (1 + dt damping)
///   q' = q + dt w'
/// so the steady speed of a held full action is max_accel / damping.
/// Angles are not wrapped (the observation reads them through cos and sin).
///
/// Observation (10): [cos q1, cos q2, sin q1, sin q2, target x, target y,
/// w1, w2, fingertip x - target x, fingertip y - target y] (MuJoCo's
/// Reacher-v5 layout without its constant z entry).
/// Reset: q uniform in [-start_noise, start_noise]^2, w = 0, the target
/// uniform by area in the annulus [target_min_radius, target_max_radius].
/// Reward after the step: -|fingertip - target| - ctrl_cost |u|^2.
/// Success: |fingertip - target| < success_radius. Models Environment.
template <class S = float>
class Reacher {
public:
    using Scalar = S;

    explicit Reacher(ReacherOptions opt = {}) : opt_(opt) {
        if (opt_.horizon < 1) throw InvalidArgument("ReacherOptions: horizon must be >= 1");
        detail::sanity::check_positive(opt_.link1, "ReacherOptions: link1");
        detail::sanity::check_positive(opt_.link2, "ReacherOptions: link2");
        detail::sanity::check_positive(opt_.dt, "ReacherOptions: dt");
        detail::sanity::check_positive(opt_.max_accel, "ReacherOptions: max_accel");
        detail::sanity::check_positive(opt_.success_radius, "ReacherOptions: success_radius");
        auto non_negative = [](double v, const char* what) {
            if (!(std::isfinite(v) && v >= 0.0))
                throw InvalidArgument(std::string("ReacherOptions: ") + what + " must be finite and >= 0, got " +
                                      std::to_string(v));
        };
        non_negative(opt_.damping, "damping");
        non_negative(opt_.ctrl_cost, "ctrl_cost");
        non_negative(opt_.start_noise, "start_noise");
        non_negative(opt_.target_min_radius, "target_min_radius");
        non_negative(opt_.target_max_radius, "target_max_radius");
        const double inner = std::abs(opt_.link1 - opt_.link2), outer = opt_.link1 + opt_.link2;
        if (opt_.target_min_radius < inner)
            throw InvalidArgument("ReacherOptions: target_min_radius " + std::to_string(opt_.target_min_radius) +
                                  " is below the reachable |link1 - link2| = " + std::to_string(inner));
        if (opt_.target_max_radius > outer)
            throw InvalidArgument("ReacherOptions: target_max_radius " + std::to_string(opt_.target_max_radius) +
                                  " is beyond the reachable link1 + link2 = " + std::to_string(outer));
        if (opt_.target_max_radius < opt_.target_min_radius)
            throw InvalidArgument("ReacherOptions: target_max_radius must be >= target_min_radius");
        q_ = w_ = Eigen::Vector2d::Zero();
        target_ = Eigen::Vector2d(opt_.target_max_radius, 0.0);
    }

    static constexpr Index kObsDim = 10;
    static constexpr Index kActDim = 2;

    Index obs_dim() const { return kObsDim; }
    Index act_dim() const { return kActDim; }
    Index horizon() const { return opt_.horizon; }
    const ReacherOptions& options() const { return opt_; }

    /// Fingertip position at joint angles (q1, q2).
    static Eigen::Vector2d fingertip(const ReacherOptions& o, double q1, double q2) {
        return Eigen::Vector2d(o.link1 * std::cos(q1) + o.link2 * std::cos(q1 + q2),
                        o.link1 * std::sin(q1) + o.link2 * std::sin(q1 + q2));
    }
    Eigen::Vector2d fingertip() const { return fingertip(opt_, q_(0), q_(1)); }
    double distance() const { return (fingertip() - target_).norm(); }

    Vector<S> reset(Rng& rng) {
        for (Index i = 0; i < 2; ++i) q_(i) = rng.uniform(-opt_.start_noise, opt_.start_noise);
        w_.setZero();
        const double r2min = opt_.target_min_radius * opt_.target_min_radius;
        const double r2max = opt_.target_max_radius * opt_.target_max_radius;
        const double rho = std::sqrt(rng.uniform(r2min, r2max));
        const double phi = rng.uniform(-std::numbers::pi, std::numbers::pi);
        target_ = Eigen::Vector2d(rho * std::cos(phi), rho * std::sin(phi));
        t_ = 0;
        return observation();
    }

    StepResult<S> step(const Vector<S>& action) {
        check_action(action, kActDim, "Reacher");
        detail::sanity::check_started(opt_.horizon, t_, "Reacher");
        double ctrl = 0.0;
        for (Index i = 0; i < 2; ++i) {
            const double u = std::clamp(static_cast<double>(action(i)), -1.0, 1.0);
            ctrl += u * u;
            w_(i) = (w_(i) + opt_.dt * opt_.max_accel * u) / (1.0 + opt_.dt * opt_.damping);
            q_(i) += opt_.dt * w_(i);
        }
        ++t_;
        const double d = distance();
        const bool success = d < opt_.success_radius;
        StepResult<S> r;
        r.obs = observation();
        r.reward = static_cast<S>(-d - opt_.ctrl_cost * ctrl);
        r.success = success;
        r.terminated = opt_.terminate_on_success && success;
        r.truncated = !r.terminated && t_ >= opt_.horizon;
        if (r.terminated) t_ = opt_.horizon;
        return r;
    }

    const Eigen::Vector2d& angles() const { return q_; }
    const Eigen::Vector2d& velocities() const { return w_; }
    const Eigen::Vector2d& target() const { return target_; }
    /// Steps taken in this episode (-1 before the first reset).
    Index steps() const { return t_; }

    /// Episode state (angles, velocities, target, step count) for checkpoints.
    void save(ArchiveWriter& w, std::string_view prefix) const {
        const std::string b(prefix);
        w.write_array(b + ".q", q_);
        w.write_array(b + ".qdot", w_);
        w.write_array(b + ".target", target_);
        w.write_i64(b + ".t", t_);
    }
    void load(ArchiveReader& r, std::string_view prefix) {
        const std::string b(prefix);
        Eigen::Vector2d q = r.read_array<double>(b + ".q", 2, 1);
        Eigen::Vector2d w = r.read_array<double>(b + ".qdot", 2, 1);
        Eigen::Vector2d target = r.read_array<double>(b + ".target", 2, 1);
        if (target.norm() > opt_.link1 + opt_.link2) r.fail(b + ".target", "is out of the arm's reach");
        const auto t = r.read_i64(b + ".t");
        if (t < -1 || t > opt_.horizon) r.fail(b + ".t", "is outside [-1, horizon]");
        q_ = q;
        w_ = w;
        target_ = target;
        t_ = static_cast<Index>(t);
    }

private:
    Vector<S> observation() const {
        const Eigen::Vector2d tip = fingertip();
        Vector<S> o(kObsDim);
        o << static_cast<S>(std::cos(q_(0))), static_cast<S>(std::cos(q_(1))), static_cast<S>(std::sin(q_(0))),
            static_cast<S>(std::sin(q_(1))), static_cast<S>(target_(0)), static_cast<S>(target_(1)),
            static_cast<S>(w_(0)), static_cast<S>(w_(1)), static_cast<S>(tip(0) - target_(0)),
            static_cast<S>(tip(1) - target_(1));
        return o;
    }

    ReacherOptions opt_;
    Eigen::Vector2d q_, w_, target_;
    Index t_ = -1;
};

static_assert(Environment<Reacher<float>>);

}  // namespace mpirl::envs
