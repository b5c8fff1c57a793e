// The rig firmware core: command handler, safety supervisor, waveform player and load-cell
// sampler, with the board behind a Hal (see hal.hpp). The application pushes received frames in
// with ingest() and calls step() once per control tick; everything the core does to the world
// goes through the Hal. No globals, no heap, no exceptions, no RTTI, no floating point.
//
// States, transitions, fault actions and the order of checks are in docs/firmware.md.
#pragma once

#include <cstddef>
#include <cstdint>

#include "firmware/faults.hpp"
#include "firmware/hal.hpp"
#include "protocols/contract.hpp"
#include "protocols/rig.hpp"

namespace orni::fw {

using proto::FaultCode;
using proto::Frame;
using proto::Reject;
using proto::State;
// The wire contract the core enforces (protocols/contract.hpp).
using proto::ChannelLimits;
using proto::check_table;
using proto::Config;
using proto::config_value;
using proto::ConfigItem;
using proto::kConfigItemCount;
using proto::kConfigItems;
using proto::kMaxTableSamples;
using proto::kNone;
using proto::limits_crc32;
using proto::table_crc32;
using proto::TableVerdict;

inline constexpr int kChannels = proto::kChannels;
inline constexpr int kAxes = proto::kAxes;
inline constexpr std::uint32_t kStatusPeriodUs = 100000; // status frame every 100 ms
inline constexpr std::uint16_t kNoPulse = 0;             // set_pulse_us(ch, 0): servo limp
// Park holds the rest pulse this long before the pulses stop: a servo lags its pulse by its
// position loop (a few ms) and its speed, and must be at rest, not on the way, when it goes limp.
inline constexpr std::uint32_t kParkHoldUs = 250000;
// Calibration mode ends when the host's heartbeats stop for the watchdog timeout, or for this
// long while no configuration has been committed yet (there is no timeout to go by).
inline constexpr std::uint32_t kCalibrationHostTimeoutUs = 1000000;
// The e-stop input's debounce. A stop demand (Hal::estop_input true) takes effect at the read
// that sees it; a release counts only once the input has read "no stop" at every step for this
// much step time, each step counting at most one tick (at a 1 ms tick: 20 reads in a row). Until
// then, from start-up too, arm and clear are refused (`faulted`).
inline constexpr std::uint32_t kEstopDebounceUs = 20000;

// The clock check's verdict, as the diagnostics report it (diagnostics_clock.clock_check).
using proto::ClockVerdict;  // protocols/enums.def


// A board's hard ceilings: compiled into its image (the MCU board's kBoardCeilings), or given to
// the simulated rig at its start; no frame can lift them. A config_set past one is refused
// (out_of_range) and never reaches the pending configuration, and a stored configuration past
// one is ignored at start-up.
struct Ceilings {
  std::int32_t min_pulse_us = 500;           // no channel limit below
  std::int32_t max_pulse_us = 2500;          // no channel limit above
  std::int32_t max_speed_us_per_s = 20000;   // no slew limit faster
  std::int32_t force_limit_mN = 100000;      // no over-force trip higher, per axis
  std::int32_t watchdog_timeout_ms = 5000;   // no heartbeat watchdog longer
};
inline constexpr Ceilings kDefaultCeilings{};

// Whole-set check of a configuration for a firmware tick (what commit does): ok or inconsistent
// (out of the ceilings included).
Reject validate_config(const Config& config, std::uint32_t tick_us,
                       const Ceilings& ceilings = kDefaultCeilings);
// The check of one settable value against the ceilings (config_set): ok or out_of_range.
Reject check_ceiling(proto::ConfigKey key, std::int32_t value, const Ceilings& ceilings);

// The stored configuration (Hal::load_config / store_config), 112 bytes, little-endian:
//   0 magic "ORNC", 4 u16 format version (1), 6 u16 length (112), 8 u32 rig_id, 12 u32 tick_us,
//   16 23 x i32: per channel min, max, rest, max_speed (channel 0, 1, 2), gain x3, offset x3,
//   force_limit x3, watchdog_timeout_ms, sample_rate_hz; 108 u32 CRC-32 (zlib) of bytes 0..107.
inline constexpr std::size_t kConfigImageBytes = 112;
void encode_config_image(const Config& config, const Identity& identity,
                         std::uint8_t (&image)[kConfigImageBytes]);
// True (and `config` set) only for an intact image of this rig and tick whose configuration
// validate_config accepts.
bool decode_config_image(const std::uint8_t* image, std::size_t size, const Identity& identity,
                         Config& config, const Ceilings& ceilings = kDefaultCeilings);

// What the Core found in storage at construction.
enum class StoredConfig : std::uint8_t {
  none,     // no storage, or nothing stored
  loaded,   // a valid image: it is the active configuration
  invalid,  // an image that failed its checks (CRC, magic, rig, tick, values): ignored
};

// Player phase, as in the event frame's arg (protocols/enums.def).
using proto::Phase;

class Core {
 public:
  Core(const Hal& hal, const Identity& identity, const Ceilings& ceilings = kDefaultCeilings);

