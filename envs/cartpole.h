#pragma once
// CartPole-v1 / -v0 (gymnasium/envs/classic_control/cartpole.py), euler integrator.
#include <math.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <vector>

#include "engine/rng.h"
#include "engine/soa_array.h"
#include "engine/vector_env.h"
#include "envs/vector_math.h"

namespace lockstep::envs {

struct CartPole {
  // Gymnasium's constants, with its names.
  static constexpr double gravity = 9.8;
  static constexpr double masscart = 1.0;
  static constexpr double masspole = 0.1;
  static constexpr double total_mass = masspole + masscart;
  static constexpr double length = 0.5;  // half the pole's length
  static constexpr double polemass_length = masspole * length;
  static constexpr double force_mag = 10.0;
  static constexpr double tau = 0.02;
  static constexpr double theta_threshold_radians = 12 * 2 * std::numbers::pi / 360;
  static constexpr double x_threshold = 2.4;
  static constexpr double reset_bound = 0.05;

  using Action = int32_t;
  static constexpr size_t kObsDim = 4;
  static constexpr size_t kActionDim = 1;
  static constexpr const char* kActionColumn = "action";  // its name in golden CSVs
  static constexpr int32_t kNumActions = 2;
  static constexpr const char* kObsNames[kObsDim] = {"x", "x_dot", "theta", "theta_dot"};

  Physics physics;
  SoaArray<double> x, x_dot, theta, theta_dot;

  explicit CartPole(const VectorEnvOptions& options) : physics(options.physics) {}

  void resize(size_t n) {
    for (auto* v : {&x, &x_dot, &theta, &theta_dot}) v->assign(n, 0.0);
  }

  template <class V>
  void visit_state(V&& visit) {
    visit("x", x);
    visit("x_dot", x_dot);
    visit("theta", theta);
    visit("theta_dot", theta_dot);
  }

  // reset(): uniform(-0.05, 0.05, size=4), float64.
  void reset(size_t i, RngStream& rng, float* obs) {
    x[i] = rng.uniform(-reset_bound, reset_bound);
    x_dot[i] = rng.uniform(-reset_bound, reset_bound);
    theta[i] = rng.uniform(-reset_bound, reset_bound);
    theta_dot[i] = rng.uniform(-reset_bound, reset_bound);
    observe(i, i + 1, obs);
  }

  void observe(size_t begin, size_t end, float* obs) const {
    for (size_t i = begin; i < end; ++i) {
      obs[4 * i + 0] = static_cast<float>(x[i]);
      obs[4 * i + 1] = static_cast<float>(x_dot[i]);
      obs[4 * i + 2] = static_cast<float>(theta[i]);
      obs[4 * i + 3] = static_cast<float>(theta_dot[i]);
    }
  }

  // Each chunk: sin/cos of theta first (glibc when exact, a polynomial when fast),
  // then the rest of the step, a loop without calls that the compiler
  // vectorises. The arithmetic is the same IEEE operations either way.
  void step(size_t begin, size_t end, const Action* action, float* obs, double* reward,
            uint8_t* terminated) {
    constexpr size_t kChunk = 64;
    double sines[kChunk], cosines[kChunk];
    for (size_t c = begin; c < end; c += kChunk) {
      const size_t n = std::min(kChunk, end - c);
      if (physics == Physics::Fast) {
        // A stepped state has |theta| <= theta_threshold_radians (0.2094):
        // beyond it the episode terminated and the instance was reset.
        vmath::sincos_small(&theta[c], sines, cosines, n);
      } else {
        // glibc's sincos shares the argument reduction of sin and cos and
        // returns the same bits as the two calls (tested).
        for (size_t k = 0; k < n; ++k) ::sincos(theta[c + k], &sines[k], &cosines[k]);
      }
      integrate(n, action + c, sines, cosines, &x[c], &x_dot[c], &theta[c], &theta_dot[c],
                obs + 4 * c, reward + c, terminated + c);
    }
  }

  static void integrate(size_t n, const int32_t* __restrict action, const double* __restrict sines,
                        const double* __restrict cosines, double* __restrict x,
                        double* __restrict x_dot, double* __restrict theta,
                        double* __restrict theta_dot, float* __restrict obs,
                        double* __restrict reward, uint8_t* __restrict terminated) {
    for (size_t k = 0; k < n; ++k) {
      const double costheta = cosines[k], sintheta = sines[k];
      const double force = action[k] == 1 ? force_mag : -force_mag;
      // np.square is x*x (unlike `**2`, which is libm pow).
      const double temp =
          (force + polemass_length * (theta_dot[k] * theta_dot[k]) * sintheta) / total_mass;
      const double thetaacc =
          (gravity * sintheta - costheta * temp) /
          (length * (4.0 / 3.0 - masspole * (costheta * costheta) / total_mass));
      const double xacc = temp - polemass_length * thetaacc * costheta / total_mass;
      // Euler: every update uses the old values.
      const double new_x = x[k] + tau * x_dot[k];
      const double new_x_dot = x_dot[k] + tau * xacc;
      const double new_theta = theta[k] + tau * theta_dot[k];
      const double new_theta_dot = theta_dot[k] + tau * thetaacc;
      x[k] = new_x;
      x_dot[k] = new_x_dot;
      theta[k] = new_theta;
      theta_dot[k] = new_theta_dot;
      terminated[k] = (new_x < -x_threshold) | (new_x > x_threshold) |
                      (new_theta < -theta_threshold_radians) |
                      (new_theta > theta_threshold_radians);
      reward[k] = 1.0;  // also on the terminating step
      obs[4 * k + 0] = static_cast<float>(new_x);
      obs[4 * k + 1] = static_cast<float>(new_x_dot);
      obs[4 * k + 2] = static_cast<float>(new_theta);
      obs[4 * k + 3] = static_cast<float>(new_theta_dot);
    }
  }
};

}  // namespace lockstep::envs
