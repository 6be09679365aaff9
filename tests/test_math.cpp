// The math the physics relies on: glibc sincos equals sin and cos bit for bit
// (the exact CartPole uses it), and the fast paths' stated error bounds.
#include <gtest/gtest.h>
#include <math.h>

#include <cstring>
#include <vector>

#include "engine/rng.h"
#include "envs/libm.h"
#include "envs/vector_math.h"

using namespace lockstep;

namespace {

int64_t ulps(double a, double b) {
  int64_t x, y;
  std::memcpy(&x, &a, 8);
  std::memcpy(&y, &b, 8);
  if (x < 0) x = std::numeric_limits<int64_t>::min() - x;
  if (y < 0) y = std::numeric_limits<int64_t>::min() - y;
  return x > y ? x - y : y - x;
}

std::vector<double> uniform_inputs(double low, double high, size_t n) {
  RngStream rng(7, StreamPurpose::Test, 1);
  std::vector<double> x(n);
  for (auto& v : x) v = rng.uniform(low, high);
  return x;
}

}  // namespace

TEST(Math, GlibcSincosEqualsSinAndCos) {
  for (double range : {0.25, 4.0, 100.0}) {
    for (double v : uniform_inputs(-range, range, 200000)) {
      double s, c;
      ::sincos(v, &s, &c);
      const double sv = std::sin(v);
      ASSERT_EQ(std::memcmp(&s, &sv, 8), 0) << v;
      const double cv = std::cos(v);
      ASSERT_EQ(std::memcmp(&c, &cv, 8), 0) << v;
    }
  }
}

TEST(Math, LibmPowIsTheRealCall) {
  // pow(x, 2.0) != x*x for ~0.08% of inputs in glibc 2.36; the wrapper must
  // not be folded into x*x, so over many inputs some must differ.
  size_t differ = 0;
  for (double v : uniform_inputs(-10, 10, 200000)) differ += libm::pow(v, 2.0) != v * v;
  EXPECT_GT(differ, 10u);
}

TEST(Math, SmallAngleSinCosWithinTwoUlp) {
  const auto x = uniform_inputs(-vmath::kSmallAngle, vmath::kSmallAngle, 400000);
  std::vector<double> s(x.size()), c(x.size());
  vmath::sincos_small(x.data(), s.data(), c.data(), x.size());
  int64_t worst = 0, differ = 0;
  for (size_t k = 0; k < x.size(); ++k) {
    worst = std::max({worst, ulps(s[k], std::sin(x[k])), ulps(c[k], std::cos(x[k]))});
    differ += s[k] != std::sin(x[k]) || c[k] != std::cos(x[k]);
  }
  EXPECT_LE(worst, 2);
  EXPECT_GT(differ, 0);  // it is a different computation, not glibc in disguise
}

TEST(Math, SmallAngleFallsBackOutsideItsRange) {
  const std::vector<double> x = {-3.0, 0.1, 2.0, 1e4};
  std::vector<double> s(4), c(4), hs(4), hc(4);
  vmath::sincos_small(x.data(), s.data(), c.data(), 4);
  vmath::sincos(x.data(), hs.data(), hc.data(), 4);
  for (size_t k : {0u, 2u, 3u}) {
    EXPECT_EQ(s[k], hs[k]);
    EXPECT_EQ(c[k], hc[k]);
  }
}

TEST(Math, HighwaySinCosWithinThreeUlp) {
  const auto x = uniform_inputs(-100, 100, 400000);
  std::vector<double> s(x.size()), c(x.size());
  vmath::sincos(x.data(), s.data(), c.data(), x.size());
  int64_t worst = 0;
  for (size_t k = 0; k < x.size(); ++k)
    worst = std::max({worst, ulps(s[k], std::sin(x[k])), ulps(c[k], std::cos(x[k]))});
  EXPECT_LE(worst, 3);
}

TEST(Math, VectorResultDoesNotDependOnPosition) {
  // The same input gives the same bits at any offset (the tail is padded).
  const auto x = uniform_inputs(-3, 3, 37);
  std::vector<double> whole(37), part(37);
  vmath::sin(x.data(), whole.data(), 37);
  for (size_t offset : {1u, 3u, 5u})
    for (size_t k = offset; k < 37; ++k) {
      vmath::sin(x.data() + offset, part.data(), 37 - offset);
      ASSERT_EQ(part[k - offset], whole[k]);
    }
}
