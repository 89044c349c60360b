// mpirl/envs/box2d/tabletop_expert.hpp
// Scripted experts for every task of the Box2D tabletop suite: per-task state
// machines on privileged state, in the spirit of Meta-World's hard-coded
// policies. They keep acting sensibly after success (hold the goal).
#pragma once

#include <box2d/box2d.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "mpirl/core/error.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/envs/box2d/tabletop.hpp"
#include "mpirl/envs/box2d/tabletop_scene.hpp"
#include "mpirl/envs/box2d/world.hpp"

namespace mpirl::envs {

/// Options of the tabletop experts.
struct TabletopExpertOptions {
    /// Std of the Gaussian noise act(env, rng) adds to dx and dy (before
    /// clipping to [-1, 1]); the grip command is never noised. 0: clean.
    double action_noise = 0.0;
};

/// The scripted expert of the environment's current task. Stateful within an
/// episode (its phase); it starts over by itself when the environment is at
/// step 0, so one expert serves consecutive episodes and task switches
/// (reset() forces a restart). Usage:
///   `env.reset(rng); while (!env.episode_over()) env.step(expert.act(env, rng));`
/// Without noise the action depends only on the environment's state.
class TabletopExpert {
public:
    using Env = TabletopEnv;

    explicit TabletopExpert(TabletopExpertOptions options = {}) : opt_(options) {
        if (!(std::isfinite(opt_.action_noise) && opt_.action_noise >= 0.0))
            throw InvalidArgument("TabletopExpertOptions: action_noise must be finite and >= 0, got " +
                                  std::to_string(opt_.action_noise));
    }

    const TabletopExpertOptions& options() const { return opt_; }

    /// The clean action for the environment's current state (3 entries in [-1, 1]).
    Vector<double> act(const TabletopEnv& env) {
        if (env.elapsed_steps() < 0) throw StateError("TabletopExpert::act: the environment has not been reset");
        if (env.elapsed_steps() == 0 || env.elapsed_steps() < last_step_) reset();
        last_step_ = env.elapsed_steps();
        const detail::tabletop::Scene& sc = env.scene();
        ctx_ = Ctx{&sc, sc.effector->GetPosition(), env.grip(), env.holding(), env.options().max_step};
        const Cmd c = command(sc);
        ++timer_;
        return to_action(c, env.options().max_step);
    }

    /// The action with options().action_noise added (draws from rng only when
    /// the noise is on).
    Vector<double> act(const TabletopEnv& env, Rng& rng) {
        Vector<double> a = act(env);
        if (opt_.action_noise > 0.0)
            for (Index i = 0; i < 2; ++i) a(i) = std::clamp(a(i) + rng.normal(0.0, opt_.action_noise), -1.0, 1.0);
        return a;
    }

    /// Starts an episode (act() also does this by itself at step 0).
    void reset(const TabletopEnv&, Rng&) { reset(); }
    void reset() {
        phase_ = 0;
        timer_ = 0;
        radius_ = 0.0f;
        pushing_ = false;
        last_step_ = -1;
    }

    int phase() const { return phase_; }

private:
    struct Cmd {
        b2Vec2 target;
        bool close;
    };
    struct Ctx {
        const detail::tabletop::Scene* sc = nullptr;
        b2Vec2 e{0, 0};
        double grip = 0.0;
        bool holding = false;
        double max_step = 0.02;
    };

    static constexpr double kTol = 0.006;  // m: a waypoint is reached within this

    static float U(double m) { return detail::tabletop::U(m); }
    static b2Vec2 unit(b2Vec2 v) {
        const float n = v.Length();
        return n > 1e-9f ? (1.0f / n) * v : b2Vec2(0, 0);
    }
    static b2Vec2 polar(b2Vec2 c, float r, float a) { return c + b2Vec2(r * std::cos(a), r * std::sin(a)); }
    static float angle_of(b2Vec2 v) { return std::atan2(v.y, v.x); }

    Vector<double> to_action(const Cmd& c, double max_step) const {
        const b2Vec2 d = c.target - ctx_.e;
        double ax = d.x / U(max_step), ay = d.y / U(max_step);
        const double m = std::max(std::abs(ax), std::abs(ay));
        if (m > 1.0) {  // keep the direction: straight paths between waypoints
            ax /= m;
            ay /= m;
        }
        Vector<double> a(3);
        a << ax, ay, c.close ? 1.0 : -1.0;
        return a;
    }