  // One received frame, at the time it was received.
  void ingest(const Frame& frame, std::uint32_t now_us);
  // One control tick. now_us wraps at 2^32; only differences are used.
  void step(std::uint32_t now_us);

  State state() const { return state_; }
  FaultCode fault_code() const { return fault_code_; }
  bool limits_valid() const { return limits_valid_; }
  bool table_valid() const { return table_valid_; }
  bool tared() const { return tared_; }
  const Config& active_config() const { return active_; }
  const Config& pending_config() const { return pending_; }
  std::int32_t tare_counts(int axis) const { return tare_counts_[axis]; }
  std::int32_t force_mN(int axis) const { return force_mN_[axis]; }
  std::uint16_t output_pulse_us(int channel) const { return out_us_[channel]; }
  std::uint16_t rx_frames() const { return rx_frames_; }
  std::uint16_t rx_errors() const { return rx_errors_; }
  std::uint16_t loadcell_seq() const { return seq_; }
  Phase phase() const { return player_.phase; }
  std::uint32_t tick_us() const { return tick_us_; }
  StoredConfig stored_config() const { return stored_config_; }
  bool store_pending() const { return store_pending_; }
  bool calibrating() const { return calibrating_; }
  std::uint32_t calibrations() const { return calibrations_; }
  const Ceilings& ceilings() const { return ceilings_; }
  std::uint32_t store_failures() const { return store_failures_; }
  // The e-stop input as last read demands a stop (status flag bit 3).
  bool estop_demanded() const { return estop_demand_; }
  // The e-stop holds the rig: demanded, or not yet released for kEstopDebounceUs (status flag
  // bit 7). Never with no input (Hal::estop_input null).
  bool estop_held() const;
  ClockVerdict clock_verdict() const { return clock_verdict_; }

 private:
  using Action = FaultAction;

  struct Player {
    bool starting = false;
    bool stop_pending = false;
    std::uint8_t stop_cycles = 0;
    Phase phase = Phase::done;
    std::uint32_t k = 0;             // samples played since the start
    std::uint32_t acc_us = 0;        // time into the current sample
    std::uint32_t ramp_in_end = 0;   // k where ramp-in ends
    std::uint32_t ramp_out_begin = 0;
    std::uint32_t end = 0;           // k where the run is over
    std::int64_t ramp_out_a0_q16 = 0; // amplitude at the start of ramp-out, 65536 = 1
    std::int32_t target_us[kChannels] = {};
  };

  // An upload in progress. Each table_data sample, arriving in index order, is checked as it
  // comes (check_table's checks, spread over the upload so that no single ingest does them all):
  // its bytes go into the running CRC and the first failure of each kind is kept, to be decided
  // at table_end in the documented order (CRC, then limits, then slew, then the wrap).
  struct Upload {
    bool active = false;
    Reject error = Reject::ok;
    std::uint8_t table_id = 0;
    std::uint8_t channels = 0;
    std::uint16_t samples = 0;
    std::uint16_t next = 0;
    std::uint16_t tick_us = 0;
    std::uint32_t crc = 0;  // CRC-32 of samples 0..next-1 (the table_end.crc32 layout)
    TableVerdict outside;   // the first sample outside its limits (ok: none so far)
    TableVerdict slew;      // the first step k-1 -> k over the slew limit (ok: none so far)
  };

  // ingest handlers
  void on_estop(const Frame& f, std::uint32_t now);
  void on_heartbeat(const Frame& f, std::uint32_t now);
  void on_control(const Frame& f, std::uint32_t now);
  void on_run(const Frame& f, std::uint32_t now);
  void on_stop(const Frame& f, std::uint32_t now);
  void on_tare(const Frame& f, std::uint32_t now);
  void on_jog(const Frame& f, std::uint32_t now);
  void on_config_set(const Frame& f, std::uint32_t now);
  void on_config_get(const Frame& f, std::uint32_t now);
  void on_table_begin(const Frame& f, std::uint32_t now);
  void on_table_data(const Frame& f, std::uint32_t now);
  void on_table_end(const Frame& f, std::uint32_t now);
  void on_diagnostics_get(const Frame& f, std::uint32_t now);

  Reject commit(std::uint32_t now);
  void check_upload_sample(std::uint16_t k);
  std::int32_t read_only_value(std::uint8_t key) const;
  bool heartbeat_alive(std::uint32_t now) const;
  bool loadcell_alive(std::uint32_t now) const;
  bool fault_cause_gone(std::uint32_t now) const;
  bool any_pulsing() const;
  std::uint32_t rx_lost() const;

  // step stages
  void sample_loadcell(std::uint32_t now);
  void supervise(std::uint32_t now);
  void advance_player(std::uint32_t elapsed_us, std::uint32_t now);
  void advance_jogs(std::uint32_t dt_us, std::uint32_t now);
  void drive_outputs(std::uint32_t dt_us);
  std::int64_t resume_ps(int channel, const ChannelLimits& limits) const;
  void store_config();
  void read_estop(std::uint32_t dt_us);
  bool estop_holds_now(std::uint32_t now);
  void check_clock();
  void stream(std::uint32_t elapsed_us);

