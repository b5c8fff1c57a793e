// The limits file: what servo calibration found on one rig (per channel min, max, rest, max
// speed, the margins and how each limit was found) and, when the load cell was calibrated, its
// gain and offset per axis. TOML, written by `orni calibrate`, read by every command that drives
// a rig. It names the rig it belongs to, and carries the CRC-32 of its channel limits exactly as
// the firmware computes it (proto::limits_crc32), so the host can check that the rig enforces these
// very limits (config key limits_crc32) and that the file was not damaged.
//
//   [rig]
//   id = 1
//   tick_us = 1000
//   calibrated_utc = "2026-12-13T23:30:00Z"
//   limits_crc32 = 0x1234ABCD
//   [[channel]]                  # three of them, in order 0, 1, 2
//   min_pulse_us = 1130
//   max_pulse_us = 1870
//   rest_pulse_us = 1500
//   max_speed_us_per_s = 4800
//   margin_us = 30               # backed off this far from where travel ended
//   speed_fraction = 0.8         # max speed = this x the speed measured
//   min_found_by = "force"       # force | feedback | ceiling (the configured outer bound)
//   max_found_by = "force"
//   end_min_us = 1100            # where travel was seen to end (0: not reached)
//   end_max_us = 1900
//   measured_speed_us_per_s = 6000
//   [loadcell]                   # optional
//   gain_uN_per_count = [1000, 1000, 1000]
//   offset_counts = [1200, -800, 3500]
//   mass_g = 200
//   [loadcell_noise]             # optional: the bring-up's liveness check, the stand unloaded
//   samples = 1000               # per axis
//   mean_counts = [1201.4, -799.2, 5461.0]  # raw counts (the amplifier's zero and the weight)
//   sd_counts = [3.02, 2.97, 3.05]          # the noise
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "protocols/contract.hpp"

namespace orni::rig {

// How calibration found a channel's end of travel: by the force on the stand, by the servo's
// position feedback, or not at all (the configured outer bound, the ceiling).
enum class FoundBy { force, feedback, ceiling };
// "force", "feedback", "ceiling": the limits file's words.
std::string_view to_string(FoundBy f);
std::optional<FoundBy> found_by_from_string(std::string_view word);

struct ChannelCalibration {
  proto::ChannelLimits limits;
  double margin_us = 0;
  double speed_fraction = 0;
  FoundBy min_found_by = FoundBy::ceiling;
  FoundBy max_found_by = FoundBy::ceiling;
  std::int32_t end_min_us = 0;
  std::int32_t end_max_us = 0;
  double measured_speed_us_per_s = 0;
};

struct LoadCellCalibration {
  std::array<std::int32_t, 3> gain_uN_per_count = {0, 0, 0};
  std::array<std::int32_t, 3> offset_counts = {0, 0, 0};
  double mass_g = 0;
};

// The load cell's noise at rest, unloaded, per axis (orni rig bringup, step loadcell).
struct LoadCellNoise {
  std::uint32_t samples = 0;
  std::array<double, 3> mean_counts = {0, 0, 0};
  std::array<double, 3> sd_counts = {0, 0, 0};
};

struct Limits {
  std::uint32_t rig_id = 0;
  std::uint32_t tick_us = 1000;
  std::string calibrated_utc;
  std::array<ChannelCalibration, 3> channel;
  std::optional<LoadCellCalibration> loadcell;
  std::optional<LoadCellNoise> loadcell_noise;

  // proto::limits_crc32 of the channel limits.
  std::uint32_t crc32() const;
  // A firmware configuration with these limits (and load-cell calibration, when present) over
  // `base` (force limits, watchdog, sample rate, and gains/offsets when the file has none).
  proto::Config apply_to(proto::Config base) const;
};

// Throws std::invalid_argument with one line naming the file and what is wrong: not a regular
// file (looked at before it is opened, so a FIFO never blocks), a missing, unknown or mistyped
// key (an integer key takes only a TOML integer, 1200.0 is refused; a number key only a finite
// number, inside its range: margin_us 0..2000, speed_fraction (0, 1], measured speed 0..1e7,
// mass_g 0.001..1e6, noise samples 1..1e9, sd_counts 0..1e7), a limit the firmware would refuse, a CRC that does not match the values.
Limits load_limits(const std::string& path);
// The same checks on TOML text (a journal's stored copy of the limits file); `name` stands for
// the file in messages.
Limits parse_limits(const std::string& text, const std::string& name);
// TOML text of a limits file (with its CRC). Every string value is written by toml++'s own
// serializer, so whatever it holds (quotes, newlines, backslashes, brackets, any Unicode) reads
// back as exactly that string and never as more keys or tables; a string that is not UTF-8
// (which TOML cannot hold) throws std::invalid_argument instead of being written altered.
std::string format_limits(const Limits& l);
// Writes atomically (temp file, fsync, rename): an existing file is replaced whole or not at all.
void save_limits(const std::string& path, const Limits& l);
// Throws std::invalid_argument unless the file is for this rig and this tick.
void check_limits_match(const Limits& l, const std::string& path, std::uint32_t rig_id,
                        std::uint32_t tick_us);

}  // namespace orni::rig
