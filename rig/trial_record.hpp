// The rig's record of one trial in the run journal, typed: its outcome an enum, its table and
// samples the binary forms of rig/trial.hpp. The journal stores it as one of its generic
// attempts (evolve::AttemptRecord: evolve/ knows nothing of rigs); this file is the mapping,
// and the only place the outcome's words are read or written (docs/rig.md, "Trial records":
// the `trials` table, journal schema 3, unchanged).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "evolve/journal.hpp"

namespace orni::rig {

enum class TrialOutcome {
  scored,   // a fitness
  refused,  // the table breaks the limits under the refuse policy: never reached the rig
  aborted,  // interrupted (fault, lost link, timeout, too many samples lost): run it again
};
// "scored", "refused", "aborted": the journal's, the console's and the log's word.
std::string_view to_string(TrialOutcome o);
// The outcome a word names, or nothing.
std::optional<TrialOutcome> trial_outcome_from_string(std::string_view word);

// One trial: an evaluation attempt on a rig, with what was uploaded and measured.
struct TrialRecord {
  std::int64_t individual = -1;
  int attempt = 0;  // 1, 2, ... for one individual, across resumes
  TrialOutcome outcome = TrialOutcome::aborted;
  std::string reason;        // one line; empty when scored
  std::string started_utc;
  double duration_s = 0;
  std::string summary_json;  // the trial's figures (summary_json in rig/trial.hpp)
  std::string table;         // binary: the uploaded table (encode_table)
  std::string samples;       // binary: the samples captured (encode_samples)
};

// The journal's attempt for a trial, and back. trial_of throws evolve::JournalError (naming
// `journal_path`, the individual and the attempt) for an outcome that is not a trial's.
evolve::AttemptRecord attempt_of(const TrialRecord& t);
TrialRecord trial_of(const evolve::AttemptRecord& a, const std::string& journal_path);

// Journal::add_attempt / attempts for trials: the same transactions, the same checks.
void add_trial(evolve::Journal& journal, const TrialRecord& t);
// Trials of one individual (or all with individual = -1), in the order written.
std::vector<TrialRecord> trials(const evolve::Journal& journal, std::int64_t individual = -1);

}  // namespace orni::rig
