#include "envs/box2d/racing.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>
#include <string>

#include "engine/error.h"
#include "engine/memory.h"
#include "envs/box2d/racing_world.h"
#include "envs/libm.h"

namespace lockstep::envs::box2d {

using namespace racing;

namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kKmh = 3.6;  // km/h per m/s

// sin and cos go through envs/libm.h: the same calls in every build (see there).

// The engine's torque curve, N m: rising from idle to its peak, falling to the redline.
constexpr double kIdleTorque = 250, kPeakTorque = 380, kPeakTorqueRpm = 5000, kRedlineTorque = 300;
double engine_torque(double rpm) {
  if (rpm <= kPeakTorqueRpm)
    return kIdleTorque +
           (rpm - kIdleRpm) * (kPeakTorque - kIdleTorque) / (kPeakTorqueRpm - kIdleRpm);
  return kPeakTorque -
         (rpm - kPeakTorqueRpm) * (kPeakTorque - kRedlineTorque) / (kRedlineRpm - kPeakTorqueRpm);
}

double gear_ratio(int32_t gear) {
  return kGearRatios[static_cast<size_t>(gear - 1)] * kFinalDrive;
}

// The engine's rpm from the rear (driven) wheels' spin.
double wheel_rpm(const double* spin, int32_t gear) {
  return 0.5 * (spin[2] + spin[3]) * gear_ratio(gear) * 60 / (2 * kPi);
}

double wrap_angle(double a) {  // to [-pi, pi)
  return a - 2 * kPi * std::floor((a + kPi) / (2 * kPi));
}

// TORCS's wheel order, positions in the chassis frame (x forward, y left).
struct Wheel {
  double x, y;
  bool steered, driven;
  double brake_torque, cornering_stiffness;
};
constexpr std::array<Wheel, 4> kWheels = {{
    {+kAxle, -kWheelTrack, true, false, kBrakeTorqueFront,
     kCorneringStiffnessFront},  // front right
    {+kAxle, +kWheelTrack, true, false, kBrakeTorqueFront, kCorneringStiffnessFront},  // front left
    {-kAxle, -kWheelTrack, false, true, kBrakeTorqueRear, kCorneringStiffnessRear},    // rear right
    {-kAxle, +kWheelTrack, false, true, kBrakeTorqueRear, kCorneringStiffnessRear},    // rear left
}};

b2Vec2 vec(double x, double y) {
  return {static_cast<float>(x), static_cast<float>(y)};
}

}  // namespace

// --- the track ----------------------------------------------------------------

bool racing::make_track(const std::array<double, kTrackParams>& params, TrackGeometry& track) {
  const size_t m = kTrackPoints;
  track.params = params;
  track.centre.resize(m);
  track.tangent.resize(m);
  track.arc.resize(m + 1);
  track.left_edge.resize(m);
  track.right_edge.resize(m);
  const double radius = params[0];
  for (size_t j = 0; j < m; ++j) {
    const double theta = 2 * kPi * static_cast<double>(j) / static_cast<double>(m);
    double r = 1;
    for (size_t k = 0; k < kHarmonics; ++k)
      r += params[1 + 2 * k] * libm::cos(static_cast<double>(k + 2) * theta + params[2 + 2 * k]);
    track.centre[j] = {radius * r * libm::cos(theta), radius * r * libm::sin(theta)};
  }
  const auto at = [&](size_t j) { return track.centre[j % m]; };
  track.arc[0] = 0;
  for (size_t j = 0; j < m; ++j) {
    const auto a = at(j), b = at(j + 1);
    track.arc[j + 1] = track.arc[j] + std::hypot(b[0] - a[0], b[1] - a[1]);
  }
  track.length = track.arc[m];
  bool ok = true;
  for (size_t j = 0; j < m; ++j) {
    const auto prev = at(j + m - 1), here = at(j), next = at(j + 1);
    const double tx = next[0] - prev[0], ty = next[1] - prev[1], norm = std::hypot(tx, ty);
    track.tangent[j] = {tx / norm, ty / norm};
    // The bend's radius through three neighbours (the circumscribed circle's).
    const double ax = here[0] - prev[0], ay = here[1] - prev[1];
    const double bx = next[0] - here[0], by = next[1] - here[1];
    const double cross = std::abs(ax * by - ay * bx);
    const double bend = std::hypot(ax, ay) * std::hypot(bx, by) * norm / (2 * cross);
    if (cross > 0 && bend < kMinBendRadius) ok = false;
    const double nx = -track.tangent[j][1], ny = track.tangent[j][0];  // left
    track.left_edge[j] = vec(here[0] + kHalfWidth * nx, here[1] + kHalfWidth * ny);
    track.right_edge[m - 1 - j] = vec(here[0] - kHalfWidth * nx, here[1] - kHalfWidth * ny);
  }
  // Parts of the track more than a hairpin apart along it keep their distance
  // (every 4th vertex: 2.5 m apart at most, far below the clearance).
  const double hairpin = kPi * kMinBendRadius * 1.3;
  for (size_t j = 0; ok && j < m; j += 4)
    for (size_t k = j + 4; k < m; k += 4) {
      const double along = track.arc[k] - track.arc[j];
      if (std::min(along, track.length - along) <= hairpin) continue;
      const double dx = track.centre[k][0] - track.centre[j][0];
      const double dy = track.centre[k][1] - track.centre[j][1];
      if (dx * dx + dy * dy < kMinSelfClearance * kMinSelfClearance) {
        ok = false;
        break;
      }
    }
  return ok;
}

