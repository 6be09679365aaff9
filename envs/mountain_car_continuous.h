#pragma once
// MountainCarContinuous-v0 (gymnasium/envs/classic_control/continuous_mountain_car.py).
//
// Its state is an np.float32 array after every step (np.float64 right after
// reset), and the step mixes it with Python floats, so the bits depend on
// NumPy's promotion rules; `NumpyRules` applies them operation by operation.
#include <cmath>
#include <cstdint>
#include <vector>

#include "engine/error.h"
#include "engine/rng.h"
#include "engine/soa_array.h"
#include "engine/vector_env.h"
#include "envs/libm.h"
#include "envs/numpy_scalar.h"

namespace lockstep::envs {

struct MountainCarContinuous {
  static constexpr double min_action = -1.0;
  static constexpr double max_action = 1.0;
  static constexpr double min_position = -1.2;
  static constexpr double max_position = 0.6;
  static constexpr double max_speed = 0.07;
  static constexpr double goal_position = 0.45;  // not 0.5 as in the discrete env
  static constexpr double goal_velocity = 0.0;
  static constexpr double power = 0.0015;

  using Action = float;
  static constexpr size_t kObsDim = 2;
  static constexpr size_t kActionDim = 1;
  static constexpr const char* kActionColumn = "force";  // its name in golden CSVs
  static constexpr const char* kObsNames[kObsDim] = {"position", "velocity"};

  NumpyRules numpy;
  SoaArray<double> position, velocity;  // float32 values except right after reset
  SoaArray<uint8_t> state_is_float32;   // 0 after reset (np.float64 state), 1 after a step

  explicit MountainCarContinuous(const VectorEnvOptions& options) : numpy{options.numpy} {
    if (options.physics == Physics::Fast)
      throw InputError("MountainCarContinuous-v0 has no fast physics; use exact");
  }

  void resize(size_t n) {
    position.assign(n, 0.0);
    velocity.assign(n, 0.0);
    state_is_float32.assign(n, 0);
  }

  template <class V>
  void visit_state(V&& visit) {
    visit("position", position);
    visit("velocity", velocity);
    visit("state_is_float32", state_is_float32);
  }

  void reset(size_t i, RngStream& rng, float* obs) {
    position[i] = rng.uniform(-0.6, -0.4);
    velocity[i] = 0.0;
    state_is_float32[i] = 0;
    obs[2 * i] = static_cast<float>(position[i]);
    obs[2 * i + 1] = static_cast<float>(velocity[i]);
  }

  void step(size_t begin, size_t end, const Action* action, float* obs, double* reward,
            uint8_t* terminated) {
    for (size_t i = begin; i < end; ++i) {
      const PyType state_type = state_is_float32[i] ? PyType::Float32 : PyType::Float64;
      Scalar pos{position[i], state_type};
      Scalar vel{velocity[i], state_type};
      const Scalar a{action[i], PyType::Float32};

      // force = min(max(action[0], min_action), max_action): Python builtins
      // keep the first argument unless the other one wins, type included.
      Scalar force = a;
      if (numpy.greater(py(min_action), force)) force = py(min_action);
      if (numpy.less(py(max_action), force)) force = py(max_action);

      const Scalar cosine = py(std::cos(numpy.mul(py(3), pos).value));  // math.cos -> Python float
      vel = numpy.add(vel, numpy.sub(numpy.mul(force, py(power)), numpy.mul(py(0.0025), cosine)));
      if (numpy.greater(vel, py(max_speed))) vel = py(max_speed);
      if (numpy.less(vel, py(-max_speed))) vel = py(-max_speed);
      pos = numpy.add(pos, vel);
      if (numpy.greater(pos, py(max_position))) pos = py(max_position);
      if (numpy.less(pos, py(min_position))) pos = py(min_position);
      if (numpy.equal(pos, py(min_position)) && numpy.less(vel, py(0))) vel = py(0);

      const bool done = numpy.greater_equal(pos, py(goal_position)) &&
                        numpy.greater_equal(vel, py(goal_velocity));
      // The penalty uses the unclipped action: math.pow(action[0], 2) * 0.1.
      reward[i] = (done ? 100.0 : 0.0) - libm::pow(static_cast<double>(a.value), 2.0) * 0.1;
      terminated[i] = done;

      // self.state = np.array([position, velocity], dtype=np.float32)
      const float new_position = static_cast<float>(pos.value);
      const float new_velocity = static_cast<float>(vel.value);
      position[i] = new_position;
      velocity[i] = new_velocity;
      state_is_float32[i] = 1;
      obs[2 * i] = new_position;
      obs[2 * i + 1] = new_velocity;
    }
  }
};

}  // namespace lockstep::envs
