// Calibration of a rig through a Session: the servo channels' safe travel and speed (the limits
// file, rig/limits.hpp) and the load cell's gain and zero per axis. Both run on the real rig
// and on the simulated one alike; the algorithm, every default and what aborts are in
// docs/rig.md, "Calibration".
//
// Servos, per channel in turn, each direction from rest: jog outward in small steps, and after
// each step (settled) compare the load cell with the baseline taken at rest and, where the
// channel reports its position, the measured position with the commanded one. The end of travel
// is where the force rises past the threshold ("force") or the horn stops following
// ("feedback"); the limit is that end backed off by the margin. Reaching the plan's outer bound
// (the absolute range, or the travel ceiling) without an end gives a "ceiling" limit at that
// bound. Then a step response across the found travel measures the speed each channel really
// reaches; its slew limit is set to a fraction of it. Anomalies abort at once: the servos are
// jogged back to rest when the link is alive, the rig is disarmed, and CalibrationError says why
// in one line.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "rig/limits.hpp"
#include "rig/session.hpp"

namespace orni::rig {

struct CalibrationError : std::runtime_error {
  using std::runtime_error::runtime_error;
};
// The operator stopped the calibration (Ctrl-C): the servos are back at rest, the rig disarmed
// with its previous configuration, and nothing was found.
struct CalibrationInterrupted : CalibrationError {
  using CalibrationError::CalibrationError;
};

// Every number of a servo calibration. Times are rig time; sample counts follow from them at
// the rig's load-cell stream rate.
struct CalibrationPlan {
  // travel
  std::int32_t range_min_us = 1000;  // the absolute range: nothing outside is ever commanded
  std::int32_t range_max_us = 2000;
  std::array<std::int32_t, 3> rest_us = {1500, 1500, 1500};
  std::int32_t step_us = 5;              // one jog step outward
  std::int32_t jog_speed_us_per_s = 250; // speed of a step outward
  std::int32_t move_speed_us_per_s = 1000;  // back to rest and within found travel; also the
                                            // firmware's slew limit while searching
  double settle_ms = 20;   // after a step, before averaging
  double average_ms = 10;  // samples averaged at each step (and for the baseline)
  // end of travel
  double force_threshold_N = 0.1;         // |force - baseline at rest| above this: an end
  std::int32_t follow_tolerance_us = 15;  // |measured - commanded| above this: an end
  // the result
  std::int32_t margin_us = 30;     // limit = end of travel backed off by this
  double speed_fraction = 0.8;     // slew limit = this x the speed measured
  double speed_span_fraction = 0.8;  // the step response spans this part of the found travel
  // speed of a channel without position feedback (us/s, from its datasheet); 0: refuse it
  std::array<double, 3> given_speed_us_per_s = {0, 0, 0};
  // hard ceilings during calibration
  double ceiling_force_N = 1.0;  // a settled reading this far from the baseline: abort
  // The stand's load-cell rating: no firmware trip is ever set above it (the probes below run
  // under it).
  double stand_rating_N = 20.0;
  // The firmware's over-force trip (any axis, from the tare at rest) while searching and during
  // the step responses. The host's ceiling reads only settled samples and so leaves out the
  // stand force of the wings' own motion; the trips must sit above that force, which depends on
  // the ornithopter and the servos (a direct-drive flap loads the stand with ~3 N per 1 us step,
  // the cable-Bezier linkage with ~0.1 N at 1000 us/s but ~4 N in a step at top speed). So they
  // are derived: the force ceiling plus trip_headroom x the peak force of a probe of the motion
  // near rest (each channel out +-probe_us and back at the move speed before the search; out
  // +-probe_step_us at the speed ceiling, within the found travel, before the step responses),
  // never above the stand's rating. > 0: the trip as given instead.
  double trip_headroom = 2.0;
  std::int32_t probe_us = 20;
  std::int32_t probe_step_us = 200;
  double search_trip_force_N = 0;
  double step_trip_force_N = 0;
  std::int32_t ceiling_speed_us_per_s = 10000; // the fastest any servo is driven (step response)
  std::int32_t ceiling_travel_us = 500;        // the farthest from rest a search goes
  // anomalies
  double stuck_window_ms = 200;    // identical load-cell readings this long: stuck
  double sample_timeout_ms = 250;  // no sample this long: missing
  double timeout_slack_ms = 500;   // a jog not done this long after it should be: stuck
  // for a rig that has no committed configuration yet
  std::int32_t nominal_gain_uN_per_count = 1000;  // load-cell gain until it is calibrated
  std::int32_t sample_rate_hz = 1000;
  std::int32_t watchdog_timeout_ms = 200;
  double trial_force_limit_N = 20.0;  // the force limit committed with the found limits
};

// Throws std::invalid_argument with one line naming the first number that does not fit.
void check_plan(const CalibrationPlan& p);
// What `orni calibrate servos --dry-run` prints: the plan, step by step, with its numbers and
// the longest it can take. Moves nothing.
std::vector<std::string> describe_plan(const CalibrationPlan& p);

using Progress = std::function<void(const std::string& line)>;

// Calibrates the three servo channels of a connected, idle, fault-free rig and leaves it idle
// with the found limits committed (and so stored by its firmware). Throws CalibrationError; when
// `*interrupt` turns true (Ctrl-C) it stops within a jog, brings the servos back to rest,
// disarms, puts the rig's previous configuration back and throws CalibrationInterrupted.
Limits calibrate_servos(Session& s, const CalibrationPlan& p, const Progress& progress = {},
                        const std::atomic<bool>* interrupt = nullptr);

// Load-cell calibration: the mass's weight along +x, +y, then -z (hanging), one at a time.
inline constexpr std::array<int, 3> kLoadSign = {+1, +1, -1};
enum class LoadStep { place, remove };
// Asks the operator to place or remove the mass on one axis (sign: the direction it pulls the
// stand) and returns when done; throwing aborts the calibration.
using Operator = std::function<void(int axis, int sign, LoadStep step, double mass_g)>;

struct LoadcellPlan {
  double mass_g = 200;
  double settle_ms = 1000;        // after the operator is done, before averaging (a hung mass swings)
  double average_ms = 500;
  double zero_tolerance = 0.02;   // the zero after removal, as a fraction of the mass's reading
  double min_response_counts = 50;  // a reading smaller than this: the mass was not placed
  std::int32_t probe_gain_uN_per_count = 1000;  // while measuring: the stream reads counts
  double gravity_mps2 = 9.80665;  // standard gravity (local g differs by up to 0.3 %)
  double stuck_window_ms = 200;
  double sample_timeout_ms = 250;
  // The configuration committed with the gains when the rig has none (e.g. a limits file's).
  std::optional<proto::Config> base;
};

// Tare, then the mass on each axis: counts per newton and the zero (counts at rest, the
// ornithopter mounted) per axis, committed into the rig's configuration. Throws
// CalibrationError (and restores the rig's previous configuration when it can).
LoadCellCalibration calibrate_loadcell(Session& s, const LoadcellPlan& p, const Operator& op,
                                       const Progress& progress = {});

// The load cell at rest, unloaded (`orni rig bringup`, step loadcell): `samples` readings per
// axis in counts (the zero found as calibrate_loadcell finds it, at the probe gain), the rig's
// configuration put back after. Per axis the mean and standard deviation, in counts, and
// whether every reading was the same (a stuck amplifier: a live 24-bit cell never repeats
// itself for long), and whether it converts at all: the offsets are then moved by 100 counts,
// and an axis whose reading does not follow gets no fresh conversions (the firmware streams its
// last reading: a dead amplifier). A rig without configuration is read at nominal_config().
// Throws CalibrationError when the rig is not idle or sends no stream.
struct LoadcellCheck {
  LoadCellNoise noise;
  std::array<bool, 3> stuck = {false, false, false};
  std::array<bool, 3> converts = {true, true, true};
};
LoadcellCheck check_loadcell(Session& s, const LoadcellPlan& p, std::size_t samples);

// A configuration for a rig that has none: the plan's nominal load-cell gain, zero offsets, its
// trial force limit, watchdog and sample rate (what a limits file is committed over), and as
// channel limits the absolute range, rest and move speed the servo search starts from.
proto::Config nominal_config(const CalibrationPlan& p = {});

// Commits a limits file's limits (over the rig's configuration, or the plan's defaults when it
// has none) and checks that the rig then reports the file's limits_crc32. Throws
// std::invalid_argument when the file is for another rig or tick (check_limits_match),
// CalibrationError when the rig refuses it or reports another CRC.
void upload_limits(Session& s, const Limits& l, const std::string& path,
                   const CalibrationPlan& defaults = {});

// The host's check of a trial table against a limits file, as the firmware will check it:
// nullopt when it fits, else the reason, e.g. "outside-limits (channel 1, sample 5)".
std::optional<std::string> table_violation(const Limits& l, const Table& t,
                                           std::uint8_t channels = 3);

}  // namespace orni::rig
