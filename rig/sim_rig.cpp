#include "rig/sim_rig.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <thread>

#include "evolve/atomic_file.hpp"
#include "sim/ode.hpp"
#include "sim/servo_drive.hpp"

namespace orni::rig {

namespace {

constexpr double kPi = 3.14159265358979323846;

// ---- settings: one table serves set, list and doc, so they cannot drift ----------------------

struct Setting {
  std::string key;
  std::string doc;
  std::function<std::string(const SimRigConfig&)> get;
  std::function<void(SimRigConfig&, const std::string&)> set;
};

double parse_double(const std::string& key, const std::string& v) {
  std::size_t used = 0;
  double d = 0;
  try {
    d = std::stod(v, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != v.size() || v.empty() || !std::isfinite(d)) {
    throw std::invalid_argument(key + ": '" + v + "' is not a number");
  }
  return d;
}

std::string fmt(double d) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.9g", d);
  return buf;
}

std::vector<Setting> make_settings() {
  std::vector<Setting> s;
  auto num = [&s](std::string key, std::string doc, auto field, double lo, double hi) {
    s.push_back({key, doc,
                 [field](const SimRigConfig& c) { return fmt(static_cast<double>(field(c))); },
                 [key, field, lo, hi](SimRigConfig& c, const std::string& v) {
                   const double d = parse_double(key, v);
                   if (d < lo || d > hi) {
                     throw std::invalid_argument(key + ": " + v + " is outside [" + fmt(lo) +
                                                 ", " + fmt(hi) + "]");
                   }
                   using T = std::remove_reference_t<decltype(field(c))>;
                   if constexpr (std::is_integral_v<T>) {
                     if (d != std::floor(d)) {
                       throw std::invalid_argument(key + ": " + v + " is not a whole number");
                     }
                   }
                   field(c) = static_cast<T>(d);
                 }});
  };
  for (int ch = 0; ch < 3; ++ch) {
    const std::string p = "servo" + std::to_string(ch) + ".";
    const auto i = static_cast<std::size_t>(ch);
    num(p + "zero_us", "pulse at the model's rest position, us",
        [i](auto& c) -> auto& { return c.servo[i].zero_us; }, 500, 2500);
    num(p + "unit_per_us", "plant channel unit (rad or m) per us of pulse",
        [i](auto& c) -> auto& { return c.servo[i].unit_per_us; }, 1e-9, 1);
    num(p + "max_speed_us_per_s", "the servo's own top speed, us of pulse per s",
        [i](auto& c) -> auto& { return c.servo[i].max_speed_us_per_s; }, 1, 1e6);
    num(p + "tau_s", "position loop time constant, s",
        [i](auto& c) -> auto& { return c.servo[i].tau_s; }, 1e-4, 1);
    num(p + "max_accel_us_per_s2", "the servo's largest change of speed (its inertia), us/s^2",
        [i](auto& c) -> auto& { return c.servo[i].max_accel_us_per_s2; }, 1, 1e9);
    num(p + "stop_lo_us", "hidden lower mechanical end stop, us",
        [i](auto& c) -> auto& { return c.servo[i].stop_lo_us; }, 500, 2500);
    num(p + "stop_hi_us", "hidden upper mechanical end stop, us",
        [i](auto& c) -> auto& { return c.servo[i].stop_hi_us; }, 500, 2500);
    num(p + "stop_stiffness_N_per_us", "stand force per us of commanded overtravel at a stop, N",
        [i](auto& c) -> auto& { return c.servo[i].stop_stiffness_N_per_us; }, 0, 100);
    num(p + "stall_force_N", "largest stand force of the servo pressing a stop, N",
        [i](auto& c) -> auto& { return c.servo[i].stall_force_N; }, 0, 30);
    num(p + "contact_axis", "stand axis a stop contact pushes along (0 x, 1 y, 2 z)",
        [i](auto& c) -> auto& { return c.servo[i].contact_axis; }, 0, 2);
    num(p + "feedback", "1: the servo reports its measured position, 0: it does not",
        [i](auto& c) -> auto& { return c.servo[i].feedback; }, 0, 1);
  }
  const char* axes[] = {"x", "y", "z"};
  for (std::size_t a = 0; a < 3; ++a) {
    num(std::string("loadcell.counts_per_N_") + axes[a], "true gain of the axis, counts per N",
        [a](auto& c) -> auto& { return c.loadcell.counts_per_N[a]; }, -1e7, 1e7);
    num(std::string("loadcell.offset_counts_") + axes[a], "zero offset of the axis, counts",
        [a](auto& c) -> auto& { return c.loadcell.offset_counts[a]; }, -4e6, 4e6);
  }
  num("loadcell.noise_counts", "Gaussian noise, standard deviation, counts",
      [](auto& c) -> auto& { return c.loadcell.noise_counts; }, 0, 1e6);
  num("loadcell.rate_hz", "ADC conversions per second",
      [](auto& c) -> auto& { return c.loadcell.rate_hz; }, 1, 100000);
  num("loadcell.roll_deg", "mounting misalignment of the cell's frame about x, deg",
      [](auto& c) -> auto& { return c.loadcell.roll_deg; }, -30, 30);
  num("loadcell.pitch_deg", "mounting misalignment of the cell's frame about y, deg",
      [](auto& c) -> auto& { return c.loadcell.pitch_deg; }, -30, 30);
  num("loadcell.drift_counts", "zero drift amplitude (sinusoidal, every axis), counts",
      [](auto& c) -> auto& { return c.loadcell.drift_counts; }, 0, 1e6);
  num("loadcell.drift_period_s", "zero drift period, s",
      [](auto& c) -> auto& { return c.loadcell.drift_period_s; }, 1, 1e7);
  num("plant.drag_scale", "the plant's drag coefficient over the host model's",
      [](auto& c) -> auto& { return c.gap.drag_scale; }, 0.1, 10);
  num("plant.wing_mass_scale", "the plant's wing mass (and inertia) over the host model's",
      [](auto& c) -> auto& { return c.gap.wing_mass_scale; }, 0.1, 10);
  num("faults.drop_every", "drop every nth frame each way (0 none)",
      [](auto& c) -> auto& { return c.faults.drop_every; }, 0, 1e9);
  num("faults.stuck_loadcell_at_s", "load cell repeats its counts from then on (-1 never)",
      [](auto& c) -> auto& { return c.faults.stuck_loadcell_at_s; }, -1, 1e9);
  num("faults.stuck_loadcell_into_run_s",
      "load cell repeats its counts from this long after the first run starts (-1 never)",
      [](auto& c) -> auto& { return c.faults.stuck_loadcell_into_run_s; }, -1, 1e9);
  num("faults.stuck_loadcell_axis",
      "the amplifier that sticks: -1 all three, 0..2 the HX711 of axis x, y or z alone",
      [](auto& c) -> auto& { return c.faults.stuck_loadcell_axis; }, -1, 2);
  num("faults.dead_loadcell_at_s", "load cell stops sampling from then on (-1 never)",
      [](auto& c) -> auto& { return c.faults.dead_loadcell_at_s; }, -1, 1e9);
  num("faults.cut_link_at_s", "the link is cut then (-1 never)",
      [](auto& c) -> auto& { return c.faults.cut_link_at_s; }, -1, 1e9);
  num("faults.estop_at_s", "the e-stop button is pressed then, and stays pressed (-1 never)",
      [](auto& c) -> auto& { return c.faults.estop_at_s; }, -1, 1e9);
  num("faults.estop_open_at_s",
      "the normally-closed e-stop circuit opens then (a cut wire), and stays open (-1 never)",
      [](auto& c) -> auto& { return c.faults.estop_open_at_s; }, -1, 1e9);
  num("faults.clock_mismatch_hz",
      "the board's clock check measures this core clock, Hz: a fault that never clears (0 none)",
      [](auto& c) -> auto& { return c.faults.clock_mismatch_hz; }, 0, 1e9);
  for (std::size_t a = 0; a < 3; ++a) {
    num(std::string("load.mass_") + axes[a] + "_g",
        std::string("a calibration mass on the stand, g, signed by the way it pulls along ") +
            axes[a] + " (one axis at a time; also at run time on rig-sim's console)",
        [a](auto& c) -> auto& { return c.load.mass_g[a]; }, -1e5, 1e5);
  }
  num("rig.id", "rig identity reported as config key rig_id",
      [](auto& c) -> auto& { return c.identity.rig_id; }, 0, 4294967295.0);
  num("rig.tick_us", "firmware control tick, us",
      [](auto& c) -> auto& { return c.identity.tick_us; }, 100, 65535);
  num("rig.plant_dt_s", "plant time step, s (a tick is split into whole steps)",
      [](auto& c) -> auto& { return c.plant_dt_s; }, 1e-5, 0.01);
  num("rig.seed", "seed of the load-cell noise",
      [](auto& c) -> auto& { return c.seed; }, 0, 1.8e19);
  return s;
}

const std::vector<Setting>& settings_table() {
  static const std::vector<Setting> table = make_settings();
  return table;
}

}  // namespace

SimRigConfig default_sim_rig(const std::string& preset_name) {
  const sim::Preset p = sim::preset(preset_name);  // throws for an unknown name
  SimRigConfig c;
  c.preset = preset_name;
  const bool direct = p.model.actuation == sim::Actuation::direct;
  // direct: 0.1 deg per us, stops +-400 us (+-40 deg) around rest; cable: 60 um per us, so the
  // model's +-30 mm range is +-500 us, stops at +-25 mm.
  const double unit = direct ? 0.1 * kPi / 180.0 : 60e-6;
  const double stop = direct ? 400 : 417;
  const int axes[3] = {2, 0, 1};  // flap pushes up/down, sweep fore/aft, pitch sideways
  for (std::size_t ch = 0; ch < 3; ++ch) {
    c.servo[ch].unit_per_us = unit;
    c.servo[ch].stop_lo_us = c.servo[ch].zero_us - stop;
    c.servo[ch].stop_hi_us = c.servo[ch].zero_us + stop;
    c.servo[ch].contact_axis = axes[ch];
  }
  return c;
}

namespace {
struct GapLevel {
  const char* name;
  double drag_scale, wing_mass_scale, tau_scale, speed_scale, roll_deg, pitch_deg, noise_counts,
      drift_counts;
};
// docs/rig.md, "The reality gap", documents these values: keep them together.
constexpr GapLevel kGapLevels[] = {
    {"none", 1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 3, 0},
    {"mild", 1.15, 1.10, 1.5, 0.85, 1.0, 1.5, 10, 20},
    {"severe", 1.40, 1.30, 3.0, 0.6, 3.0, 4.0, 30, 80},
};
}  // namespace

const std::vector<std::string>& gap_levels() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> v;
    for (const GapLevel& g : kGapLevels) v.emplace_back(g.name);
    return v;
  }();
  return names;
}

