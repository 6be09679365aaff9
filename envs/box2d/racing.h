#pragma once
// Racing-v0: the book's chapter-8 driving task. The book drives TORCS through
// gym_torcs; TORCS does not exist on our machines, so this is a top-down
// Box2D car on a closed track with TORCS's observation, action and reward
// (BOOK.md, chapter 8):
//
//   observation (29 float32): angle / pi, track[19] / 200, trackPos,
//     speedX / 300, speedY / 300, speedZ / 300, wheelSpinVel[4] / 100, rpm / 10000
//   action (3): steer in [-1, 1] (+1: full left), accel in [0, 1], brake in [0, 1]
//   reward: speedX cos(angle) - |speedX sin(angle)| - speedX |trackPos|, speedX in km/h
//
// angle is the car's heading minus the track axis's direction (radians,
// positive: pointing left of it); track[k] the distance in metres from the
// car's centre to the nearest edge along the ray at (-90 + 10 k) degrees from
// its heading (positive: to the left), at most 200, and -1 for all 19 when
// the car is off the track, as TORCS reports; trackPos the signed distance
// from the track axis over the half width (+1: the left edge); speedX and
// speedY the chassis's velocity along and across its heading in km/h
// (speedZ is 0: the track is flat); wheelSpinVel the wheels' spin in rad/s
// in TORCS's order (front right, front left, rear right, rear left); rpm the
// engine's. The observation's scales are gym_torcs's; its raw units are
// TORCS's.
//
// The episode ends (terminated) with reward -100 when |trackPos| > 1, and
// when, after a warm-up, a step's reward falls below 5 (no progress:
// standing, crawling or facing backwards). `laps` counts the completed laps.
//
// The car is a rigid chassis (a Box2D body) with four wheels as force
// elements at its corners, as TORCS's own simulation models a car: each
// wheel has its spin, a friction circle, rear-wheel drive through a
// six-gear automatic box, brakes on all four, steering on the front two.
// Each step holds the action for kSubsteps Box2D steps of 1/50 s.
//
// Each episode draws a new track from the instance's reset stream: a closed
// curve r(theta) = R (1 + sum_k a_k cos(k theta + phi_k)), k = 2..5, kept only
// if every bend's radius is at least kMinBendRadius and the track never comes
// near itself; its nine parameters are part of the state, the geometry is
// recomputed from them.
#include <box2d/box2d.h>

#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include "engine/rng.h"
#include "engine/soa_array.h"
#include "engine/vector_env.h"