    bool reached(b2Vec2 p) const { return (ctx_.e - p).Length() < U(kTol); }
    void next(int phase) {
        phase_ = phase;
        timer_ = 0;
    }
    /// Goes to `p`; moves to phase `then` once there (or after `patience` steps).
    Cmd waypoint(b2Vec2 p, int then, bool close = false, int patience = 80) {
        if (reached(p) || timer_ > patience) next(then);
        return {p, close};
    }

    /// Approach a point on `body` along `n` (outward normal at the grasp
    /// point), touch, close the grip; phase `first`..`first+3`, then `done`.
    Cmd grasp(const b2Body* body, b2Vec2 contact_point, b2Vec2 n, int first, int done) {
        const float r = U(detail::tabletop::kEffRadius);
        const int p = phase_ - first;
        if (p == 0) {
            if (ctx_.grip > 0.0) return {ctx_.e, false};
            return waypoint(contact_point + (r + U(0.03)) * n, first + 1);
        }
        // stop just short of the surface (pushing would send a light object
        // away), then close within the grasp range
        const b2Vec2 near = contact_point + (r + U(0.002)) * n;
        const float gap = detail::tabletop::World::distance(ctx_.sc->effector, body);
        if (p == 1) {
            if (gap < U(0.005)) next(first + 2);
            else if (timer_ > 30) next(first);
            return {near, false};
        }
        if (p == 2) {
            if (ctx_.holding) next(done);
            else if (timer_ > 4) next(first + 3);
            return {near, true};
        }
        // p == 3: open again and retry
        if (ctx_.grip <= 0.0) next(first);
        return {ctx_.e, false};
    }

    /// Pushes a disc of radius `obj_r` (m) at `o` towards `g`: orbits the
    /// disc at a clearance until behind it (seen from the goal), then pushes
    /// through its centre; goes back to orbiting when the push drifts off.
    Cmd push_disc(b2Vec2 o, double obj_r, b2Vec2 g, double max_step_m) {
        const float R = U(obj_r + detail::tabletop::kEffRadius);
        const float orbit = R + U(0.02);
        const b2Vec2 d = unit(g - o);
        const b2Vec2 n(-d.y, d.x);
        const b2Vec2 rel = ctx_.e - o;
        const float along = b2Dot(rel, d), lat = b2Dot(rel, n);
        const float alpha = std::atan2(lat, along);  // pi: right behind the disc
        const float off = static_cast<float>(detail::tabletop::kPi) - std::abs(alpha);
        if (pushing_ ? off > 0.6f : off > 0.3f) {
            pushing_ = false;
            const float side = lat >= 0.0f ? 1.0f : -1.0f;
            const float a = side * (std::abs(alpha) + std::min(off, 0.6f));
            return {o + (orbit * std::cos(a)) * d + (orbit * std::sin(a)) * n, false};
        }
        pushing_ = true;
        // slow down near the goal: a pushed disc slides on after contact
        const float dist = (g - o).Length();
        const float depth = std::min(U(max_step_m), 0.5f * dist + U(0.003));
        return {o - (R - depth) * d, false};
    }

    /// Turns a bar about `p` by pushing it: from the side behind it (seen
    /// along the turning direction `sign`, +1 counter-clockwise) at radius
    /// `rho`; `arm` is the bar's world angle, `half_w` its half width (m).
    /// Approaches through a point `out` further out, then pushes along the
    /// arc until `done`, and holds.
    Cmd rotary_push(b2Vec2 p, float rho, float arm, double half_w, float sign, bool done, float out = 0.05f) {
        const float re = U(detail::tabletop::kEffRadius);
        const float phi = std::asin(std::min(0.95f, (re + U(half_w + 0.003)) / rho));
        if (phase_ == 0) return waypoint(polar(p, rho + U(out), arm - sign * (phi + 0.4f)), 1);
        if (phase_ == 1) return waypoint(polar(p, rho, arm - sign * (phi + 0.1f)), 2);
        if (done) return {ctx_.e, false};
        return {polar(p, rho, angle_of(ctx_.e - p) + sign * 0.3f), false};
    }

