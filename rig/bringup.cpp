#include "rig/bringup.hpp"

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <functional>
#include <optional>
#include <sstream>

#include <nlohmann/json.hpp>

#include "evolve/atomic_file.hpp"

namespace orni::rig {
namespace {

using namespace std::chrono_literals;
using Json = nlohmann::json;

// The state file: {"rig_id": N, "steps": {"identity": ["finding", ...], ...}}, the findings
// of every step passed. The report is made from it whole after each step.
struct State {
  std::optional<std::uint32_t> rig_id;
  Json steps = Json::object();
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
  return st;
}

void save(const State& st, const BringupOptions& o) {
  Json j;
  j["rig_id"] = st.rig_id.value_or(0);
  j["steps"] = st.steps;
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
  return found;
}

}  // namespace

BringupOutcome run_bringup(Session& s, BringupOperator& op, const BringupOptions& o) {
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
      continue;
    }
    op.say(std::string("bringup: ") + step);
    const std::string name = step;
    std::vector<std::string> found;
    if (name == "identity") found = step_identity(s, op);
    if (name == "clock") found = step_clock(s, op);
    if (name == "estop") found = step_estop(s, op, o);
    st.steps[step] = found;
    save(st, o);
    out.passed.push_back(step);
  }
  out.complete = true;
  op.say("bringup: every guided step passed. Next: orni calibrate servos --link ... --out LIMITS, "
         "orni calibrate loadcell --link ... --mass-g G --limits LIMITS, then a first play at "
         "low amplitude");
  return out;
}

}  // namespace orni::rig
