// A rig run's trials sample by sample, from its journal alone: `orni report --trials-csv FILE`
// (every sample of every trial with its phase) and `--trial-figures` (one force trace per
// trial). The samples' binary form is rig/trial.hpp's, documented in docs/rig.md.
#pragma once

#include <string>
#include <vector>

#include "evolve/journal.hpp"

namespace orni::app {

// CSV text, one row per sample of every trial, trials in the order written (numbered from 1):
// trial,individual,attempt,outcome,index,seq,phase,fx_N,fy_N,fz_N,cmd0_us,cmd1_us,cmd2_us,
// meas0_us,meas1_us,meas2_us. Forces as the rig streamed them (the session's tare; not the
// trial's baseline removed); a commanded or measured pulse the rig did not send is empty.
// Throws std::runtime_error naming the trial whose samples are not whole records.
std::string trials_csv(const evolve::Journal& journal);

// DIR/trials/trial-N.{svg,png} for every trial with samples: the three forces against time (at
// the trial's 1 kHz sample rate), the measured window shaded by its own series. Returns the
// files written.
std::vector<std::string> write_trial_figures(const evolve::Journal& journal, const std::string& dir);

}  // namespace orni::app
