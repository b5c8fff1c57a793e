// The rig as an evolve::Evaluator: one trial at a time on the load-cell stand, each attempt
// journaled (rig::add_trial, rig/trial_record.hpp) before its result is returned to the run driver.
//
//   - the session is opened by activate() (in fast mode, for each attempt: every attempt has a
//     rig of its own) and again after a lost link, with back-off; each time the
//     rig's identity and tick are checked against the limits file, the limits (and load-cell
//     calibration) are uploaded and the rig's own limits CRC compared with the file's, and the
//     load cell is tared;
//   - a trial aborted by something transient (a lost link, a watchdog or stale-load-cell trip,
//     a timeout, lost samples) is run again, up to `attempts` times in one evaluation;
//   - a trial that needs a person (stuck load cell, tare drift, e-stop, over-force) pauses the
//     run: RigPause is thrown, the run driver stops, `orni evolve --resume` continues with that
//     very individual. If the same genome then trips the same fault again, it is scored as
//     failed with the reason instead ("a fault that repeats on the same genome");
//   - a table refused by the limits policy is a failed result (ok = false) without a trial.
#pragma once

#include <array>
#include <chrono>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "evolve/evaluator.hpp"
#include "evolve/journal.hpp"
#include "evolve/pattern.hpp"
#include "rig/limits.hpp"
#include "rig/session.hpp"
#include "rig/trial.hpp"
#include "rig/trial_table.hpp"

namespace orni::rig {

struct RigPause : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct RigEvaluatorConfig {
  std::string link_spec;                 // drivers::open_link
  // Opens the link (each connect and reconnect); empty: drivers::open_link(link_spec).
  std::function<std::unique_ptr<drivers::Link>()> open_link;
  // Fast mode (rig/fast_stand.hpp): every trial attempt on a rig of its own. When set, each
  // attempt opens a new session on the link this returns for key (individual id, attempt):
  // key = (id + 1) * 1000 + attempt. open_link is then not used.
  std::function<std::unique_ptr<drivers::Link>(std::uint64_t key)> open_trial_link;
  evolve::PatternKind pattern = evolve::PatternKind::sine;
  evolve::PatternRanges ranges;
  ChannelMap map;
  TablePolicy policy = TablePolicy::refuse;
  TrialSpec trial;
  Limits limits;
  std::string limits_path;               // for messages
  // A table played as it is for every genome (`orni rig play TABLE.csv`): no pattern decoded,
  // no policy; the host has checked it against the limits, the firmware checks it again.
  std::optional<TableBuild> fixed_table;
  proto::Config base;                       // force limits, watchdog, sample rate (limits on top)
  SessionOptions session;                // its clock also times the back-off
  int attempts = 3;                      // transient aborts per evaluation before pausing
  int repeats = 1;                       // scored trials per genome; the fitness is their mean
  std::vector<std::chrono::milliseconds> backoff = {std::chrono::milliseconds(200),
                                                    std::chrono::milliseconds(500),
                                                    std::chrono::milliseconds(1000),
                                                    std::chrono::milliseconds(2000),
                                                    std::chrono::milliseconds(4000)};
  bool sleep_cooldown = true;
  // The simulator's prediction of a genome's peak stand force on each axis over a whole trial
  // (N, signed, from the tare at rest), or nothing when it cannot say (the simulation failed).
  // A genome predicted past the rig's force limit (base.force_limit_mN) on any axis is refused
  // before any trial: the stand would trip. Empty: no prediction. `orni evolve --backend rig`
  // sets it from the preset's model on the simulated stand (sim::stand_prediction).
  std::function<std::optional<std::array<double, 3>>(const evolve::Pattern&)> predict_peak_N;
};

// Sensible base configuration for trials: force limits 20 N per axis, 250 ms watchdog (five
// heartbeat periods), 1 kHz.
proto::Config default_trial_base();

// "" when a predicted whole-run peak stand force (N, per axis) is within the force limits of
// `base`, else one line saying which axis and by how much: the stand would trip. What the
// evaluator and `orni rig play` refuse a genome with before it moves.
std::string over_force_reason(const std::array<double, 3>& peak_N, const proto::Config& base);

class RigEvaluator : public evolve::Evaluator {
 public:
  // `journal` (may be null in tests) receives every trial; `log` gets one line per trial and
  // per reconnect.
  RigEvaluator(RigEvaluatorConfig cfg, evolve::Journal* journal,
               std::function<void(const std::string&)> log = {});
  ~RigEvaluator() override;

  bool deterministic() const override { return false; }
  std::size_t gene_count() const override;
  std::string describe() const override;

  std::uint64_t trials_run() const { return trials_run_; }
  std::uint64_t reconnects() const { return reconnects_; }
  Session* session() { return session_.get(); }

 protected:
  // Connects (RigPause when the rig cannot be reached or refuses the limits file); in fast
  // mode nothing: each attempt opens its own rig.
  void do_activate() override;
  // Disarms the rig if it is armed and closes the session.
  void do_deactivate() override;
  // Each candidate's trials journaled under its id.
  std::vector<evolve::Result> do_evaluate(std::span<const evolve::Candidate> batch) override;

 private:
  void drop_session();
  evolve::Result evaluate_one(const evolve::Genome& g, std::int64_t id);
  std::optional<TableBuild> table_for(const evolve::Genome& g, evolve::Result& res);
  // Empty, or the one-line reason the genome's predicted peak stand force refuses it (a fixed
  // table has no genome to predict: none).
  std::string predicted_over_force(const evolve::Genome& g) const;
  // After a genome scored failed for a second over-force: clears the latched fault so that the
  // run goes on, retrying while the firmware refuses; RigPause if it never allows it.
  void clear_over_force(const std::string& why);
  void ensure_session();
  std::uint64_t trial_key_ = 0;  // fast mode: the attempt the next session is opened for
  void record(std::int64_t id, const TrialResult& t, const TableBuild& b,
              const std::vector<double>& genes);

  RigEvaluatorConfig cfg_;
  evolve::Journal* journal_;
  std::function<void(const std::string&)> log_;
  std::unique_ptr<Session> session_;
  std::uint64_t trials_run_ = 0;
  std::uint64_t reconnects_ = 0;
};

}  // namespace orni::rig
