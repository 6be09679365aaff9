#pragma once
// MountainCar-v0 (gymnasium/envs/classic_control/mountain_car.py). All float64.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "engine/error.h"
#include "engine/rng.h"
#include "engine/soa_array.h"
#include "engine/vector_env.h"

namespace lockstep::envs {

struct MountainCar {
  static constexpr double min_position = -1.2;
  static constexpr double max_position = 0.6;
  static constexpr double max_speed = 0.07;
  static constexpr double goal_position = 0.5;
  static constexpr double goal_velocity = 0.0;
  static constexpr double force = 0.001;
  static constexpr double gravity = 0.0025;

  using Action = int32_t;
  static constexpr size_t kObsDim = 2;
  static constexpr size_t kActionDim = 1;
  static constexpr const char* kActionColumn = "action";  // its name in golden CSVs
  static constexpr int32_t kNumActions = 3;
  static constexpr const char* kObsNames[kObsDim] = {"position", "velocity"};

  SoaArray<double> position, velocity;

  explicit MountainCar(const VectorEnvOptions& options) {
    if (options.physics == Physics::Fast)
      throw InputError(
          "MountainCar-v0 has no fast physics (it has no sin/cos to vectorise); use exact");
  }

  void resize(size_t n) {
    position.assign(n, 0.0);
    velocity.assign(n, 0.0);
  }

  template <class V>
  void visit_state(V&& visit) {
    visit("position", position);
    visit("velocity", velocity);
  }

  // reset(): [uniform(-0.6, -0.4), 0].
  void reset(size_t i, RngStream& rng, float* obs) {
    position[i] = rng.uniform(-0.6, -0.4);
    velocity[i] = 0.0;
    obs[2 * i] = static_cast<float>(position[i]);
    obs[2 * i + 1] = static_cast<float>(velocity[i]);
  }

  void step(size_t begin, size_t end, const Action* action, float* obs, double* reward,
            uint8_t* terminated) {
    for (size_t i = begin; i < end; ++i) {
      double v = velocity[i] + ((action[i] - 1) * force + std::cos(3 * position[i]) * (-gravity));
      v = std::min(std::max(v, -max_speed), max_speed);  // np.clip
      double p = position[i] + v;
      p = std::min(std::max(p, min_position), max_position);
      if (p == min_position && v < 0) v = 0;
      position[i] = p;
      velocity[i] = v;
      terminated[i] = p >= goal_position && v >= goal_velocity;
      reward[i] = -1.0;
      obs[2 * i] = static_cast<float>(p);
      obs[2 * i + 1] = static_cast<float>(v);
    }
  }
};

}  // namespace lockstep::envs
