// One trial on the load-cell stand: the candidate's table played for a whole number of flap
// cycles and scored from the measured force. The trial protocol, in order:
//
//   1. the rig must be idle and fault-free; the load cell is read at rest (baseline) and
//      checked: a stuck cell (exactly constant counts) stops the run, a baseline drifted beyond
//      `tare_drift_limit_N` from the session's tare stops it (a damaged gauge, a loose mount);
//   2. upload the table (the host has checked it against the limits; the firmware checks again);
//   3. arm, run ramp-in + settle + measure cycles + ramp-out, capturing the stream;
//   4. when the player is done (back to armed), disarm; a fault, a lost link or a timeout on the
//      way aborts the trial (the firmware has already stopped or parked the servos);
//   5. score: the cycle-averaged vertical force over the measured cycles, minus the baseline,
//      with the spread over cycles, the peaks and the samples lost; a cell that sticks in the
//      measured window (a run of identical samples starting there) or loses too many samples
//      aborts the trial instead: nothing measured on a faulty cell is ever scored;
//   6. cool down, longer the harder the servos worked.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "rig/session.hpp"
#include "rig/trial_record.hpp"
#include "rig/trial_table.hpp"

namespace orni::rig {

struct TrialSpec {
  int ramp_in_cycles = 1;
  int settle_cycles = 1;    // steady cycles played before the measured ones
  int measure_cycles = 3;
  int ramp_out_cycles = 1;
  int baseline_samples = 100;        // at rest, before the trial
  double tare_drift_limit_N = 0.25;  // |baseline| beyond this on any axis stops the run
  double lateral_penalty = 0;        // fitness -= this x mean lateral force magnitude (N)
  double max_lost_fraction = 0.05;   // more samples lost in the measured window: aborted
  // A run of this many identical samples (all three axes) that starts in the measured window
  // (it is followed into the ramp-out) is a stuck cell: the trial is aborted, never scored, and
  // the run pauses. A live 24-bit cell never repeats itself 20 times. At rest, a baseline of at
  // least this many samples, all identical, is a stuck cell too.
  int stuck_samples = 20;
  // Cool-down after a trial: cooldown_per_duty_s x duty x trial seconds, clamped, where duty is
  // the mean commanded servo speed over the trial as a fraction of the slew limit.
  double cooldown_per_duty_s = 1.0;
  double cooldown_min_s = 0.0;
  double cooldown_max_s = 30.0;
};

struct TrialResult {
  TrialOutcome outcome = TrialOutcome::aborted;
  std::string reason;             // refused / aborted: why (one line)
  proto::FaultCode fault = proto::FaultCode::none;  // aborted by a rig fault: which
  bool link_lost = false;
  bool pause_run = false;         // the run must stop for a person (see run_trial)
  double fitness_N = 0;           // scored: mean vertical force over the measured cycles
  std::array<double, 3> baseline_N = {0, 0, 0};
  std::array<double, 3> mean_force_N = {0, 0, 0};   // baseline removed
  std::array<double, 3> peak_force_N = {0, 0, 0};   // signed, largest magnitude, baseline removed
  std::vector<double> cycle_mean_z_N;               // one per measured cycle
  double spread_z_N = 0;          // standard deviation of the cycle means
  double lateral_N = 0;           // mean |(x, y)| over the measured cycles
  std::uint64_t samples_lost = 0;  // seq gaps over the whole trial
  std::size_t samples_measured = 0;
  // The scored window, sample indices [measured_begin, measured_end); -1 before scoring.
  std::int64_t measured_begin = -1;
  std::int64_t measured_end = -1;
  double duty = 0;
  double cooldown_s = 0;
  double duration_s = 0;          // host time of the trial (the session's clock), cool-down excluded
  std::vector<RigSample> samples; // everything captured
  std::vector<RigEvent> events;
  std::vector<RigFault> faults;
};

// Runs one trial; never throws for what the rig does. `pause_run` in the result says the run
// cannot go on without a person (stuck load cell, tare drift, an e-stop, an over-force trip, a
// protocol or internal fault): the evaluator then pauses it. Does not sleep the cool-down when
// `sleep_cooldown` is false (tests).
TrialResult run_trial(Session& session, const TableBuild& table, const TrialSpec& spec,
                      std::uint32_t sample_rate_hz, const std::array<proto::ChannelLimits, 3>& limits,
                      bool sleep_cooldown = true);

// Step 5 of the protocol, the scoring, from what a played trial captured: `r.samples`,
// `r.events` (the steady phase's start) and `r.baseline_N`, for a table of period `period_s`
// played at `sample_rate_hz`. A pure function (no session, no clock): it fills the measured
// window, the forces, the cycle means and their spread, the lateral force, the samples measured,
// the fitness and the duty (busiest channel's mean commanded speed over its slew limit), or
// returns why the trial cannot be scored (no steady phase, a period that is not whole samples,
// a stuck cell in the window, which also sets `pause_run`, or too many samples lost).
std::optional<std::string> score_trial(TrialResult& r, const TrialSpec& spec, double period_s,
                                       std::uint32_t sample_rate_hz,
                                       const std::array<proto::ChannelLimits, 3>& limits);

// Binary forms for the journal (docs/rig.md, "Trial records"): little-endian; table: u16 pulses
// sample-major (3 per sample); samples (journal schema 3): per sample u32 index, u16 seq,
// 3 x i16 force mN, 3 x u16 commanded us, 3 x u16 measured us (0: none), 24 bytes. Schema 2's
// 18-byte records without the measured positions are refused with the journal.
inline constexpr std::size_t kSampleRecordBytes = 24;
std::string encode_table(const Table& t);
std::string encode_samples(const std::vector<RigSample>& s);
// Throws std::invalid_argument for a blob that is not whole records.
std::vector<RigSample> decode_samples(const std::string& blob);
// A sample's trial phase: "armed" (before the ramp-in), "ramp-in", "settle" (steady, before the
// measured cycles), "measured" (in [measured_begin, measured_end)), "steady" (after them, e.g.
// an aborted trial's), "ramp-out", "done"; from the trial's phase events.
std::string_view sample_phase(const RigSample& x, const std::vector<RigEvent>& events,
                              std::int64_t measured_begin, std::int64_t measured_end);
// The trial's figures as one JSON object (for the journal's summary column).
std::string summary_json(const TrialResult& r, const TableBuild& table);

}  // namespace orni::rig
