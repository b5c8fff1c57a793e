// A repertoire of diverse good patterns, built in simulation by MAP-Elites (Mouret & Clune 2015;
// Cully et al., Nature 2015) and searched on the stand by Intelligent Trial and Error
// (`--optimizer ite`). This header is the contract between the two: the builder
// (`orni repertoire build`, repertoire.cpp) writes one, the stand optimiser reads one.
//
// The behaviour space is a grid over `spec.names.size()` descriptors, each normalised to [0, 1]
// and cut into `spec.bins[i]` equal bins; a cell holds at most one elite, the best genome the
// simulator found whose behaviour falls in it. Descriptors are measured on the motion as it is
// played (the servo table under the run's limits and table policy), so a repertoire built under
// one stand's limits describes what that stand can play.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "evolve/genome.hpp"
#include "evolve/pattern.hpp"

namespace orni::evolve {

struct RepertoireSpec {
  std::vector<std::string> names;  // one per descriptor, e.g. "flap_hz", "stroke", "phase"
  std::vector<int> bins;           // bins per descriptor (same length as names, each >= 1)
  // What each normalised descriptor 0 and 1 mean, in the descriptor's own unit (documented).
  std::vector<double> lo, hi;
};

struct Elite {
  std::vector<int> cell;           // bin index per descriptor
  std::vector<double> descriptor;  // normalised, in [0, 1] per descriptor
  Genome genome;
  double fitness = 0;              // the simulator's score (the same score the stand measures)
};

struct Repertoire {
  PatternKind pattern = PatternKind::sine;
  RepertoireSpec spec;
  std::vector<Elite> elites;        // one per filled cell, ordered by cell (row-major)
  std::int64_t evaluations = 0;     // simulator evaluations spent building it
  std::string source;               // preset, limits and settings it was built with (one line)
};

// The repertoire file (JSON, docs/evolution.md "Repertoire"): written atomically (a temporary
// beside `path`, synced, renamed), so a kill leaves the old file or the new one. load() throws
// std::runtime_error with one line naming the file and what is wrong (not JSON, a missing or
// mistyped field, a cell out of the grid or given twice, a descriptor outside [0, 1], a genome
// of the wrong gene count for its pattern, a non-finite number).
void save_repertoire(const std::string& path, const Repertoire& r);
Repertoire load_repertoire(const std::string& path);

// --- Helpers shared by the builder, the file and the stand optimiser ---

// The bin of a normalised descriptor d in [0, 1] among `bins` equal bins: floor(d * bins),
// with d = 1 in the last bin (and anything below 0 in bin 0, above 1 in the last).
int bin_of(double d, int bins);
// Row-major index of `cell` in the grid (the last descriptor varies fastest), and the cells.
std::size_t cell_index(const RepertoireSpec& spec, const std::vector<int>& cell);
std::size_t cell_count(const RepertoireSpec& spec);
// Empty when `r` is a well-formed repertoire (what load() checks after parsing: the spec, each
// elite's cell inside the grid and matching bin_of() of its descriptor, no cell twice,
// descriptors in [0, 1], finite numbers, the pattern's gene count); otherwise one line.
// save() refuses a repertoire this rejects.
std::string validate(const Repertoire& r);

}  // namespace orni::evolve