void apply_gap(SimRigConfig& c, std::string_view level) {
  for (const GapLevel& g : kGapLevels) {
    if (level != g.name) continue;
    const ServoSim base;  // the servo the host's model assumes (sim::ServoSpec's defaults)
    c.gap.drag_scale = g.drag_scale;
    c.gap.wing_mass_scale = g.wing_mass_scale;
    for (ServoSim& s : c.servo) {
      s.tau_s = base.tau_s * g.tau_scale;
      s.max_speed_us_per_s = base.max_speed_us_per_s * g.speed_scale;
    }
    c.loadcell.roll_deg = g.roll_deg;
    c.loadcell.pitch_deg = g.pitch_deg;
    c.loadcell.noise_counts = g.noise_counts;
    c.loadcell.drift_counts = g.drift_counts;
    return;
  }
  throw std::invalid_argument("gap level '" + std::string(level) + "' is not none, mild or severe");
}

void set_sim_rig(SimRigConfig& c, std::string_view assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string_view::npos || eq == 0) {
    throw std::invalid_argument("rig setting '" + std::string(assignment) +
                                "' is not key=value");
  }
  const std::string key(assignment.substr(0, eq));
  const std::string value(assignment.substr(eq + 1));
  for (const Setting& s : settings_table()) {
    if (s.key == key) {
      s.set(c, value);
      return;
    }
  }
  throw std::invalid_argument("unknown rig setting '" + key + "' (see orni rig-sim --list)");
}

