// The run journal: one SQLite file per run holding its config and seed and every individual
// ever made, with genes, generation, parents, fitness, reason and metrics. Written in
// transactions before anything is reported, so a run killed at any moment resumes from it.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <stdexcept>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "evolve/individual.hpp"

struct sqlite3;

namespace orni::evolve {

// Any problem with a journal file: one line naming the file and what is wrong.
struct JournalError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

inline constexpr int kJournalSchemaVersion = 1;

// Per-generation summary, over every individual of the generation (inherited results count).
struct GenerationSummary {
  int generation = 0;
  int evaluated = 0;  // evaluations actually run for this generation
  int failed = 0;     // results with ok == false
  double best = 0, mean = 0, median = 0, worst = 0;  // over ok results; 0 when none
  double wall_s = 0;  // wall-clock time spent evaluating this generation (cumulative on resume)
};

// One trial: an evaluation attempt on a rig, with what was uploaded and measured.
struct TrialRecord {
  std::int64_t individual = -1;
  int attempt = 0;           // 1, 2, ... for one individual, across resumes
  std::string outcome;       // scored, refused, aborted, failed
  std::string reason;        // one line; empty when scored
  std::string started_utc;
  double duration_s = 0;
  std::string summary_json;  // the evaluator's figures (forces, spread, drops, phases, faults)
  std::string table;         // binary: the uploaded table
  std::string samples;       // binary: raw load-cell samples and commanded pulses
};

class Journal {
 public:
  // Creates a new journal; refuses (JournalError) if the file exists, so nothing is ever
  // overwritten. `config` is free-form (key, value) text pairs stored verbatim, `seed` the run's.
  static Journal create(const std::string& path,
                        const std::vector<std::pair<std::string, std::string>>& config,
                        std::uint64_t seed);
  // Opens an existing journal read-write for resuming; JournalError if it is missing, not a
  // SQLite database, fails its integrity check, has another schema version, or is open for
  // writing in another process (create() and open() hold an exclusive flock until closed).
  static Journal open(const std::string& path);
  // Opens read-only (orni report).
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
  // JournalError if any of its ids or (generation, slot) pairs already exist.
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

  // ---- trials: evaluation attempts on a rig ---------------------------------------------
  // Every attempt is written, in its own durable transaction, whatever its outcome; an aborted
  // one leads to no result and the individual is evaluated again (attempt + 1). The table is
  // created on first use, so journals made before it existed still open.
  void add_trial(const TrialRecord& t);
  // Trials of one individual (or all with individual = -1), in the order written.
  std::vector<TrialRecord> trials(std::int64_t individual = -1) const;

 private:
  Journal(sqlite3* db, std::string path);
  void lock_for_writing();
  sqlite3* db_ = nullptr;
  std::string path_;
  int lock_fd_ = -1;  // flock held by a read-write journal
};

}  // namespace orni::evolve
