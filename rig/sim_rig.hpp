// The simulated rig: the real firmware core (fw::Core, compiled for the host) against a
// simulated plant — the ornithopter of a sim preset clamped to the test stand (sim::StandPlant),
// three simulated hobby servos and a simulated 3-axis load cell — served on any drivers::Link.
// `orni rig-sim` wraps it; tests drive it tick by tick.
//
// Time: the firmware's clock is the simulation's (tick_us per tick, exactly); run() paces ticks
// against the wall clock at `speed` times real time, and stamps frames that arrive between two
// ticks with the interpolated simulation time. What is hidden from the host (the true servo
// stops, speeds and load-cell gain) lives here and nowhere in the firmware.
//
// Threading: one thread drives a SimRig (tick, pump, run); request_stop() may be called from any
// thread or a signal handler.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "drivers/link.hpp"
#include "rig/candump_log.hpp"
#include "firmware/core.hpp"
#include "sim/presets.hpp"
#include "sim/stand.hpp"

namespace orni::rig {

// One hobby servo, position-commanded by a pulse width, driving one plant channel (all four
// wings through mirrored linkages). Its horn is the plant actuator, moved by the simulator's own
// servo model (sim::servo_rate_us, the model.drive=servo-table servos): it follows the command
// with time constant tau_s at no more than max_speed, changing speed at no more than max_accel
// (its inertia), with no more than the model's actuator force or torque, and never past its
// mechanical end stops; limp (no pulse), it coasts to rest. Pressing against a stop, it pushes on the
// stand: stop_stiffness_N_per_us per us of commanded overtravel, up to stall_force_N, along
// contact_axis (x 0, y 1, z 2; towards + at the upper stop, - at the lower one).
struct ServoSim {
  double zero_us = 1500;            // pulse at plant channel position 0 (the model's rest)
  double unit_per_us = 0;           // plant channel unit (rad or m) per us of pulse
  double max_speed_us_per_s = 6000; // the servo's own top speed
  double tau_s = 0.004;             // position loop time constant
  double max_accel_us_per_s2 = 300000;  // its inertia: top speed from rest in 20 ms
  double stop_lo_us = 1100;         // hidden mechanical end stops
  double stop_hi_us = 1900;
  double stop_stiffness_N_per_us = 0.05;
  double stall_force_N = 4.0;
  int contact_axis = 2;
  bool feedback = true;             // a potentiometer tapped to an ADC: measured positions