std::array<double, kTrackParams> racing::draw_track(RngStream& rng, TrackGeometry& track) {
  std::array<double, kTrackParams> params{};
  for (int attempt = 0; attempt < kTrackAttempts; ++attempt) {
    params[0] = rng.uniform(kMinRadius, kMaxRadius);
    for (size_t k = 0; k < kHarmonics; ++k) {
      // Amplitudes shrink with the harmonic: a_k in [0, kAmplitude / k).
      params[1 + 2 * k] = rng.uniform(0.0, kAmplitude / static_cast<double>(k + 2));
      params[2 + 2 * k] = rng.uniform(-kPi, kPi);
    }
    if (make_track(params, track)) return params;
  }
  params = {};
  params[0] = 0.5 * (kMinRadius + kMaxRadius);  // a circle: always a valid track
  make_track(params, track);
  return params;
}

// --- the kernel ---------------------------------------------------------------

Racing::Racing(const VectorEnvOptions& options) {
  if (options.max_episode_steps == 0)
    throw InputError("Racing-v0 needs a time limit (env.max_episode_steps > 0)");
}

Racing::~Racing() = default;

void Racing::resize(size_t n) {
  // A world's Box2D heap: the track's two 400-vertex chains with their
  // broad-phase proxies and tree nodes, about 64 KiB (an estimate).
  constexpr long double kWorldHeap = 64 * 1024;
  const long double geometry =
      kTrackPoints * (2 * 2 * sizeof(double) + sizeof(double) + 2 * sizeof(b2Vec2));
  MemoryBudget()
      .add("the Box2D worlds and tracks",
           {static_cast<long double>(n), sizeof(RacingWorld) + kWorldHeap + geometry})
      .check("Racing with " + std::to_string(n) + " instances");
  track_params.assign(n * kTrackParams, 0.0);
  for (auto* v : {&car_x, &car_y, &car_yaw, &car_vx, &car_vy, &car_yaw_rate, &steer_angle})
    v->assign(n, 0.0f);
  wheel_spin.assign(n * 4, 0.0);
  gear.assign(n, 1);
  for (auto* v : {&track_segment, &laps, &episode_steps}) v->assign(n, 0);
  track_position.assign(n, 0.0);
  distance_raced.assign(n, 0.0);
  worlds.clear();
  tracks.assign(n, TrackGeometry{});
  for (size_t i = 0; i < n; ++i) {
    worlds.push_back(std::make_unique<RacingWorld>(static_cast<float>(kHalfLength),
                                                   static_cast<float>(kHalfWidthCar),
                                                   static_cast<float>(kMass)));
    tracks[i].params.fill(std::numeric_limits<double>::quiet_NaN());  // no track yet
  }
}

