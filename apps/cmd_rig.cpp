// `orni rig status`: connects, reads the rig's status and its diagnostics, prints them
// (rig/rig_status.hpp formats them). `orni rig bringup`: rig/bringup.hpp with the operator on
// stdin and stdout.
#include <cstdio>
#include <iostream>
#include <string>

#include "apps/checks.hpp"
#include "apps/commands.hpp"
#include "rig/bringup.hpp"
#include "rig/rig_status.hpp"
#include "rig/session.hpp"

namespace orni::app {
namespace {

class StdinOperator final : public rig::BringupOperator {
 public:
  std::string ask(const std::string& question) override {
    std::printf("%s\n", question.c_str());
    std::fflush(stdout);
    std::string line;
    if (!std::getline(std::cin, line)) {
      throw rig::BringupStopped("no answer (input ended) to: " + question);
    }
    return line;
  }
  void say(const std::string& line) override {
    std::printf("%s\n", line.c_str());
    std::fflush(stdout);
  }
};

}  // namespace

int run_rig_bringup(const RigBringupArgs& a) {
  if (a.limits.empty()) throw UsageError("--limits is required");
  require_output_file("--limits", a.limits + ".bringup.json");
  require_output_file("--limits", a.limits + ".bringup.md");
  rig::BringupOptions o;
  o.state_path = a.limits + ".bringup.json";
  o.report_path = a.limits + ".bringup.md";
  auto s = open_rig_session(a.link, a.time_scale);
  StdinOperator op;
  try {
    rig::run_bringup(*s, op, o);
  } catch (const rig::BringupStopped& e) {
    std::fprintf(stderr, "orni: bringup stopped: %s\n", e.what());
    return 1;
  }
  op.say("bringup: report in " + o.report_path);
  return 0;
}

int run_rig_status(const RigStatusArgs& a) {
  auto s = open_rig_session(a.link, a.time_scale);
  const rig::RigDiagnostics d = s->diagnostics();
  for (const std::string& line : rig::status_lines(s->rig_id(), s->tick_us(), s->status(), d)) {
    std::printf("%s\n", line.c_str());
  }
  std::fflush(stdout);
  return 0;
}

}  // namespace orni::app
