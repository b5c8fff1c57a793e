#include "evolve/pattern.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

namespace orni::evolve {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Composite Simpson rule of channel c of f over [a, b] with n (even) intervals.
template <class F>
double simpson(F f, std::size_t c, double a, double b, int n) {
  const double h = (b - a) / n;
  double sum = f(a)[c] + f(b)[c];
  for (int i = 1; i < n; ++i) sum += (i % 2 == 1 ? 4.0 : 2.0) * f(a + i * h)[c];
  return sum * h / 3.0;
}

// Degree-9 Bernstein sum, written independently of the power basis used by Pattern.
double bernstein(const std::array<double, kBezierPoints>& p, double u) {
  static constexpr double kC9[kBezierPoints] = {1, 9, 36, 84, 126, 126, 84, 36, 9, 1};
  double b = 0.0;
  for (int k = 0; k < 10; ++k) b += p[k] * kC9[k] * std::pow(u, k) * std::pow(1.0 - u, 9 - k);
  return b;
}

Genome random_genome(std::mt19937& rng, std::size_t n) {
  std::uniform_real_distribution<double> dist(-1.0, 1.0);
  Genome g;
  for (std::size_t i = 0; i < n; ++i) g.genes.push_back(dist(rng));
  return g;
}

// Random bezier genomes plus the extreme ones (alternating +-1 control points, shortest period).
std::vector<Genome> bezier_genomes() {
  std::mt19937 rng(20240611);
  std::vector<Genome> out;
  for (int i = 0; i < 40; ++i) out.push_back(random_genome(rng, 31));
  Genome alt;
  for (int i = 0; i < 30; ++i) alt.genes.push_back(i % 2 == 0 ? 1.0 : -1.0);
  alt.genes.push_back(-1.0);
  out.push_back(alt);
  return out;
}

const auto kVel = [](const Pattern& p) { return [&p](double t) { return p.velocity(t); }; };

// ---------------------------------------------------------------- kinds, counts

TEST(PatternKind, GeneCount) {
  EXPECT_EQ(gene_count(PatternKind::sine), 7u);
  EXPECT_EQ(gene_count(PatternKind::bezier), 31u);
}

TEST(PatternKind, StringRoundTrip) {
  for (PatternKind k : {PatternKind::sine, PatternKind::bezier}) {
    EXPECT_EQ(pattern_kind_from_string(to_string(k)), k);
  }
  EXPECT_EQ(to_string(PatternKind::sine), "sine");
  EXPECT_EQ(to_string(PatternKind::bezier), "bezier");
}

TEST(PatternKind, RejectsUnknownName) {
  try {
    pattern_kind_from_string("x");
    FAIL() << "no throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "unknown pattern 'x' (expected sine or bezier)");
  }
  EXPECT_THROW(pattern_kind_from_string("Sine"), std::invalid_argument);
  EXPECT_THROW(pattern_kind_from_string(""), std::invalid_argument);
}

// ---------------------------------------------------------------- decode rejects

std::string decode_error(PatternKind kind, const Genome& g, const PatternRanges& r = {}) {
  try {
    Pattern::decode(kind, g, r);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(PatternDecode, RejectsBadGenomes) {
  EXPECT_EQ(decode_error(PatternKind::sine, Genome{{0, 0, 0, 0, 0}}),
            "genome has 5 genes, pattern needs 7");
  EXPECT_EQ(decode_error(PatternKind::bezier, Genome{std::vector<double>(7, 0.0)}),
            "genome has 7 genes, pattern needs 31");
  Genome g{std::vector<double>(7, 0.0)};
  g.genes[4] = 1.0000001;
  EXPECT_EQ(decode_error(PatternKind::sine, g), "gene 4 is 1.0000001, outside [-1, 1]");
  g.genes[4] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(decode_error(PatternKind::sine, g), "gene 4 is not finite");
  Genome b{std::vector<double>(31, 0.0)};
  b.genes[30] = std::numeric_limits<double>::infinity();
  EXPECT_EQ(decode_error(PatternKind::bezier, b), "gene 30 is not finite");
  b.genes[30] = 0.0;
  EXPECT_EQ(decode_error(PatternKind::bezier, b), "");
}

TEST(PatternDecode, RejectsGenesOutsideTheRangesGeneLimit) {
  // The default (cable models): genes limited to [-1, 1].
  Genome g{std::vector<double>(7, 0.0)};
  g.genes[3] = -1.5;
  EXPECT_EQ(decode_error(PatternKind::sine, g), "gene 3 is -1.5, outside [-1, 1]");
  // A wider limit is honoured as such.
  PatternRanges r;
  r.gene_limit = 2.0;
  EXPECT_EQ(decode_error(PatternKind::sine, g, r), "");
  g.genes[3] = 2.25;
  EXPECT_EQ(decode_error(PatternKind::sine, g, r), "gene 3 is 2.25, outside [-2, 2]");
  // No limit (the direct model): any finite gene, never a non-finite one.
  r.gene_limit = kNoGeneLimit;
  g.genes[3] = -1e300;
  EXPECT_EQ(decode_error(PatternKind::sine, g, r), "");
  g.genes[3] = -std::numeric_limits<double>::infinity();
  EXPECT_EQ(decode_error(PatternKind::sine, g, r), "gene 3 is not finite");
  // A limit below 1 (generation 0 is uniform in [-1, 1]) or NaN is a bad range.
  g.genes[3] = 0.0;
  for (double bad : {0.5, std::numeric_limits<double>::quiet_NaN()}) {
    r.gene_limit = bad;
    EXPECT_EQ(decode_error(PatternKind::sine, g, r),
              "pattern ranges: gene_limit must be >= 1 (or no limit)");
  }
}

TEST(PatternDecode, RejectsRangesWithoutAPositivePeriod) {
  PatternRanges r;
  r.freq_min_hz = 0.0;
  EXPECT_THROW(Pattern::decode(PatternKind::sine, Genome{std::vector<double>(7, -1.0)}, r),
               std::invalid_argument);
  r = {};
  r.period_min_s = 3.0;  // above period_max_s
  EXPECT_THROW(Pattern::decode(PatternKind::bezier, Genome{std::vector<double>(31, 0.0)}, r),
               std::invalid_argument);
}

// ---------------------------------------------------------------- sine

TEST(SinePattern, DecodesHandBuiltGenome) {
  // amplitude genes 1, 0, -1 -> 20, 10, 0; phase genes 0.5, 0, -0.5 -> pi/2, 0, -pi/2;
  // frequency gene -1 -> 0.25 Hz, period 4 s.
  const Pattern p = Pattern::decode(PatternKind::sine, Genome{{1, 0.5, 0, 0, -1, -0.5, -1}}, {});
  EXPECT_EQ(p.kind(), PatternKind::sine);
  EXPECT_DOUBLE_EQ(p.amplitude()[0], 20.0);
  EXPECT_DOUBLE_EQ(p.amplitude()[1], 10.0);
  EXPECT_DOUBLE_EQ(p.amplitude()[2], 0.0);
  EXPECT_DOUBLE_EQ(p.phase_rad()[0], 1.5707963267948966);
  EXPECT_DOUBLE_EQ(p.phase_rad()[1], 0.0);
  EXPECT_DOUBLE_EQ(p.phase_rad()[2], -1.5707963267948966);
  EXPECT_DOUBLE_EQ(p.frequency_hz(), 0.25);
  EXPECT_DOUBLE_EQ(p.period_s(), 4.0);

  // v0 = 20 cos(pi t / 2), v1 = 10 sin(pi t / 2), v2 = 0.
  struct Case {
    double t, v0, v1;
  };
  for (const Case& c : {Case{0.0, 20.0, 0.0}, Case{0.5, 14.142135623730951, 7.0710678118654755},
                        Case{2.0 / 3.0, 10.0, 8.660254037844386}, Case{1.0, 0.0, 10.0},
                        Case{2.0, -20.0, 0.0}, Case{3.0, 0.0, -10.0}, Case{-1.0, 0.0, -10.0}}) {
    const ChannelValues v = p.velocity(c.t);
    EXPECT_NEAR(v[0], c.v0, 1e-12) << "t=" << c.t;
    EXPECT_NEAR(v[1], c.v1, 1e-12) << "t=" << c.t;
    EXPECT_EQ(v[2], 0.0);
  }
  // d0(1) = 40/pi (cos(pi/2) - cos(pi)) = 40/pi; d1(2) = 20/pi (cos 0 - cos pi) = 40/pi.
  EXPECT_NEAR(p.displacement(1.0)[0], 12.732395447351627, 1e-12);
  EXPECT_NEAR(p.displacement(2.0)[1], 12.732395447351627, 1e-12);
  EXPECT_NEAR(p.displacement(4.0)[1], 0.0, 1e-12);
  EXPECT_EQ(p.displacement(0.0), (ChannelValues{0.0, 0.0, 0.0}));
}

TEST(SinePattern, FrequencyAndAmplitudeScaling) {
  const Pattern hi = Pattern::decode(PatternKind::sine, Genome{{0, -1, 0, 1, 0, 0, 1}}, {});
  EXPECT_DOUBLE_EQ(hi.frequency_hz(), 4.0);
  EXPECT_DOUBLE_EQ(hi.amplitude()[0], 10.0);
  EXPECT_DOUBLE_EQ(hi.phase_rad()[0], -kPi);
  EXPECT_DOUBLE_EQ(hi.phase_rad()[1], kPi);
  const Pattern mid = Pattern::decode(PatternKind::sine, Genome{{0, 0, 0, 0, 0, 0, 0}}, {});
  EXPECT_DOUBLE_EQ(mid.frequency_hz(), 2.125);

  PatternRanges r;
  r.amplitude_max = 3.0;
  r.freq_min_hz = 1.0;
  r.freq_max_hz = 3.0;
  const Pattern custom = Pattern::decode(PatternKind::sine, Genome{{0.5, 0, 0, 0, 0, 0, 0}}, r);
  EXPECT_DOUBLE_EQ(custom.amplitude()[0], 2.25);
  EXPECT_DOUBLE_EQ(custom.frequency_hz(), 2.0);
  // 2.25 sin(4 pi * 1/8) = 2.25
  EXPECT_NEAR(custom.velocity(0.125)[0], 2.25, 1e-12);
}

TEST(SinePattern, DisplacementMatchesNumericalIntegration) {
  std::mt19937 rng(7);
  for (int i = 0; i < 20; ++i) {
    const Pattern p = Pattern::decode(PatternKind::sine, random_genome(rng, 7), {});
    for (double frac : {0.3, 1.0, 2.7, -1.6}) {
      const double t = frac * p.period_s();
      const ChannelValues d = p.displacement(t);
      for (std::size_t c = 0; c < kChannels; ++c) {
        const double num =
            t >= 0 ? simpson(kVel(p), c, 0.0, t, 10000) : -simpson(kVel(p), c, t, 0.0, 10000);
        const double scale = std::max(std::abs(num), p.amplitude()[c] * p.period_s());
        EXPECT_NEAR(d[c], num, 1e-9 * scale + 1e-15) << "genome " << i << " t " << t;
      }
    }
  }
}

TEST(SinePattern, PeriodicInVelocityAndDisplacement) {
  std::mt19937 rng(11);
  for (int i = 0; i < 20; ++i) {
    const Pattern p = Pattern::decode(PatternKind::sine, random_genome(rng, 7), {});
    const double T = p.period_s();
    for (double t : {0.0, 0.13, 0.77 * T, -0.4 * T}) {
      for (int k : {1, 3, -2}) {
        const ChannelValues v0 = p.velocity(t), v1 = p.velocity(t + k * T);
        const ChannelValues d0 = p.displacement(t), d1 = p.displacement(t + k * T);
        for (std::size_t c = 0; c < kChannels; ++c) {
          EXPECT_NEAR(v0[c], v1[c], 1e-9);
          EXPECT_NEAR(d0[c], d1[c], 1e-9);
        }
      }
    }
  }
}

// ---------------------------------------------------------------- genes beyond [-1, 1]

// The decoder's reading of a gene outside [-1, 1], written independently: mirror at +-1 until
// inside (amplitude, frequency, period and control-point genes) ...
double mirrored(double g) {
  while (g > 1.0 || g < -1.0) g = g > 1.0 ? 2.0 - g : -2.0 - g;
  return g;
}
// ... or shift by whole turns (phase genes: pi g is an angle).
double turned(double g) {
  while (g > 1.0) g -= 2.0;
  while (g < -1.0) g += 2.0;
  return g;
}

PatternRanges unlimited() {
  PatternRanges r;
  r.gene_limit = kNoGeneLimit;
  return r;
}

TEST(UnlimitedGenes, ReflectAndWrapByHand) {
  for (double g : {-1.0, -0.5, -0.0, 0.0, 0.3, 1.0}) {  // the identity inside [-1, 1]
    EXPECT_EQ(reflect_gene(g), g);
    EXPECT_EQ(wrap_gene(g), g);
  }
  struct Case {
    double g, reflected, wrapped;
  };
  for (const Case& c :
       {Case{1.5, 0.5, -0.5}, Case{-1.5, -0.5, 0.5}, Case{2.0, 0.0, 0.0}, Case{3.0, -1.0, -1.0},
        Case{3.25, -0.75, -0.75}, Case{-3.25, 0.75, 0.75}, Case{4.5, 0.5, 0.5}, Case{5.0, 1.0, 1.0},
        Case{-6.5, 0.5, -0.5}, Case{1e6 + 0.5, 0.5, 0.5}}) {
    EXPECT_DOUBLE_EQ(reflect_gene(c.g), c.reflected) << c.g;
    EXPECT_DOUBLE_EQ(wrap_gene(c.g), c.wrapped) << c.g;
  }
  for (double g : {1e300, -1e300, std::numeric_limits<double>::max()}) {
    EXPECT_LE(std::abs(reflect_gene(g)), 1.0) << g;
    EXPECT_LE(std::abs(wrap_gene(g)), 1.0) << g;
  }
}

// Genes in [-1, 1] decode as they always did (the hand-computed tests above), whatever the limit.
TEST(UnlimitedGenes, InsideTheUnitRangeDecodeExactlyAsWithTheUnitLimit) {
  std::mt19937 rng(5);
  for (int i = 0; i < 50; ++i) {
    const Genome s = random_genome(rng, 7), b = random_genome(rng, 31);
    const Pattern s1 = Pattern::decode(PatternKind::sine, s, {});
    const Pattern s2 = Pattern::decode(PatternKind::sine, s, unlimited());
    EXPECT_EQ(s1.amplitude(), s2.amplitude());
    EXPECT_EQ(s1.phase_rad(), s2.phase_rad());
    EXPECT_EQ(s1.period_s(), s2.period_s());
    const Pattern b1 = Pattern::decode(PatternKind::bezier, b, {});
    const Pattern b2 = Pattern::decode(PatternKind::bezier, b, unlimited());
    EXPECT_EQ(b1.control_points(), b2.control_points());
    EXPECT_EQ(b1.period_s(), b2.period_s());
  }
}

TEST(UnlimitedGenes, SineHandComputed) {
  // amplitude genes 1.5 -> 0.5 -> 15; -1.5 -> -0.5 -> 5; 3.0 -> -1 -> 0.
  // phase genes 1.5 -> -0.5 -> -pi/2; -1.25 -> 0.75 -> 3 pi/4; 4.5 -> 0.5 -> pi/2.
  // frequency gene -2.0 -> 0 -> 2.125 Hz (default ranges 0.25..4 Hz).
  const Pattern p = Pattern::decode(PatternKind::sine,
                                    Genome{{1.5, 1.5, -1.5, -1.25, 3.0, 4.5, -2.0}}, unlimited());
  EXPECT_DOUBLE_EQ(p.amplitude()[0], 15.0);
  EXPECT_DOUBLE_EQ(p.amplitude()[1], 5.0);
  EXPECT_DOUBLE_EQ(p.amplitude()[2], 0.0);
  EXPECT_DOUBLE_EQ(p.phase_rad()[0], -kPi / 2);
  EXPECT_DOUBLE_EQ(p.phase_rad()[1], 3 * kPi / 4);
  EXPECT_DOUBLE_EQ(p.phase_rad()[2], kPi / 2);
  EXPECT_DOUBLE_EQ(p.frequency_hz(), 2.125);
  // The phase is an angle: pi * 1.5 and -pi/2 are the same velocity command.
  for (double t : {0.0, 0.1, 0.37}) {
    EXPECT_NEAR(p.velocity(t)[0], 15.0 * std::sin(2 * kPi * 2.125 * t + kPi * 1.5), 1e-12);
  }
}

TEST(UnlimitedGenes, AnyFiniteGeneDecodesInsideThePhysicalRanges) {
  std::mt19937 rng(99);
  std::uniform_real_distribution<double> wide(-7.0, 7.0);
  const double big = std::numeric_limits<double>::max();
  const std::vector<double> extremes = {1.0 + 1e-15, -1.0 - 1e-15, 2.0,   -2.0, 3.0, -3.0,
                                        1e6 + 0.3,   -1e15,        1e300, -big, big};
  const PatternRanges r = unlimited();
  for (int i = 0; i < 300; ++i) {
    Genome s{std::vector<double>(7)}, b{std::vector<double>(31)};
    for (double& g : s.genes) g = i < 11 ? extremes[i] : wide(rng);
    for (double& g : b.genes) g = i < 11 ? extremes[i] : wide(rng);
    const Pattern ps = Pattern::decode(PatternKind::sine, s, r);
    for (std::size_t c = 0; c < kChannels; ++c) {
      EXPECT_GE(ps.amplitude()[c], 0.0);
      EXPECT_LE(ps.amplitude()[c], r.amplitude_max);
      EXPECT_GE(ps.phase_rad()[c], -kPi);
      EXPECT_LE(ps.phase_rad()[c], kPi);
    }
    EXPECT_GE(ps.frequency_hz(), r.freq_min_hz * (1 - 1e-15));
    EXPECT_LE(ps.frequency_hz(), r.freq_max_hz * (1 + 1e-15));
    EXPECT_TRUE(std::isfinite(ps.velocity(0.3)[0]));
    const Pattern pb = Pattern::decode(PatternKind::bezier, b, r);
    EXPECT_GE(pb.period_s(), r.period_min_s);
    EXPECT_LE(pb.period_s(), r.period_max_s);
    for (std::size_t c = 0; c < kChannels; ++c)
      for (std::size_t k = 2; k < 8; ++k) {  // p1, p8 may exceed by the closure, as inside [-1, 1]
        EXPECT_LE(std::abs(pb.control_points()[c][k]), r.velocity_max);
      }
    EXPECT_TRUE(std::isfinite(pb.velocity(0.3)[1]));
  }
}

// Every gene decodes as its mirror image into [-1, 1] (its turn, for a phase): checked against
// the decoding of that image, for moderately large genes where the repeated mirroring of
// mirrored() is exact.
TEST(UnlimitedGenes, DecodeAsTheirMirrorImage) {
  std::mt19937 rng(123);
  std::uniform_real_distribution<double> wide(-9.0, 9.0);
  for (int i = 0; i < 200; ++i) {
    Genome s{std::vector<double>(7)}, image_s{std::vector<double>(7)};
    for (std::size_t k = 0; k < 7; ++k) {
      s.genes[k] = wide(rng);
      image_s.genes[k] = (k % 2 == 1 && k < 6) ? turned(s.genes[k]) : mirrored(s.genes[k]);
    }
    const Pattern p = Pattern::decode(PatternKind::sine, s, unlimited());
    const Pattern q = Pattern::decode(PatternKind::sine, image_s, {});
    for (std::size_t c = 0; c < kChannels; ++c) {
      EXPECT_NEAR(p.amplitude()[c], q.amplitude()[c], 1e-12);
      EXPECT_NEAR(p.phase_rad()[c], q.phase_rad()[c], 1e-12);
    }
    EXPECT_NEAR(p.period_s(), q.period_s(), 1e-12);

    Genome b{std::vector<double>(31)}, image_b{std::vector<double>(31)};
    for (std::size_t k = 0; k < 31; ++k) {
      b.genes[k] = wide(rng);
      image_b.genes[k] = mirrored(b.genes[k]);
    }
    const Pattern pb = Pattern::decode(PatternKind::bezier, b, unlimited());
    const Pattern qb = Pattern::decode(PatternKind::bezier, image_b, {});
    EXPECT_NEAR(pb.period_s(), qb.period_s(), 1e-12);
    for (std::size_t c = 0; c < kChannels; ++c)
      for (std::size_t k = 0; k < kBezierPoints; ++k)
        EXPECT_NEAR(pb.control_points()[c][k], qb.control_points()[c][k], 1e-11);
  }
}

// A small step of a gene is a small step of the pattern, across the bounds too (no jump where
// the mirror folds, no flat region where a mutation would do nothing).
TEST(UnlimitedGenes, DecodingIsContinuousAndNowhereFlat) {
  const double h = 1e-6;
  for (double g0 : {0.999, 1.0, 1.2, 2.9999, 3.0, -1.0, -1.7, -3.0, 5.0}) {
    for (std::size_t k = 0; k < 7; ++k) {
      Genome a{std::vector<double>(7, 0.1)}, b = a;
      a.genes[k] = g0;
      b.genes[k] = g0 + h;
      const Pattern pa = Pattern::decode(PatternKind::sine, a, unlimited());
      const Pattern pb = Pattern::decode(PatternKind::sine, b, unlimited());
      for (std::size_t c = 0; c < kChannels; ++c) {
        EXPECT_LT(std::abs(pa.velocity(0.05)[c] - pb.velocity(0.05)[c]), 1e-3)
            << "gene " << k << " at " << g0;
      }
      const std::size_t c = std::min<std::size_t>(k / 2, kChannels - 1);
      const double moved = k == 6       ? std::abs(pa.period_s() - pb.period_s())
                           : k % 2 == 0 ? std::abs(pa.amplitude()[c] - pb.amplitude()[c])
                                        : std::abs(pa.phase_rad()[c] - pb.phase_rad()[c]);
      EXPECT_GT(moved, 0.0) << "gene " << k << " at " << g0 << " does nothing";
    }
  }
}

// ---------------------------------------------------------------- bezier

TEST(BezierPattern, DecodesPeriod) {
  Genome g{std::vector<double>(31, 0.0)};
  g.genes[30] = -1.0;
  EXPECT_DOUBLE_EQ(Pattern::decode(PatternKind::bezier, g, {}).period_s(), 0.05);
  g.genes[30] = 1.0;
  EXPECT_DOUBLE_EQ(Pattern::decode(PatternKind::bezier, g, {}).period_s(), 2.0);
  g.genes[30] = 0.0;
  EXPECT_DOUBLE_EQ(Pattern::decode(PatternKind::bezier, g, {}).period_s(), 1.025);
  EXPECT_EQ(Pattern::decode(PatternKind::bezier, g, {}).kind(), PatternKind::bezier);
}

TEST(BezierPattern, HandComputedClosureAndValues) {
  // channel 0: q = 2, 5, 0 x6, -1, 4 -> p0 = p9 = 3, e = 5 - 1 - 6 = -2, p1 = 6, p8 = 0.
  Genome g{std::vector<double>(31, 0.0)};
  g.genes[0] = 0.2;
  g.genes[1] = 0.5;
  g.genes[8] = -0.1;
  g.genes[9] = 0.4;
  PatternRanges r;
  r.period_min_s = 1.0;
  r.period_max_s = 3.0;  // period gene 0 -> T = 2
  const Pattern p = Pattern::decode(PatternKind::bezier, g, r);
  ASSERT_DOUBLE_EQ(p.period_s(), 2.0);
  const auto& pts = p.control_points()[0];
  const double expected[10] = {3, 6, 0, 0, 0, 0, 0, 0, 0, 3};
  for (int k = 0; k < 10; ++k) EXPECT_NEAR(pts[k], expected[k], 1e-14) << "k=" << k;
  // B(1/2) = (3 * 1 + 6 * 9 + 3 * 1) / 2^9 = 60 / 512
  EXPECT_NEAR(p.velocity(1.0)[0], 0.1171875, 1e-13);
  EXPECT_NEAR(p.velocity(0.0)[0], 3.0, 1e-14);
  // One full period: T * mean(p) = 2 * 12 / 10
  EXPECT_NEAR(p.displacement(2.0)[0], 2.4, 1e-13);
  EXPECT_NEAR(p.displacement(-4.0)[0], -4.8, 1e-13);
  // Channels 1, 2 have all-zero genes: constant zero.
  EXPECT_EQ(p.velocity(0.7)[1], 0.0);
  EXPECT_EQ(p.displacement(0.7)[2], 0.0);
}

TEST(BezierPattern, ClosureLeavesClosedPolygonUnchanged) {
  // velocity_max 8, powers of two: q0 = q9 = 2, q1 = 4, q8 = 0 (q1 - q0 = q9 - q8 = 2).
  PatternRanges r;
  r.velocity_max = 8.0;
  Genome g{std::vector<double>(31, 0.0)};
  const double genes[10] = {0.25, 0.5, -0.75, 1.0, -1.0, 0.125, 0.375, -0.5, 0.0, 0.25};
  for (std::size_t c = 0; c < kChannels; ++c)
    for (int k = 0; k < 10; ++k) g.genes[10 * c + k] = genes[k] * (c == 1 ? -1.0 : 1.0);
  const Pattern p = Pattern::decode(PatternKind::bezier, g, r);
  for (std::size_t c = 0; c < kChannels; ++c)
    for (int k = 0; k < 10; ++k)
      EXPECT_EQ(p.control_points()[c][k], 8.0 * g.genes[10 * c + k]) << c << "," << k;
}

TEST(BezierPattern, ClosureMakesValueAndSlopeContinuous) {
  for (const Genome& g : bezier_genomes()) {
    const Pattern p = Pattern::decode(PatternKind::bezier, g, {});
    const double T = p.period_s();
    for (std::size_t c = 0; c < kChannels; ++c) {
      const auto& pts = p.control_points()[c];
      EXPECT_NEAR(pts[0], pts[9], 1e-12);
      EXPECT_NEAR(pts[1] - pts[0], pts[9] - pts[8], 1e-12);
      for (int k = 2; k < 8; ++k) EXPECT_EQ(pts[k], 10.0 * g.genes[10 * c + k]);
      // The curve end B(1) meets the start B(0).
      EXPECT_NEAR(bernstein(pts, 1.0), bernstein(pts, 0.0), 1e-12);
    }
    // Through the public API: value just before the boundary, and one-sided second-order
    // slopes on both sides (in curve units, dB/du = T dv/dt). A jump would blow up the left one.
    const double h = 1e-4 * T;
    const ChannelValues v0 = p.velocity(0.0), vb = p.velocity(T * (1.0 - 1e-9));
    const ChannelValues l1 = p.velocity(T - h), l2 = p.velocity(T - 2 * h);
    const ChannelValues r1 = p.velocity(h), r2 = p.velocity(2 * h);
    for (std::size_t c = 0; c < kChannels; ++c) {
      EXPECT_NEAR(vb[c], v0[c], 1e-5);
      const double left = T * (3 * v0[c] - 4 * l1[c] + l2[c]) / (2 * h);
      const double right = T * (-3 * v0[c] + 4 * r1[c] - r2[c]) / (2 * h);
      EXPECT_NEAR(left, right, 1e-2) << "channel " << c;
      EXPECT_NEAR(right, 9.0 * (p.control_points()[c][1] - p.control_points()[c][0]), 1e-2);
    }
  }
}

TEST(BezierPattern, VelocityAtZeroIsFirstControlPoint) {
  for (const Genome& g : bezier_genomes()) {
    const Pattern p = Pattern::decode(PatternKind::bezier, g, {});
    for (std::size_t c = 0; c < kChannels; ++c)
      EXPECT_DOUBLE_EQ(p.velocity(0.0)[c], p.control_points()[c][0]);
  }
}

TEST(BezierPattern, HornerAgreesWithBernstein) {
  for (const Genome& g : bezier_genomes()) {
    const Pattern p = Pattern::decode(PatternKind::bezier, g, {});
    const double T = p.period_s();
    for (int i = 0; i < 500; ++i) {
      const double u = i / 500.0;
      const ChannelValues v = p.velocity(u * T);
      for (std::size_t c = 0; c < kChannels; ++c)
        EXPECT_NEAR(v[c], bernstein(p.control_points()[c], u), 1e-9) << "u=" << u;
    }
  }
}

TEST(BezierPattern, EqualControlPointsGiveConstant) {
  Genome g{std::vector<double>(31, 0.3)};
  g.genes[30] = -0.6;
  const Pattern p = Pattern::decode(PatternKind::bezier, g, {});
  for (double t : {0.0, 0.01, 0.1234, 0.5, 3.3, -2.71}) {
    const ChannelValues v = p.velocity(t), d = p.displacement(t);
    for (std::size_t c = 0; c < kChannels; ++c) {
      EXPECT_NEAR(v[c], 3.0, 1e-12) << t;
      EXPECT_NEAR(d[c], 3.0 * t, 1e-12 * (1 + std::abs(t))) << t;
    }
  }
}

TEST(BezierPattern, PeriodicVelocity) {
  for (const Genome& g : bezier_genomes()) {
    const Pattern p = Pattern::decode(PatternKind::bezier, g, {});
    const double T = p.period_s();
    for (double frac : {0.0, 0.1, 0.5, 0.93}) {
      const double t = frac * T;
      const ChannelValues v = p.velocity(t);
      for (int k : {1, 2, 7, -1, -3}) {
        const ChannelValues w = p.velocity(t + k * T);
        for (std::size_t c = 0; c < kChannels; ++c) EXPECT_NEAR(v[c], w[c], 1e-9);
      }
    }
  }
}

TEST(BezierPattern, DisplacementMatchesNumericalIntegration) {
  for (const Genome& g : bezier_genomes()) {
    const Pattern p = Pattern::decode(PatternKind::bezier, g, {});
    const double T = p.period_s();
    // Grid points fall on the period boundaries (n multiple of 4 per period), where the curve is
    // only C1, so each Simpson panel stays inside one polynomial piece.
    const ChannelValues d = p.displacement(2.5 * T), dn = p.displacement(-1.5 * T);
    const ChannelValues d1 = p.displacement(0.37 * T), d2 = p.displacement(1.37 * T);
    for (std::size_t c = 0; c < kChannels; ++c) {
      const double scale = 10.0 * T;
      const double num = simpson(kVel(p), c, 0.0, 2.5 * T, 10000);
      EXPECT_NEAR(d[c], num, 1e-9 * std::max(scale, std::abs(num)));
      const double numn = -simpson(kVel(p), c, -1.5 * T, 0.0, 6000);
      EXPECT_NEAR(dn[c], numn, 1e-9 * std::max(scale, std::abs(numn)));
      // Each full period adds T * mean(p).
      double mean = 0.0;
      for (double pk : p.control_points()[c]) mean += pk / 10.0;
      EXPECT_NEAR(d2[c] - d1[c], T * mean, 1e-12 * scale);
    }
  }
}

TEST(BezierPattern, DisplacementDerivativeIsVelocity) {
  for (const Genome& g : bezier_genomes()) {
    const Pattern p = Pattern::decode(PatternKind::bezier, g, {});
    const double T = p.period_s(), h = 1e-5 * T;
    for (double frac : {0.2, 0.61, 1.9, -0.45}) {
      const double t = frac * T;
      const ChannelValues a = p.displacement(t - h), b = p.displacement(t + h);
      const ChannelValues v = p.velocity(t);
      for (std::size_t c = 0; c < kChannels; ++c) EXPECT_NEAR((b[c] - a[c]) / (2 * h), v[c], 1e-4);
    }
  }
}

}  // namespace
}  // namespace orni::evolve