std::vector<std::pair<std::string, std::string>> sim_rig_settings(const SimRigConfig& c) {
  std::vector<std::pair<std::string, std::string>> out;
  for (const Setting& s : settings_table()) out.emplace_back(s.key, s.get(c));
  return out;
}

std::string_view sim_rig_setting_doc(std::string_view key) {
  for (const Setting& s : settings_table()) {
    if (s.key == key) return s.doc;
  }
  return {};
}

void randomize_stops(SimRigConfig& c, std::uint64_t seed, double outer_lo_us, double outer_hi_us,
                     double min_inset_us, double max_inset_us) {
  std::mt19937_64 g(seed);
  auto draw = [&] {
    const double u = static_cast<double>(g() >> 11) * 0x1.0p-53;
    return min_inset_us + u * (max_inset_us - min_inset_us);
  };
  for (ServoSim& s : c.servo) {
    s.stop_lo_us = std::round(outer_lo_us + draw());
    s.stop_hi_us = std::round(outer_hi_us - draw());
  }
}

std::optional<std::uint32_t> stored_rig_id(const std::string& flash_file, std::uint32_t tick_us) {
  struct stat st {};
  if (flash_file.empty() || ::stat(flash_file.c_str(), &st) != 0 || !S_ISREG(st.st_mode)) {
    return std::nullopt;
  }
  std::ifstream in(flash_file, std::ios::binary);
  std::uint8_t image[fw::kConfigImageBytes] = {};
  if (!in.read(reinterpret_cast<char*>(image), sizeof image)) return std::nullopt;
  const std::uint32_t id = static_cast<std::uint32_t>(image[8]) |
                           static_cast<std::uint32_t>(image[9]) << 8 |
                           static_cast<std::uint32_t>(image[10]) << 16 |
                           static_cast<std::uint32_t>(image[11]) << 24;
  proto::Config config;
  if (!fw::decode_config_image(image, sizeof image, fw::Identity{id, tick_us}, config)) {
    return std::nullopt;
  }
  return id;
}

