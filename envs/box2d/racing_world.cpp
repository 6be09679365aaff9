#include "envs/box2d/racing_world.h"

#include <algorithm>
#include <cstring>

namespace lockstep::envs::box2d {
namespace {

constexpr uint16_t kEdgeCategory = 0x0001, kChassisCategory = 0x0002;

// Keeps the nearest hit on the track body; the chassis (the rays start
// inside it, where Box2D reports no hit anyway) is skipped by its body.
// The nearest fraction does not depend on the order Box2D visits fixtures.
struct NearestEdge final : b2RayCastCallback {
  const b2Body* track = nullptr;
  float fraction = 1.0f;
  float ReportFixture(b2Fixture* fixture, const b2Vec2&, const b2Vec2&, float f) override {
    if (fixture->GetBody() != track) return -1.0f;  // ignore, continue
    fraction = std::min(fraction, f);
    return f;  // clip the ray here: only nearer hits are reported after
  }
};

bool same_bits(float a, float b) {
  return std::memcmp(&a, &b, sizeof a) == 0;
}

}  // namespace

RacingWorld::RacingWorld(float half_length, float half_width, float mass)
    : world_(b2Vec2(0.0f, 0.0f)) {
  // The chassis never sleeps: a car at rest must still answer its throttle.
  world_.SetAllowSleeping(false);
  b2BodyDef def;
  def.type = b2_dynamicBody;
  def.allowSleep = false;
  chassis_ = world_.CreateBody(&def);
  b2PolygonShape box;
  box.SetAsBox(half_length, half_width);  // centred: the body's origin is its centre of mass
  b2FixtureDef fixture;
  fixture.shape = &box;
  fixture.density = mass / (4.0f * half_length * half_width);
  fixture.filter.categoryBits = kChassisCategory;
  fixture.filter.maskBits = 0;
  chassis_->CreateFixture(&fixture);
}

void RacingWorld::build_track(std::span<const b2Vec2> left_edge,
                              std::span<const b2Vec2> right_edge) {
  if (track_) world_.DestroyBody(track_);
  b2BodyDef def;  // static
  track_ = world_.CreateBody(&def);
  for (std::span<const b2Vec2> edge : {left_edge, right_edge}) {
    b2ChainShape loop;
    loop.CreateLoop(edge.data(), static_cast<int32>(edge.size()));
    b2FixtureDef fixture;
    fixture.shape = &loop;
    fixture.filter.categoryBits = kEdgeCategory;
    fixture.filter.maskBits = 0;
    track_->CreateFixture(&fixture);
  }
}

ChassisState RacingWorld::chassis() const {
  const b2Vec2 p = chassis_->GetPosition(), v = chassis_->GetLinearVelocity();
  return {p.x, p.y, chassis_->GetAngle(), v.x, v.y, chassis_->GetAngularVelocity()};
}

void RacingWorld::place_chassis(const ChassisState& s) {
  const ChassisState now = chassis();
  const auto same = [](const ChassisState& a, const ChassisState& b) {
    return same_bits(a.x, b.x) && same_bits(a.y, b.y) && same_bits(a.yaw, b.yaw) &&
           same_bits(a.vx, b.vx) && same_bits(a.vy, b.vy) && same_bits(a.yaw_rate, b.yaw_rate);
  };
  if (same(now, s)) return;
  // With the centre of mass at the body's origin, SetTransform sets Box2D's
  // sweep to exactly these floats, as a step would have left them.
  chassis_->SetTransform(b2Vec2(s.x, s.y), s.yaw);
  chassis_->SetLinearVelocity(b2Vec2(s.vx, s.vy));
  chassis_->SetAngularVelocity(s.yaw_rate);
}

float RacingWorld::ray_cast(b2Vec2 from, b2Vec2 to) const {
  // Most rays meet an edge within a few metres (the side ones at the half
  // width), and a short ray visits a small part of the broad-phase tree: the
  // first 15% of the ray first, the rest only if that met nothing.
  constexpr float kNear = 0.15f;
  const b2Vec2 middle = from + kNear * (to - from);
  NearestEdge near;
  near.track = track_;
  world_.RayCast(&near, from, middle);
  if (near.fraction < 1.0f) return kNear * near.fraction;
  NearestEdge far;
  far.track = track_;
  world_.RayCast(&far, middle, to);
  return far.fraction < 1.0f ? kNear + (1 - kNear) * far.fraction : 1.0f;
}

}  // namespace lockstep::envs::box2d