  // The horn's motion as the simulator's servo model takes it.
  sim::ServoSpec motion() const {
    return {max_speed_us_per_s, tau_s, max_accel_us_per_s2, stop_lo_us, stop_hi_us};
  }
};

// A 3-axis strain-gauge load cell with a 24-bit amplifier: counts = offset + gain * F + noise,
// rounded, clipped to full scale, sampled at rate_hz.
struct LoadCellSim {
  std::array<double, 3> counts_per_N = {1000, 1000, 1000};  // true gain, stand axes x, y, z
  std::array<double, 3> offset_counts = {1200, -800, 3500};
  double noise_counts = 3;  // Gaussian, standard deviation
  double rate_hz = 1000;    // ADC conversions per second
  std::int32_t full_scale_counts = (1 << 23) - 1;
  // The cell's frame is mounted off the stand's by a roll (about x) then a pitch (about y): the
  // force it converts is the stand force rotated into its frame (a few degrees leak forward and
  // sideways force into the lift axis and take a cos off the lift).
  double roll_deg = 0;
  double pitch_deg = 0;
  // Slow zero drift (thermal wander), the same on every axis: drift_counts x sin(2 pi t /
  // drift_period_s + phase), the phase drawn from the rig's seed. Bounded, so a long run stays
  // inside the trial's tare bound; within a trial it is what the rest reading cannot remove.
  double drift_counts = 0;
  double drift_period_s = 120;
};

// How the plant differs from the host simulator's model of it (the reality gap): scales on the
// preset's own values, applied to the stand's plant only. The host is told none of it.
struct PlantGap {
  double drag_scale = 1;       // x aero.drag_coefficient
  double wing_mass_scale = 1;  // x wing.mass_kg (so its inertia too: same shape)
};

// Faults to inject; times are simulation seconds (negative: never).
struct FaultPlan {
  std::uint32_t drop_every = 0;     // drop every nth frame, each direction (0 none, 1 all)
  double stuck_loadcell_at_s = -1;  // from then on the same counts, sample after sample
  // The same, this long after the first run starts (the player enters running): a cell that
  // sticks in the middle of a trial, whenever that trial comes.
  double stuck_loadcell_into_run_s = -1;
  // Which amplifier sticks (stuck_loadcell_at_s, stuck_loadcell_into_run_s): -1 all three (the
  // board's), 0..2 the HX711 of axis x, y or z alone (its DOUT/SCK lost: the others go on).
  int stuck_loadcell_axis = -1;
  double dead_loadcell_at_s = -1;   // from then on no samples at all
  double cut_link_at_s = -1;        // the link is cut for good
  // The e-stop button is pressed then, and the e-stop circuit opens then (a cut wire); each
  // stays so until a test releases it (SimRig::press_estop, open_estop_circuit).
  double estop_at_s = -1;
  double estop_open_at_s = -1;
  // The board's boot-time clock check measures this core clock, Hz (0: the board's clock is
  // right, no check reported): the firmware latches clock_mismatch, a fault that never clears.
  double clock_mismatch_hz = 0;
};

// A known mass hung on the stand, as an operator does for `orni calibrate loadcell`: grams per
// stand axis, signed by the direction it pulls the stand (a mass hanging from the stand pulls
// -z; one over a pulley on x pulls +x). At most one axis carries a mass at a time. Its weight
// (mass x the preset's gravity) adds to the force on the load cell.
struct CalibrationMass {
  std::array<double, 3> mass_g = {0, 0, 0};
};

struct SimRigConfig {
  std::string preset = "direct-sine";  // the ornithopter on the stand (sim presets)
  std::vector<std::string> preset_overrides;  // `key=value` for the preset
  double plant_dt_s = 0.0005;          // plant steps per tick: tick_us / plant_dt
  double stand_height_m = 1.0;
  fw::Identity identity{1, 1000};
  std::array<ServoSim, 3> servo;
  LoadCellSim loadcell;
  PlantGap gap;
  FaultPlan faults;
  CalibrationMass load;                // `load.mass_x_g` ...: a mass on the stand from the start
  std::uint64_t seed = 1;              // load-cell noise and drift phase
  // The firmware's configuration storage (the board's flash sector) as a file: empty, none.
  // A rig restarted on the same file starts with the configuration last committed.
  std::string flash_file;
};

// The defaults for a preset: servo scaling from its actuation (direct: 0.1 deg per us, stops at
// +-40 deg; cable: 60 um per us, stops at +-25 mm), servo torque from the model.
SimRigConfig default_sim_rig(const std::string& preset = "direct-sine");

// The named reality-gap levels (docs/rig.md, "The reality gap"): none (the plant is the host's
// model; today's rig), mild, severe. Sets the plant scales, the servos' time constant and top
// speed, the cell's misalignment, noise and drift; the rest is left as it is. Throws
// std::invalid_argument naming the level for an unknown one.
void apply_gap(SimRigConfig& c, std::string_view level);
// The level names, in order.
const std::vector<std::string>& gap_levels();

// `key=value` settings of a SimRigConfig (servoN.*, loadcell.*, faults.*, rig.*); throws
// std::invalid_argument with a one-line reason. sim_rig_settings lists every key with its
// current value; sim_rig_setting_doc documents one.
void set_sim_rig(SimRigConfig& c, std::string_view assignment);
std::vector<std::pair<std::string, std::string>> sim_rig_settings(const SimRigConfig& c);
std::string_view sim_rig_setting_doc(std::string_view key);

// Throws std::invalid_argument with a one-line reason for a configuration no SimRig can be built
// from (unknown preset or override, rest outside the stops, a plant step not dividing the tick).
void check_sim_rig(const SimRigConfig& c);

// Hidden end stops drawn at random: per channel, each stop `inset_us` in [min_inset, max_inset]
// inside the given outer travel [outer_lo, outer_hi] (a reproducible rig for calibration tests).
void randomize_stops(SimRigConfig& c, std::uint64_t seed, double outer_lo_us, double outer_hi_us,
                     double min_inset_us, double max_inset_us);

// The rig's id as stored in a flash file (the firmware's configuration image, fw::kConfigImageBytes,
// intact and for this tick), or nullopt: no file, not a regular file, nothing stored, or an image
// the firmware would not load. `orni rig-sim --flash FILE` keeps the id of the rig that stored it.
std::optional<std::uint32_t> stored_rig_id(const std::string& flash_file, std::uint32_t tick_us);

struct SimRigStats {
  std::uint64_t ticks = 0;
  std::uint64_t frames_in = 0;     // ingested by the core
  std::uint64_t frames_out = 0;    // handed to the link
  std::uint64_t dropped_in = 0;    // injected drops
  std::uint64_t dropped_out = 0;
  std::uint64_t send_failures = 0; // link down or refused
  std::uint64_t late_ticks = 0;    // run(): ticks that started more than a tick late
  std::uint64_t plant_resets = 0;  // the plant's ODE world failed and was rebuilt
};

class SimRig {
 public:
  // Throws std::invalid_argument for a bad configuration. `link` and `log` (may be null) must
  // outlive the SimRig.
  SimRig(SimRigConfig config, drivers::Link& link, CandumpLog* log = nullptr);
  ~SimRig();
  SimRig(const SimRig&) = delete;
  SimRig& operator=(const SimRig&) = delete;

  // Every frame waiting on the link, ingested at the current time.
  void pump();
  // One firmware tick: the plant advances one tick under the pulses last commanded, faults
  // fall due, then the core steps at the new time (reading the load cell and feedback).
  void tick();
  // Paced: pump and tick at `speed` times real time until request_stop() or, if
  // duration_s > 0, that much simulation time. on_tick (optional) runs after every tick.
  void run(double speed, double duration_s = 0, const std::function<void(const SimRig&)>& on_tick = {});
  void request_stop() { stop_.store(true); }