void Racing::reset(size_t i, RngStream& rng, float* obs) {
  TrackGeometry& track = tracks[i];
  const std::array<double, kTrackParams> params = draw_track(rng, track);
  std::copy(params.begin(), params.end(), &track_params[i * kTrackParams]);
  worlds[i]->build_track(track.left_edge, track.right_edge);
  // On the start line, on the axis, facing along it, at rest in first gear.
  car_x[i] = static_cast<float>(track.centre[0][0]);
  car_y[i] = static_cast<float>(track.centre[0][1]);
  car_yaw[i] = static_cast<float>(std::atan2(track.tangent[0][1], track.tangent[0][0]));
  car_vx[i] = car_vy[i] = car_yaw_rate[i] = 0.0f;
  std::fill_n(&wheel_spin[i * 4], 4, 0.0);
  gear[i] = 1;
  steer_angle[i] = 0.0f;
  track_segment[i] = 0;
  track_position[i] = 0.0;
  distance_raced[i] = 0.0;
  laps[i] = 0;
  episode_steps[i] = 0;
  sync_world(i);
  observe(i, obs);
}

void Racing::sync_world(size_t i) {
  TrackGeometry& track = tracks[i];
  const double* params = &track_params[i * kTrackParams];
  if (std::memcmp(track.params.data(), params, sizeof(double) * kTrackParams) != 0) {
    std::array<double, kTrackParams> loaded;
    std::copy_n(params, kTrackParams, loaded.begin());
    if (!std::isfinite(loaded[0]) || loaded[0] <= 0 || !make_track(loaded, track)) {
      track.params.fill(std::numeric_limits<double>::quiet_NaN());  // stays refused
      throw InputError("Racing-v0: instance " + std::to_string(i) +
                       "'s track_params make no valid track");
    }
    worlds[i]->build_track(track.left_edge, track.right_edge);
  }
  if (gear[i] < 1 || gear[i] > static_cast<int32_t>(kGearRatios.size()))
    throw InputError("Racing-v0: instance " + std::to_string(i) + "'s gear " +
                     std::to_string(gear[i]) + " is outside 1..6");
  if (track_segment[i] < 0 || static_cast<size_t>(track_segment[i]) >= kTrackPoints)
    throw InputError("Racing-v0: instance " + std::to_string(i) + "'s track_segment " +
                     std::to_string(track_segment[i]) + " is outside 0..399");
  worlds[i]->place_chassis({car_x[i], car_y[i], car_yaw[i], car_vx[i], car_vy[i], car_yaw_rate[i]});
}

void Racing::step(size_t begin, size_t end, const float* actions, float* obs, double* reward,
                  uint8_t* terminated) {
  for (size_t i = begin; i < end; ++i) {
    sync_world(i);
    const float* a = &actions[i * kActionDim];
    drive(i, std::clamp(a[0], -1.0f, 1.0f), std::clamp(a[1], 0.0f, 1.0f),
          std::clamp(a[2], 0.0f, 1.0f));
    const ChassisState c = worlds[i]->chassis();
    car_x[i] = c.x;
    car_y[i] = c.y;
    car_yaw[i] = c.yaw;
    car_vx[i] = c.vx;
    car_vy[i] = c.vy;
    car_yaw_rate[i] = c.yaw_rate;
    episode_steps[i] += 1;
    const Reading r = observe(i, obs);
    const double progress = r.speed_x_kmh * libm::cos(r.angle) -
                            std::abs(r.speed_x_kmh * libm::sin(r.angle)) -
                            r.speed_x_kmh * std::abs(r.track_pos);
    bool done = false;
    double step_reward = progress;
    if (std::abs(r.track_pos) > 1) {
      done = true;
      step_reward = kOffTrackReward;
    } else if (episode_steps[i] > kWarmupSteps && progress < kMinProgress) {
      done = true;
      step_reward = kNoProgressReward;
    }
    reward[i] = step_reward;
    terminated[i] = done;
  }
}

