// What a run leaves behind, all of it derivable from the journal alone: generations.csv,
// best.json and the paper's figures (fitness against generation, the best pattern, its
// actuator positions, a strip of one flap cycle).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "evolve/journal.hpp"
#include "rig/limits.hpp"
#include "rig/trial.hpp"
#include "rig/stand_prediction.hpp"
#include "sim/presets.hpp"
#include "sim/stand.hpp"

namespace orni::app {

using sim::ConfigPairs;  // sim/presets.hpp
using sim::config_pairs;
using sim::preset_from_config;

// The best ok individual of the whole run (highest fitness, then lowest id); false if none.
bool best_individual(const evolve::Journal& journal, evolve::Individual& out);

// best.json text for an individual flown with `p`.
std::string best_json(const sim::Preset& p, const evolve::Individual& ind);

// A rig run's reality gap: for every scored trial, the force measured on the stand beside the
// force the simulator predicts on its simulated stand (rig/stand_prediction.hpp) for the same genome, as
// reality_gap.csv and a scatter figure reality_gap.{svg,png}, the trial's spread over its cycles
// as error bars. Returns the files.
std::vector<std::string> write_reality_gap(const evolve::Journal& journal, const sim::Preset& p,
                                           const std::string& dir);

// Writes every output of a run into `dir` (created if missing). Returns the files written.
std::vector<std::string> write_run_outputs(const evolve::Journal& journal, const std::string& dir);

// Re-simulates a genome: writes <dir>/strip.{svg,png}, pattern and actuator figures and
// <dir>/trace.csv. Returns the files written.
std::vector<std::string> write_replay(const sim::Preset& p, const evolve::Genome& genome,
                                      const std::string& dir);

}  // namespace orni::app
