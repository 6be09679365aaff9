#pragma once
// Pendulum-v1 (gymnasium/envs/classic_control/pendulum.py). Never terminates.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <vector>

#include "engine/rng.h"
#include "engine/soa_array.h"
#include "engine/vector_env.h"
#include "envs/libm.h"
#include "envs/vector_math.h"

namespace lockstep::envs {

struct Pendulum {
  static constexpr double max_speed = 8;
  static constexpr float max_torque = 2.0f;
  static constexpr double dt = 0.05;
  static constexpr double g = 10.0;
  static constexpr double m = 1.0;
  static constexpr double l = 1.0;
  static constexpr double pi = std::numbers::pi;
  static constexpr double DEFAULT_X = pi;   // reset: theta in [-pi, pi]
  static constexpr double DEFAULT_Y = 1.0;  //        theta_dot in [-1, 1]

  using Action = float;
  static constexpr size_t kObsDim = 3;
  static constexpr size_t kActionDim = 1;
  static constexpr const char* kActionColumn = "torque";  // its name in golden CSVs
  static constexpr const char* kObsNames[kObsDim] = {"cos_theta", "sin_theta", "theta_dot"};

  Physics physics;
  NumpySemantics numpy;
  SoaArray<double> theta, theta_dot;  // theta is never wrapped, as in Gymnasium

  explicit Pendulum(const VectorEnvOptions& options)
      : physics(options.physics), numpy(options.numpy) {}

  void resize(size_t n) {
    theta.assign(n, 0.0);
    theta_dot.assign(n, 0.0);
  }

  template <class V>
  void visit_state(V&& visit) {
    visit("theta", theta);
    visit("theta_dot", theta_dot);
  }

  void reset(size_t i, RngStream& rng, float* obs) {
    theta[i] = rng.uniform(-DEFAULT_X, DEFAULT_X);
    theta_dot[i] = rng.uniform(-DEFAULT_Y, DEFAULT_Y);
    obs[3 * i + 0] = static_cast<float>(std::cos(theta[i]));
    obs[3 * i + 1] = static_cast<float>(std::sin(theta[i]));
    obs[3 * i + 2] = static_cast<float>(theta_dot[i]);
  }

  // angle_normalize(x) = ((x + pi) % (2*pi)) - pi, with NumPy's floor-mod.
  static double angle_normalize(double x) {
    const double divisor = 2 * pi;
    double mod = std::fmod(x + pi, divisor);
    if (mod != 0) {
      if (mod < 0) mod += divisor;  // divisor > 0: fix the sign as floor-mod does
    } else {
      mod = 0.0;  // copysign(0, divisor)
    }
    return mod - pi;
  }

  void step(size_t begin, size_t end, const Action* action, float* obs, double* reward,
            uint8_t* terminated) {
    if (physics == Physics::Fast) {
      step_fast(begin, end, action, obs, reward, terminated);
      return;
    }
    const bool numpy2 = numpy == NumpySemantics::V2;
    for (size_t i = begin; i < end; ++i) {
      const double th = theta[i], thdot = theta_dot[i];
      const float u = std::min(std::max(action[i], -max_torque), max_torque);  // np.clip, float32
      // NumPy 2 keeps `u**2`, `0.001*u**2` and `3.0*u` in float32; NumPy 1 promotes to float64.
      const double torque_cost = numpy2 ? static_cast<double>(0.001f * libm::powf(u, 2.0f))
                                        : 0.001 * libm::pow(static_cast<double>(u), 2.0);
      const double torque_term =
          numpy2 ? static_cast<double>(3.0f * u) : 3.0 * static_cast<double>(u);
      const double costs =
          libm::pow(angle_normalize(th), 2.0) + 0.1 * libm::pow(thdot, 2.0) + torque_cost;
      double newthdot = thdot + (3 * g / (2 * l) * std::sin(th) + torque_term) * dt;
      newthdot = std::min(std::max(newthdot, -max_speed), max_speed);
      const double newth = th + newthdot * dt;
      theta[i] = newth;
      theta_dot[i] = newthdot;
      reward[i] = -costs;  // from the state before the step
      terminated[i] = 0;
      obs[3 * i + 0] = static_cast<float>(std::cos(newth));
      obs[3 * i + 1] = static_cast<float>(std::sin(newth));
      obs[3 * i + 2] = static_cast<float>(newthdot);
    }
  }

  // Fast: Highway sin/cos, x*x for `**2`, an fma floor-mod; the float32
  // torque terms keep NumPy's rounding (they cost nothing). theta stays within
  // Highway's valid range because the time limit bounds it:
  // |theta| <= pi + 200 * 8 * 0.05 = 83.2 < 39000.
  void step_fast(size_t begin, size_t end, const Action* action, float* obs, double* reward,
                 uint8_t* terminated) {
    constexpr size_t kChunk = 64;
    double sines[kChunk], cosines[kChunk];
    constexpr double two_pi = 2 * pi;
    const bool numpy2 = numpy == NumpySemantics::V2;
    for (size_t c = begin; c < end; c += kChunk) {
      const size_t n = std::min(kChunk, end - c);
      vmath::sin(&theta[c], sines, n);
      for (size_t k = 0; k < n; ++k) {
        const size_t i = c + k;
        const double th = theta[i], thdot = theta_dot[i];
        const float u = std::min(std::max(action[i], -max_torque), max_torque);
        const double ud = u;
        const double torque_cost =
            numpy2 ? static_cast<double>(0.001f * (u * u)) : 0.001 * (ud * ud);
        const double torque_term = numpy2 ? static_cast<double>(3.0f * u) : 3.0 * ud;
        // floor-mod by 2*pi: x - k * 2pi with one rounding is the exact remainder.
        const double shifted = th + pi;
        double mod = std::fma(-std::floor(shifted / two_pi), two_pi, shifted);
        mod = mod < 0 ? mod + two_pi : mod;
        const double normalized = mod - pi;
        reward[i] = -(normalized * normalized + 0.1 * (thdot * thdot) + torque_cost);
        double newthdot = thdot + (3 * g / (2 * l) * sines[k] + torque_term) * dt;
        newthdot = std::min(std::max(newthdot, -max_speed), max_speed);
        theta[i] = th + newthdot * dt;
        theta_dot[i] = newthdot;
        terminated[i] = 0;
      }
      vmath::sincos(&theta[c], sines, cosines, n);
      for (size_t k = 0; k < n; ++k) {
        const size_t i = c + k;
        obs[3 * i + 0] = static_cast<float>(cosines[k]);
        obs[3 * i + 1] = static_cast<float>(sines[k]);
        obs[3 * i + 2] = static_cast<float>(theta_dot[i]);
      }
    }
  }
};

}  // namespace lockstep::envs