// ---- the rig -----------------------------------------------------------------------------------

namespace {
int substeps_of(const SimRigConfig& c) {
  const double tick_s = c.identity.tick_us * 1e-6;
  const int n = static_cast<int>(std::lround(tick_s / c.plant_dt_s));
  if (n < 1 || std::abs(n * c.plant_dt_s - tick_s) > 1e-9) {
    throw std::invalid_argument("rig.plant_dt_s must divide rig.tick_us into whole steps");
  }
  return n;
}

// The plant's preset: the named one, its overrides, then the gap's scales.
sim::Preset preset_of(const SimRigConfig& c) {
  sim::Preset p = sim::preset(c.preset);
  for (const std::string& o : c.preset_overrides) sim::apply_override(p, o);
  p.model.aero.drag_coefficient *= c.gap.drag_scale;
  p.model.wing.mass_kg *= c.gap.wing_mass_scale;
  return p;
}

// splitmix64: the drift phase from the seed, without drawing on the noise stream (a rig with
// no drift makes exactly the noise it always made).
std::uint64_t mix(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

// Rotation taking stand-frame vectors into the cell's frame: R = (Ry(pitch) Rx(roll))^T.
std::array<std::array<double, 3>, 3> cell_rotation(double roll_deg, double pitch_deg) {
  const double r = roll_deg * kPi / 180.0, p = pitch_deg * kPi / 180.0;
  const double cr = std::cos(r), sr = std::sin(r), cp = std::cos(p), sp = std::sin(p);
  // Ry(p) Rx(r) = [[cp, sp sr, sp cr], [0, cr, -sr], [-sp, cp sr, cp cr]]; its transpose:
  return {{{cp, 0, -sp}, {sp * sr, cr, cp * sr}, {sp * cr, -sr, cp * cr}}};
}
}  // namespace

void check_sim_rig(const SimRigConfig& c) {
  preset_of(c);
  substeps_of(c);
  for (std::size_t ch = 0; ch < 3; ++ch) {
    const ServoSim& s = c.servo[ch];
    if (!(s.stop_lo_us < s.zero_us && s.zero_us < s.stop_hi_us)) {
      throw std::invalid_argument("servo" + std::to_string(ch) +
                                  ": the rest position must lie between the end stops");
    }
    if (!(s.unit_per_us > 0)) {
      throw std::invalid_argument("servo" + std::to_string(ch) + ".unit_per_us must be > 0");
    }
  }
  if (!(c.loadcell.rate_hz > 0)) throw std::invalid_argument("loadcell.rate_hz must be > 0");
  int loaded = 0;
  for (double g : c.load.mass_g) loaded += g != 0 ? 1 : 0;
  if (loaded > 1) {
    throw std::invalid_argument("load.mass_*_g: a calibration mass on one axis at a time");
  }
  if (!(c.gap.drag_scale > 0) || !(c.gap.wing_mass_scale > 0)) {
    throw std::invalid_argument("plant.drag_scale and plant.wing_mass_scale must be > 0");
  }
}

SimRig::SimRig(SimRigConfig config, drivers::Link& link, CandumpLog* log)
    : config_(std::move(config)), link_(link), log_(log), rng_(config_.seed) {
  check_sim_rig(config_);
  preset_ = preset_of(config_);
  substeps_ = substeps_of(config_);
  drift_phase_ = 2 * kPi * static_cast<double>(mix(config_.seed) >> 11) * 0x1.0p-53;
  cell_from_stand_ = cell_rotation(config_.loadcell.roll_deg, config_.loadcell.pitch_deg);
  new_plant();
  fw::Hal hal;
  hal.ctx = this;
  hal.set_pulse_us = &SimRig::hal_set_pulse;
  hal.read_loadcell = &SimRig::hal_read_loadcell;
  hal.transmit = &SimRig::hal_transmit;
  hal.estop_input = &SimRig::hal_estop;
  hal.read_servo_us = &SimRig::hal_read_servo;
  hal.rx_lost = &SimRig::hal_rx_lost;
  if (!config_.flash_file.empty()) {
    hal.load_config = &SimRig::hal_load_config;
    hal.store_config = &SimRig::hal_store_config;
  }
  if (config_.faults.clock_mismatch_hz > 0) hal.clock_check = &SimRig::hal_clock_check;
  for (std::size_t a = 0; a < 3; ++a) mass_g_[a].store(config_.load.mass_g[a]);
  core_ = std::make_unique<fw::Core>(hal, config_.identity);
}

SimRig::~SimRig() {
  if (log_ != nullptr) log_->flush();
}

void SimRig::new_plant() {
  plant_ = std::make_unique<sim::StandPlant>(preset_.model, config_.plant_dt_s,
                                             config_.stand_height_m);
}

double SimRig::servo_position_us(int ch) const {
  const auto i = static_cast<std::size_t>(ch);
  return config_.servo[i].zero_us +
         plant_->last().state.actuator_pos[i] / config_.servo[i].unit_per_us;
}

bool SimRig::drop_now(std::uint64_t& counter) {
  ++counter;
  const std::uint32_t n = config_.faults.drop_every;
  return n != 0 && counter % n == 0;
}

void SimRig::hal_set_pulse(void* ctx, int ch, std::uint16_t pulse_us) {
  static_cast<SimRig*>(ctx)->cmd_us_[static_cast<std::size_t>(ch)] = pulse_us;
}

bool SimRig::hal_read_loadcell(void* ctx, std::int32_t counts[3]) {
  auto* self = static_cast<SimRig*>(ctx);
  if (self->adc_dead_ || !self->adc_ready_) return false;
  self->adc_ready_ = false;
  {
    const LoadCellSim& lc = self->config_.loadcell;
    const double drift =
        lc.drift_counts == 0
            ? 0.0
            : lc.drift_counts * std::sin(2 * kPi * self->time_s() / lc.drift_period_s + self->drift_phase_);
    const int stuck_axis = self->config_.faults.stuck_loadcell_axis;
    for (std::size_t a = 0; a < 3; ++a) {
      if (self->adc_stuck_ && (stuck_axis < 0 || static_cast<std::size_t>(stuck_axis) == a)) continue;
      const auto& row = self->cell_from_stand_[a];
      const double f = row[0] * self->force_N_[0] + row[1] * self->force_N_[1] + row[2] * self->force_N_[2];
      const double v = lc.offset_counts[a] + lc.counts_per_N[a] * f + drift +
                       lc.noise_counts * self->noise_(self->rng_);
      const double fs = lc.full_scale_counts;
      self->last_counts_[a] = static_cast<std::int32_t>(std::lround(std::clamp(v, -fs, fs)));
    }
  }
  for (int a = 0; a < 3; ++a) counts[a] = self->last_counts_[static_cast<std::size_t>(a)];
  return true;
}

void SimRig::hal_transmit(void* ctx, const proto::Frame& f) {
  auto* self = static_cast<SimRig*>(ctx);
  if (self->cut_) return;
  if (self->drop_now(self->tx_seen_)) {
    ++self->stats_.dropped_out;
    return;
  }
  if (!self->link_.send(f)) {
    ++self->stats_.send_failures;
    return;
  }
  ++self->stats_.frames_out;
  if (self->log_ != nullptr) self->log_->write(f, LogDir::rig_to_host);
}

bool SimRig::hal_estop(void* ctx) { return static_cast<SimRig*>(ctx)->estop_demanded(); }

bool SimRig::hal_read_servo(void* ctx, int ch, std::uint16_t* pulse_us) {
  auto* self = static_cast<SimRig*>(ctx);
  if (!self->config_.servo[static_cast<std::size_t>(ch)].feedback) return false;
  const double p = std::clamp(self->servo_position_us(ch), 1.0, 65535.0);
  *pulse_us = static_cast<std::uint16_t>(std::lround(p));
  return true;
}

// The receive queue's overflows: frames the rig's link lost before the core saw them.
std::uint32_t SimRig::hal_rx_lost(void* ctx) {
  const std::uint64_t n = static_cast<SimRig*>(ctx)->link_.stats().rx_overflows;
  return n > 0xFFFFFFFFu ? 0xFFFFFFFFu : static_cast<std::uint32_t>(n);
}

bool SimRig::hal_load_config(void* ctx, std::uint8_t* image, std::size_t size) {
  auto* self = static_cast<SimRig*>(ctx);
  std::ifstream in(self->config_.flash_file, std::ios::binary);
  if (!in) return false;  // nothing stored yet
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (bytes.empty()) return false;
  // Like erased flash, whatever the file does not hold reads as 0xFF.
  for (std::size_t i = 0; i < size; ++i) {
    image[i] = i < bytes.size() ? static_cast<std::uint8_t>(bytes[i]) : std::uint8_t{0xFF};
  }
  return true;
}

bool SimRig::hal_store_config(void* ctx, const std::uint8_t* image, std::size_t size) {
  auto* self = static_cast<SimRig*>(ctx);
  try {
    evolve::write_file_atomically(self->config_.flash_file,
                                  std::string(reinterpret_cast<const char*>(image), size));
  } catch (const std::exception&) {
    return false;  // counted by the core (store_failures)
  }
  return true;
}

// Only installed with faults.clock_mismatch_hz: a crystal other than the board's (the STM32F405
// board definitions' 168 MHz SYSCLK).
bool SimRig::hal_clock_check(void* ctx, fw::ClockCheck* out) {
  const auto* self = static_cast<const SimRig*>(ctx);
  out->source = fw::ClockSource::hse_pll;
  out->expected_hz = 168000000;
  out->measured_hz = static_cast<std::uint32_t>(std::llround(self->config_.faults.clock_mismatch_hz));
  out->ok = false;
  return true;
}

void SimRig::place_mass(int axis, double mass_g) {
  if (axis < 0 || axis > 2) throw std::invalid_argument("a mass goes on axis 0, 1 or 2 (x, y, z)");
  if (!std::isfinite(mass_g) || std::abs(mass_g) > 1e5) {
    throw std::invalid_argument("a calibration mass is a finite number of grams, at most 1e5");
  }
  for (int a = 0; a < 3; ++a) {
    if (a != axis) mass_g_[static_cast<std::size_t>(a)].store(0);
  }
  mass_g_[static_cast<std::size_t>(axis)].store(mass_g);
}

std::array<double, 3> SimRig::masses_g() const {
  return {mass_g_[0].load(), mass_g_[1].load(), mass_g_[2].load()};
}

void SimRig::ingest(const proto::Frame& f, std::uint64_t at_us) {
  if (drop_now(rx_seen_)) {
    ++stats_.dropped_in;
    return;
  }
  if (log_ != nullptr) log_->write(f, LogDir::host_to_rig);
  ++stats_.frames_in;
  core_->ingest(f, static_cast<std::uint32_t>(at_us));
}

void SimRig::pump() {
  if (cut_) return;
  while (auto f = link_.receive(std::chrono::microseconds{0})) ingest(*f, t_us_);
}

void SimRig::cut_link() {
  if (cut_) return;
  cut_ = true;
  if (cutter_) cutter_();
}

void SimRig::advance_plant() {
  const double dt = plant_->dt_s();
  auto horn_rates = [this, dt] {
    sim::ChannelValues v{};
    const sim::StepState& st = plant_->last().state;
    for (std::size_t ch = 0; ch < 3; ++ch) {
      const ServoSim& s = config_.servo[ch];
      const double rate_us = st.actuator_rate[ch] / s.unit_per_us;
      // No pulse: the servo goes limp. The plant has no free-wheeling actuator, so a limp servo
      // is modelled as one that coasts to rest (it does not fall back under the wing's weight).
      const double r = cmd_us_[ch] == fw::kNoPulse
                           ? sim::servo_limp_rate_us(s.motion(), rate_us, dt)
                           : sim::servo_rate_us(s.motion(), cmd_us_[ch],
                                                servo_position_us(static_cast<int>(ch)), rate_us,
                                                dt);
      v[ch] = r * s.unit_per_us;
    }
    return v;
  };
  sim::Vec3 stand = sim::Vec3::Zero();
  try {
    for (int k = 0; k < substeps_; ++k) stand += plant_->step(horn_rates()).force_stand_N;
    // The cell converts the force averaged over the tick (an ADC integrates over its
    // conversion), not the last plant step's: that would alias the servo loop's step-to-step
    // ripple into the mean (sim/stand.cpp, tick_force).
    stand /= static_cast<double>(substeps_);
  } catch (const sim::OdeError&) {
    ++stats_.plant_resets;
    new_plant();
    stand = plant_->last().force_stand_N;
  }
  // Stop contacts: a servo commanded past a stop presses against it.
  sim::Vec3 contact = sim::Vec3::Zero();
  for (std::size_t ch = 0; ch < 3; ++ch) {
    const ServoSim& s = config_.servo[ch];
    if (cmd_us_[ch] == fw::kNoPulse) continue;
    const double pos_us = servo_position_us(static_cast<int>(ch));
    double push = 0;
    if (cmd_us_[ch] > s.stop_hi_us && pos_us >= s.stop_hi_us - 2.0) push = cmd_us_[ch] - s.stop_hi_us;
    if (cmd_us_[ch] < s.stop_lo_us && pos_us <= s.stop_lo_us + 2.0) push = cmd_us_[ch] - s.stop_lo_us;
    const double f = std::clamp(push * s.stop_stiffness_N_per_us, -s.stall_force_N, s.stall_force_N);
    contact[s.contact_axis] += f;
  }
  sim::Vec3 weight = sim::Vec3::Zero();
  for (int a = 0; a < 3; ++a) {
    weight[a] = mass_g_[static_cast<std::size_t>(a)].load() * 1e-3 * preset_.model.gravity_mps2;
  }
  force_N_ = stand + external_N_ + contact + weight;
}

void SimRig::tick() {
  const std::uint32_t tick_us = config_.identity.tick_us;
  advance_plant();
  t_us_ += tick_us;
  ++stats_.ticks;
  const double t = time_s();
  const FaultPlan& fp = config_.faults;
  if (fp.stuck_loadcell_at_s >= 0 && t >= fp.stuck_loadcell_at_s) adc_stuck_ = true;
  if (first_run_us_ < 0 && core_->state() == proto::State::running) {
    first_run_us_ = static_cast<std::int64_t>(t_us_);
  }
  if (fp.stuck_loadcell_into_run_s >= 0 && first_run_us_ >= 0 &&
      static_cast<double>(static_cast<std::int64_t>(t_us_) - first_run_us_) * 1e-6 >=
          fp.stuck_loadcell_into_run_s) {
    adc_stuck_ = true;
  }
  if (fp.dead_loadcell_at_s >= 0 && t >= fp.dead_loadcell_at_s) adc_dead_ = true;
  // The e-stop faults happen once, at the first tick at or after their time (a test may close
  // the loop again).
  if (!estop_press_done_ && fp.estop_at_s >= 0 && t >= fp.estop_at_s) {
    estop_press_done_ = true;
    estop_pressed_.store(true);
  }
  if (!estop_open_done_ && fp.estop_open_at_s >= 0 && t >= fp.estop_open_at_s) {
    estop_open_done_ = true;
    estop_open_.store(true);
  }
  if (fp.cut_link_at_s >= 0 && t >= fp.cut_link_at_s) cut_link();
  // The ADC converts at its own rate; the firmware takes the latest conversion when it steps.
  adc_acc_s_ += tick_us * 1e-6;
  const double period = 1.0 / config_.loadcell.rate_hz;
  if (adc_acc_s_ + 1e-12 >= period) {
    adc_acc_s_ = std::fmod(adc_acc_s_ + 1e-12, period);
    adc_ready_ = true;
  }
  core_->step(static_cast<std::uint32_t>(t_us_));
}

namespace {
constexpr int kMaxFramesPerLateTick = 64;
}  // namespace

void SimRig::run(double speed, double duration_s,
                 const std::function<void(const SimRig&)>& on_tick) {
  if (!(speed > 0)) throw std::invalid_argument("speed must be > 0");
  using clock = std::chrono::steady_clock;
  const auto tick_real = std::chrono::duration<double>(config_.identity.tick_us * 1e-6 / speed);
  auto start = clock::now();
  const std::uint64_t t0 = t_us_;
  const std::uint64_t end_us =
      duration_s > 0 ? t0 + static_cast<std::uint64_t>(std::llround(duration_s * 1e6)) : 0;
  for (std::uint64_t k = 1; !stop_.load(); ++k) {
    const auto deadline = start + std::chrono::duration_cast<clock::duration>(tick_real * static_cast<double>(k));
    // Frames between ticks are ingested as they come, stamped with the interpolated time.
    const bool behind = clock::now() >= deadline;
    for (;;) {
      const auto now = clock::now();
      if (now >= deadline || stop_.load()) break;
      if (cut_ || !link_.up()) {
        std::this_thread::sleep_until(deadline);
        break;
      }
      const auto left = std::chrono::duration_cast<std::chrono::microseconds>(deadline - now);
      auto f = link_.receive(left);
      if (!f) continue;
      const double into = std::chrono::duration<double>(clock::now() - (deadline - std::chrono::duration_cast<clock::duration>(tick_real))).count() * speed;
      const auto off = static_cast<std::uint64_t>(
          std::clamp(into * 1e6, 0.0, static_cast<double>(config_.identity.tick_us - 1)));
      ingest(*f, t_us_ + off);
    }
    // Behind real time the window above is empty: still take what has arrived (bounded), as
    // the MCU's receive interrupt would, so a slow host CPU never starves the rig of heartbeats.
    // On time, the window took them: no extra poll on the tick.
    for (int n = 0; behind && n < kMaxFramesPerLateTick && !stop_.load() && !cut_ && link_.up(); ++n) {
      auto f = link_.receive(std::chrono::microseconds(0));
      if (!f) break;
      ingest(*f, t_us_ + config_.identity.tick_us - 1);
    }
    tick();
    if (on_tick) on_tick(*this);
    if (end_us != 0 && t_us_ >= end_us) break;
    // More than a tick late: count it; more than 100 ticks late: give up catching up.
    const auto late = clock::now() - deadline;
    if (late > tick_real) ++stats_.late_ticks;
    if (late > tick_real * 100.0) {
      start = clock::now() - std::chrono::duration_cast<clock::duration>(tick_real * static_cast<double>(k));
    }
  }
  if (log_ != nullptr) log_->flush();
}

}  // namespace orni::rig
