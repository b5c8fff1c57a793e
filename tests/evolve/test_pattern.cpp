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
