// The live console's hub: a rig::LiveSink that keeps what the page shows, bounded, and cuts it
// into frames for the browser. Publishing (the rig's side) only ever takes a short mutex and
// appends to a bounded buffer: a sample that finds the ring full is dropped and counted, so a
// page that stops reading (or a console that stopped draining) never slows the session's
// receiver, the heartbeat or the trial.
//
// Frames (JSON text, one WebSocket message each): `frame()` returns what arrived since the last
// call: the samples (decimated: every `decimate`-th by sample seq), the rig status, the trial
// phase, the faults, the trials ended and the generations finished; `snapshot()` everything
// kept, for a page that has just connected (fitness history, reality-gap points, last faults).
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "evolve/journal.hpp"
#include "rig/live.hpp"

namespace orni::console {

struct HubOptions {
  std::size_t sample_capacity = 4096;  // samples between two frames (4 s at 1 kHz)
  int decimate = 5;                    // 1 kHz -> 200 Hz on the page
  std::size_t history = 10000;         // trials, generations and gap points kept for new pages
};

// A scored trial's point on the reality-gap scatter.
struct GapPoint {
  std::int64_t individual = -1;
  double predicted_N = 0;
  double measured_N = 0;
  double spread_N = 0;
};

struct HubStats {
  std::uint64_t samples_published = 0;
  std::uint64_t samples_dropped = 0;  // the ring was full
  std::uint64_t frames = 0;
  std::uint64_t stop_requests = 0;
};

class Hub final : public rig::LiveSink {
 public:
  explicit Hub(HubOptions o = {});
  ~Hub() override;
  Hub(const Hub&) = delete;
  Hub& operator=(const Hub&) = delete;

  // rig::LiveSink
  void sample(const rig::RigSample& s) override;
  void status(const rig::RigStatus& s) override;
  void fault(const rig::RigFault& f) override;
  void event(const rig::RigEvent& e) override;
  void trial_started(std::int64_t individual) override;
  void trial_phase(rig::TrialPhase p) override;
  void trial_ended(const rig::TrialReport& r) override;
  bool take_stop_request() override;

  // The run driver's side (apps/): a generation's summary; what the run is (one line).
  void generation(const evolve::GenerationSummary& g);
  void set_title(const std::string& title);
  // The reality gap: `predict` (simulated stand force for a scored trial's genome, NaN when it
  // cannot say) runs on the hub's own thread, never on the trial's.
  void set_predictor(std::function<double(const rig::TrialReport&)> predict);
  void gap_point(const GapPoint& p);

  // The operator's Stop (the server, after the token is checked).
  void request_stop();

  std::string frame();     // JSON: what changed since the last frame()
  std::string snapshot();  // JSON: everything kept
  HubStats stats() const;

 private:
  void predictor_loop();

  HubOptions opt_;
  mutable std::mutex mu_;
  std::vector<rig::RigSample> ring_;  // since the last frame, at most sample_capacity
  HubStats stats_;
  std::optional<rig::RigStatus> status_;
  rig::TrialPhase phase_ = rig::TrialPhase::idle;
  std::int64_t individual_ = -1;
  std::deque<rig::RigFault> faults_;       // the last 32
  std::vector<rig::RigFault> new_faults_;  // since the last frame
  std::deque<rig::TrialReport> trials_;
  std::uint64_t trials_total_ = 0;
  std::deque<evolve::GenerationSummary> generations_;
  std::vector<evolve::GenerationSummary> new_generations_;
  std::deque<GapPoint> gap_;
  std::vector<GapPoint> new_gap_;
  std::vector<rig::TrialReport> new_trials_;
  std::string title_;
  std::atomic<bool> stop_{false};

  std::function<double(const rig::TrialReport&)> predict_;
  std::deque<rig::TrialReport> to_predict_;  // bounded: 64
  std::condition_variable predict_cv_;
  bool quit_ = false;
  std::thread predictor_;
};

}  // namespace orni::console
