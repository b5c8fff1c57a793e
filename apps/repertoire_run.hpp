// The parts of `orni repertoire build` that the threaded build and the MPI build (rank 0) share.
#pragma once

#include <optional>
#include <string>

#include "apps/commands.hpp"
#include "evolve/evaluator.hpp"
#include "evolve/journal.hpp"
#include "evolve/map_elites.hpp"
#include "sim/presets.hpp"

namespace orni::app {

struct PreparedRepertoire {
  sim::Preset preset;
  std::string dir;
  std::optional<evolve::Journal> journal;  // open for writing
  evolve::MapElitesSettings settings;
  bool resuming = false;
};

// Creates DIR/run.db for a new build, or opens it with --resume (the journal's settings, flags
// that would change them refused); UsageError in one line for anything wrong, before anything
// is written.
PreparedRepertoire prepare_repertoire(const RepertoireArgs& a);

// Runs MAP-Elites on `evaluator` (sub-batches of `eval_batch`), progress on stderr, Ctrl-C
// finishing the sub-batch in flight; finished, writes repertoire.json and the map. Returns 0
// finished, 130 stopped.
int drive_repertoire(PreparedRepertoire& run, evolve::Evaluator& evaluator, int eval_batch);

}  // namespace orni::app
