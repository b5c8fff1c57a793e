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

// Physical ranges the genes are scaled to. Documented in docs/simulation.md.
struct PatternRanges {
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

// A decoded pattern, in physical units. Cheap to copy; evaluation is allocation-free.
class Pattern {
 public:
  // Throws std::invalid_argument with a one-line reason for a wrong gene count or a gene that
  // is not finite or outside [-1, 1].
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