  void player_targets();
  void latch_fault(FaultCode code, std::uint8_t channel, std::int32_t value, std::uint32_t now);
  void send_fault(FaultCode code, State before, std::uint8_t channel, std::int32_t value);
  void set_state(State s, std::uint32_t now);
  void cancel_motion();
  void cut_outputs();
  void reject_frame(const Frame& f, Reject why, std::uint32_t now);
  void send_event(proto::EventCode code, std::uint8_t arg, std::uint16_t value,
                  std::uint32_t now);
  void send_status();
  void send(const Frame& f);
  std::uint32_t clock_ms(std::uint32_t now) const;

  void set_calibrating(bool on, std::uint32_t now);

  Hal hal_;
  std::uint32_t rig_id_;
  std::uint32_t tick_us_;
  Ceilings ceilings_;

  // Calibration mode: entered at rest (idle: disarmed, its pulses stop at the next tick; or a
  // fault whose park has ended) by control op 4, left by op 5 or
  // when the host's heartbeats stop. Only in it may a commit change the calibration (channel
  // limits, load-cell gains and offsets, the sample rate) or loosen a safety setting (raise a
  // force limit or the watchdog timeout); commits that did are counted.
  bool calibrating_ = false;
  std::uint32_t calibrations_ = 0;

  State state_ = State::idle;
  FaultCode fault_code_ = FaultCode::none;
  Action action_ = Action::none;

  Config active_;
  Config pending_;
  bool limits_valid_ = false;
  std::uint32_t sample_period_us_ = 0;

  // persistence: the active configuration is stored after a commit, once the rig is idle
  StoredConfig stored_config_ = StoredConfig::none;
  bool store_pending_ = false;
  bool stored_crc_known_ = false;
  std::uint32_t stored_crc_ = 0;  // CRC field of the image last stored or loaded
  std::uint32_t store_failures_ = 0;

  // time
  bool stepped_ = false;
  std::uint32_t last_step_us_ = 0;
  std::uint64_t uptime_us_ = 0;

  // host heartbeat
  bool hb_alive_ = false;
  bool hb_version_ok_ = false;
  std::uint32_t last_hb_us_ = 0;

  // e-stop input (read_estop): a stop demanded as last read, and the step time it has read
  // "no stop" without a break since (counted up to kEstopDebounceUs)
  bool estop_demand_ = false;
  std::uint32_t estop_quiet_us_ = 0;

  // the board's clock check at construction; a mismatch is announced by a fault frame at the
  // first step (the board's link may not be up while the core is built)
  ClockVerdict clock_verdict_ = ClockVerdict::not_checked;
  bool announce_fault_ = false;
  std::int32_t boot_fault_value_ = 0;

  // load cell
  bool lc_alive_ = false;
  std::uint32_t last_sample_us_ = 0;
  std::int32_t force_mN_[kAxes] = {};
  std::int32_t tare_counts_[kAxes] = {};
  bool tared_ = false;
  std::uint16_t tare_target_ = 0;
  std::uint16_t tare_count_ = 0;
  std::int64_t tare_sum_[kAxes] = {};
  std::uint16_t seq_ = 0;
  std::uint32_t stream_acc_us_ = 0;
  std::uint32_t status_acc_us_ = 0;

  // waveform table (one buffer: an accepted table_begin discards the previous table)
  std::uint16_t table_[kMaxTableSamples][kChannels] = {};
  bool table_valid_ = false;
  std::uint16_t table_samples_ = 0;
  std::uint8_t table_channels_ = 0;
  std::uint16_t table_tick_us_ = 0;
  Upload upload_;
  Player player_;

  // motion
  std::int64_t hold_ps_[kChannels] = {};       // armed: where each channel is held
  bool jog_active_[kChannels] = {};
  std::int64_t jog_target_ps_[kChannels] = {};
  std::int64_t jog_speed_us_per_s_[kChannels] = {};

  // output safety layer: positions in picoseconds of pulse width (1 us = 1e6 ps), so that
  // max_speed_us_per_s * dt_us is exactly the allowed change
  bool pulsing_[kChannels] = {};
  std::uint32_t park_held_us_[kChannels] = {};  // park: time the rest pulse has been held
  std::int64_t out_ps_[kChannels] = {};
  std::uint16_t out_us_[kChannels] = {};
  // Where each servo was last driven to, kept while it is limp (a cut, a park's end, idle):
  // the next first pulse starts there. Unknown until the first pulse after start-up.
  bool known_[kChannels] = {};
  std::int64_t known_ps_[kChannels] = {};

  std::uint16_t rx_frames_ = 0;
  std::uint16_t rx_errors_ = 0;
};

}  // namespace orni::fw