// kSubsteps Box2D steps with the action held: each wheel's spin changes by its
// drive and brake torques and by the road's reaction; the road's force on a
// wheel is what stops its slip within a substep (the stiff-tyre limit), across
// it the cornering stiffness's (at most what stops the sideways motion), both
// inside the friction circle.
void Racing::drive(size_t i, double steer, double accel, double brake) {
  RacingWorld& world = *worlds[i];
  b2Body& body = world.body();
  double* spin = &wheel_spin[i * 4];
  const double steering = steer * kSteerLock;
  steer_angle[i] = static_cast<float>(steering);
  const double h = kPhysicsDt;
  const double quarter_mass = kMass / 4, load = kMass * kGravity / 4;
  // The mass a wheel's slip sees: its quarter of the car and its own inertia.
  const double slip_mass = 1.0 / (1.0 / quarter_mass + kWheelRadius * kWheelRadius / kWheelInertia);
  for (int sub = 0; sub < kSubsteps; ++sub) {
    const double rpm = wheel_rpm(spin, gear[i]);
    const double engine_rpm = std::max(rpm, kIdleRpm);
    double torque = accel * engine_torque(engine_rpm);
    if (rpm > kIdleRpm) torque -= (1 - accel) * kEngineBrakeTorque;
    if (engine_rpm >= kRedlineRpm) torque = std::min(torque, 0.0);  // the limiter
    const double drive_torque = torque * gear_ratio(gear[i]) / 2;   // each rear wheel

    const double yaw = body.GetAngle();
    for (size_t w = 0; w < 4; ++w) {
      const Wheel& wheel = kWheels[w];
      const b2Vec2 point = body.GetWorldPoint(vec(wheel.x, wheel.y));
      const b2Vec2 v = body.GetLinearVelocityFromWorldPoint(point);
      const double heading = yaw + (wheel.steered ? steering : 0.0);
      const double fx = libm::cos(heading), fy = libm::sin(heading);  // forward; left is (-fy, fx)
      const double v_long = v.x * fx + v.y * fy, v_lat = -v.x * fy + v.y * fx;

      const double grip = kFriction * load;
      if (wheel.driven) spin[w] += h * drive_torque / kWheelInertia;
      const double brake_torque = brake * wheel.brake_torque;
      const double braking = h * brake_torque / kWheelInertia;
      // A brake that stops the wheel within the substep locks it if it also
      // holds it against the road's force, the one that stops this corner of
      // the car (within grip); otherwise it slows the spin and the road
      // stops the slip.
      bool locked = false;
      double f_long = 0;
      if (std::abs(spin[w]) <= braking) {
        f_long = std::clamp(-quarter_mass * v_long / h, -grip, grip);
        locked = std::abs(f_long) * kWheelRadius <= brake_torque;
      }
      if (!locked) {
        spin[w] = std::abs(spin[w]) <= braking ? 0.0 : spin[w] - std::copysign(braking, spin[w]);
        f_long = slip_mass * (spin[w] * kWheelRadius - v_long) / h;
      }
      const double slip_angle = std::atan2(v_lat, std::max(std::abs(v_long), 1.0));
      double f_lat = -std::copysign(std::min(wheel.cornering_stiffness * std::abs(slip_angle),
                                             quarter_mass * std::abs(v_lat) / h),
                                    v_lat);
      const double force = std::hypot(f_long, f_lat);
      if (force > grip) {  // sliding
        f_long *= grip / force;
        f_lat *= grip / force;
      }
      spin[w] = locked ? 0.0 : spin[w] - h * f_long * kWheelRadius / kWheelInertia;
      body.ApplyForce(vec(f_long * fx - f_lat * fy, f_long * fy + f_lat * fx), point, true);
    }
    const b2Vec2 v = body.GetLinearVelocity();
    const double speed = std::hypot(v.x, v.y);
    body.ApplyForceToCenter(vec(-kDragCoefficient * speed * v.x, -kDragCoefficient * speed * v.y),
                            true);
    world.step(static_cast<float>(h));
  }
  // The automatic gearbox, once a step.
  const double rpm = wheel_rpm(spin, gear[i]);
  if (rpm > kUpshiftRpm && gear[i] < static_cast<int32_t>(kGearRatios.size()))
    gear[i] += 1;
  else if (rpm < kDownshiftRpm && gear[i] > 1)
    gear[i] -= 1;
}

