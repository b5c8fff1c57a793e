// The run journal: one SQLite file per run holding its config and seed and every individual
// ever made, with genes, generation, parents, fitness, reason and metrics. Written in
// transactions before anything is reported, so a run killed at any moment resumes from it.
//
// Integrity (since schema 2): every row of every table carries a CRC-64 of its contents (column
// `crc`), and a `census` table holds each table's row count. Opening a journal checks every
// row, the slots of every generation, the trials' numbering and the census before anything is
// written; a damaged journal is refused with one line naming the first bad row, and its file is
// left byte for byte as it was. A journal is created whole or not at all: it is built under a
// temporary name in the same directory and renamed into place. See docs/evolution.md.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <stdexcept>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "evolve/individual.hpp"

struct sqlite3;

namespace orni::evolve {

// Any problem with a journal file: one line naming the file and what is wrong.
struct JournalError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// 1: before row checksums (refused: see docs/evolution.md, "The journal's integrity").
// 2: every row with its CRC-64, the census, generations with their size (refused: metrics as
//    k=v text, trial samples without measured servo positions).
// 3: individuals.metrics a JSON object; trial samples with the measured servo positions
//    (rig/trial.hpp, docs/rig.md "Trial records").
inline constexpr int kJournalSchemaVersion = 3;

// CRC-64/XZ (ECMA-182 polynomial, reflected, initial value and final xor all ones): the
// row checksum. crc64("123456789") == 0x995DC9BBDF1939FA.
std::uint64_t crc64(std::string_view bytes);

// Per-generation summary, over every individual of the generation (inherited results count).
struct GenerationSummary {
  int generation = 0;
  int evaluated = 0;  // evaluations actually run for this generation
  int failed = 0;     // results with ok == false
  double best = 0, mean = 0, median = 0, worst = 0;  // over ok results; 0 when none
  double wall_s = 0;  // wall-clock time spent evaluating this generation (cumulative on resume)
};

// One attempt at evaluating an individual, filed by an evaluator that journals its own
// attempts (the rig, whose trials rig/trial_record.hpp maps onto these). The journal keeps them
// whole and checksummed and knows nothing of what they mean: `outcome` is the evaluator's word
// for how the attempt ended, `summary_json` its figures, `input` and `output` its binary data.
// Stored in the `trials` table (schema 3; columns outcome, reason, started_utc, duration_s,
// summary, table_data = input, samples = output: docs/rig.md, "Trial records").
struct AttemptRecord {
  std::int64_t individual = -1;
  int attempt = 0;           // 1, 2, ... for one individual, across resumes
  std::string outcome;       // the evaluator's word, never empty
  std::string reason;        // one line
  std::string started_utc;
  double duration_s = 0;
  std::string summary_json;  // a JSON object
  std::string input;         // binary: what the attempt was given
  std::string output;        // binary: what it measured
};

class Journal {
 public:
  // Creates a new journal; refuses (JournalError) if the file exists, so nothing is ever
  // overwritten. `config` is free-form (key, value) text pairs stored verbatim, `seed` the run's,
  // `meta` run-level values stored with them (as set_meta would, reserved keys refused).
  // Atomic: the journal is built whole (schema, seed, config, meta) in a new hidden file beside
  // `path`, synced and renamed to `path` (never over an existing file), so a process killed at
  // any moment leaves either no file at `path` or a journal that open() accepts. Temporaries
  // left by killed creations (no process holds them) are removed by the next create() of the
  // same path.
  static Journal create(const std::string& path,
                        const std::vector<std::pair<std::string, std::string>>& config,
                        std::uint64_t seed,
                        const std::vector<std::pair<std::string, std::string>>& meta = {});
  // Opens an existing journal read-write for resuming; JournalError if it is missing, not a
  // SQLite database, fails its integrity check (pages, then every row's checksum and the
  // journal's structure), has another schema version, or is open for writing in another
  // process (create() and open() hold an exclusive flock until closed). The lock is taken and
  // every check made before the first write; a refused file is never written.
  static Journal open(const std::string& path);
  // Opens read-only (orni report), with the same checks.
  static Journal open_read_only(const std::string& path);

  Journal(Journal&&) noexcept;
  Journal& operator=(Journal&&) noexcept;
  ~Journal();

  const std::string& path() const { return path_; }
  std::uint64_t seed() const;
  std::vector<std::pair<std::string, std::string>> config() const;
  // Free-form run-level values (e.g. "status" = "running" | "stopped" | "finished").
  void set_meta(const std::string& key, const std::string& value);
  std::optional<std::string> meta(const std::string& key) const;

  // Stores a whole planned generation (results may be empty or inherited) in one transaction.
  // Its slots must be 0 .. size-1, each once. JournalError if any of its ids or (generation,
  // slot) pairs already exist.
  void add_generation(std::span<const Individual> planned);
  // Stores the results of evaluated individuals in one transaction; each id must exist and
  // have no result yet (JournalError otherwise: nothing is counted twice). `wall_s` is added
  // to the generation's evaluation time.
  void record_results(std::span<const std::pair<std::int64_t, Result>> results, double wall_s);
  // Marks a generation complete (all results in) and stores its summary, in one transaction.
  void complete_generation(int generation);

  // The highest generation stored, or -1 if none.
  int last_generation() const;
  bool generation_complete(int generation) const;
  // Every individual of a generation, ordered by slot, with results where stored.
  std::vector<Individual> generation(int generation) const;
  std::vector<GenerationSummary> summaries() const;  // complete generations, in order
  std::int64_t next_id() const;  // 1 + the largest id stored (0 when empty)
  std::int64_t evaluations() const;  // results recorded by evaluation (not inherited)

  // ---- attempts: an evaluator's own record of each try (the rig's trials) ----------------
  // Every attempt is written, in its own durable transaction, whatever its outcome; one that
  // leads to no result is followed by another (attempt + 1). Numbered 1, 2, ... in the order
  // written. JournalError for an individual that does not exist.
  void add_attempt(const AttemptRecord& a);
  // Attempts of one individual (or all with individual = -1), in the order written.
  std::vector<AttemptRecord> attempts(std::int64_t individual = -1) const;

 private:
  Journal(sqlite3* db, std::string path);
  sqlite3* db_ = nullptr;
  std::string path_;
  int lock_fd_ = -1;  // flock held by a read-write journal
};

// Testing only: called with the name of each step of Journal::create as it is passed
// ("temporary", "schema", "closed", "synced", "renamed", "directory synced"), so that a test
// can kill the process at each one. nullptr (the default) for none.
using CreateStepHook = void (*)(const char* step);
void set_create_step_hook(CreateStepHook hook);

}  // namespace orni::evolve