    /// Pushes a disc into the slot of a cabinet (frame `cab`: the slot opens
    /// towards its local -y): pure pursuit of the slot's axis, 20 cm ahead of
    /// the disc, so that it enters the slot straight; then backs out.
    Cmd slide_into(b2Vec2 o, double obj_r, const detail::tabletop::Frame& cab, double max_step) {
        const b2Vec2 in = cab.dir(0, 1);
        if (phase_ == 0) {
            // done well inside the success distance; chasing the last
            // centimetres inside the slot would send the effector round the
            // disc and push it out again
            if ((o - cab.o).Length() < U(0.025)) next(1);
            const float along = b2Dot(o - cab.o, in);
            const float look = U(0.2);
            const b2Vec2 aim = along + look < 0.0f ? cab.o + (along + look) * in : cab.o;
            return push_disc(o, obj_r, aim, max_step);
        }
        return {cab.o - U(0.2) * in, false};
    }

    Cmd command(const detail::tabletop::Scene& sc) {
        namespace tt = detail::tabletop;
        namespace g = detail::tabletop::geom;
        const float re = U(tt::kEffRadius);
        const double s = sc.size;
        const double max_step = ctx_.max_step;
        switch (sc.task) {
            case tt::TaskId::Reach: return {sc.goal, false};

            case tt::TaskId::Push:
            case tt::TaskId::PickPlace: {
                const b2Vec2 o = sc.object->GetPosition();
                const float R = U(g::puck_r * s) + re;
                if (phase_ <= 3) {
                    const b2Vec2 n = unit(ctx_.e - o);
                    return grasp(sc.object, o + U(g::puck_r * s) * n, n, 0, 4);
                }
                if (phase_ == 4) {  // carry
                    if (!ctx_.holding) {
                        next(0);
                        return {ctx_.e, false};
                    }
                    const b2Vec2 err = sc.goal - o;
                    if (err.Length() < U(0.006)) next(5);
                    return {ctx_.e + err, true};
                }
                if (phase_ == 5) {  // release
                    if (ctx_.grip <= 0.0) next(6);
                    return {ctx_.e, false};
                }
                return {o + (R + U(0.05)) * unit(ctx_.e - o), false};  // step back and wait
            }

            case tt::TaskId::ButtonPress:
            case tt::TaskId::ButtonPressWall: {
                const double hy = g::button_hy * s, travel = g::button_travel * s;
                const b2Vec2 press = sc.fx.point(0, -hy - tt::kEffRadius + travel + 0.01);
                if (sc.task == tt::TaskId::ButtonPress) {
                    if (phase_ == 0) return waypoint(sc.fx.point(0, -hy - tt::kEffRadius - 0.03), 1);
                    return {press, false};
                }
                const double yw = -hy - g::wall_gap - g::wall_half_thick;
                if (phase_ == 0) return waypoint(sc.fx.point(0.125, yw - 0.05), 1);
                if (phase_ == 1) return waypoint(sc.fx.point(0.125, -hy - 0.042), 2);
                if (phase_ == 2) return waypoint(sc.fx.point(0.0, -hy - 0.042), 3);
                return {press, false};
            }

            case tt::TaskId::DrawerOpen: {
                const b2Vec2 k = sc.object->GetPosition();
                const b2Vec2 n = sc.fx.dir(0, -1);
                const double khy = g::drawer_handle_hy * s;
                if (phase_ <= 3) return grasp(sc.object, k + U(khy) * n, n, 0, 4);
                if (!ctx_.holding) {
                    next(3);
                    return {ctx_.e, false};
                }
                const float left = sc.travel - sc.slider->GetJointTranslation();
                return {ctx_.e + (left + U(0.01)) * n, true};
            }

            case tt::TaskId::DrawerClose: {
                const b2Vec2 k = sc.object->GetPosition();
                const b2Vec2 n = sc.fx.dir(0, -1);
                const double khy = g::drawer_handle_hy * s;
                const b2Vec2 face = k + U(khy) * n + re * n;
                if (phase_ == 0) return waypoint(face + U(0.03) * n, 1);
                return {face - (sc.slider->GetJointTranslation() + U(0.01)) * n, false};
            }

            case tt::TaskId::DoorOpen: {
                const b2Vec2 k = sc.object->GetPosition();
                const b2Vec2 n = sc.object->GetWorldVector(b2Vec2(0, -1));
                const double khy = g::door_handle_hy * s;
                if (phase_ <= 3) return grasp(sc.object, k + U(khy) * n, n, 0, 4);
                if (!ctx_.holding) {
                    next(3);
                    return {ctx_.e, false};
                }
                const b2Vec2 c = sc.hinge->GetAnchorA();
                if (phase_ == 4) {
                    radius_ = (ctx_.e - c).Length();
                    next(5);
                }
                if (tt::hinge_progress(sc) >= 1.3) return {ctx_.e, true};
                return {polar(c, radius_, angle_of(ctx_.e - c) - 0.25f), true};
            }

            case tt::TaskId::DoorLock:
            case tt::TaskId::DoorUnlock: {
                const bool lock = sc.task == tt::TaskId::DoorLock;
                const b2Vec2 t = sc.aux->GetPosition();
                const b2Vec2 p = sc.latch->GetAnchorA();
                const b2Vec2 u = unit(t - p);
                if (phase_ <= 3) return grasp(sc.aux, t, u, 0, 4);
                if (!ctx_.holding) {
                    next(3);
                    return {ctx_.e, false};
                }
                if (phase_ == 4) {
                    radius_ = (ctx_.e - p).Length();
                    next(5);
                }
                const double f = tt::latch_fraction(sc);
                if ((lock && f >= 0.97) || (!lock && f <= 0.03)) return {ctx_.e, true};
                return {polar(p, radius_, angle_of(ctx_.e - p) + (lock ? -0.3f : 0.3f)), true};
            }

            case tt::TaskId::LeverPull: {
                const double L = g::lever_len * s;
                const b2Vec2 p = sc.hinge->GetAnchorA();
                if (phase_ == 0) return waypoint(sc.fx.point(-L - 0.07, 0.0), 1);
                if (phase_ == 1) return waypoint(sc.fx.point(-L - 0.07, 0.05), 2);
                if (phase_ == 2) return waypoint(sc.fx.point(-0.8 * L, 0.045), 3);
                if (tt::hinge_progress(sc) >= 0.95 * sc.range) return {ctx_.e, false};
                return {polar(p, U(0.78 * L), angle_of(ctx_.e - p) + 0.3f), false};
            }

            case tt::TaskId::FaucetOpen: {
                const double L = g::faucet_len * s;
                const b2Vec2 p = sc.hinge->GetAnchorA();
                const float rho = U(0.75 * L);
                const float phi = std::asin(std::min(0.95f, (re + U(g::faucet_half_w * s + 0.003)) / rho));
                const float arm = sc.fx.angle + sc.hinge->GetJointAngle();
                if (phase_ == 0) return waypoint(sc.fx.point(0.75 * L, -0.08), 1);
                if (phase_ == 1) return waypoint(polar(p, rho, arm - phi - 0.1f), 2);
                if (tt::hinge_progress(sc) >= 0.95 * sc.range) return {ctx_.e, false};
                return {polar(p, rho, angle_of(ctx_.e - p) + 0.3f), false};
            }

            case tt::TaskId::DialTurn: {
                const b2Vec2 p = sc.hinge->GetAnchorA();
                const float rho = U(g::dial_r * s + tt::kEffRadius + 0.006);
                const float phi = std::asin(std::min(0.95f, (re + U(g::dial_knob_half_w * s + 0.003)) / rho));
                const float knob = sc.fx.angle - static_cast<float>(tt::kPi / 2) + sc.hinge->GetJointAngle();
                if (phase_ == 0) return waypoint(polar(p, rho + U(0.04), knob - phi - 0.35f), 1);
                if (phase_ == 1) return waypoint(polar(p, rho, knob - phi - 0.1f), 2);
                if (tt::hinge_progress(sc) >= 0.95 * sc.range) return {ctx_.e, false};
                return {polar(p, rho, angle_of(ctx_.e - p) + 0.3f), false};
            }

            case tt::TaskId::PlateSlide:
            case tt::TaskId::PlateSlideSide: return slide_into(sc.object->GetPosition(), g::plate_r * s, sc.gx, max_step);

            case tt::TaskId::SweepInto: {
                const b2Vec2 o = sc.object->GetPosition();
                if (sc.captured) return {ctx_.e, false};
                return push_disc(o, g::puck_r * s, sc.goal, max_step);
            }

            case tt::TaskId::PlateSlideBack: {
                const b2Vec2 o = sc.object->GetPosition();
                const b2Vec2 n = sc.fx.dir(0, -1);
                const double pr = g::plate_r * s;
                const float R = U(pr) + re;
                if (phase_ == 0) return waypoint(sc.fx.point(0, -0.16), 1);
                if (phase_ <= 4) return grasp(sc.object, o + U(pr) * n, n, 1, 5);
                if (phase_ == 5 || phase_ == 6) {
                    if (!ctx_.holding) {
                        next(4);
                        return {ctx_.e, false};
                    }
                    if (phase_ == 5) {  // straight out of the slot first
                        if (b2Dot(o - sc.fx.o, n) > U(0.14)) next(6);
                        return {ctx_.e + U(0.02) * n, true};
                    }
                    const b2Vec2 err = sc.goal - o;
                    if (err.Length() < U(0.006)) next(7);
                    return {ctx_.e + err, true};
                }
                if (phase_ == 7) {
                    if (ctx_.grip <= 0.0) next(8);
                    return {ctx_.e, false};
                }
                return {o + (R + U(0.05)) * unit(ctx_.e - o), false};
            }

            case tt::TaskId::WindowOpen:
            case tt::TaskId::WindowClose: {
                const bool open = sc.task == tt::TaskId::WindowOpen;
                const b2Vec2 k = sc.object->GetPosition();
                const b2Vec2 a = sc.fx.dir(open ? -1 : 1, 0);  // the push direction
                const b2Vec2 down = sc.fx.dir(0, -1);
                const b2Vec2 side = k - U(g::window_knob_hx * s + tt::kEffRadius + 0.004) * a + U(0.008) * down;
                if (phase_ == 0) return waypoint(side + U(0.06) * down, 1);
                if (phase_ == 1) return waypoint(side, 2);
                const double f = tt::slider_fraction(sc);
                if ((open && f >= 0.97) || (!open && f <= 0.03)) return {side + U(0.005) * a, false};
                return {side + U(0.03) * a, false};
            }

            case tt::TaskId::HandlePull: {
                const b2Vec2 k = sc.object->GetPosition();
                const b2Vec2 n = sc.fx.dir(0, -1);
                if (phase_ <= 3) return grasp(sc.object, k + U(g::handle_knob_hy * s) * n, n, 0, 4);
                if (!ctx_.holding) {
                    next(3);
                    return {ctx_.e, false};
                }
                return {ctx_.e + (sc.slider->GetJointTranslation() + U(0.01)) * n, true};
            }

            case tt::TaskId::DoorClose: {
                const b2Vec2 p = sc.hinge->GetAnchorA();
                const float arm = sc.fx.angle + sc.hinge->GetJointAngle();
                const bool done = tt::hinge_progress(sc) <= 0.03 * sc.range;
                return rotary_push(p, U(1.5 * g::door_half_len * s), arm, g::door_half_thick * s, 1.0f, done);
            }

            case tt::TaskId::FaucetClose: {
                const b2Vec2 p = sc.hinge->GetAnchorA();
                const float arm = sc.fx.angle + sc.hinge->GetJointAngle();
                const bool done = tt::hinge_progress(sc) <= 0.03 * sc.range;
                return rotary_push(p, U(0.75 * g::faucet_len * s), arm, g::faucet_half_w * s, -1.0f, done);
            }

            case tt::TaskId::HandlePress:
            case tt::TaskId::HandlePressSide: {
                const b2Vec2 n = sc.fx.dir(0, -1);
                const double khy = g::handle_knob_hy * s, travel = g::handle_travel * s;
                const b2Vec2 rest = sc.fx.point(0, -g::handle_bar_hy * s);
                if (phase_ == 0) return waypoint(rest + U(khy + tt::kEffRadius + 0.03) * n, 1);
                const b2Vec2 full = rest - U(travel) * n;
                return {full + (U(khy) + re - U(0.005)) * n, false};
            }
        }
        return {ctx_.e, false};
    }

    TabletopExpertOptions opt_{};
    Ctx ctx_{};
    int phase_ = 0;
    int timer_ = 0;
    float radius_ = 0.0f;
    bool pushing_ = false;
    Index last_step_ = -1;
};

}  // namespace mpirl::envs
