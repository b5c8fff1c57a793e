// The simulator's prediction of a rig trial: the simulated stand as a rig run plays its genomes
// (the preset's model driven through the servo table under the run's limits, its table policy
// and its trial cycles), and a genome's mean stand force on it. Needs the simulator: in
// orni_rig_sim, never in the host library.
#pragma once

#include <optional>

#include "evolve/genome.hpp"
#include "evolve/journal.hpp"
#include "rig/limits.hpp"
#include "rig/trial.hpp"
#include "rig/trial_table.hpp"
#include "sim/presets.hpp"
#include "sim/stand.hpp"

namespace orni::rig {

// The simulated stand under `limits` (tick, channel limits), `policy` and the trial's cycles
// (sim::stand_setup). What each trial's force is predicted with before it is played (the peak,
// against the force limit), live on the console and in the report (the mean).
sim::StandSetup predicted_stand(const sim::Preset& p, const Limits& limits, TablePolicy policy,
                                const TrialSpec& trial);
// The same from what a rig run's journal stores (rig.limits_toml, rig.table_policy,
// rig.measure_cycles), so a report from any directory predicts what the rig played; nullopt for
// a journal without them (not a rig run).
std::optional<sim::StandSetup> predicted_stand(const evolve::Journal& journal,
                                               const sim::Preset& p);

// A genome's predicted stand trial on `stand`: the mean vertical force on the load cell over the
// measured cycles, N, the policy applied as the rig applies it; NaN when the simulation cannot
// say (a refused table, an explosion).
double predicted_stand_force_N(const sim::StandSetup& stand, const sim::Preset& p,
                               const evolve::Genome& genome);

}  // namespace orni::rig
