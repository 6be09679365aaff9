#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "engine/rng.h"

using namespace lockstep;

TEST(Rng, PhiloxKnownAnswer) {
  // Random123's published known-answer vector for Philox4x32-10 with a zero
  // counter and key (kat_vectors: "philox4x32 10 0 0 0 0 0 0").
  r123::Philox4x32 philox;
  const auto out = philox({{0, 0, 0, 0}}, {{0, 0}});
  EXPECT_EQ(out[0], 0x6627e8d5u);
  EXPECT_EQ(out[1], 0xe169c58du);
  EXPECT_EQ(out[2], 0xbc57ac4cu);
  EXPECT_EQ(out[3], 0x9b00dbd8u);
  // Our block function is that generator with (seed, purpose, index, block) laid out as documented.
  const auto block = philox_block(0, 0, 0, 0);
  EXPECT_EQ(block[0], 0x6627e8d5u);
  EXPECT_EQ(block[3], 0x9b00dbd8u);
}

TEST(Rng, StreamIsPlainDataAndAddressable) {
  RngStream a(42, StreamPurpose::Test, 3);
  std::vector<uint32_t> first(10);
  for (auto& v : first) v = a.next_u32();
  // Restarting at any counter gives the same continuation.
  RngStream b(42, StreamPurpose::Test, 3, 7);
  EXPECT_EQ(b.next_u32(), first[7]);
  // Other seed, purpose or index: another stream.
  EXPECT_NE(RngStream(43, StreamPurpose::Test, 3).next_u32(), first[0]);
  EXPECT_NE(RngStream(42, StreamPurpose::EnvReset, 3).next_u32(), first[0]);
  EXPECT_NE(RngStream(42, StreamPurpose::Test, 4).next_u32(), first[0]);
}

TEST(Rng, UniformRangesAndMoments) {
  RngStream rng(1, StreamPurpose::Test, 0);
  const int n = 400000;
  double sum = 0, sum_sq = 0, lo = 1, hi = 0;
  for (int k = 0; k < n; ++k) {
    const double u = rng.uniform_double();
    ASSERT_GE(u, 0.0);
    ASSERT_LT(u, 1.0);
    const float f = rng.uniform_float();
    ASSERT_GE(f, 0.0f);
    ASSERT_LT(f, 1.0f);
    sum += u;
    sum_sq += u * u;
    lo = std::min(lo, u);
    hi = std::max(hi, u);
  }
  const double mean = sum / n, var = sum_sq / n - mean * mean;
  EXPECT_NEAR(mean, 0.5, 5 * std::sqrt(1.0 / 12 / n));
  EXPECT_NEAR(var, 1.0 / 12, 0.002);
  EXPECT_LT(lo, 1e-4);
  EXPECT_GT(hi, 1 - 1e-4);
}

TEST(Rng, UniformIntIsUnbiased) {
  // Chi-square over 7 bins (7 does not divide 2^32, so modulo would be biased
  // only negligibly; the test checks the method, and the bounds).
  RngStream rng(2, StreamPurpose::Test, 0);
  const int n = 700000;
  std::vector<int> counts(7);
  for (int k = 0; k < n; ++k) {
    const uint32_t v = rng.uniform_int(7);
    ASSERT_LT(v, 7u);
    ++counts[v];
  }
  double chi2 = 0;
  for (int c : counts) chi2 += (c - n / 7.0) * (c - n / 7.0) / (n / 7.0);
  EXPECT_LT(chi2, 22.5);  // p = 0.001 for 6 degrees of freedom
  // n = 1 and a power of two.
  EXPECT_EQ(rng.uniform_int(1), 0u);
  for (int k = 0; k < 1000; ++k) ASSERT_LT(rng.uniform_int(2), 2u);
}

TEST(Rng, NormalMoments) {
  RngStream rng(3, StreamPurpose::Test, 0);
  const int n = 400000;
  double sum = 0, sum_sq = 0, sum_4 = 0;
  for (int k = 0; k < n; ++k) {
    const double z = rng.normal();
    ASSERT_TRUE(std::isfinite(z));
    sum += z;
    sum_sq += z * z;
    sum_4 += z * z * z * z;
  }
  EXPECT_NEAR(sum / n, 0.0, 5 / std::sqrt(n));
  EXPECT_NEAR(sum_sq / n, 1.0, 0.01);
  EXPECT_NEAR(sum_4 / n, 3.0, 0.06);
}

TEST(Rng, SlotAddressedDrawsDoNotDependOnSplitting) {
  std::vector<int32_t> whole(1000), parts(1000);
  uniform_ints_at(9, StreamPurpose::Test, 5, 3, 0, 1000, whole.data());
  for (size_t begin = 0; begin < 1000; begin += 77) {
    const size_t count = std::min<size_t>(77, 1000 - begin);
    uniform_ints_at(9, StreamPurpose::Test, 5, 3, begin, count, parts.data() + begin);
  }
  EXPECT_EQ(whole, parts);
  for (int32_t v : whole) ASSERT_LT(static_cast<uint32_t>(v), 3u);
  std::vector<float> f(1000), g(1000);
  uniform_floats_at(9, StreamPurpose::Test, 5, -2.0f, 2.0f, 0, 1000, f.data());
  uniform_floats_at(9, StreamPurpose::Test, 5, -2.0f, 2.0f, 0, 500, g.data());
  uniform_floats_at(9, StreamPurpose::Test, 5, -2.0f, 2.0f, 500, 500, g.data() + 500);
  EXPECT_EQ(f, g);
  for (float v : f) ASSERT_TRUE(v >= -2.0f && v < 2.0f);
}
