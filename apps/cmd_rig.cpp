// `orni rig status`: connects, reads the rig's status and its diagnostics, prints them
// (rig/rig_status.hpp formats them).
#include <cstdio>
#include <string>

#include "apps/commands.hpp"
#include "rig/rig_status.hpp"
#include "rig/session.hpp"

namespace orni::app {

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
