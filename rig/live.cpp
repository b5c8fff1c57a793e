#include "rig/live.hpp"

namespace orni::rig {

const char* to_string(TrialPhase p) {
  switch (p) {
    case TrialPhase::idle: return "idle";
    case TrialPhase::baseline: return "baseline";
    case TrialPhase::upload: return "upload";
    case TrialPhase::ramp_in: return "ramp-in";
    case TrialPhase::steady: return "steady";
    case TrialPhase::ramp_out: return "ramp-out";
    case TrialPhase::stopping: return "stopping";
    case TrialPhase::scoring: return "scoring";
    case TrialPhase::cooldown: return "cooldown";
  }
  return "?";
}

}  // namespace orni::rig
