// MAP-Elites (Mouret & Clune 2015), building a Repertoire (evolve/repertoire.hpp) through the
// evaluator interface and the journal. Hand-written: no Debian package provides it.
//
// The run is a sequence of batches, each a journal generation of `batch_size` individuals
// (the last may be shorter), planned (Journal::add_generation) before it is evaluated. Batches
// 0 .. initial_batches-1 are random genomes, uniform in [-1, 1] per gene; every later genome is
// a variation of two elites picked uniformly from the archive (Iso+LineDD, Vassiliades & Mouret
// 2018: child = x + sigma_iso N(0, I) + sigma_line N(0, 1) (y - x), then folded into the
// pattern's box with in_unit_box, which decodes to the same pattern). A batch is a pure function
// of the archive after the previous one and (seed, batch number), so a killed run replays its
// archive from the journal and goes on to the same repertoire, whatever the evaluator's threads
// or processes.
//
// The archive: an evaluated genome whose result is ok and whose descriptor (DescriptorFn) is
// defined goes to the cell bin_of() gives it; it takes the cell when the cell is empty or when
// its fitness is strictly greater than the elite's (a tie keeps the elite). Within a batch,
// genomes are inserted in slot order once the whole batch is in.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "evolve/evaluator.hpp"
#include "evolve/journal.hpp"
#include "evolve/repertoire.hpp"
#include "evolve/run.hpp"
#include "evolve/servo_table.hpp"

namespace orni::evolve {

struct MapElitesSettings {
  RepertoireSpec spec;
  PatternKind pattern = PatternKind::sine;
  std::int64_t budget = 4000;   // evaluations
  std::uint64_t seed = 1;
  int batch_size = 100;         // genomes per batch (journal generation); not the threads'
  int initial_batches = 5;      // random batches before variation starts
  double sigma_iso = 0.02;      // gene units (the box is 2 wide: 0.01 of the paper's [0, 1])
  double sigma_line = 0.2;
};

// Throws std::invalid_argument with one line for settings that cannot run.
void validate(const MapElitesSettings& s);

// The settings as journal meta (map_elites.*, spec included) and back; JournalError-free:
// std::invalid_argument naming the key for a missing or malformed value.
std::vector<std::pair<std::string, std::string>> map_elites_meta(const MapElitesSettings& s);
MapElitesSettings map_elites_from_meta(const Journal& journal);

// A genome's normalised descriptor (one per spec descriptor, each in [0, 1]), or nothing when
// it has none (its motion cannot be played): it then fills no cell.
using DescriptorFn = std::function<std::optional<std::vector<double>>(const Genome&)>;

// The archive as a repertoire: one elite per filled cell, row-major.
class Archive {
 public:
  explicit Archive(RepertoireSpec spec);
  // True when `genome` took its cell (empty, or strictly better than its elite).
  bool offer(const Genome& genome, const std::vector<double>& descriptor, double fitness);
  std::size_t filled() const { return filled_; }
  const RepertoireSpec& spec() const { return spec_; }
  // The filled cells' elites, row-major.
  std::vector<Elite> elites() const;
  // The i-th filled cell's elite in row-major order (i < filled()).
  const Elite& elite(std::size_t i) const { return *cells_[order_.at(i)]; }

 private:
  RepertoireSpec spec_;
  std::vector<std::optional<Elite>> cells_;
  std::vector<std::size_t> order_;  // filled cell indices, ascending
  std::size_t filled_ = 0;
};

// The batch `batch` of a run (its genomes, in slot order): random while batch <
// initial_batches or the archive is empty, else Iso+LineDD variations of its elites.
std::vector<Genome> plan_batch(const MapElitesSettings& s, std::size_t genes,
                               const Archive& archive, std::int64_t batch);

struct MapElitesProgress {
  Progress run;           // generation = batch; generations = batches in the budget
  std::size_t filled = 0;  // cells filled after the last complete batch
  double best = 0;         // best elite's fitness
};

// Runs to the budget or until `stop` (checked after every reported sub-batch; the batch in
// flight is finished and journaled first). The evaluator gets each batch through
// evaluate_batches in sub-batches of `eval_batch` genomes (its threads' or workers' share: it
// changes nothing in the result). `out`, when given, receives the archive as it stands at the
// end (finished or stopped), `evaluations` and `pattern` set, `source` left to the caller.
// The evaluator is activated before the first genome it gets and left active for its owner.
RunStatus run_map_elites(Journal& journal, Evaluator& evaluator, const MapElitesSettings& s,
                         const DescriptorFn& describe, int eval_batch,
                         const std::function<void(const MapElitesProgress&)>& report,
                         const std::atomic<bool>& stop, Repertoire* out);

// ---- Behaviour descriptors of a motion as played ---------------------------------------

// The first harmonic of one period of samples x[0..n-1] (one DFT bin, by hand): x is
// approximately mean + amplitude sin(2 pi i / n + phase_rad). phase in (-pi, pi].
struct Harmonic {
  double amplitude = 0;
  double phase_rad = 0;
};
Harmonic first_harmonic(std::span<const double> x);

// What the descriptors are measured on: the table a genome plays (build_servo_table under the
// run's limits and policy), read back through the channel map as each pattern channel's
// displacement from rest in µs (sign undone). The flapping motion is pattern channel 0 for the
// direct model (the flap hinge), the mean of channels 1 and 2 for the cable model (the two
// struts flap together); the second motion is the pitch: channel 2 (direct), half the
// difference of channels 1 and 2 (cable).
struct Behaviour {
  double flap_hz = 0;    // 1 / the period as played
  double stroke_us = 0;  // the flapping motion's first-harmonic amplitude, µs
  double phase_rad = 0;  // the pitch's first-harmonic phase less the flapping's, in (-pi, pi]
};
std::optional<Behaviour> table_behaviour(const TableBuild& build, const ChannelMap& map,
                                         const ServoLimitSet& limits, bool direct_actuation);

// The spec of those three: flap_hz over the pattern's frequency range (sine: freq_min..max;
// Bezier: 1/period_max..1/period_min), stroke_us over 0 .. the flapping servo's largest
// excursion from rest under `limits`, phase_rad over -pi..pi. `bins` per descriptor.
RepertoireSpec behaviour_spec(PatternKind kind, const PatternRanges& ranges,
                              const ServoLimitSet& limits, const ChannelMap& map,
                              bool direct_actuation, std::vector<int> bins);
// A behaviour normalised by the spec: (v - lo) / (hi - lo), clamped to [0, 1].
std::vector<double> normalise(const RepertoireSpec& spec, const Behaviour& b);

}  // namespace orni::evolve
