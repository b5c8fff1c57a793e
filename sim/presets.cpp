#include "sim/presets.hpp"

#include <charconv>
#include <cmath>
#include <string>
#include <stdexcept>
#include <variant>

#include "evolve/text.hpp"

namespace orni::sim {
namespace {

using evolve::PatternKind;

// A reference to one field of a preset, with its domain: numbers must be finite, >= min (> min
// when `exclusive`) and <= max. Every number has a maximum, so that no setting can ask for a
// flight without end (flight.duration_s=1e308 used to overflow the step count into a 0-step
// "completed" flight).
struct Field {
  std::variant<double*, int*, bool*, Actuation*, AeroModel*, AeroFrame*, PatternKind*, Drive*,
               evolve::TablePolicy*, Score*>
      ref;
  double min = 0;
  bool exclusive = false;
  double max = 0;
};

// The names and doc lines of the 18 cable attachment coordinates,
// cable.actuatorK.{wing,base}_{s,c,h}_m, built once.
struct CableGeometryKeys {
  std::string key[3][2][3];
  std::string doc[3][2][3];
  CableGeometryKeys() {
    const char* end_name[2] = {"wing", "base"};
    const char* axis_name[3] = {"s", "c", "h"};
    const char* axis_doc[3] = {"s, out along the span from the root", "c, along the chord away from "
                               "the body's middle", "h, up"};
    // Why each default (paper 2.1.3: centre actuator on the centre line near the root, strut
    // parallel to the wing; the other two symmetric off the line, slightly further out, struts
    // at slight angles; the other ends at a point above the body).
    const char* why[3][2][3] = {
        {{"0.15: near the root, the nearest at which the whole stroke stays well conditioned",
          "0: on the wing's centre line", "0: in the wing's plane"},
         {"-0.02: over the body's side", "-0.15: over the body's middle, so the strut runs along "
          "the chord (it sweeps)", "0: the strut parallel to the wing"}},
        {{"0.17: slightly further out than actuator 0",
          "0.15: off the centre line, at the chord's edge (the pitch lever)",
          "0: on the wing's plane"},
         {"-0.02: over the body's side", "0: one point for actuators 1 and 2",
          "0.088: 20 deg with the wing, a slight angle (less leaves the up-stroke singular)"}},
        {{"0.17: mirror of actuator 1", "-0.15: mirror of actuator 1", "0: on the wing's plane"},
         {"-0.02: the point of actuator 1", "0: the point of actuator 1",
          "0.088: the point of actuator 1"}}};
    for (int k = 0; k < 3; ++k) {
      for (int e = 0; e < 2; ++e) {
        for (int a = 0; a < 3; ++a) {
          key[k][e][a] = "cable.actuator" + std::to_string(k) + "." + end_name[e] + "_" +
                         axis_name[a] + "_m";
          doc[k][e][a] = std::string("cable: actuator ") + std::to_string(k) + "'s point on the " +
                         (e == 0 ? "wing" : "body") + ", " + axis_doc[a] + ", m (default " +
                         why[k][e][a] + ")";
        }
      }
    }
  }
};

// Walks every setting of `p` in a stable order. The one table behind listing, documenting
// and setting, so the three cannot drift.
template <class F>
void for_each_setting(Preset& p, F&& f) {
  constexpr double kPiRad = 3.14159265358979323846;
  // (0, hi], [0, hi], [lo, hi]
  auto pos = [](auto* r, double hi) { return Field{r, 0.0, true, hi}; };
  auto nonneg = [](auto* r, double hi) { return Field{r, 0.0, false, hi}; };
  auto in = [](auto* r, double lo, double hi) { return Field{r, lo, false, hi}; };
  auto& m = p.model;
  f("pattern.kind", "sine | bezier", Field{&p.pattern});
  f("pattern.amplitude_max", "sine: largest amplitude A_c, channel unit (rad/s or m/s)",
    nonneg(&p.ranges.amplitude_max, 1e4));
  f("pattern.freq_min_hz", "sine: lowest frequency, Hz", pos(&p.ranges.freq_min_hz, 1000));
  f("pattern.freq_max_hz", "sine: highest frequency, Hz", pos(&p.ranges.freq_max_hz, 1000));
  f("pattern.velocity_max", "bezier: largest control point, channel unit",
    nonneg(&p.ranges.velocity_max, 1e4));
  f("pattern.period_min_s", "bezier: shortest period, s", pos(&p.ranges.period_min_s, 1000));
  f("pattern.period_max_s", "bezier: longest period, s", pos(&p.ranges.period_max_s, 1000));
  f("model.actuation", "direct | cable | cable-literal", Field{&m.actuation});
  f("model.gravity_mps2", "gravity, m/s^2", nonneg(&m.gravity_mps2, 1000));
  f("body.length_m", "body size along x, m", pos(&m.body.length_m, 100));
  f("body.width_m", "body size along y (wing roots on its sides), m", pos(&m.body.width_m, 100));
  f("body.height_m", "body size along z, m", pos(&m.body.height_m, 100));
  f("body.mass_kg", "body mass without wings, kg", pos(&m.body.mass_kg, 1e4));
  f("wing.span_m", "wing length root to tip, m", pos(&m.wing.span_m, 100));
  f("wing.chord_m", "wing width, m", pos(&m.wing.chord_m, 100));
  f("wing.thickness_m", "wing thickness (inertia only), m", pos(&m.wing.thickness_m, 100));
  f("wing.mass_kg", "mass of one wing, kg", pos(&m.wing.mass_kg, 1e4));
  f("wing.root_x_m", "|x| of the front and back wing roots, m", nonneg(&m.wing.root_x_m, 100));
  f("direct.max_torque_Nm", "direct: torque limit per rotation axis, N m",
    pos(&m.direct.max_torque_Nm, 1e6));
  f("direct.angle_limit_rad", "direct: +- limit of each rotation axis, rad",
    pos(&m.direct.angle_limit_rad, kPiRad));
  f("cable.max_force_N", "cable: force limit per actuator, N", pos(&m.cable.max_force_N, 1e6));
  f("cable.range_m", "cable: total actuator travel, centred on rest, m",
    pos(&m.cable.range_m, 100));
  f("cable.strut_mass_kg", "cable-literal: mass of each strut half, kg",
    pos(&m.cable.strut_mass_kg, 1e4));
  // Every attachment point and lever of the three actuators (the same on the four wings, in
  // each wing's mirrored root frame). The why of each default is in its doc line.
  static const CableGeometryKeys keys;
  for (int k = 0; k < 3; ++k) {
    for (int end = 0; end < 2; ++end) {
      auto& point = end == 0 ? m.cable.actuators[k].wing_sch_m : m.cable.actuators[k].base_sch_m;
      for (int axis = 0; axis < 3; ++axis) {
        f(keys.key[k][end][axis], keys.doc[k][end][axis], in(&point[axis], -1.0, 1.0));
      }
    }
  }
  f("aero.model", "paper | blade-element", Field{&m.aero.model});
  f("aero.frame",
    "world | body: wing velocity in still air (world) or relative to the body (the paper's "
    "words read literally: the body's own motion meets no air)",
    Field{&m.aero.frame});
  f("aero.air_density_kg_m3", "air density, kg/m^3", nonneg(&m.aero.air_density_kg_m3, 1e4));
  f("aero.drag_coefficient", "flat-plate drag coefficient C_d",
    nonneg(&m.aero.drag_coefficient, 100));
  f("aero.strips", "blade-element: spanwise strips per wing", in(&m.aero.strips, 1, 1000));
  f("aero.robofly", "blade-element: Dickinson lift/drag fits (true | false)",
    Field{&m.aero.robofly});
  auto& d = m.drive;
  f("drive.mode",
    "velocity | servo-table: the pattern's velocities straight to the actuators (the paper), or "
    "the genome's servo table played as the rig's firmware plays it, through servos (the stand)",
    Field{&d.mode});
  f("drive.policy", "servo-table: a table outside the limits is refused, clamped or scaled",
    Field{&d.policy});
  f("drive.us_per_unit",
    "servo-table: pulse us per channel unit (rad or m) on every channel; 0: the simulated rig's "
    "(direct 0.1 deg per us, cable 60 um per us)",
    nonneg(&d.us_per_unit, 1e9));
  f("drive.tick_us", "servo-table: the firmware's control tick, us", in(&d.tick_us, 100, 65535));
  static const char* kServoKey[3] = {"drive.servo0.", "drive.servo1.", "drive.servo2."};
  for (std::size_t ch = 0; ch < 3; ++ch) {
    auto& l = d.limits[ch];
    const std::string k = kServoKey[ch];
    f(k + "min_pulse_us", "servo-table: the calibrated lower limit, us", in(&l.min_pulse_us, 0, 65535));
    f(k + "max_pulse_us", "servo-table: the calibrated upper limit, us", in(&l.max_pulse_us, 0, 65535));
    f(k + "rest_pulse_us", "servo-table: the rest pulse (channel position 0), us",
      in(&l.rest_pulse_us, 0, 65535));
    f(k + "max_speed_us_per_s", "servo-table: the calibrated slew limit, us/s",
      in(&l.max_speed_us_per_s, 1, 1000000));
  }
  f("drive.servo.max_speed_us_per_s", "servo-table: the servos' own top speed, us/s",
    pos(&d.servo.max_speed_us_per_s, 1e7));
  f("drive.servo.tau_s", "servo-table: the servos' position loop time constant, s",
    pos(&d.servo.tau_s, 10));
  f("drive.servo.max_accel_us_per_s2",
    "servo-table: the servos' largest change of speed (their inertia), us/s^2",
    pos(&d.servo.max_accel_us_per_s2, 1e12));
  f("drive.servo.stop_lo_us", "servo-table: the servos' lower mechanical end stop, us",
    in(&d.servo.stop_lo_us, 0, 65535));
  f("drive.servo.stop_hi_us", "servo-table: the servos' upper mechanical end stop, us",
    in(&d.servo.stop_hi_us, 0, 65535));
  f("flight.score",
    "free-flight | stand: height gained in free flight (the paper), or the mean vertical force "
    "of the table played on the simulated stand as a rig trial scores it (needs "
    "drive.mode=servo-table)",
    Field{&p.flight.score});
  auto& st = p.flight.stand;
  f("stand.ramp_in_cycles", "score=stand: cycles ramped in", in(&st.ramp_in_cycles, 0, 255));
  f("stand.settle_cycles", "score=stand: steady cycles before the measured ones",
    in(&st.settle_cycles, 0, 1000));
  f("stand.measure_cycles", "score=stand: measured cycles", in(&st.measure_cycles, 1, 1000));
  f("stand.ramp_out_cycles", "score=stand: cycles ramped out", in(&st.ramp_out_cycles, 0, 255));
  f("stand.baseline_ticks", "score=stand: firmware ticks at rest for the rest reading",
    in(&st.baseline_ticks, 0, 100000));
  f("stand.dt_s", "score=stand: plant step (divides the firmware tick), s",
    in(&st.dt_s, 1e-5, 0.01));
  f("stand.height_m", "score=stand: height the stand holds the body at, m",
    in(&st.height_m, -1e6, 1e6));
  f("stand.force_limit_N", "score=stand: the stand's over-force trip per axis; a table "
    "predicted past it is refused, N", pos(&st.force_limit_N, 1e6));
  f("stand.lateral_penalty", "score=stand: fitness -= this x mean lateral force",
    nonneg(&st.lateral_penalty, 1000));
  f("flight.duration_s", "simulated time per evaluation, s", pos(&p.flight.duration_s, 3600));
  f("flight.dt_s", "time step, s", in(&p.flight.dt_s, 1e-5, 0.1));
  f("flight.start_height_m", "start height (there is no ground), m",
    in(&p.flight.start_height_m, -1e6, 1e6));
  f("flight.max_speed_mps", "explosion: the whole model's centre of mass faster than this, m/s",
    pos(&p.flight.max_speed_mps, 1e6));
  f("flight.max_body_spin_radps", "explosion: body angular speed above this, rad/s",
    pos(&p.flight.max_body_spin_radps, 1e6));
  f("flight.max_joint_gap_m", "explosion: a ball joint separated by more, m",
    pos(&p.flight.max_joint_gap_m, 100));
  auto& ga = p.evolution.ga;
  f("evolution.population", "individuals per generation", in(&ga.population, 2, 1000000));
  f("evolution.generations", "generations to run", in(&p.evolution.generations, 1, 1000000));
  f("evolution.parent_fraction", "top fraction that mates", nonneg(&ga.parent_fraction, 1));
  f("evolution.replaced_fraction", "bottom fraction replaced by offspring",
    nonneg(&ga.replaced_fraction, 1));
  f("evolution.crossover_rate", "probability of two-point crossover per mating",
    nonneg(&ga.crossover_rate, 1));
  f("evolution.mutations_per_genome", "mean mutated genes per offspring",
    nonneg(&ga.mutations_per_genome, 1000));
  f("evolution.mutation_range", "largest additive mutation, gene units",
    pos(&ga.mutation_range, 10));
  f("evolution.mutation_scale", "exponential scale of mutations, fraction of the range",
    pos(&ga.mutation_scale, 100));
  f("evolution.reevaluate_survivors", "evaluate survivors again (noisy evaluators)",
    Field{&ga.reevaluate_survivors});
}

std::string format(double v) { return evolve::shortest_text(v); }

std::string text_of(const Field& f) {
  return std::visit(
      [](auto* r) -> std::string {
        using T = std::remove_pointer_t<decltype(r)>;
        if constexpr (std::is_same_v<T, double>) return format(*r);
        else if constexpr (std::is_same_v<T, int>) return std::to_string(*r);
        else if constexpr (std::is_same_v<T, bool>) return *r ? "true" : "false";
        else return std::string(to_string(*r));
      },
      f.ref);
}

std::string domain_of(const Field& f) {
  const bool number = std::holds_alternative<double*>(f.ref) || std::holds_alternative<int*>(f.ref);
  if (!number) return "";
  return std::string(f.exclusive ? "> " : ">= ") + format(f.min) + ", <= " + format(f.max);
}

void set_field(const Field& f, std::string_view key, std::string_view text) {
  auto bad = [&](std::string_view why) {
    throw std::invalid_argument("setting " + std::string(key) + ": '" + std::string(text) +
                                "' " + std::string(why));
  };
  auto check_domain = [&](double v) {
    if (!std::isfinite(v)) bad("is not a finite number");
    if (f.exclusive ? !(v > f.min) : !(v >= f.min)) {
      bad((f.exclusive ? "must be > " : "must be >= ") + format(f.min));
    }
    if (!(v <= f.max)) bad("must be <= " + format(f.max));
  };
  std::visit(
      [&](auto* r) {
        using T = std::remove_pointer_t<decltype(r)>;
        const char* b = text.data();
        const char* e = b + text.size();
        if constexpr (std::is_same_v<T, double>) {
          double v = 0;
          auto [p, ec] = std::from_chars(b, e, v);
          if (ec != std::errc() || p != e) bad("is not a number");
          check_domain(v);
          *r = v;
        } else if constexpr (std::is_same_v<T, int>) {
          int v = 0;
          auto [p, ec] = std::from_chars(b, e, v);
          if (ec != std::errc() || p != e) bad("is not an integer");
          check_domain(v);
          *r = v;
        } else if constexpr (std::is_same_v<T, bool>) {
          if (text == "true") *r = true;
          else if (text == "false") *r = false;
          else bad("is not true or false");
        } else if constexpr (std::is_same_v<T, Actuation>) {
          *r = actuation_from_string(text);
        } else if constexpr (std::is_same_v<T, AeroModel>) {
          *r = aero_model_from_string(text);
        } else if constexpr (std::is_same_v<T, AeroFrame>) {
          *r = aero_frame_from_string(text);
        } else if constexpr (std::is_same_v<T, Score>) {
          *r = score_from_string(text);
        } else if constexpr (std::is_same_v<T, Drive>) {
          *r = drive_from_string(text);
        } else if constexpr (std::is_same_v<T, evolve::TablePolicy>) {
          *r = evolve::table_policy_from_string(text);
        } else {
          *r = evolve::pattern_kind_from_string(text);
        }
      },
      f.ref);
}

Preset direct_sine() {
  Preset p;
  p.name = "direct-sine";
  p.description = "paper 3.1: four wings on ball joints, three velocity-driven axes each, sine";
  p.pattern = PatternKind::sine;
  p.ranges.amplitude_max = 20.0;  // rad/s
  p.ranges.freq_min_hz = 0.25;
  p.ranges.freq_max_hz = 5.0;
  p.model.actuation = Actuation::direct;
  p.model.body.mass_kg = 0.030;  // + 4 x 5 g wings = 50 g
  p.model.wing.mass_kg = 0.005;
  p.model.direct.max_torque_Nm = 1.0;
  p.flight.duration_s = 10.0;
  p.flight.dt_s = 0.002;
  p.evolution.ga.population = 100;
  p.evolution.ga.mutation_range = 2.0;
  p.evolution.ga.gene_limit = p.ranges.gene_limit = evolve::kNoGeneLimit;  // paper 2.2.2
  p.evolution.generations = 200;
  // Demonstration: 2.625 Hz flapping at 20 rad/s peak (+-69 deg) starting mid-downstroke
  // (phase -pi/2), no sweep, pitch 12 rad/s a quarter period behind, so the pitch angle runs
  // from 0 (flat, mid-downstroke) to 83 deg (edge-on, mid-upstroke): it climbs about 29 m in
  // 10 s in still air (see docs/simulation.md).
  p.demo.genes = {1.0, -0.5, -1.0, 0.0, 0.2, 0.0, 0.0};
  return p;
}

Preset cable_sine() {
  Preset p;
  p.name = "cable-sine";
  p.description = "paper 3.2.1: three 6 cm / 6 N linear actuators per wing, sine, 250 g";
  p.pattern = PatternKind::sine;
  p.ranges.amplitude_max = 50.0;  // m/s: the paper's evolved input reached 50 m/s
  p.ranges.freq_min_hz = 0.5;
  p.ranges.freq_max_hz = 20.0;
  p.model.actuation = Actuation::cable;
  // The paper's 250 g: "a lightweight balsa wood body frame, set of light servos and controller
  // chip". It gives 15 g wings only for the Bezier run, whose mass "was increased to 310 grams
  // total, including 15-gram wings" to be more realistic: 310 - 250 = 60 = 4 x 15, so this run's
  // wings weighed next to nothing. Massless wings cannot be integrated (explicit drag on a wing
  // of inertia I is stable at 2 ms only while I > ~c w dt), so the lightest wing of this size
  // the paper's numbers admit: the direct run's 5 g (its whole model weighs 50 g). 230 g + 4 x
  // 5 g = the paper's 250 g. See docs/simulation.md, "Cable actuation".
  p.model.body.mass_kg = 0.230;
  p.model.wing.mass_kg = 0.005;
  p.model.cable.max_force_N = 6.0;
  p.model.cable.range_m = 0.06;
  p.flight.duration_s = 4.0;
  p.flight.dt_s = 0.002;
  p.evolution.ga.population = 100;
  p.evolution.ga.mutation_range = 1.0;
  p.evolution.generations = 80;
  // Demonstration: the best of 150 random genomes: 4.8 Hz, it holds its altitude for 4 s
  // (+0.18 m), like the paper's best ("barely able to maintain its altitude").
  p.demo.genes = {-0.36, -0.08, -0.8, -0.96, -0.12, 0.37, -0.56};
  return p;
}

Preset cable_bezier() {
  Preset p;
  p.name = "cable-bezier";
  p.description = "paper 3.2.2: the cable model at 310 g incl. 15 g wings, 50 N, Bezier";
  p.pattern = PatternKind::bezier;
  p.ranges.velocity_max = 10.0;  // m/s: the paper's evolved pattern peaked at 8 m/s
  p.ranges.period_min_s = 0.05;
  p.ranges.period_max_s = 2.0;
  p.model.actuation = Actuation::cable;
  p.model.body.mass_kg = 0.250;  // + 4 x 15 g wings = 310 g
  p.model.wing.mass_kg = 0.015;
  p.model.cable.max_force_N = 50.0;
  p.model.cable.range_m = 0.06;
  p.flight.duration_s = 4.0;
  p.flight.dt_s = 0.002;
  p.evolution.ga.population = 100;
  p.evolution.ga.mutation_range = 1.0;
  p.evolution.generations = 73;
  // Demonstration: the best of 150 random genomes (it completes and falls 1.7 m in 4 s;
  // flying is the GA's job).
  p.demo.genes = {-0.05, 0.87,  0.94,  -0.55, -0.57, 0.28,  -0.21, -0.37, 0.81, -0.61, -0.42,
                  0.66,  -0.56, 0.72,  0.99,  0.63,  0.8,   -0.46, 0.4,   -0.47, 0.02, 0.89,
                  -0.7,  -0.97, 0.19,  0.1,   -0.09, 0.67,  0.96,  0.52,  -0.99};
  return p;
}

}  // namespace

std::vector<std::string> preset_names() { return {"direct-sine", "cable-sine", "cable-bezier"}; }

Preset preset(std::string_view name) {
  if (name == "direct-sine") return direct_sine();
  if (name == "cable-sine") return cable_sine();
  if (name == "cable-bezier") return cable_bezier();
  std::string known;
  for (const auto& n : preset_names()) known += (known.empty() ? "" : ", ") + n;
  throw std::invalid_argument("unknown preset '" + std::string(name) + "' (known: " + known + ")");
}

std::vector<std::pair<std::string, std::string>> settings(const Preset& p) {
  std::vector<std::pair<std::string, std::string>> out;
  Preset copy = p;
  for_each_setting(copy, [&](std::string_view key, std::string_view, const Field& f) {
    out.emplace_back(std::string(key), text_of(f));
  });
  return out;
}

std::string_view setting_doc(std::string_view key) {
  static Preset scratch;
  std::string_view doc;
  for_each_setting(scratch, [&](std::string_view k, std::string_view d, const Field&) {
    if (k == key) doc = d;
  });
  return doc;
}

std::string setting_domain(std::string_view key) {
  Preset scratch;
  std::string domain;
  for_each_setting(scratch, [&](std::string_view k, std::string_view, const Field& f) {
    if (k == key) domain = domain_of(f);
  });
  return domain;
}

void set_setting(Preset& p, std::string_view key, std::string_view value) {
  bool found = false;
  for_each_setting(p, [&](std::string_view k, std::string_view, const Field& f) {
    if (k == key) {
      set_field(f, key, value);
      found = true;
    }
  });
  if (!found) {
    throw std::invalid_argument("unknown setting '" + std::string(key) +
                                "' (see `orni presets show PRESET`)");
  }
}

void apply_override(Preset& p, std::string_view assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string_view::npos || eq == 0) {
    throw std::invalid_argument("override '" + std::string(assignment) +
                                "' is not of the form key=value");
  }
  set_setting(p, assignment.substr(0, eq), assignment.substr(eq + 1));
}

ConfigPairs config_pairs(const Preset& p) {
  ConfigPairs out{{"preset", p.name}};
  for (auto& kv : settings(p)) out.push_back(std::move(kv));
  return out;
}

Preset preset_from_config(const ConfigPairs& config) {
  if (config.empty() || config.front().first != "preset") {
    throw std::runtime_error("the journal's config does not start with its preset");
  }
  try {
    Preset p = preset(config.front().second);
    for (std::size_t i = 1; i < config.size(); ++i) {
      set_setting(p, config[i].first, config[i].second);
    }
    return p;
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(std::string("the journal's config does not fit this orni: ") +
                             e.what());
  }
}

}  // namespace orni::sim
