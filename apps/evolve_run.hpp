// The parts of `orni evolve` that the threaded run and the MPI run (rank 0) share.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "apps/commands.hpp"
#include "evolve/evaluator.hpp"
#include "evolve/journal.hpp"
#include "evolve/optimizer.hpp"
#include "sim/presets.hpp"

namespace orni::app {

struct LiveConsole;  // apps/live_console.hpp

struct PreparedRun {
  sim::Preset preset;
  std::string dir;                         // where the outputs go
  std::optional<evolve::Journal> journal;  // open for writing
  bool resuming = false;                   // --resume
  bool rig = false;                        // --backend rig (resuming: the journal's backend)
  std::vector<evolve::Genome> initial_genomes;  // --seed-from: the first generation's first slots
  LiveConsole* console = nullptr;          // --console: told every generation and trial
  // --optimizer other than ga: its settings (new run: the flags; resuming: the journal's).
  std::optional<evolve::OptimizerSettings> optimizer;
};

// `--limits F [--table-policy P]` in simulation: the preset plays the servo table under F's
// limits and tick (drive.mode=servo-table), with P (else the preset's policy); UsageError for a
// bad file or policy. Also `orni repertoire build`'s.
void under_limits(sim::Preset& p, const EvolveArgs& a);

// Opens the journal to resume (--resume) or creates a new one in --out; UsageError for flags
// that do not fit, a journal that exists already or one that cannot be opened.
PreparedRun prepare_run(const EvolveArgs& a);

// Runs the evolution on `evaluator` in batches of `batch`, with progress on stderr and Ctrl-C
// handling; when it finished, closes the evaluator and writes the run's outputs. Returns the
// exit status: 0 finished, 3 paused by the rig (a fault that needs a person), 130 stopped by
// Ctrl-C (after saying how to resume; the evaluator is left to the caller).
int drive_run(PreparedRun& run, evolve::Evaluator& evaluator, int batch);

}  // namespace orni::app
