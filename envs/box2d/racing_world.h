#pragma once
// One Racing-v0 instance's Box2D objects: a world without gravity (the track
// is seen from above), the track's two edges as chain loops on a static body,
// and the car's chassis, a dynamic box. The edges are what the range finders'
// ray casts hit; nothing collides with anything (every fixture's mask is 0),
// so a world holds no contacts and no constraints, and the chassis's position,
// angle and velocities are the whole of Box2D's state: the kernel
// (racing.h) keeps them in its arrays and puts them back after a checkpoint
// is loaded, with the same bits as a world that never stopped.
#include <box2d/box2d.h>

#include <array>
#include <optional>
#include <span>

#include "engine/vector_env.h"

namespace lockstep::envs::box2d {

// The chassis as Box2D holds it (float32), in world metres and radians.
struct ChassisState {
  float x = 0, y = 0, yaw = 0;
  float vx = 0, vy = 0, yaw_rate = 0;
  bool operator==(const ChassisState&) const = default;
};

class RacingWorld {
 public:
  // half_length and half_width: the chassis box; mass in kg.
  RacingWorld(float half_length, float half_width, float mass);
  RacingWorld(const RacingWorld&) = delete;
  RacingWorld& operator=(const RacingWorld&) = delete;

  // Replaces the track: two closed polylines, the left and right edges.
  void build_track(std::span<const b2Vec2> left_edge, std::span<const b2Vec2> right_edge);

  // Puts the chassis where `s` says, unless it is there already (bitwise).
  void place_chassis(const ChassisState& s);
  ChassisState chassis() const;
  b2Body& body() { return *chassis_; }
  const b2Body& body() const { return *chassis_; }

  // One Box2D step of dt seconds with the forces applied to the body since
  // the last (no constraints: the iteration counts do not matter).
  void step(float dt) { world_.Step(dt, 8, 3); }

  // The fraction of the segment from -> to before it first meets a track
  // edge; 1 when it meets none.
  float ray_cast(b2Vec2 from, b2Vec2 to) const;

 private:
  b2World world_;
  b2Body* track_ = nullptr;
  b2Body* chassis_ = nullptr;
};

}  // namespace lockstep::envs::box2d
