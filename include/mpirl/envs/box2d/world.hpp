// mpirl/envs/box2d/world.hpp
// A move-only owner of a Box2D 2.4 b2World plus the body, fixture and joint
// helpers shared by the Box2D environment suites (tabletop, stacking).
//
// Determinism: Box2D 2.4 is deterministic for one build and one sequence of
// calls. Environments therefore build a fresh World at every reset (never
// reuse a stepped one) so that a replay of one seed is bit-identical;
// World::state_hash() lets tests compare two runs.
#pragma once

#include <box2d/box2d.h>
#include <box2d/b2_distance.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <memory>
#include <span>
#include <string>

#include "mpirl/core/error.hpp"

namespace mpirl::detail {

/// Box2D computes in float, options are doubles: a double that passes
/// std::isfinite can still become inf as a float (|v| > 3.4e38) or flush to
/// zero (0 < v < 1.2e-38), and either turns the simulation into NaN without
/// an error. Every option (or value derived from options) that reaches
/// Box2D is validated with these, not with std::isfinite alone.
inline bool finite_as_float(double v) {
    return std::isfinite(v) && std::abs(v) <= static_cast<double>(std::numeric_limits<float>::max());
}
/// Finite as a float and at least the smallest normal float (so > 0 after
/// the cast, and no denormal arithmetic).
inline bool positive_as_float(double v) {
    return finite_as_float(v) && v >= static_cast<double>(std::numeric_limits<float>::min());
}

/// Material and collision filtering of one fixture. Units: density kg/m^2
/// (Box2D units), friction and restitution are Box2D's coefficients.
struct FixtureParams {
    float density = 1.0f;
    float friction = 0.5f;
    float restitution = 0.0f;
    bool sensor = false;
    std::uint16_t category = 0x0001;  ///< collision category bits
    std::uint16_t mask = 0xFFFF;      ///< categories this fixture collides with
};

/// Damping and flags of one body. Damping is Box2D's per-second linear and
/// angular damping.
struct BodyParams {
    float linear_damping = 0.0f;
    float angular_damping = 0.0f;
    bool fixed_rotation = false;
    bool bullet = false;
    float angle = 0.0f;  ///< initial angle, radians
};

/// Owns one b2World (which is neither copyable nor movable itself, hence the
/// unique_ptr) and a static ground body used as the anchor of joints to the
/// table. Raw b2Body / b2Joint pointers handed out stay valid until the World
/// is destroyed or the body / joint is destroyed through it; moving a World
/// keeps them valid (the b2World stays where it is on the heap).
class World {
public:
    explicit World(b2Vec2 gravity = b2Vec2(0.0f, 0.0f)) : world_(std::make_unique<b2World>(gravity)) {
        b2BodyDef def;
        def.type = b2_staticBody;
        def.position.Set(0.0f, 0.0f);
        ground_ = world_->CreateBody(&def);
    }

    World(const World&) = delete;
    World& operator=(const World&) = delete;
    World(World&& other) noexcept = default;
    World& operator=(World&& other) noexcept = default;
    ~World() = default;

    /// False only for a moved-from World.
    bool valid() const noexcept { return world_ != nullptr; }

    b2World& get() { return *checked(); }
    const b2World& get() const { return *checked(); }
    b2World* operator->() { return checked(); }
    const b2World* operator->() const { return checked(); }

    /// The static body at the origin that joints to the table attach to.
    b2Body* ground() const { checked(); return ground_; }

    /// Advances the simulation by dt seconds (Box2D's solver iterations).
    void step(float dt, int velocity_iterations = 8, int position_iterations = 3) {
        checked()->Step(dt, velocity_iterations, position_iterations);
    }

    // ---- bodies and fixtures ----

    b2Body* add_body(b2BodyType type, b2Vec2 position, const BodyParams& p = {}) {
        b2BodyDef def;
        def.type = type;
        def.position = position;
        def.angle = p.angle;
        def.linearDamping = p.linear_damping;
        def.angularDamping = p.angular_damping;
        def.fixedRotation = p.fixed_rotation;
        def.bullet = p.bullet;
        return checked()->CreateBody(&def);
    }

    /// A box of half extents (hx, hy) centred at `center` (body frame),
    /// rotated by `angle` radians relative to the body.
    static b2Fixture* add_box(b2Body* body, float hx, float hy, const FixtureParams& f = {},
                              b2Vec2 center = b2Vec2(0.0f, 0.0f), float angle = 0.0f) {
        if (!(hx > 0.0f) || !(hy > 0.0f))
            throw InvalidArgument("World::add_box: half extents must be positive, got " + std::to_string(hx) +
                                  " x " + std::to_string(hy));
        b2PolygonShape shape;
        shape.SetAsBox(hx, hy, center, angle);
        return attach(body, shape, f);
    }

    static b2Fixture* add_circle(b2Body* body, float radius, const FixtureParams& f = {},
                                 b2Vec2 center = b2Vec2(0.0f, 0.0f)) {
        if (!(radius > 0.0f))
            throw InvalidArgument("World::add_circle: radius must be positive, got " + std::to_string(radius));
        b2CircleShape shape;
        shape.m_radius = radius;
        shape.m_p = center;
        return attach(body, shape, f);
    }

