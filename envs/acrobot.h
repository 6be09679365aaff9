#pragma once
// Acrobot-v1 (gymnasium/envs/classic_control/acrobot.py), book dynamics, one
// RK4 step of dt = 0.2 per action.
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

struct Acrobot {
  static constexpr double pi = std::numbers::pi;
  static constexpr double dt = 0.2;
  static constexpr double LINK_LENGTH_1 = 1.0;
  static constexpr double LINK_MASS_1 = 1.0;
  static constexpr double LINK_MASS_2 = 1.0;
  static constexpr double LINK_COM_POS_1 = 0.5;
  static constexpr double LINK_COM_POS_2 = 0.5;
  static constexpr double LINK_MOI = 1.0;
  static constexpr double MAX_VEL_1 = 4 * pi;
  static constexpr double MAX_VEL_2 = 9 * pi;
  static constexpr double AVAIL_TORQUE[3] = {-1.0, 0.0, +1};
  static constexpr double g = 9.8;

  using Action = int32_t;
  static constexpr size_t kObsDim = 6;
  static constexpr size_t kActionDim = 1;
  static constexpr const char* kActionColumn = "action";  // its name in golden CSVs
  static constexpr int32_t kNumActions = 3;
  static constexpr const char* kObsNames[kObsDim] = {"cos_theta1", "sin_theta1", "cos_theta2",
                                                     "sin_theta2", "dtheta1",    "dtheta2"};

  Physics physics;
  SoaArray<double> theta1, theta2, dtheta1, dtheta2;

  explicit Acrobot(const VectorEnvOptions& options) : physics(options.physics) {}

  void resize(size_t n) {
    for (auto* v : {&theta1, &theta2, &dtheta1, &dtheta2}) v->assign(n, 0.0);
  }

  template <class V>
  void visit_state(V&& visit) {
    visit("theta1", theta1);
    visit("theta2", theta2);
    visit("dtheta1", dtheta1);
    visit("dtheta2", dtheta2);
  }

  // reset(): uniform(-0.1, 0.1, size=4).astype(np.float32).
  void reset(size_t i, RngStream& rng, float* obs) {
    for (auto* v : {&theta1, &theta2, &dtheta1, &dtheta2})
      (*v)[i] = static_cast<float>(rng.uniform(-0.1, 0.1));
    // The reset observation takes cos/sin of float32 values; for angles this
    // small float32(cos(double(x))) equals NumPy's float32 cos.
    write_obs(i, std::cos(theta1[i]), std::sin(theta1[i]), std::cos(theta2[i]), std::sin(theta2[i]),
              obs);
  }

  void write_obs(size_t i, double c1, double s1, double c2, double s2, float* obs) const {
    obs[6 * i + 0] = static_cast<float>(c1);
    obs[6 * i + 1] = static_cast<float>(s1);
    obs[6 * i + 2] = static_cast<float>(c2);
    obs[6 * i + 3] = static_cast<float>(s2);
    obs[6 * i + 4] = static_cast<float>(dtheta1[i]);
    obs[6 * i + 5] = static_cast<float>(dtheta2[i]);
  }

  // _dsdt, "book" variant. The trigonometric terms come in precomputed so the
  // exact (glibc) and fast (Highway) paths share this formula; `square` is
  // Python's `**2` (libm pow when exact).
  template <class Square>
  static void derivatives(double torque, double w1, double w2, double cos_t2, double sin_t2,
                          double cos_phi2, double cos_phi1, Square square, double out[4]) {
    constexpr double m1 = LINK_MASS_1, m2 = LINK_MASS_2, l1 = LINK_LENGTH_1;
    constexpr double lc1 = LINK_COM_POS_1, lc2 = LINK_COM_POS_2, I1 = LINK_MOI, I2 = LINK_MOI;
    constexpr double lc1_sq = lc1 * lc1, lc2_sq = lc2 * lc2, l1_sq = l1 * l1;  // exact: 0.25, 1
    const double d1 = m1 * lc1_sq + m2 * (l1_sq + lc2_sq + 2 * l1 * lc2 * cos_t2) + I1 + I2;
    const double d2 = m2 * (lc2_sq + l1 * lc2 * cos_t2) + I2;
    const double phi2 = m2 * lc2 * g * cos_phi2;
    const double phi1 = -m2 * l1 * lc2 * square(w2) * sin_t2 -
                        2 * m2 * l1 * lc2 * w2 * w1 * sin_t2 + (m1 * lc1 + m2 * l1) * g * cos_phi1 +
                        phi2;
    const double ddtheta2 = (torque + d2 / d1 * phi1 - m2 * l1 * lc2 * square(w1) * sin_t2 - phi2) /
                            (m2 * lc2_sq + I2 - square(d2) / d1);
    const double ddtheta1 = -(d2 * ddtheta2 + phi1) / d1;
    out[0] = w1;
    out[1] = w2;
    out[2] = ddtheta1;
    out[3] = ddtheta2;
  }

  static double wrap(double x) {
    const double diff = pi - (-pi);
    while (x > pi) x = x - diff;
    while (x < -pi) x = x + diff;
    return x;
  }
  static double bound(double x, double lo, double hi) { return std::min(std::max(x, lo), hi); }