  // A cutter for FaultPlan::cut_link_at_s and cut_link() (e.g. PtyEndpoint::cut); without one
  // a cut only stops this rig from using the link.
  void set_link_cutter(std::function<void()> cut) { cutter_ = std::move(cut); }
  void cut_link();
  // The e-stop circuit, normally closed as a board wires it (docs/hardware.md): the button's
  // contact in series with its wiring. The board reads a stop demand whenever the loop is open:
  // the button pressed, or the wire cut or the connector out (a bring-up's test connector).
  // Either may be set from any thread (a test driving a paced rig).
  void press_estop(bool pressed) { estop_pressed_.store(pressed); }
  void open_estop_circuit(bool open) { estop_open_.store(open); }
  // What the board's input reads: true while the loop is open.
  bool estop_demanded() const { return estop_pressed_.load() || estop_open_.load(); }
  // A dead weight or a push on the stand, e.g. a calibration mass (stand frame, N, +z up).
  void set_external_load_N(const sim::Vec3& f) { external_N_ = f; }
  // A calibration mass of `mass_g` grams on stand axis `axis` (0 x, 1 y, 2 z), pulling the
  // stand towards + (mass_g > 0) or - (mass_g < 0); 0 takes it off. Any mass on another axis is
  // taken off first (one axis at a time). From the next tick on; may be called from any thread
  // (the rig-sim console). Throws std::invalid_argument for an axis outside 0..2 or a mass that
  // is not finite or beyond 100 kg.
  void place_mass(int axis, double mass_g);
  // The masses on the stand now, grams per axis (signed as place_mass takes them).
  std::array<double, 3> masses_g() const;

  double time_s() const { return static_cast<double>(t_us_) * 1e-6; }
  std::uint64_t time_us() const { return t_us_; }
  const fw::Core& core() const { return *core_; }
  const SimRigConfig& config() const { return config_; }
  const SimRigStats& stats() const { return stats_; }
  // The servo horns, as pulse widths (the truth, whatever the feedback reports).
  double servo_position_us(int ch) const;
  std::uint16_t commanded_pulse_us(int ch) const { return cmd_us_[static_cast<std::size_t>(ch)]; }
  // Force on the stand's load cell, N, stand frame: plant + external load + stop contacts.
  const sim::Vec3& true_force_N() const { return force_N_; }
  const sim::StandPlant& plant() const { return *plant_; }
  bool link_cut() const { return cut_; }

 private:
  static void hal_set_pulse(void* ctx, int ch, std::uint16_t pulse_us);
  static bool hal_read_loadcell(void* ctx, std::int32_t counts[3]);
  static void hal_transmit(void* ctx, const proto::Frame& f);
  static bool hal_estop(void* ctx);
  static bool hal_read_servo(void* ctx, int ch, std::uint16_t* pulse_us);
  static std::uint32_t hal_rx_lost(void* ctx);
  static bool hal_load_config(void* ctx, std::uint8_t* image, std::size_t size);
  static bool hal_clock_check(void* ctx, fw::ClockCheck* out);
  static bool hal_store_config(void* ctx, const std::uint8_t* image, std::size_t size);

  void ingest(const proto::Frame& f, std::uint64_t at_us);
  void advance_plant();
  void new_plant();
  bool drop_now(std::uint64_t& counter);

  SimRigConfig config_;
  sim::Preset preset_;
  drivers::Link& link_;
  CandumpLog* log_;
  std::unique_ptr<sim::StandPlant> plant_;
  std::unique_ptr<fw::Core> core_;
  std::function<void()> cutter_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> noise_{0.0, 1.0};

  std::uint64_t t_us_ = 0;
  std::array<std::uint16_t, 3> cmd_us_ = {0, 0, 0};
  sim::Vec3 force_N_ = sim::Vec3::Zero();
  sim::Vec3 external_N_ = sim::Vec3::Zero();
  std::atomic<bool> estop_pressed_{false};
  std::atomic<bool> estop_open_{false};
  std::array<std::atomic<double>, 3> mass_g_{};
  bool estop_press_done_ = false;  // the fault plan's press and open have happened
  bool estop_open_done_ = false;
  bool cut_ = false;
  double adc_acc_s_ = 0;
  bool adc_ready_ = false;
  bool adc_stuck_ = false;
  std::int64_t first_run_us_ = -1;  // when the core first entered running
  bool adc_dead_ = false;
  std::array<std::int32_t, 3> last_counts_ = {0, 0, 0};
  double drift_phase_ = 0;                  // of the cell's zero drift, from the seed
  std::array<std::array<double, 3>, 3> cell_from_stand_{};  // the mounting rotation
  std::uint64_t rx_seen_ = 0;
  std::uint64_t tx_seen_ = 0;
  int substeps_ = 1;
  std::atomic<bool> stop_{false};
  SimRigStats stats_;
};

}  // namespace orni::rig