    /// A convex polygon of 3 to b2_maxPolygonVertices vertices (body frame).
    static b2Fixture* add_polygon(b2Body* body, std::span<const b2Vec2> vertices, const FixtureParams& f = {}) {
        if (vertices.size() < 3 || vertices.size() > static_cast<std::size_t>(b2_maxPolygonVertices))
            throw InvalidArgument("World::add_polygon: need 3 to " + std::to_string(b2_maxPolygonVertices) +
                                  " vertices, got " + std::to_string(vertices.size()));
        // Box2D 2.4.1 only asserts on a degenerate hull (and silently makes a
        // unit box in release builds), so reject it here.
        float area2 = 0.0f;
        for (std::size_t i = 0; i < vertices.size(); ++i) {
            const b2Vec2& p = vertices[i];
            const b2Vec2& q = vertices[(i + 1) % vertices.size()];
            area2 += b2Cross(p, q);
            for (std::size_t j = i + 1; j < vertices.size(); ++j)
                if (b2DistanceSquared(p, vertices[j]) < 0.25f * b2_linearSlop * b2_linearSlop)
                    throw InvalidArgument("World::add_polygon: vertices " + std::to_string(i) + " and " +
                                          std::to_string(j) + " coincide");
        }
        if (!(std::abs(area2) > 4.0f * b2_linearSlop * b2_linearSlop))
            throw InvalidArgument("World::add_polygon: vertices are degenerate (collinear or zero area)");
        b2PolygonShape shape;
        shape.Set(vertices.data(), static_cast<int32>(vertices.size()));
        return attach(body, shape, f);
    }

    /// A regular n-gon of circumradius r (n in [3, 8]), first vertex at angle 0.
    static b2Fixture* add_regular_polygon(b2Body* body, int n, float radius, const FixtureParams& f = {}) {
        if (n < 3 || n > b2_maxPolygonVertices)
            throw InvalidArgument("World::add_regular_polygon: n must be in [3, " +
                                  std::to_string(b2_maxPolygonVertices) + "], got " + std::to_string(n));
        if (!(radius > 0.0f))
            throw InvalidArgument("World::add_regular_polygon: radius must be positive");
        b2Vec2 v[b2_maxPolygonVertices];
        for (int i = 0; i < n; ++i) {
            const float a = 2.0f * b2_pi * static_cast<float>(i) / static_cast<float>(n);
            v[i].Set(radius * std::cos(a), radius * std::sin(a));
        }
        return add_polygon(body, std::span<const b2Vec2>(v, static_cast<std::size_t>(n)), f);
    }

    // ---- joints ----

    /// Top-down friction against the table: a friction joint between `body`
    /// and the ground resists sliding (N) and spinning (N m) up to the limits.
    /// The body keeps colliding with the fixtures of the ground body (walls
    /// attached to it): Box2D would otherwise skip every contact between two
    /// bodies a joint connects.
    b2FrictionJoint* add_table_friction(b2Body* body, float max_force, float max_torque) {
        b2FrictionJointDef def;
        def.Initialize(ground(), body, body->GetWorldCenter());
        def.maxForce = max_force;
        def.maxTorque = max_torque;
        def.collideConnected = true;
        return static_cast<b2FrictionJoint*>(checked()->CreateJoint(&def));
    }

    /// A slider of `b` along `axis` (world frame, normalised here) through
    /// `anchor`, relative to `a`; translation limited to [lower, upper] metres
    /// when lower < upper.
    b2PrismaticJoint* add_prismatic(b2Body* a, b2Body* b, b2Vec2 anchor, b2Vec2 axis, float lower, float upper) {
        if (axis.Normalize() < b2_epsilon) throw InvalidArgument("World::add_prismatic: axis must be non-zero");
        b2PrismaticJointDef def;
        def.Initialize(a, b, anchor, axis);
        def.enableLimit = lower < upper;
        def.lowerTranslation = lower;
        def.upperTranslation = upper;
        def.collideConnected = false;
        return static_cast<b2PrismaticJoint*>(checked()->CreateJoint(&def));
    }

    /// A hinge of `b` on `a` at `anchor` (world frame); angle limited to
    /// [lower, upper] radians when lower < upper.
    b2RevoluteJoint* add_revolute(b2Body* a, b2Body* b, b2Vec2 anchor, float lower, float upper) {
        b2RevoluteJointDef def;
        def.Initialize(a, b, anchor);
        def.enableLimit = lower < upper;
        def.lowerAngle = lower;
        def.upperAngle = upper;
        def.collideConnected = false;
        return static_cast<b2RevoluteJoint*>(checked()->CreateJoint(&def));
    }

    /// A rigid weld of `b` to `a` at `anchor`, keeping their current relative
    /// pose (used for grasping).
    b2WeldJoint* add_weld(b2Body* a, b2Body* b, b2Vec2 anchor) {
        b2WeldJointDef def;
        def.Initialize(a, b, anchor);
        def.collideConnected = false;
        return static_cast<b2WeldJoint*>(checked()->CreateJoint(&def));
    }