namespace lockstep::envs::box2d {

class RacingWorld;

namespace racing {
// The track.
inline constexpr size_t kTrackPoints = 400;                  // centre-line vertices
inline constexpr size_t kHarmonics = 4;                      // k = 2..5
inline constexpr size_t kTrackParams = 1 + 2 * kHarmonics;   // R, then (a_k, phi_k)
inline constexpr double kMinRadius = 120, kMaxRadius = 180;  // R, metres: laps of 0.75-1.2 km
inline constexpr double kAmplitude = 0.6;                    // a_k in [0, kAmplitude / k)
inline constexpr double kHalfWidth = 6;          // metres (TORCS's road tracks: 10-15 m wide)
inline constexpr double kMinBendRadius = 15;     // metres, at the centre line
inline constexpr double kMinSelfClearance = 30;  // metres between parts of the track a lap apart
inline constexpr int kTrackAttempts = 100;       // draws before settling for a circle
// The car (about a TORCS "car1-trb1": 1200 kg, 4.6 x 1.9 m).
inline constexpr double kMass = 1200;                             // kg
inline constexpr double kHalfLength = 2.3, kHalfWidthCar = 0.95;  // the chassis box, metres
inline constexpr double kAxle = 1.3;          // front and rear axles from the centre
inline constexpr double kWheelTrack = 0.8;    // wheels from the centre line
inline constexpr double kWheelRadius = 0.33;  // metres
inline constexpr double kWheelInertia = 1.5;  // kg m^2, wheel and its drive line
inline constexpr double kFriction = 1.2;      // tyre on asphalt
// N per radian of slip, a tyre: stiffer at the rear, so the car understeers
// as road cars are set up to (the same at both ends spins it out under power).
inline constexpr double kCorneringStiffnessFront = 5e4, kCorneringStiffnessRear = 7e4;
inline constexpr double kSteerLock = 0.366;  // radians at |steer| = 1 (TORCS's)
inline constexpr double kBrakeTorqueFront = 3000, kBrakeTorqueRear = 2000;  // N m, a wheel
inline constexpr double kDragCoefficient = 0.4;  // N / (m/s)^2: 0.5 rho Cd A
inline constexpr double kGravity = 9.81;
// The engine and its gearbox.
inline constexpr std::array<double, 6> kGearRatios = {3.2, 2.3, 1.7, 1.35, 1.1, 0.9};
inline constexpr double kFinalDrive = 3.6;
inline constexpr double kIdleRpm = 1000, kRedlineRpm = 8000;
inline constexpr double kUpshiftRpm = 7000, kDownshiftRpm = 3000;
inline constexpr double kEngineBrakeTorque = 40;  // N m at the engine, throttle closed
// Time.
inline constexpr double kPhysicsDt = 1.0 / 50;
inline constexpr int kSubsteps = 5;  // an env step is 0.1 s
// The rules.
inline constexpr int kWarmupSteps = 50;    // 5 s before "no progress" can end an episode
inline constexpr double kMinProgress = 5;  // km/h of reward
inline constexpr double kOffTrackReward = -100, kNoProgressReward = -100;
// Sensors and the observation's scales (gym_torcs's).
inline constexpr int kRangeFinders = 19;
inline constexpr double kRangeFinderReach = 200;  // metres
inline constexpr double kSpeedScale = 300;        // km/h
inline constexpr double kWheelSpinScale = 100, kRpmScale = 10000;

// A track's geometry, recomputed from its parameters (not state).
struct TrackGeometry {
  std::array<double, kTrackParams> params{};
  std::vector<std::array<double, 2>> centre;   // [kTrackPoints]
  std::vector<std::array<double, 2>> tangent;  // unit, at each vertex
  std::vector<double> arc;                     // distance along the centre line to vertex k
  // The centre line +- kHalfWidth for Box2D's one-sided chains, each in the
  // order that puts the road on its right: the left edge in driving order,
  // the right edge reversed.
  std::vector<b2Vec2> left_edge, right_edge;
  double length = 0;  // a lap, metres
};
// Fills `track` from params (no allocation once its vectors have their size);
// false if the track breaks the bend radius or self-clearance rule.
bool make_track(const std::array<double, kTrackParams>& params, TrackGeometry& track);
// A new track from a reset stream: its parameters, with `track` made from them.
std::array<double, kTrackParams> draw_track(RngStream& rng, TrackGeometry& track);

// A driver for `--policy heuristic`, the render's GIF and the tests: steer
// towards the axis, hold a speed the road ahead allows.
void heuristic(const float* observation, float* action);
}  // namespace racing

struct Racing {
  using Action = float;
  static constexpr size_t kObsDim = 29;
  static constexpr size_t kActionDim = 3;
  static constexpr int kTimeLimit = 3000;  // 300 s: about ten laps

  // The state a checkpoint keeps.
  SoaArray<double> track_params;                                        // [N][kTrackParams]
  SoaArray<float> car_x, car_y, car_yaw, car_vx, car_vy, car_yaw_rate;  // Box2D's chassis
  SoaArray<double> wheel_spin;      // [N][4] rad/s, TORCS's wheel order
  SoaArray<int32_t> gear;           // 1..6
  SoaArray<float> steer_angle;      // the front wheels', radians (for drawing)
  SoaArray<int32_t> track_segment;  // the centre-line segment the car is nearest
  SoaArray<double> track_position;  // metres along the centre line, in [0, lap)
  SoaArray<double> distance_raced;  // metres, forward minus backward
  SoaArray<int32_t> laps;           // completed laps
  SoaArray<int32_t> episode_steps;

  // Not state: each instance's world and track geometry.
  std::vector<std::unique_ptr<RacingWorld>> worlds;
  std::vector<racing::TrackGeometry> tracks;

  explicit Racing(const VectorEnvOptions& options);
  ~Racing();

  void resize(size_t n);

  template <class V>
  void visit_state(V&& visit) {
    visit("track_params", track_params);
    visit("car_x", car_x);
    visit("car_y", car_y);
    visit("car_yaw", car_yaw);
    visit("car_vx", car_vx);
    visit("car_vy", car_vy);
    visit("car_yaw_rate", car_yaw_rate);
    visit("wheel_spin", wheel_spin);
    visit("gear", gear);
    visit("steer_angle", steer_angle);
    visit("track_segment", track_segment);
    visit("track_position", track_position);
    visit("distance_raced", distance_raced);
    visit("laps", laps);
    visit("episode_steps", episode_steps);
  }

  void reset(size_t i, RngStream& rng, float* obs);
  void step(size_t begin, size_t end, const float* actions, float* obs, double* reward,
            uint8_t* terminated);
  void draw_scene(size_t i, Scene& scene) const;

 private:
  // Makes instance i's world and geometry agree with its state (after a
  // reset they do; after a checkpoint is loaded they are rebuilt).
  void sync_world(size_t i);
  void drive(size_t i, double steer, double accel, double brake);
  // Observes instance i: fills its row of obs; returns the step's reward
  // terms (before the rules replace it).
  struct Reading {
    double angle, track_pos, speed_x_kmh;
  };
  Reading observe(size_t i, float* obs);
};

}  // namespace lockstep::envs::box2d
