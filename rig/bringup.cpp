#include "rig/bringup.hpp"

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <functional>
#include <optional>
#include <sstream>

#include <nlohmann/json.hpp>

#include "evolve/atomic_file.hpp"
#include "rig/limits.hpp"
#include "rig/rig_commands.hpp"
#include "rig/rig_evaluator.hpp"

namespace orni::rig {
namespace {

using namespace std::chrono_literals;
using Json = nlohmann::json;

// The state file: {"rig_id": N, "steps": {"identity": ["finding", ...], ...}}, the findings
// of every step passed. The report is made from it whole after each step.
struct State {
  std::optional<std::uint32_t> rig_id;
  Json steps = Json::object();
  Json data = Json::object();  // the load-cell steps' figures, which the servos step writes
};

State load_state(const std::string& path) {
  State st;
  std::ifstream in(path);
  if (!in) return st;  // nothing yet: a first bring-up
  std::stringstream text;
  text << in.rdbuf();
  const Json j = Json::parse(text.str(), nullptr, false);
  if (j.is_discarded() || !j.is_object() || !j.contains("rig_id") ||
      !j["rig_id"].is_number_unsigned() || !j.contains("steps") || !j["steps"].is_object()) {
    throw BringupStopped(path + ": not a bring-up state file");
  }
  st.rig_id = j["rig_id"].get<std::uint32_t>();
  st.steps = j["steps"];
  if (j.contains("data") && j["data"].is_object()) st.data = j["data"];
  return st;
}

void save(const State& st, const BringupOptions& o) {
  Json j;
  j["rig_id"] = st.rig_id.value_or(0);
  j["steps"] = st.steps;
  j["data"] = st.data;
  evolve::write_file_atomically(o.state_path, j.dump(2) + "\n");
  std::string md = "# Bring-up of rig " + std::to_string(st.rig_id.value_or(0)) + "\n";
  for (const char* step : kBringupSteps) {
    if (!st.steps.contains(step)) continue;
    md += std::string("\n## ") + step + "\n\n";
    for (const auto& line : st.steps[step]) md += "- " + line.get<std::string>() + "\n";
  }
  evolve::write_file_atomically(o.report_path, md);
}

// The first status received after `after` for which pred holds, within `wait`.
std::optional<RigStatus> status_after(Session& s, Clock::time_point after,
                                      std::chrono::milliseconds wait,
                                      const std::function<bool(const RigStatus&)>& pred) {
  const auto deadline = s.clock().now() + s.host_time(wait);
  for (;;) {
    const RigStatus st = s.status();
    if (st.valid && st.at > after && pred(st)) return st;
    if (s.clock().now() >= deadline) return std::nullopt;
    s.idle(s.host_time(20ms));
  }
}

bool yes(const std::string& answer) { return answer == "y" || answer == "yes"; }

std::vector<std::string> step_identity(Session& s, BringupOperator& op) {
  const RigDiagnostics d = s.diagnostics();
  std::vector<std::string> found = {
      "rig id " + std::to_string(s.rig_id()) + ", control tick " + std::to_string(s.tick_us()) +
          " us, protocol version " + std::to_string(proto::kProtocolVersion),
      std::string("board clock: ") + to_string(d.clock_source) +
          (d.clock_hz > 0 ? " at " + std::to_string(d.clock_hz) + " Hz" : "")};
  for (const auto& f : found) op.say("  " + f);
  if (!yes(op.ask("Is this the rig you mean to bring up? [y/n]"))) {
    throw BringupStopped("identity: not the rig the operator meant; nothing was changed");
  }
  return found;
}

std::vector<std::string> step_clock(Session& s, BringupOperator& op) {
  const RigDiagnostics d = s.diagnostics();
  switch (d.clock_check) {
    case fw::ClockVerdict::mismatch:
      throw BringupStopped("clock: the board measured its core clock at " +
                           std::to_string(d.clock_hz) +
                           " Hz, not what its board definition says: the crystal does not match "
                           "(fault clock_mismatch; the rig will not arm). Build the image for "
                           "this board (scripts/build_mcu.sh BOARD)");
    case fw::ClockVerdict::ok: {
      const std::string f = "the core clock matches the board definition (" +
                            std::to_string(d.clock_hz) + " Hz measured at boot)";
      op.say("  " + f);
      return {f};
    }
    case fw::ClockVerdict::not_checked: break;
  }
  const std::string f = "the board made no clock check (a simulated rig, or no reference)";
  op.say("  " + f);
  return {f};
}

// Asks the operator to do something to the e-stop loop, then waits for a status showing the
// input `demanded` (and, released, the hold over). false: the rig did not show it.
bool estop_shows(Session& s, BringupOperator& op, const BringupOptions& o,
                 const std::string& ask, bool demanded) {
  op.ask(ask);
  const auto asked = s.clock().now();
  return status_after(s, asked, o.status_wait, [&](const RigStatus& st) {
           return demanded ? (st.flags & kStatusEStop) != 0
                           : (st.flags & (kStatusEStop | kStatusEStopHeld)) == 0;
         }).has_value();
}

std::vector<std::string> step_estop(Session& s, BringupOperator& op, const BringupOptions& o) {
  std::vector<std::string> found;
  const auto check = [&](const std::string& ask, bool demanded, const std::string& what,
                         const std::string& hint) {
    if (!estop_shows(s, op, o, ask, demanded)) {
      throw BringupStopped("e-stop: the rig did not show " + what + " within " +
                           std::to_string(o.status_wait.count()) + " ms: " + hint);
    }
    found.push_back("the rig showed " + what);
    op.say("  " + found.back());
  };
  check("Make sure the e-stop is released, then press Enter.", false, "the e-stop released",
        "check that the loop is closed (NC contact, connector, wire to the input pin)");
  check("Press the e-stop, then press Enter.", true, "the e-stop pressed",
        "the input does not follow the button: check the wiring to the e-stop pin");
  check("Release the e-stop, then press Enter.", false, "the e-stop released again",
        "the input stays open: check the contact and the loop");
  if (yes(op.ask("Does the e-stop loop have a test connector? [y/n]"))) {
    check("Unplug the test connector (the loop open), then press Enter.", true,
          "the open circuit as a stop", "an open loop must stop the rig: the wiring is not NC");
    check("Plug the test connector back in, then press Enter.", false,
          "the loop closed again", "check the connector");
  } else {
    found.push_back("no test connector: the open-circuit test was not made");
  }
  if (s.status().state == proto::State::fault) s.clear_fault();
  s.take_faults();  // the e-stop faults the test asked for: seen, not a fault of what follows
  return found;
}

constexpr const char* kAxis[3] = {"x", "y", "z"};

template <class... A>
std::string strf(const char* format, A... args) {
  char buf[512];
  std::snprintf(buf, sizeof buf, format, args...);
  return buf;
}

std::vector<std::string> step_loadcell(Session& s, BringupOperator& op, const BringupOptions& o,
                                       State& st) {
  op.ask("Take every mass and hand off the stand (the ornithopter mounted, nothing else), then "
         "press Enter.");
  LoadcellCheck c;
  try {
    c = check_loadcell(s, o.loadcell, o.noise_samples);
  } catch (const CalibrationError& e) {
    throw BringupStopped(std::string("loadcell: ") + e.what());
  }
  std::string dead;
  for (std::size_t a = 0; a < 3; ++a) {
    if (!c.converts[a]) dead += std::string(dead.empty() ? "" : ", ") + kAxis[a];
  }
  if (!dead.empty()) {
    throw BringupStopped("loadcell: dead: no conversions from axis " + dead +
                         " (the reading does not follow an offset change): the board reads the "
                         "three HX711 together, so one that never converts stops all: check "
                         "each HX711's DOUT and SCK wiring and its supply");
  }
  std::string stuck;
  for (std::size_t a = 0; a < 3; ++a) {
    if (!c.stuck[a]) continue;
    if (stuck.empty()) {
      stuck = strf("loadcell: axis %s stuck: the same reading (%.0f counts) in all %u samples: "
                   "check the wiring of axis %s's HX711 (DOUT and SCK)",
                   kAxis[a], c.noise.mean_counts[a], c.noise.samples, kAxis[a]);
    } else {
      stuck += strf("; axis %s stuck too", kAxis[a]);
    }
  }
  if (!stuck.empty()) throw BringupStopped(stuck);
  std::vector<std::string> found;
  for (std::size_t a = 0; a < 3; ++a) {
    found.push_back(strf("axis %s: mean %.1f counts, noise %.2f counts (standard deviation) over "
                         "%u samples, unloaded",
                         kAxis[a], c.noise.mean_counts[a], c.noise.sd_counts[a], c.noise.samples));
    op.say("  " + found.back());
  }
  st.data["loadcell"] = {{"samples", c.noise.samples},
                         {"mean_counts", c.noise.mean_counts},
                         {"sd_counts", c.noise.sd_counts}};
  return found;
}

std::vector<std::string> step_loadcell_cal(Session& s, BringupOperator& op,
                                           const BringupOptions& o, State& st) {
  LoadcellPlan p = o.loadcell;
  if (!p.base) p.base = nominal_config(o.servos);
  const Operator place = [&op](int axis, int sign, LoadStep step, double mass_g) {
    const std::string where = std::string(sign > 0 ? "+" : "-") + kAxis[axis];
    if (step == LoadStep::place) {
      op.ask(strf("Hang %g g on %s%s, then press Enter.", mass_g, where.c_str(),
                  axis == 2 ? " (from the stand)" : " (over a pulley, pulling the stand that way)"));
    } else {
      op.ask("Remove the mass from " + where + ", then press Enter.");
    }
  };
  LoadCellCalibration c;
  try {
    c = calibrate_loadcell(s, p, place, [&op](const std::string& l) { op.say("  " + l); });
  } catch (const CalibrationError& e) {
    throw BringupStopped(std::string("loadcell-cal: ") + e.what());
  }
  std::vector<std::string> found;
  for (std::size_t a = 0; a < 3; ++a) {
    found.push_back(strf("axis %s: gain %d uN per count, offset %d counts (%g g)", kAxis[a],
                         c.gain_uN_per_count[a], c.offset_counts[a], c.mass_g));
  }
  st.data["loadcell-cal"] = {{"gain_uN_per_count", c.gain_uN_per_count},
                             {"offset_counts", c.offset_counts},
                             {"mass_g", c.mass_g}};
  return found;
}

// The load-cell steps' figures, as the state file holds them (absent: not passed).
std::optional<LoadCellCalibration> recorded_cal(const State& st) {
  if (!st.data.contains("loadcell-cal")) return std::nullopt;
  const Json& j = st.data["loadcell-cal"];
  LoadCellCalibration c;
  c.gain_uN_per_count = j.at("gain_uN_per_count").get<std::array<std::int32_t, 3>>();
  c.offset_counts = j.at("offset_counts").get<std::array<std::int32_t, 3>>();
  c.mass_g = j.at("mass_g").get<double>();
  return c;
}

std::optional<LoadCellNoise> recorded_noise(const State& st) {
  if (!st.data.contains("loadcell")) return std::nullopt;
  const Json& j = st.data["loadcell"];
  LoadCellNoise n;
  n.samples = j.at("samples").get<std::uint32_t>();
  n.mean_counts = j.at("mean_counts").get<std::array<double, 3>>();
  n.sd_counts = j.at("sd_counts").get<std::array<double, 3>>();
  return n;
}

// The load-cell calibration of the step before on the rig (a rig restarted between the two
// steps has lost it unless its firmware stored it): its configuration, or the nominal one.
void commit_cal(Session& s, const LoadCellCalibration& c, const CalibrationPlan& plan) {
  proto::Config cfg = nominal_config(plan);
  try {
    s.get(proto::ConfigKey::limits_crc32);
    cfg = s.read_config();
  } catch (const SessionError& e) {
    if (e.reject != proto::Reject::no_limits) throw;
  }
  bool same = true;
  for (std::size_t a = 0; a < 3; ++a) {
    same = same && cfg.gain_uN_per_count[a] == c.gain_uN_per_count[a] &&
           cfg.offset_counts[a] == c.offset_counts[a];
    cfg.gain_uN_per_count[a] = c.gain_uN_per_count[a];
    cfg.offset_counts[a] = c.offset_counts[a];
  }
  if (!same) s.configure(cfg);
}

std::vector<std::string> step_servos(Session& s, BringupOperator& op, const BringupOptions& o,
                                     const State& st) {
  if (!yes(op.ask("The servos will move through their travel to find its ends: keep hands and "
                  "cables clear of the wings. Start? [y/n]"))) {
    throw BringupStopped("servos: the operator did not start the calibration; nothing moved");
  }
  Limits l;
  try {
    if (const auto c = recorded_cal(st)) commit_cal(s, *c, o.servos);
    l = calibrate_servos(s, o.servos, [&op](const std::string& line) { op.say("  " + line); },
                         o.interrupt);
  } catch (const CalibrationInterrupted& e) {
    throw BringupStopped(std::string("servos: ") + e.what() + "; " + o.limits_path +
                         " was not written: run the bring-up again to resume at servos");
  } catch (const std::exception& e) {
    throw BringupStopped(std::string("servos: ") + e.what());
  }
  l.loadcell = recorded_cal(st);
  l.loadcell_noise = recorded_noise(st);
  if (o.calibrated_utc) l.calibrated_utc = o.calibrated_utc();
  save_limits(o.limits_path, l);
  std::vector<std::string> found;
  for (std::size_t ch = 0; ch < 3; ++ch) {
    const ChannelCalibration& c = l.channel[ch];
    found.push_back(strf("channel %zu: %d..%d us (ends by %s, %s), rest %d us, slew limit %d us/s",
                         ch, c.limits.min_pulse_us, c.limits.max_pulse_us, std::string(to_string(c.min_found_by)).c_str(),
                         std::string(to_string(c.max_found_by)).c_str(), c.limits.rest_pulse_us,
                         c.limits.max_speed_us_per_s));
  }
  found.push_back(strf("wrote %s (limits_crc32 0x%08X)", o.limits_path.c_str(), l.crc32()));
  op.say("  " + found.back());
  return found;
}

std::vector<std::string> step_first_play(Session& s, BringupOperator& op,
                                         const BringupOptions& o) {
  Limits l;
  try {
    l = load_limits(o.limits_path);
    check_limits_match(l, o.limits_path, s.rig_id(), s.tick_us());
  } catch (const std::invalid_argument& e) {
    throw BringupStopped(std::string("first-play: ") + e.what());
  }
  const TableBuild t = rest_sine_table(l, o.play_fraction, o.play_period_s);
  if (t.refused) {
    throw BringupStopped("first-play: the rest-centred sine breaks the limits of " +
                         o.limits_path + ": " + t.reason);
  }
  const int cycles = o.play.ramp_in_cycles + o.play.settle_cycles + o.play.measure_cycles +
                     o.play.ramp_out_cycles;
  if (!yes(op.ask(strf("The servos will play a sine about rest, %.0f %% of their travel, %.2f s "
                       "a cycle, for %d cycles: keep clear of the wings. Start? [y/n]",
                       100 * o.play_fraction, t.period_s, cycles)))) {
    throw BringupStopped("first-play: the operator did not start the play; nothing moved");
  }
  TrialResult r;
  try {
    r = play_table(s, l, o.limits_path, t, o.play, default_trial_base());
  } catch (const std::exception& e) {
    throw BringupStopped(std::string("first-play: ") + e.what());
  }
  if (r.outcome != TrialOutcome::scored) {
    throw BringupStopped("first-play: " + std::string(to_string(r.outcome)) + ": " + r.reason);
  }
  std::vector<std::string> found = {
      strf("played %zu samples a cycle (%.2f s), %.0f %% of the travel about rest, %d cycles",
           t.table.size(), t.period_s, 100 * o.play_fraction, cycles),
      strf("mean force %+.3f, %+.3f, %+.3f N (x, y, z), peak %+.3f, %+.3f, %+.3f N, over %zu "
           "samples",
           r.mean_force_N[0], r.mean_force_N[1], r.mean_force_N[2], r.peak_force_N[0],
           r.peak_force_N[1], r.peak_force_N[2], r.samples_measured)};
  for (const auto& f : found) op.say("  " + f);
  if (!yes(op.ask("Did the motion look right (smooth, centred on rest, no knock at either end)? "
                  "[y/n]"))) {
    throw BringupStopped("first-play: the operator saw the motion go wrong: check each horn and "
                         "linkage, then run the bring-up again (it resumes at first-play)");
  }
  found.push_back("the operator saw the motion look right");
  return found;
}

}  // namespace

BringupOutcome run_bringup(Session& s, BringupOperator& op, const BringupOptions& o) {
  if (o.limits_path.empty()) throw BringupStopped("no limits file to write");
  if (!o.until.empty() &&
      std::find(std::begin(kBringupSteps), std::end(kBringupSteps), o.until) == std::end(kBringupSteps)) {
    throw BringupStopped("no bring-up step '" + o.until + "'");
  }
  State st = load_state(o.state_path);
  if (st.rig_id && *st.rig_id != s.rig_id()) {
    throw BringupStopped(o.state_path + ": is the bring-up of rig " + std::to_string(*st.rig_id) +
                         ", but this is rig " + std::to_string(s.rig_id()));
  }
  st.rig_id = s.rig_id();
  BringupOutcome out;
  for (const char* step : kBringupSteps) {
    if (st.steps.contains(step)) {
      out.skipped.push_back(step);
      op.say(std::string("bringup: ") + step + ": passed before, skipped");
      if (step == o.until) return out;
      continue;
    }
    op.say(std::string("bringup: ") + step);
    const std::string name = step;
    std::vector<std::string> found;
    if (name == "identity") found = step_identity(s, op);
    if (name == "clock") found = step_clock(s, op);
    if (name == "estop") found = step_estop(s, op, o);
    if (name == "loadcell") found = step_loadcell(s, op, o, st);
    if (name == "loadcell-cal") found = step_loadcell_cal(s, op, o, st);
    if (name == "servos") found = step_servos(s, op, o, st);
    if (name == "first-play") found = step_first_play(s, op, o);
    st.steps[step] = found;
    save(st, o);
    out.passed.push_back(step);
    if (name == o.until) {
      op.say("bringup: stopped after " + name + " as asked");
      return out;
    }
  }
  out.complete = true;
  op.say("bringup: every step passed; the rig's limits are in " + o.limits_path);
  return out;
}

}  // namespace orni::rig