Racing::Reading Racing::observe(size_t i, float* obs) {
  const TrackGeometry& track = tracks[i];
  const size_t m = kTrackPoints;
  const double px = car_x[i], py = car_y[i], yaw = car_yaw[i];

  // The nearest centre-line segment, searched near the last one (a step
  // moves the car a few segments at most).
  constexpr int kSearch = 12;
  size_t best = 0;
  double best_d2 = std::numeric_limits<double>::infinity(), best_t = 0;
  for (int offset = -kSearch; offset <= kSearch; ++offset) {
    const int points = static_cast<int>(m);
    const size_t k = static_cast<size_t>((track_segment[i] + offset + points) % points);
    const auto a = track.centre[k], b = track.centre[(k + 1) % m];
    const double dx = b[0] - a[0], dy = b[1] - a[1];
    const double t =
        std::clamp(((px - a[0]) * dx + (py - a[1]) * dy) / (dx * dx + dy * dy), 0.0, 1.0);
    const double qx = a[0] + t * dx - px, qy = a[1] + t * dy - py;
    const double d2 = qx * qx + qy * qy;
    if (d2 < best_d2) {
      best_d2 = d2;
      best = k;
      best_t = t;
    }
  }
  const auto a = track.centre[best], b = track.centre[(best + 1) % m];
  const double dx = b[0] - a[0], dy = b[1] - a[1], segment = std::hypot(dx, dy);
  const double lateral = (dx * (py - a[1]) - dy * (px - a[0])) / segment;  // left positive
  const auto& t0 = track.tangent[best];
  const auto& t1 = track.tangent[(best + 1) % m];
  const double axis =
      std::atan2((1 - best_t) * t0[1] + best_t * t1[1], (1 - best_t) * t0[0] + best_t * t1[0]);
  Reading r;
  r.angle = wrap_angle(yaw - axis);
  r.track_pos = lateral / kHalfWidth;

  // Where along the lap: the distance raced counts forward minus backward.
  double along = track.arc[best] + best_t * segment;
  if (along >= track.length) along -= track.length;
  double moved = along - track_position[i];
  if (moved > track.length / 2) moved -= track.length;
  if (moved < -track.length / 2) moved += track.length;
  track_segment[i] = static_cast<int32_t>(best);
  track_position[i] = along;
  distance_raced[i] += moved;
  laps[i] = static_cast<int32_t>(std::max(0.0, std::floor(distance_raced[i] / track.length)));

  const double cos_yaw = libm::cos(yaw), sin_yaw = libm::sin(yaw);
  const double vx = car_vx[i], vy = car_vy[i];
  r.speed_x_kmh = (vx * cos_yaw + vy * sin_yaw) * kKmh;
  const double speed_y_kmh = (-vx * sin_yaw + vy * cos_yaw) * kKmh;

  float* o = &obs[i * kObsDim];
  o[0] = static_cast<float>(r.angle / kPi);
  const bool on_track = std::abs(r.track_pos) <= 1;
  const b2Vec2 from(car_x[i], car_y[i]);
  for (int k = 0; k < kRangeFinders; ++k) {
    if (!on_track) {
      o[1 + k] = -1.0f;
      continue;
    }
    const double ray = yaw + (-90.0 + 10.0 * k) * kPi / 180;
    const b2Vec2 to =
        vec(px + kRangeFinderReach * libm::cos(ray), py + kRangeFinderReach * libm::sin(ray));
    o[1 + k] = worlds[i]->ray_cast(from, to);  // distance / reach
  }
  o[20] = static_cast<float>(r.track_pos);
  o[21] = static_cast<float>(r.speed_x_kmh / kSpeedScale);
  o[22] = static_cast<float>(speed_y_kmh / kSpeedScale);
  o[23] = 0.0f;  // speedZ
  const double* spin = &wheel_spin[i * 4];
  for (size_t w = 0; w < 4; ++w) o[24 + w] = static_cast<float>(spin[w] / kWheelSpinScale);
  o[28] = static_cast<float>(std::max(wheel_rpm(spin, gear[i]), kIdleRpm) / kRpmScale);
  return r;
}

// --- drawing and the heuristic -------------------------------------------------

