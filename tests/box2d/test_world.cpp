// The shared Box2D world owner: move-only ownership, helpers that reject bad
// shapes, contact queries, and bit-identical replays of one call sequence.
#include <catch2/catch.hpp>

#include <mpirl/envs/box2d/world.hpp>

#include <algorithm>
#include <type_traits>
#include <utility>

using mpirl::detail::BodyParams;
using mpirl::detail::FixtureParams;
using mpirl::detail::World;

static_assert(!std::is_copy_constructible_v<World>);
static_assert(!std::is_copy_assignable_v<World>);
static_assert(std::is_nothrow_move_constructible_v<World>);
static_assert(std::is_nothrow_move_assignable_v<World>);

namespace {

// Two boxes pushed into each other on a frictionless top-down table.
std::uint64_t run_collision(int steps) {
    World w;
    b2Body* a = w.add_body(b2_dynamicBody, b2Vec2(-1.0f, 0.0f));
    b2Body* b = w.add_body(b2_dynamicBody, b2Vec2(1.0f, 0.1f), BodyParams{.angle = 0.3f});
    World::add_box(a, 0.3f, 0.3f);
    World::add_regular_polygon(b, 5, 0.4f);
    w.add_table_friction(b, 0.5f, 0.1f);
    a->SetLinearVelocity(b2Vec2(2.0f, 0.0f));
    for (int i = 0; i < steps; ++i) w.step(1.0f / 60.0f);
    return w.state_hash();
}

}  // namespace

TEST_CASE("World owns a b2World with a static ground body and survives moves", "[box2d][world]") {
    World w;
    REQUIRE(w.valid());
    REQUIRE(w.body_count() == 1);
    REQUIRE(w.ground()->GetType() == b2_staticBody);
    b2Body* body = w.add_body(b2_dynamicBody, b2Vec2(0.5f, 0.5f));
    World::add_circle(body, 0.2f);
    World moved(std::move(w));
    REQUIRE(moved.valid());
    REQUIRE_FALSE(w.valid());  // NOLINT(bugprone-use-after-move): the moved-from state is what we test
    REQUIRE(moved.body_count() == 2);
    REQUIRE(body->GetPosition().x == Approx(0.5f));
    REQUIRE_THROWS_AS(w.step(0.01f), mpirl::StateError);
    World other;
    other = std::move(moved);
    REQUIRE(other.body_count() == 2);
}

TEST_CASE("World helpers reject degenerate shapes and bad joints", "[box2d][world]") {
    World w;
    b2Body* body = w.add_body(b2_dynamicBody, b2Vec2(0.0f, 0.0f));
    REQUIRE_THROWS_AS(World::add_box(body, 0.0f, 1.0f), mpirl::InvalidArgument);
    REQUIRE_THROWS_AS(World::add_circle(body, -1.0f), mpirl::InvalidArgument);
    REQUIRE_THROWS_AS(World::add_regular_polygon(body, 2, 1.0f), mpirl::InvalidArgument);
    REQUIRE_THROWS_AS(World::add_regular_polygon(body, 9, 1.0f), mpirl::InvalidArgument);
    const b2Vec2 line[3] = {b2Vec2(0, 0), b2Vec2(1, 0), b2Vec2(2, 0)};
    REQUIRE_THROWS_AS(World::add_polygon(body, line), mpirl::InvalidArgument);
    REQUIRE_THROWS_AS(w.add_prismatic(w.ground(), body, b2Vec2(0, 0), b2Vec2(0, 0), 0, 1),
                      mpirl::InvalidArgument);
    REQUIRE_THROWS_AS(w.destroy_body(w.ground()), mpirl::InvalidArgument);
    REQUIRE_THROWS_WITH(World::add_box(body, -1.0f, 1.0f), Catch::Contains("half extents"));
}

TEST_CASE("World joints hold their limits", "[box2d][world]") {
    World w;
    b2Body* slider = w.add_body(b2_dynamicBody, b2Vec2(0.0f, 0.0f));
    World::add_box(slider, 0.2f, 0.1f);
    b2PrismaticJoint* pj = w.add_prismatic(w.ground(), slider, b2Vec2(0, 0), b2Vec2(2, 0), 0.0f, 0.5f);
    b2Body* door = w.add_body(b2_dynamicBody, b2Vec2(3.0f, 0.0f));
    World::add_box(door, 0.5f, 0.05f, FixtureParams{}, b2Vec2(0.5f, 0.0f));
    b2RevoluteJoint* rj = w.add_revolute(w.ground(), door, b2Vec2(3.0f, 0.0f), 0.0f, 1.0f);
    slider->SetLinearVelocity(b2Vec2(3.0f, 1.0f));
    door->SetAngularVelocity(4.0f);
    for (int i = 0; i < 120; ++i) w.step(1.0f / 60.0f);
    REQUIRE(pj->GetJointTranslation() <= 0.5f + 0.01f);
    REQUIRE(pj->GetJointTranslation() >= 0.4f);
    REQUIRE(std::abs(slider->GetPosition().y) < 0.01f);  // held on the axis
    REQUIRE(rj->GetJointAngle() <= 1.0f + 0.02f);
    REQUIRE(rj->GetJointAngle() >= 0.9f);
    REQUIRE(w.joint_count() == 2);
    w.destroy_joint(pj);
    REQUIRE(w.joint_count() == 1);
}

