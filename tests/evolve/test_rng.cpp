#include "evolve/rng.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cstdint>
#include <vector>

namespace orni::evolve {
namespace {

TEST(Rng, UniformIsInUnitIntervalWithMeanOneHalf) {
  Rng rng(42, 0);
  constexpr int kDraws = 100000;
  double sum = 0.0;
  double lo = 1.0;
  double hi = 0.0;
  for (int i = 0; i < kDraws; ++i) {
    const double u = rng.uniform();
    ASSERT_GE(u, 0.0);
    ASSERT_LT(u, 1.0);
    sum += u;
    lo = std::min(lo, u);
    hi = std::max(hi, u);
  }
  EXPECT_NEAR(sum / kDraws, 0.5, 0.01);
  // The extremes of 1e5 uniform draws lie within ~1e-4 of the ends.
  EXPECT_LT(lo, 1e-3);
  EXPECT_GT(hi, 1.0 - 1e-3);
}

TEST(Rng, UniformOnAnIntervalStaysInside) {
  Rng rng(7, 3);
  double sum = 0.0;
  for (int i = 0; i < 20000; ++i) {
    const double x = rng.uniform(-1.0, 1.0);
    ASSERT_GE(x, -1.0);
    ASSERT_LT(x, 1.0);
    sum += x;
  }
  EXPECT_NEAR(sum / 20000, 0.0, 0.02);
}

TEST(Rng, BelowIsInRangeAndRoughlyUniform) {
  Rng rng(2024, 1);
  constexpr int kN = 7;
  constexpr int kDraws = 70000;
  std::array<int, kN> count{};
  for (int i = 0; i < kDraws; ++i) {
    const std::uint64_t k = rng.below(kN);
    ASSERT_LT(k, static_cast<std::uint64_t>(kN));
    ++count[k];
  }
  const double expected = static_cast<double>(kDraws) / kN;
  double chi2 = 0.0;
  for (int c : count) chi2 += (c - expected) * (c - expected) / expected;
  // 6 degrees of freedom: P(chi2 > 22.5) = 0.001. A modulo or off-by-one bug gives thousands.
  EXPECT_LT(chi2, 22.5) << "counts far from uniform";
  for (int c : count) EXPECT_GT(c, 0);
}

TEST(Rng, BelowOneIsAlwaysZeroAndHugeBoundsStayInRange) {
  Rng rng(5, 5);
  for (int i = 0; i < 1000; ++i) EXPECT_EQ(rng.below(1), 0U);
  // Just over 2^63: half of all 64-bit draws are rejected, exercising the rejection loop.
  const std::uint64_t big = (std::uint64_t{1} << 63) + 1;
  int upper_half = 0;
  for (int i = 0; i < 4000; ++i) {
    const std::uint64_t k = rng.below(big);
    ASSERT_LT(k, big);
    if (k >= (std::uint64_t{1} << 62)) ++upper_half;
  }
  EXPECT_NEAR(upper_half, 2000, 150);  // half of [0, 2^63] is >= 2^62 (sd ~32)
}

TEST(Rng, ChanceHonoursItsProbability) {
  Rng rng(11, 0);
  int hits = 0;
  for (int i = 0; i < 40000; ++i) {
    EXPECT_FALSE(rng.chance(0.0));
    EXPECT_TRUE(rng.chance(1.0));
    if (rng.chance(0.25)) ++hits;
  }
  EXPECT_NEAR(hits / 40000.0, 0.25, 0.01);
}

TEST(Rng, SameSeedAndStreamGiveTheSameSequence) {
  Rng a(123, 9);
  Rng b(123, 9);
  for (int i = 0; i < 1000; ++i) ASSERT_EQ(a.next(), b.next());
}

TEST(Rng, DifferentStreamsAndSeedsDiffer) {
  auto first = [](std::uint64_t seed, std::uint64_t stream) {
    Rng r(seed, stream);
    std::vector<std::uint64_t> v;
    for (int i = 0; i < 8; ++i) v.push_back(r.next());
    return v;
  };
  const auto base = first(1, 0);
  EXPECT_NE(base, first(1, 1));
  EXPECT_NE(base, first(2, 0));
  EXPECT_NE(first(1, 1), first(1, 2));
  // seed ^ mix64(stream) must not make (seed, stream) and (stream, seed) collide.
  EXPECT_NE(first(3, 4), first(4, 3));
  // No shared values at all between neighbouring streams (they are not shifted copies).
  const auto s1 = first(1, 1);
  for (std::uint64_t x : base)
    for (std::uint64_t y : s1) EXPECT_NE(x, y);
}

// Regression anchor: the mt19937_64 + mix64 seeding must never change, or every stored run
// stops being reproducible. Values computed once from this implementation.
TEST(Rng, GoldenValues) {
  Rng rng(1, 0);
  EXPECT_EQ(rng.next(), 0x8e9bc45c2e98d267ULL);
  EXPECT_EQ(rng.next(), 0xaf1b89b2052e0bf6ULL);
  EXPECT_EQ(rng.next(), 0x1374f48cdc93b7f2ULL);
}

}  // namespace
}  // namespace orni::evolve