    void destroy_joint(b2Joint* joint) {
        if (joint != nullptr) checked()->DestroyJoint(joint);
    }
    void destroy_body(b2Body* body) {
        if (body == ground_) throw InvalidArgument("World::destroy_body: the ground body is owned by the World");
        if (body != nullptr) checked()->DestroyBody(body);
    }

    // ---- queries ----

    /// True if a contact between a fixture of `a` and one of `b` is touching
    /// (after the last step).
    static bool touching(const b2Body* a, const b2Body* b) {
        for (const b2ContactEdge* e = a->GetContactList(); e != nullptr; e = e->next)
            if (e->other == b && e->contact->IsTouching()) return true;
        return false;
    }

    /// True if any fixture of `a` overlaps any fixture of `b` right now
    /// (geometric test; works before any step, e.g. for rejection sampling).
    static bool overlapping(const b2Body* a, const b2Body* b) {
        for (const b2Fixture* fa = a->GetFixtureList(); fa != nullptr; fa = fa->GetNext())
            for (const b2Fixture* fb = b->GetFixtureList(); fb != nullptr; fb = fb->GetNext())
                if (b2TestOverlap(fa->GetShape(), 0, fb->GetShape(), 0, a->GetTransform(), b->GetTransform()))
                    return true;
        return false;
    }

    /// As overlapping, but only for fixture pairs that would collide: sensors
    /// and pairs the collision filters exclude are ignored.
    static bool colliding_overlap(const b2Body* a, const b2Body* b) {
        for (const b2Fixture* fa = a->GetFixtureList(); fa != nullptr; fa = fa->GetNext())
            for (const b2Fixture* fb = b->GetFixtureList(); fb != nullptr; fb = fb->GetNext()) {
                if (fa->IsSensor() || fb->IsSensor()) continue;
                const b2Filter& f1 = fa->GetFilterData();
                const b2Filter& f2 = fb->GetFilterData();
                if ((f1.maskBits & f2.categoryBits) == 0 || (f2.maskBits & f1.categoryBits) == 0) continue;
                if (b2TestOverlap(fa->GetShape(), 0, fb->GetShape(), 0, a->GetTransform(), b->GetTransform()))
                    return true;
            }
        return false;
    }

    /// The smallest gap between a fixture of `a` and one of `b` (Box2D
    /// units; 0 when they overlap), over circle and polygon fixtures,
    /// ignoring sensors.
    static float distance(const b2Body* a, const b2Body* b) {
        float best = b2_maxFloat;
        for (const b2Fixture* fa = a->GetFixtureList(); fa != nullptr; fa = fa->GetNext())
            for (const b2Fixture* fb = b->GetFixtureList(); fb != nullptr; fb = fb->GetNext()) {
                if (fa->IsSensor() || fb->IsSensor()) continue;
                b2DistanceInput in;
                in.proxyA.Set(fa->GetShape(), 0);
                in.proxyB.Set(fb->GetShape(), 0);
                in.transformA = a->GetTransform();
                in.transformB = b->GetTransform();
                in.useRadii = true;
                b2SimplexCache cache;
                cache.count = 0;
                b2DistanceOutput out;
                b2Distance(&out, &cache, &in);
                best = std::min(best, out.distance);
            }
        return best;
    }

    /// FNV-1a hash of every body's position, angle and velocities, in the
    /// world's body order: equal hashes of two runs mean identical states.
    std::uint64_t state_hash() const {
        std::uint64_t h = 0xcbf29ce484222325ULL;
        auto mix = [&h](float x) {
            unsigned char bytes[sizeof(float)];
            std::memcpy(bytes, &x, sizeof(float));
            for (unsigned char c : bytes) {
                h ^= c;
                h *= 0x100000001b3ULL;
            }
        };
        for (const b2Body* b = checked()->GetBodyList(); b != nullptr; b = b->GetNext()) {
            mix(b->GetPosition().x);
            mix(b->GetPosition().y);
            mix(b->GetAngle());
            mix(b->GetLinearVelocity().x);
            mix(b->GetLinearVelocity().y);
            mix(b->GetAngularVelocity());
        }
        return h;
    }

    int body_count() const { return checked()->GetBodyCount(); }
    int joint_count() const { return checked()->GetJointCount(); }

private:
    static b2Fixture* attach(b2Body* body, const b2Shape& shape, const FixtureParams& f) {
        if (body == nullptr) throw InvalidArgument("World: fixture on a null body");
        b2FixtureDef def;
        def.shape = &shape;
        def.density = f.density;
        def.friction = f.friction;
        def.restitution = f.restitution;
        def.isSensor = f.sensor;
        def.filter.categoryBits = f.category;
        def.filter.maskBits = f.mask;
        return body->CreateFixture(&def);
    }

    b2World* checked() const {
        if (!world_) throw StateError("World: used after being moved from");
        return world_.get();
    }

    std::unique_ptr<b2World> world_;
    b2Body* ground_ = nullptr;
};

}  // namespace mpirl::detail