TEST_CASE("World table friction stops a sliding body and a weld carries it", "[box2d][world]") {
    World w;
    b2Body* puck = w.add_body(b2_dynamicBody, b2Vec2(0.0f, 0.0f));
    World::add_circle(puck, 0.3f);
    w.add_table_friction(puck, 2.0f, 0.5f);
    puck->SetLinearVelocity(b2Vec2(1.0f, 0.0f));
    for (int i = 0; i < 120; ++i) w.step(1.0f / 60.0f);
    REQUIRE(puck->GetLinearVelocity().Length() < 1e-3f);
    REQUIRE(puck->GetPosition().x > 0.0f);
    REQUIRE(puck->GetPosition().x < 1.0f);

    b2Body* carrier = w.add_body(b2_kinematicBody, b2Vec2(puck->GetPosition().x + 0.3f, 0.0f));
    World::add_box(carrier, 0.1f, 0.1f);
    w.add_weld(carrier, puck, carrier->GetPosition());
    carrier->SetLinearVelocity(b2Vec2(0.0f, 1.0f));
    for (int i = 0; i < 60; ++i) w.step(1.0f / 60.0f);
    REQUIRE(puck->GetPosition().y == Approx(carrier->GetPosition().y).margin(0.05));
}

TEST_CASE("World table friction keeps a body colliding with walls on the ground body", "[box2d][world]") {
    // Box2D skips contacts between two bodies joined with collideConnected
    // false; the friction joint joins a free body to the ground, which also
    // carries the static walls, so the joint must not switch those contacts off.
    World w;
    World::add_box(w.ground(), 0.2f, 2.0f, FixtureParams{}, b2Vec2(2.0f, 0.0f));  // a wall, face at x = 1.8
    b2Body* puck = w.add_body(b2_dynamicBody, b2Vec2(0.0f, 0.0f));
    World::add_circle(puck, 0.3f);
    w.add_table_friction(puck, 0.1f, 0.01f);
    puck->SetLinearVelocity(b2Vec2(3.0f, 0.0f));
    bool touched = false;
    float furthest = 0.0f;
    for (int i = 0; i < 120; ++i) {
        w.step(1.0f / 60.0f);
        touched = touched || World::touching(puck, w.ground());
        furthest = std::max(furthest, puck->GetPosition().x);
    }
    REQUIRE(touched);
    REQUIRE(furthest < 1.8f - 0.3f + 0.02f);  // stopped at the wall's face, not inside it
    REQUIRE(puck->GetPosition().x < 1.5f);
}

TEST_CASE("World contact and overlap queries", "[box2d][world]") {
    World w;
    b2Body* a = w.add_body(b2_dynamicBody, b2Vec2(0.0f, 0.0f));
    b2Body* b = w.add_body(b2_dynamicBody, b2Vec2(0.5f, 0.0f));
    b2Body* c = w.add_body(b2_dynamicBody, b2Vec2(5.0f, 0.0f));
    World::add_box(a, 0.3f, 0.3f);
    World::add_circle(b, 0.3f);
    World::add_circle(c, 0.3f);
    REQUIRE(World::overlapping(a, b));
    REQUIRE_FALSE(World::overlapping(a, c));
    REQUIRE_FALSE(World::touching(a, b));  // no step yet: no contacts
    w.step(1.0f / 60.0f);
    REQUIRE(World::touching(a, b));
    REQUIRE_FALSE(World::touching(a, c));
}

TEST_CASE("World replays one call sequence bit-identically", "[box2d][world]") {
    const std::uint64_t h1 = run_collision(60);
    const std::uint64_t h2 = run_collision(60);
    REQUIRE(h1 == h2);
    REQUIRE(run_collision(59) != h1);  // the hash does see the state
}

TEST_CASE("World distance and filtered overlap", "[box2d][world]") {
    World w;
    b2Body* a = w.add_body(b2_dynamicBody, b2Vec2(0.0f, 0.0f));
    b2Body* b = w.add_body(b2_dynamicBody, b2Vec2(1.0f, 0.0f));
    World::add_circle(a, 0.3f);
    World::add_box(b, 0.2f, 0.2f);
    // circle edge at 0.3, box face at 0.8; the polygon skin is part of the
    // collision surface, so the gap is what contacts see
    REQUIRE(World::distance(a, b) == Approx(0.5f - b2_polygonRadius).margin(1e-4));
    b->SetTransform(b2Vec2(0.4f, 0.0f), 0.0f);
    REQUIRE(World::distance(a, b) == Approx(0.0f).margin(1e-4));
    REQUIRE(World::colliding_overlap(a, b));
    FixtureParams ghost;
    ghost.category = 0x0002;
    ghost.mask = 0x0004;  // does not collide with a's default category
    b2Body* c = w.add_body(b2_dynamicBody, b2Vec2(0.1f, 0.0f));
    World::add_circle(c, 0.2f, ghost);
    REQUIRE(World::overlapping(a, c));
    REQUIRE_FALSE(World::colliding_overlap(a, c));
    FixtureParams sensor;
    sensor.sensor = true;
    b2Body* d = w.add_body(b2_staticBody, b2Vec2(0.0f, 0.1f));
    World::add_circle(d, 0.2f, sensor);
    REQUIRE_FALSE(World::colliding_overlap(a, d));
}
