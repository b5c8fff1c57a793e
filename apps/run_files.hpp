// What a run leaves behind, all of it derivable from the journal alone: generations.csv,
// best.json and the paper's figures (fitness against generation, the best pattern, its
// actuator positions, a strip of one flap cycle).
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "evolve/journal.hpp"
#include "sim/presets.hpp"

namespace orni::app {

using ConfigPairs = std::vector<std::pair<std::string, std::string>>;

// A run's config as the journal keeps it: ("preset", name) then every setting.
ConfigPairs config_pairs(const sim::Preset& p);
// Rebuilds the preset from a journal's config; throws std::runtime_error naming an unknown
// setting or value (a journal from another version of orni).
sim::Preset preset_from_config(const ConfigPairs& config);

// The best ok individual of the whole run (highest fitness, then lowest id); false if none.
bool best_individual(const evolve::Journal& journal, evolve::Individual& out);

// best.json text for an individual flown with `p`.
std::string best_json(const sim::Preset& p, const evolve::Individual& ind);

// A rig run's reality gap: for every scored trial, the force measured on the stand beside the
// force the simulator predicts on its simulated stand for the same pattern (scaled as the table
// was), as reality_gap.csv and a scatter figure reality_gap.{svg,png}. Returns the files.
// The simulator's prediction of a genome's stand trial (its table scaled by `scale` as the
// limits policy did): the mean vertical force on the load cell, N; NaN when the simulation
// cannot say. What the reality gap compares a measurement with.
double predicted_stand_force_N(const sim::Preset& p, const evolve::Genome& genome, double scale);

std::vector<std::string> write_reality_gap(const evolve::Journal& journal, const sim::Preset& p,
                                           const std::string& dir);

// Writes every output of a run into `dir` (created if missing). Returns the files written.
std::vector<std::string> write_run_outputs(const evolve::Journal& journal, const std::string& dir);

// Re-simulates a genome: writes <dir>/strip.{svg,png}, pattern and actuator figures and
// <dir>/trace.csv. Returns the files written.
std::vector<std::string> write_replay(const sim::Preset& p, const evolve::Genome& genome,
                                      const std::string& dir);

}  // namespace orni::app