void Racing::draw_scene(size_t i, Scene& scene) const {
  const TrackGeometry& track = tracks[i];
  scene.polygons.clear();
  if (track.centre.empty()) return;
  // A square around the track (with a margin), so that a GIF, whose size is
  // its first frame's, shows later episodes' tracks zoomed but not stretched.
  float min_x = track.left_edge[0].x, max_x = min_x, min_y = track.left_edge[0].y, max_y = min_y;
  for (const auto* edge : {&track.left_edge, &track.right_edge})
    for (const b2Vec2& p : *edge) {
      min_x = std::min(min_x, p.x);
      max_x = std::max(max_x, p.x);
      min_y = std::min(min_y, p.y);
      max_y = std::max(max_y, p.y);
    }
  const float half = 0.5f * std::max(max_x - min_x, max_y - min_y) + 10;
  const float ox = 0.5f * (min_x + max_x) - half, oy = 0.5f * (min_y + max_y) - half;
  scene.width = scene.height = 2 * half;
  scene.units_per_scale = 10;  // --scale: pixels per 10 m
  const auto place = [&](b2Vec2 p) { return std::array<float, 2>{p.x - ox, p.y - oy}; };
  scene.polygons.push_back(
      {Scene::kGrass, {{0, 0}, {scene.width, 0}, {scene.width, scene.height}, {0, scene.height}}});
  const size_t m = kTrackPoints;
  for (size_t j = 0; j < m; ++j) {  // the road, a quad a segment
    const size_t k = (j + 1) % m;
    scene.polygons.push_back(
        {Scene::kRoad,
         {place(track.left_edge[j]), place(track.left_edge[k]), place(track.right_edge[m - 1 - k]),
          place(track.right_edge[m - 1 - j])}});
  }
  {  // the start line, a metre deep
    const auto& c = track.centre[0];
    const auto& t = track.tangent[0];
    const double nx = -t[1], ny = t[0];
    const auto corner = [&](double along, double across) {
      return place(vec(c[0] + along * t[0] + across * nx, c[1] + along * t[1] + across * ny));
    };
    scene.polygons.push_back({Scene::kLine,
                              {corner(-0.5, -kHalfWidth), corner(0.5, -kHalfWidth),
                               corner(0.5, kHalfWidth), corner(-0.5, kHalfWidth)}});
  }
  const RacingWorld& world = *worlds[i];
  const b2Body& body = world.body();
  const auto box = [&](double cx, double cy, double angle, double half_l, double half_w,
                       Scene::Colour colour) {
    const double c = std::cos(angle), s = std::sin(angle);
    Scene::Polygon p{colour, {}};
    for (const auto& [u, v] : {std::pair{half_l, half_w}, std::pair{-half_l, half_w},
                               std::pair{-half_l, -half_w}, std::pair{half_l, -half_w}}) {
      const b2Vec2 local = vec(cx + u * c - v * s, cy + u * s + v * c);
      p.points.push_back(place(body.GetWorldPoint(local)));
    }
    scene.polygons.push_back(std::move(p));
  };
  for (const Wheel& wheel : kWheels)
    box(wheel.x, wheel.y, wheel.steered ? steer_angle[i] : 0.0, kWheelRadius, 0.15, Scene::kWheel);
  box(0, 0, 0, kHalfLength, kHalfWidthCar * 0.8, Scene::kCar);
}

void racing::heuristic(const float* observation, float* action) {
  const double angle = observation[0] * kPi, track_pos = observation[20];
  const double speed = observation[21] * kSpeedScale, slide = observation[22] * kSpeedScale;
  const double ahead = std::max(0.0f, observation[1 + 9]) * kRangeFinderReach;  // metres
  // Turn the wheels against the heading error and the offset from the axis,
  // and with a slide (the velocity's angle off the heading): counter-steer.
  const double drift = std::atan2(slide, std::max(speed, 10.0));
  action[0] = static_cast<float>(
      std::clamp((-angle - 0.3 * track_pos + 0.8 * drift) / kSteerLock, -1.0, 1.0));
  // A speed from which the car stops in the road it sees ahead (at 0.6 g).
  const double target = kKmh * std::sqrt(2 * 0.6 * kGravity * std::max(ahead - 8.0, 0.0)) + 20;
  // Traction control: no throttle while the rear wheels spin faster than the front ones.
  const double front = observation[24] + observation[25], rear = observation[26] + observation[27];
  const bool spinning = rear > 1.1 * front + 0.02;
  action[1] = speed < target && !spinning ? 1.0f : 0.0f;
  action[2] = speed > target + 10 ? static_cast<float>(std::min(1.0, (speed - target) / 40)) : 0.0f;
}

}  // namespace lockstep::envs::box2d
