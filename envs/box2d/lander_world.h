#pragma once
// One LunarLander instance's Box2D objects (gymnasium/envs/box2d/lunar_lander.py,
// Gymnasium 1.4.0): the world, the moon's terrain, the lander and its two legs,
// and the contact listener that sets game_over and the legs' ground contact.
// This is the part of the environment that is not plain data: it lives
// behind the kernel (lunar_lander.h), one per instance, never shared.
//
// As in Gymnasium's v3, every episode builds a new b2World, so a world's bits
// depend only on its episode's draws and actions; that is what lets the
// kernel rebuild a world exactly after a checkpoint is loaded.
//
// Gymnasium's particles are left out: they exist only when rendering and
// never touch the lander (their mask collides with the ground alone).
#include <box2d/box2d.h>

#include <array>
#include <cstdint>
#include <optional>

#include "engine/vector_env.h"

namespace lockstep::envs::box2d {

// Gymnasium's constants, with its names.
inline constexpr double FPS = 50;
inline constexpr double SCALE = 30;  // pixels per metre
inline constexpr double MAIN_ENGINE_POWER = 13;
inline constexpr double SIDE_ENGINE_POWER = 0.6;
inline constexpr double INITIAL_RANDOM = 1000;  // the reset force's bound
inline constexpr double LEG_AWAY = 20, LEG_DOWN = 18, LEG_W = 2, LEG_H = 8;
inline constexpr double LEG_SPRING_TORQUE = 40;
inline constexpr double SIDE_ENGINE_HEIGHT = 14, SIDE_ENGINE_AWAY = 12;
inline constexpr double VIEWPORT_W = 600, VIEWPORT_H = 400;
inline constexpr double W = VIEWPORT_W / SCALE, H = VIEWPORT_H / SCALE;
inline constexpr int CHUNKS = 11;
inline constexpr double helipad_y = H / 4;
// world.Step(1 / FPS, 6 * 30, 2 * 30): Gymnasium's iterations, not Box2D's 8 / 3.
inline constexpr int kVelocityIterations = 180, kPositionIterations = 60;

// The engines of one step (Gymnasium's m_power, s_power and direction).
struct EngineCommand {
  double m_power = 0;    // 0: off; 0.5..1
  double s_power = 0;    // 0: off; 0.5..1
  double direction = 0;  // side engine: -1 or +1
};

// What step() reads back after world.Step, in double as Gymnasium computes it.
struct LanderReadout {
  std::array<double, 8> state;  // the observation before its float32 cast
  bool awake;
  bool game_over;
};

class LanderWorld {
 public:
  LanderWorld() = default;
  LanderWorld(const LanderWorld&) = delete;
  LanderWorld& operator=(const LanderWorld&) = delete;

  // A new world: terrain from the 12 uniform heights in [0, H/2) (Gymnasium's
  // `height` before the helipad overwrites five), the lander with the reset
  // force (fx, fy) applied to its centre, the legs and their joints.
  void build(const std::array<double, CHUNKS + 1>& heights, double fx, double fy, double gravity);
  bool built() const { return world_.has_value(); }

  // Gymnasium's wind and turbulence (applied only while no leg touches).
  bool legs_touch() const { return leg_contact_[0] || leg_contact_[1]; }
  void apply_wind(double wind_mag, double torque_mag);
  // The engines' impulses with the step's dispersion (already divided by SCALE),
  // then world.Step; returns what the observation and reward are made of.
  LanderReadout step(const EngineCommand& engines, double dispersion0, double dispersion1);

  // Box2D's float32 state of the lander (a checkpoint keeps these to prove a
  // rebuilt world equals the one it replaces).
  std::array<float, 6> lander_pose() const;
  // The picture Gymnasium's render draws: the sky above the terrain, the
  // lander and its legs, the helipad's flags (not the particles).
  void draw(Scene& scene) const;
  bool game_over() const { return game_over_; }  // the lander's body touched the ground

 private:
  struct ContactDetector final : b2ContactListener {
    LanderWorld* owner = nullptr;
    void BeginContact(b2Contact* contact) override;
    void EndContact(b2Contact* contact) override;
  };

  ContactDetector detector_;  // declared before the world: outlives it
  std::optional<b2World> world_;
  b2Body* lander_ = nullptr;
  std::array<b2Body*, 2> legs_{};
  std::array<bool, 2> leg_contact_{};
  bool game_over_ = false;
  std::array<double, CHUNKS> smooth_y_{};
};

// Box2D initialises its contact-function table on the first contact a
// process creates, without a lock; this creates one on the calling thread
// before any shard steps a world in parallel.
void initialise_box2d_once();

}  // namespace lockstep::envs::box2d
