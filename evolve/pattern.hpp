// Wing-beat patterns: decode a genome into a periodic velocity command per actuator channel.
//
// Every model has three actuator channels (three rotation axes of a directly actuated wing, or
// three linear actuators of a cable-actuated wing); the four wings are mirror images and share
// the same three commands. A pattern maps time t_s to one velocity per channel, in the unit of
// the channel: rad/s for the direct model, m/s for the cable model.
#pragma once

#include <array>
#include <cstddef>
#include <string>
#include <string_view>

#include "evolve/genome.hpp"

namespace orni::evolve {

inline constexpr std::size_t kChannels = 3;
inline constexpr std::size_t kBezierPoints = 10;

using ChannelValues = std::array<double, kChannels>;

enum class PatternKind { sine, bezier };

std::string_view to_string(PatternKind kind);
// Throws std::invalid_argument naming the bad value.
PatternKind pattern_kind_from_string(std::string_view name);

// Physical ranges the genes are scaled to, and the genes' own limit. Documented in
// docs/simulation.md.
struct PatternRanges {
  // Genes decode() accepts: finite and within [-gene_limit, gene_limit]. 1 (the default) for
  // the cable models, whose genes the paper limits to +-1; kNoGeneLimit for the direct model,
  // whose genes it does not limit. Must agree with the GA's GaConfig::gene_limit (the presets
  // set both). Whatever the limit, every decoded value stays in the ranges below: a gene
  // outside [-1, 1] decodes as its reflection into [-1, 1] (phase genes: its wrap, the phase
  // being an angle); see decode().
  double gene_limit = 1.0;
  // sine: v_c(t) = A_c sin(2 pi f t + phi_c)
  double amplitude_max = 20.0;  // A_c in [0, amplitude_max], channel unit
  double freq_min_hz = 0.25;    // f in [freq_min_hz, freq_max_hz]
  double freq_max_hz = 4.0;
  // bezier: 10 control points per channel in [-velocity_max, velocity_max], one period
  double velocity_max = 10.0;  // channel unit
  double period_min_s = 0.05;
  double period_max_s = 2.0;
};

// Genes a pattern needs: sine 3*2 + 1 = 7, bezier 3*10 + 1 = 31.
std::size_t gene_count(PatternKind kind);

// How decode() reads a gene outside [-1, 1] (both the identity inside it, bit for bit):
// reflect_gene mirrors it into [-1, 1] at the bounds (a triangle wave of period 4), for
// amplitude, frequency, period and control-point genes; wrap_gene shifts it by whole turns,
// g - 2 round(g / 2), for phase genes. Anything that reads genes linearly (as A = amax (g+1)/2)
// must apply these first.
double reflect_gene(double g);
double wrap_gene(double g);

// The genome whose motion is `f` times g's about rest (f in (0, 1]): the genes that set the
// motion's size scaled (sine amplitude A = amax (g + 1) / 2, Bezier control-point velocities
// q = vmax g; reflected first, so a gene beyond [-1, 1] scales as the motion it really makes),
// frequency, period and phases kept. What the scale policy played (TableBuild::scale) as a
// genome of its own: built into a table, it fits where the scaled one did. Throws
// std::invalid_argument for f outside (0, 1].
Genome scaled_genome(PatternKind kind, Genome g, double f);

// A decoded pattern, in physical units. Cheap to copy; evaluation is allocation-free.
class Pattern {
 public:
  // Throws std::invalid_argument with a one-line reason for a wrong gene count, a gene that is
  // not finite or outside [-ranges.gene_limit, ranges.gene_limit], or unusable ranges.
  //
  // Genes inside [-1, 1] decode linearly (below, and docs/simulation.md). Any other finite gene
  // (the direct model's genes are not limited) decodes as reflect(g), its mirror image into
  // [-1, 1] at the bounds (a triangle wave of period 4: reflect(1.5) = 0.5, reflect(-1.5) =
  // -0.5, reflect(3.2) = -0.8), except a phase gene, which decodes as wrap(g) = g - 2 round(g/2)
  // (phi = pi g is an angle: pi * 1.5 is -pi/2). So every decoded amplitude, frequency, period
  // and control point stays in its preset range, the map is continuous (a small mutation is a
  // small change), every gene value counts (no flat region where mutations do nothing, as
  // clamping in the decoder would make), and genomes inside [-1, 1] decode exactly as before.
  static Pattern decode(PatternKind kind, const Genome& genome, const PatternRanges& ranges);

  PatternKind kind() const { return kind_; }
  double period_s() const { return period_s_; }
  double frequency_hz() const { return 1.0 / period_s_; }

  // Velocity command per channel at time t_s (any t_s, the pattern is periodic).
  ChannelValues velocity(double t_s) const;

  // Position reached by integrating velocity() from 0 to t_s, per channel (exact, closed form).
  ChannelValues displacement(double t_s) const;

  // sine only: A_c and phi_c (rad) per channel.
  const ChannelValues& amplitude() const { return amplitude_; }
  const ChannelValues& phase_rad() const { return phase_rad_; }
  // bezier only: the closed control polygon actually used per channel (after closure).
  const std::array<std::array<double, kBezierPoints>, kChannels>& control_points() const {
    return points_;
  }

 private:
  PatternKind kind_ = PatternKind::sine;
  double period_s_ = 1.0;
  ChannelValues amplitude_{};
  ChannelValues phase_rad_{};
  std::array<std::array<double, kBezierPoints>, kChannels> points_{};
  // Power-basis coefficients of B(u) per channel, for Horner evaluation on the hot path.
  std::array<std::array<double, kBezierPoints>, kChannels> poly_{};
};

}  // namespace orni::evolve