  void step(size_t begin, size_t end, const Action* action, float* obs, double* reward,
            uint8_t* terminated) {
    if (physics == Physics::Fast) {
      step_fast(begin, end, action, obs, reward, terminated);
      return;
    }
    const auto square = [](double v) { return libm::pow(v, 2.0); };
    constexpr double dt2 = dt / 2.0;
    for (size_t i = begin; i < end; ++i) {
      const double torque = AVAIL_TORQUE[action[i]];
      const double y0[4] = {theta1[i], theta2[i], dtheta1[i], dtheta2[i]};
      double k[4][4];
      double y[4] = {y0[0], y0[1], y0[2], y0[3]};
      for (int stage = 0; stage < 4; ++stage) {
        derivatives(torque, y[2], y[3], std::cos(y[1]), std::sin(y[1]),
                    std::cos(y[0] + y[1] - pi / 2.0), std::cos(y[0] - pi / 2), square, k[stage]);
        const double h = stage == 2 ? dt : dt2;  // k2, k3 at dt/2; k4 at dt
        for (int j = 0; j < 4; ++j) y[j] = y0[j] + h * k[stage][j];
      }
      double next[4];
      for (int j = 0; j < 4; ++j)
        next[j] = y0[j] + dt / 6.0 * (k[0][j] + 2 * k[1][j] + 2 * k[2][j] + k[3][j]);
      theta1[i] = wrap(next[0]);
      theta2[i] = wrap(next[1]);
      dtheta1[i] = bound(next[2], -MAX_VEL_1, MAX_VEL_1);
      dtheta2[i] = bound(next[3], -MAX_VEL_2, MAX_VEL_2);
      const double c1 = std::cos(theta1[i]);
      const bool done = -c1 - std::cos(theta2[i] + theta1[i]) > 1.0;
      terminated[i] = done;
      reward[i] = done ? 0.0 : -1.0;
      write_obs(i, c1, std::sin(theta1[i]), std::cos(theta2[i]), std::sin(theta2[i]), obs);
    }
  }

  // Fast: the same RK4, with every sin/cos of a chunk computed by Highway
  // between the stages and x*x for `**2`.
  void step_fast(size_t begin, size_t end, const Action* action, float* obs, double* reward,
                 uint8_t* terminated) {
    constexpr size_t C = 32;
    constexpr double dt2 = dt / 2.0;
    const auto square = [](double v) { return v * v; };
    double y0[4][C], y[4][C], k[4][4][C];
    double arg_a[C], arg_b[C], sin_t2[C], cos_t2[C], cos_a[C], cos_b[C];
    for (size_t c = begin; c < end; c += C) {
      const size_t n = std::min(C, end - c);
      for (size_t q = 0; q < n; ++q) {
        y0[0][q] = y[0][q] = theta1[c + q];
        y0[1][q] = y[1][q] = theta2[c + q];
        y0[2][q] = y[2][q] = dtheta1[c + q];
        y0[3][q] = y[3][q] = dtheta2[c + q];
      }
      for (int stage = 0; stage < 4; ++stage) {
        for (size_t q = 0; q < n; ++q) {
          arg_a[q] = y[0][q] + y[1][q] - pi / 2.0;
          arg_b[q] = y[0][q] - pi / 2;
        }
        vmath::sincos(y[1], sin_t2, cos_t2, n);
        vmath::cos(arg_a, cos_a, n);
        vmath::cos(arg_b, cos_b, n);
        const double h = stage == 2 ? dt : dt2;
        for (size_t q = 0; q < n; ++q) {
          double out[4];
          derivatives(AVAIL_TORQUE[action[c + q]], y[2][q], y[3][q], cos_t2[q], sin_t2[q], cos_a[q],
                      cos_b[q], square, out);
          for (int j = 0; j < 4; ++j) {
            k[stage][j][q] = out[j];
            y[j][q] = y0[j][q] + h * out[j];
          }
        }
      }
      for (size_t q = 0; q < n; ++q) {
        const size_t i = c + q;
        double next[4];
        for (int j = 0; j < 4; ++j)
          next[j] =
              y0[j][q] + dt / 6.0 * (k[0][j][q] + 2 * k[1][j][q] + 2 * k[2][j][q] + k[3][j][q]);
        theta1[i] = wrap(next[0]);
        theta2[i] = wrap(next[1]);
        dtheta1[i] = bound(next[2], -MAX_VEL_1, MAX_VEL_1);
        dtheta2[i] = bound(next[3], -MAX_VEL_2, MAX_VEL_2);
        arg_a[q] = theta2[i] + theta1[i];
      }
      // Reuse the buffers: sin/cos of theta1 and theta2, cos of their sum.
      vmath::sincos(&theta1[c], sin_t2, cos_t2, n);  // now sin/cos theta1
      vmath::cos(arg_a, cos_a, n);
      vmath::sincos(&theta2[c], arg_b, cos_b, n);  // now sin/cos theta2
      for (size_t q = 0; q < n; ++q) {
        const size_t i = c + q;
        const bool done = -cos_t2[q] - cos_a[q] > 1.0;
        terminated[i] = done;
        reward[i] = done ? 0.0 : -1.0;
        write_obs(i, cos_t2[q], sin_t2[q], cos_b[q], arg_b[q], obs);
      }
    }
  }
};

}  // namespace lockstep::envs
