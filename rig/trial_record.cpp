#include "rig/trial_record.hpp"

namespace orni::rig {

std::string_view to_string(TrialOutcome o) {
  switch (o) {
    case TrialOutcome::scored: return "scored";
    case TrialOutcome::refused: return "refused";
    case TrialOutcome::aborted: return "aborted";
  }
  return "?";
}

std::optional<TrialOutcome> trial_outcome_from_string(std::string_view word) {
  for (const TrialOutcome o : {TrialOutcome::scored, TrialOutcome::refused, TrialOutcome::aborted}) {
    if (to_string(o) == word) return o;
  }
  return std::nullopt;
}

evolve::AttemptRecord attempt_of(const TrialRecord& t) {
  evolve::AttemptRecord a;
  a.individual = t.individual;
  a.attempt = t.attempt;
  a.outcome = std::string(to_string(t.outcome));
  a.reason = t.reason;
  a.started_utc = t.started_utc;
  a.duration_s = t.duration_s;
  a.summary_json = t.summary_json;
  a.input = t.table;
  a.output = t.samples;
  return a;
}

TrialRecord trial_of(const evolve::AttemptRecord& a, const std::string& journal_path) {
  const std::optional<TrialOutcome> o = trial_outcome_from_string(a.outcome);
  if (!o) {
    throw evolve::JournalError("journal " + journal_path + ": the trial of individual " +
                               std::to_string(a.individual) + ", attempt " +
                               std::to_string(a.attempt) + " has outcome '" + a.outcome +
                               "', not scored, refused or aborted");
  }
  TrialRecord t;
  t.individual = a.individual;
  t.attempt = a.attempt;
  t.outcome = *o;
  t.reason = a.reason;
  t.started_utc = a.started_utc;
  t.duration_s = a.duration_s;
  t.summary_json = a.summary_json;
  t.table = a.input;
  t.samples = a.output;
  return t;
}

void add_trial(evolve::Journal& journal, const TrialRecord& t) { journal.add_attempt(attempt_of(t)); }

std::vector<TrialRecord> trials(const evolve::Journal& journal, std::int64_t individual) {
  std::vector<TrialRecord> out;
  for (const evolve::AttemptRecord& a : journal.attempts(individual)) {
    out.push_back(trial_of(a, journal.path()));
  }
  return out;
}

}  // namespace orni::rig
