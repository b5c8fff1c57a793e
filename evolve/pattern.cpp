#include "evolve/pattern.hpp"

#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

namespace orni::evolve {
namespace {

constexpr std::size_t kSineGenes = 2 * kChannels + 1;                // A, phi per channel + f
constexpr std::size_t kBezierGenes = kBezierPoints * kChannels + 1;  // 10 points per channel + T
constexpr std::size_t kDegree = kBezierPoints - 1;                   // degree-9 curve

constexpr double binomial(std::size_t n, std::size_t k) {
  double r = 1.0;
  for (std::size_t i = 1; i <= k; ++i)
    r = r * static_cast<double>(n - k + i) / static_cast<double>(i);
  return r;
}

// Gene g in [-1, 1] mapped to s(g) = (g + 1) / 2 in [0, 1].
double unit(double g) {
  return 0.5 * (g + 1.0);
}

// Ranges that would give a non-finite or non-positive period (division by zero downstream) are
// rejected like bad genes.
void check_ranges(PatternKind kind, const PatternRanges& r) {
  auto ok = [](double lo, double hi) {
    return std::isfinite(lo) && std::isfinite(hi) && lo > 0.0 && hi >= lo;
  };
  if (kind == PatternKind::sine) {
    if (!std::isfinite(r.amplitude_max) || r.amplitude_max < 0.0)
      throw std::invalid_argument("pattern ranges: amplitude_max must be finite and >= 0");
    if (!ok(r.freq_min_hz, r.freq_max_hz))
      throw std::invalid_argument("pattern ranges: need 0 < freq_min_hz <= freq_max_hz");
  } else {
    if (!std::isfinite(r.velocity_max) || r.velocity_max < 0.0)
      throw std::invalid_argument("pattern ranges: velocity_max must be finite and >= 0");
    if (!ok(r.period_min_s, r.period_max_s))
      throw std::invalid_argument("pattern ranges: need 0 < period_min_s <= period_max_s");
  }
}

}  // namespace

std::string_view to_string(PatternKind kind) {
  switch (kind) {
    case PatternKind::sine:
      return "sine";
    case PatternKind::bezier:
      return "bezier";
  }
  throw std::invalid_argument("unknown PatternKind value");
}

PatternKind pattern_kind_from_string(std::string_view name) {
  if (name == "sine") return PatternKind::sine;
  if (name == "bezier") return PatternKind::bezier;
  throw std::invalid_argument("unknown pattern '" + std::string(name) +
                              "' (expected sine or bezier)");
}

std::size_t gene_count(PatternKind kind) {
  return kind == PatternKind::sine ? kSineGenes : kBezierGenes;
}

double reflect_gene(double g) {
  if (g >= -1.0 && g <= 1.0) return g;
  double r = std::fmod(g + 1.0, 4.0);  // in (-4, 4)
  if (r < 0.0) r += 4.0;               // in [0, 4]
  return r <= 2.0 ? r - 1.0 : 3.0 - r;
}

double wrap_gene(double g) {
  if (g >= -1.0 && g <= 1.0) return g;
  return std::remainder(g, 2.0);  // g - 2 n, n the nearest integer to g / 2: exact
}

Pattern Pattern::decode(PatternKind kind, const Genome& genome, const PatternRanges& ranges) {
  if (!valid_gene_limit(ranges.gene_limit))
    throw std::invalid_argument("pattern ranges: gene_limit must be >= 1 (or no limit)");
  if (const std::string why = validate(genome, gene_count(kind), ranges.gene_limit); !why.empty()) {
    throw std::invalid_argument(why);
  }
  check_ranges(kind, ranges);
  const auto& g = genome.genes;
  Pattern p;
  p.kind_ = kind;

  if (kind == PatternKind::sine) {
    // genes[2c]   -> amplitude A_c = amplitude_max * s(reflect(g)), in [0, amplitude_max].
    // genes[2c+1] -> phase phi_c = pi * wrap(g), in [-pi, pi] rad.
    // genes[6]    -> frequency f = freq_min + s(reflect(g)) * (freq_max - freq_min); period 1/f.
    for (std::size_t c = 0; c < kChannels; ++c) {
      p.amplitude_[c] = ranges.amplitude_max * unit(reflect_gene(g[2 * c]));
      p.phase_rad_[c] = std::numbers::pi * wrap_gene(g[2 * c + 1]);
    }
    const double f = ranges.freq_min_hz + unit(reflect_gene(g[2 * kChannels])) *
                                              (ranges.freq_max_hz - ranges.freq_min_hz);
    p.period_s_ = 1.0 / f;
    return p;
  }

  // bezier: genes[10c + k] -> raw control point q_k = velocity_max * reflect(g) (k = 0..9).
  //         genes[30]      -> period T = period_min + s(reflect(g)) * (period_max - period_min).
  p.period_s_ = ranges.period_min_s + unit(reflect_gene(g[kBezierPoints * kChannels])) *
                                          (ranges.period_max_s - ranges.period_min_s);
  for (std::size_t c = 0; c < kChannels; ++c) {
    std::array<double, kBezierPoints> q{};
    for (std::size_t k = 0; k < kBezierPoints; ++k) {
      q[k] = ranges.velocity_max * reflect_gene(g[kBezierPoints * c + k]);
    }
    // Closure, so the repeated curve is continuous in value and slope at the period boundary:
    // B(0) = B(1) needs p0 = p9, B'(0) = B'(1) needs p1 - p0 = p9 - p8. Take p0 = p9 = mean of
    // q0, q9, then spread the slope mismatch e = q1 + q8 - 2 p0 evenly over q1 and q8 (the
    // least-squares correction given p0). p2..p7 are q2..q7 unchanged. An already-closed q is
    // left as is (e = 0). p1 and p8 may leave [-velocity_max, velocity_max] slightly (by at most
    // velocity_max): accepted: the actuators' force or torque limit bounds what the wing follows.
    auto& pts = p.points_[c];
    pts = q;
    const double p0 = 0.5 * (q[0] + q[kDegree]);
    const double e = q[1] + q[kDegree - 1] - 2.0 * p0;
    pts[0] = p0;
    pts[kDegree] = p0;
    pts[1] = q[1] - 0.5 * e;
    pts[kDegree - 1] = q[kDegree - 1] - 0.5 * e;
    // Power basis B(u) = sum_j a_j u^j with a_j = C(9,j) sum_{k<=j} (-1)^(j-k) C(j,k) p_k, so the
    // hot path is one Horner loop per channel.
    for (std::size_t j = 0; j <= kDegree; ++j) {
      double sum = 0.0;
      for (std::size_t k = 0; k <= j; ++k) {
        const double sign = ((j - k) % 2 == 0) ? 1.0 : -1.0;
        sum += sign * binomial(j, k) * pts[k];
      }
      p.poly_[c][j] = binomial(kDegree, j) * sum;
    }
  }
  return p;
}

namespace {

// Curve parameter u = frac(t / T) in [0, 1) by true modulo (negative t included), and the
// number n = floor(t / T) of whole periods, so t = T (n + u).
struct Phase {
  double n;
  double u;
};

Phase split_period(double t_s, double period_s) {
  const double x = t_s / period_s;
  double n = std::floor(x);
  double u = x - n;
  if (u >= 1.0) {  // rounding of a tiny negative x
    u = 0.0;
    n += 1.0;
  }
  return {n, u};
}

}  // namespace

ChannelValues Pattern::velocity(double t_s) const {
  ChannelValues v{};
  if (kind_ == PatternKind::sine) {
    // v_c(t) = A_c sin(2 pi f t + phi_c)
    const double omega = 2.0 * std::numbers::pi / period_s_;
    for (std::size_t c = 0; c < kChannels; ++c) {
      v[c] = amplitude_[c] * std::sin(omega * t_s + phase_rad_[c]);
    }
    return v;
  }
  // B(u) by Horner on the power basis.
  const double u = split_period(t_s, period_s_).u;
  for (std::size_t c = 0; c < kChannels; ++c) {
    const auto& a = poly_[c];
    double b = a[kDegree];
    for (std::size_t j = kDegree; j-- > 0;) b = b * u + a[j];
    v[c] = b;
  }
  return v;
}

ChannelValues Pattern::displacement(double t_s) const {
  ChannelValues d{};
  if (kind_ == PatternKind::sine) {
    // integral_0^t A sin(w s + phi) ds = A / w (cos(phi) - cos(w t + phi)), exact for any t.
    const double omega = 2.0 * std::numbers::pi / period_s_;
    for (std::size_t c = 0; c < kChannels; ++c) {
      d[c] =
          amplitude_[c] / omega * (std::cos(phase_rad_[c]) - std::cos(omega * t_s + phase_rad_[c]));
    }
    return d;
  }
  // integral_0^t B = T (n * integral_0^1 B du + integral_0^u B du) with t = T (n + u); valid for
  // negative t too (n < 0). integral_0^1 B du is the mean of the control points;
  // integral_0^u B du = sum_j a_j u^(j+1) / (j+1), by Horner.
  const auto [n, u] = split_period(t_s, period_s_);
  for (std::size_t c = 0; c < kChannels; ++c) {
    double mean = 0.0;
    for (double pk : points_[c]) mean += pk;
    mean /= static_cast<double>(kBezierPoints);
    const auto& a = poly_[c];
    double s = a[kDegree] / static_cast<double>(kDegree + 1);
    for (std::size_t j = kDegree; j-- > 0;) s = s * u + a[j] / static_cast<double>(j + 1);
    d[c] = period_s_ * (n * mean + s * u);
  }
  return d;
}

Genome scaled_genome(PatternKind kind, Genome g, double f) {
  if (!(f > 0.0 && f <= 1.0)) {
    throw std::invalid_argument("scaled_genome: the factor " + std::to_string(f) +
                                " is outside (0, 1]");
  }
  if (kind == PatternKind::sine) {
    for (std::size_t c = 0; c < kChannels && 2 * c < g.genes.size(); ++c) {
      g.genes[2 * c] = f * (reflect_gene(g.genes[2 * c]) + 1) - 1;
    }
  } else {
    for (std::size_t i = 0; i < kBezierPoints * kChannels && i < g.genes.size(); ++i) {
      g.genes[i] = f * reflect_gene(g.genes[i]);
    }
  }
  return g;
}

}  // namespace orni::evolve
