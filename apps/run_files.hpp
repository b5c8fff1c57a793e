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
#include "sim/presets.hpp"
#include "sim/stand.hpp"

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

// The simulated stand as a rig run plays its genomes: the preset's model driven through the
// servo table under the run's limits (tick, channel limits), its table policy and its trial
// cycles (sim::stand_setup). What each trial's force is predicted with before it is played (the
// peak, against the force limit), live on the console and in the report (the mean).
sim::StandSetup rig_stand_setup(const sim::Preset& p, const rig::Limits& limits,
                                rig::TablePolicy policy, const rig::TrialSpec& trial);
// The same from what a rig run's journal stores (rig.limits_toml, rig.table_policy,
// rig.measure_cycles), so a report from any directory predicts what the rig played; nullopt for
// a journal without them (not a rig run).
std::optional<sim::StandSetup> rig_stand_setup(const evolve::Journal& journal,
                                               const sim::Preset& p);

// The simulator's prediction of a genome's stand trial on `stand`: the mean vertical force on
// the load cell over the measured cycles, N, the policy applied as the rig applies it; NaN when
// the simulation cannot say (a refused table, an explosion).
double predicted_stand_force_N(const sim::StandSetup& stand, const sim::Preset& p,
                               const evolve::Genome& genome);

// A rig run's reality gap: for every scored trial, the force measured on the stand beside the
// force the simulator predicts on its simulated stand (rig_stand_setup) for the same genome, as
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
