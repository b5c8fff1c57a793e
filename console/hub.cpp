#include "console/hub.hpp"

#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cmath>
#include <nlohmann/json.hpp>

namespace orni::console {

namespace {

using nlohmann::json;

constexpr std::size_t kFaultsKept = 32;
constexpr std::size_t kPredictQueue = 64;

// A number the page can plot; NaN and infinities become null (JSON has neither).
json num(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

json to_json(const rig::RigStatus& s) {
  return {{"state", rig::to_string(s.state)}, {"fault", rig::to_string(s.fault)},
          {"flags", s.flags}, {"rx_frames", s.rx_frames}, {"rx_errors", s.rx_errors}};
}

json to_json(const rig::RigFault& f) {
  return {{"code", rig::to_string(f.code)}, {"before", rig::to_string(f.before)},
          {"channel", f.channel}, {"value", f.value}};
}

json to_json(const rig::TrialReport& r, std::uint64_t n) {
  return {{"n", n}, {"individual", r.individual}, {"outcome", std::string(rig::to_string(r.outcome))}, {"reason", r.reason},
          {"fitness_N", num(r.fitness_N)}, {"spread_N", num(r.spread_N)}};
}

json to_json(const evolve::GenerationSummary& g) {
  return {{"generation", g.generation}, {"best", num(g.best)}, {"mean", num(g.mean)},
          {"median", num(g.median)}, {"worst", num(g.worst)}, {"failed", g.failed}};
}

json to_json(const GapPoint& p) {
  return {{"individual", p.individual}, {"predicted_N", num(p.predicted_N)},
          {"measured_N", num(p.measured_N)}, {"spread_N", num(p.spread_N)}};
}

template <class T>
void keep(std::deque<T>& d, const T& v, std::size_t cap) {
  d.push_back(v);
  while (d.size() > cap) d.pop_front();
}

}  // namespace

Hub::Hub(HubOptions o) : opt_(o) {
  if (opt_.decimate < 1) opt_.decimate = 1;
  ring_.reserve(opt_.sample_capacity);
  predictor_ = std::thread([this] { predictor_loop(); });
}

Hub::~Hub() {
  {
    std::lock_guard lock(mu_);
    quit_ = true;
  }
  predict_cv_.notify_all();
  predictor_.join();
}

void Hub::sample(const rig::RigSample& s) {
  std::lock_guard lock(mu_);
  ++stats_.samples_published;
  if (s.seq % static_cast<unsigned>(opt_.decimate) != 0) return;
  if (ring_.size() >= opt_.sample_capacity) {
    ++stats_.samples_dropped;
    return;
  }
  ring_.push_back(s);
}

void Hub::status(const rig::RigStatus& s) {
  std::lock_guard lock(mu_);
  status_ = s;
}

void Hub::fault(const rig::RigFault& f) {
  std::lock_guard lock(mu_);
  keep(faults_, f, kFaultsKept);
  if (new_faults_.size() < kFaultsKept) new_faults_.push_back(f);
}

void Hub::event(const rig::RigEvent& e) {
  if (e.code != proto::EventCode::phase) return;
  std::lock_guard lock(mu_);
  // The firmware's phases inside the host's `upload .. scoring` (0 ramp-in, 1 steady,
  // 2 ramp-out, 3 done); a stop's ramp-out keeps showing `stopping`.
  if (phase_ == rig::TrialPhase::stopping) return;
  if (e.arg == 0) phase_ = rig::TrialPhase::ramp_in;
  if (e.arg == 1) phase_ = rig::TrialPhase::steady;
  if (e.arg == 2) phase_ = rig::TrialPhase::ramp_out;
}

void Hub::trial_started(std::int64_t individual) {
  std::lock_guard lock(mu_);
  individual_ = individual;
}

void Hub::trial_phase(rig::TrialPhase p) {
  std::lock_guard lock(mu_);
  phase_ = p;
}

void Hub::trial_ended(const rig::TrialReport& r) {
  {
    std::lock_guard lock(mu_);
    keep(trials_, r, opt_.history);
    ++trials_total_;
    if (new_trials_.size() < opt_.history) new_trials_.push_back(r);
    if (r.outcome != rig::TrialOutcome::scored || !predict_) return;
    if (to_predict_.size() >= kPredictQueue) return;  // the scatter misses a point, no more
    to_predict_.push_back(r);
  }
  predict_cv_.notify_one();
}

bool Hub::take_stop_request() { return stop_.exchange(false); }

void Hub::request_stop() {
  stop_.store(true);
  std::lock_guard lock(mu_);
  ++stats_.stop_requests;
}

void Hub::generation(const evolve::GenerationSummary& g) {
  std::lock_guard lock(mu_);
  keep(generations_, g, opt_.history);
  new_generations_.push_back(g);
}

void Hub::set_title(const std::string& title) {
  std::lock_guard lock(mu_);
  title_ = title;
}

void Hub::set_predictor(std::function<double(const rig::TrialReport&)> predict) {
  std::lock_guard lock(mu_);
  predict_ = std::move(predict);
}

void Hub::gap_point(const GapPoint& p) {
  std::lock_guard lock(mu_);
  keep(gap_, p, opt_.history);
  new_gap_.push_back(p);
}

void Hub::predictor_loop() {
  // The simulations behind the scatter are the least urgent work in the process: niced (this
  // thread only), so that on a busy machine they yield to the session's threads.
  setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)), 10);
  std::unique_lock lock(mu_);
  for (;;) {
    predict_cv_.wait(lock, [this] { return quit_ || !to_predict_.empty(); });
    if (quit_) return;
    const rig::TrialReport r = to_predict_.front();
    to_predict_.pop_front();
    const auto predict = predict_;
    lock.unlock();
    double predicted = NAN;
    try {
      predicted = predict(r);
    } catch (const std::exception&) {
    }
    gap_point({r.individual, predicted, r.fitness_N, r.spread_N});
    lock.lock();
  }
}

std::string Hub::frame() {
  // Taken under the lock, turned into JSON outside it: the session's receiver (which publishes
  // under its own lock, one the heartbeat thread takes too) never waits for the JSON.
  std::vector<rig::RigSample> ring;
  ring.reserve(opt_.sample_capacity);
  std::vector<rig::RigFault> faults;
  std::vector<rig::TrialReport> trials;
  std::vector<evolve::GenerationSummary> gens;
  std::vector<GapPoint> gap;
  std::optional<rig::RigStatus> status;
  rig::TrialPhase phase;
  std::int64_t individual;
  std::uint64_t dropped, first_trial;
  {
    std::lock_guard lock(mu_);
    ring.swap(ring_);
    faults.swap(new_faults_);
    trials.swap(new_trials_);
    gens.swap(new_generations_);
    gap.swap(new_gap_);
    status = status_;
    phase = phase_;
    individual = individual_;
    dropped = stats_.samples_dropped;
    first_trial = trials_total_ - trials.size() + 1;
    ++stats_.frames;
  }
  json j;
  j["type"] = "frame";
  // Samples as rows: seq, force x y z (mN), commanded 0 1 2 (us), measured 0 1 2 (us).
  json rows = json::array();
  for (const rig::RigSample& s : ring) {
    rows.push_back({s.seq, s.force_mN[0], s.force_mN[1], s.force_mN[2], s.commanded_us[0],
                    s.commanded_us[1], s.commanded_us[2], s.measured_us[0], s.measured_us[1],
                    s.measured_us[2]});
  }
  j["samples"] = std::move(rows);
  j["status"] = status ? to_json(*status) : json(nullptr);
  j["phase"] = rig::to_string(phase);
  j["individual"] = individual;
  j["dropped"] = dropped;
  json a = json::array();
  for (const auto& f : faults) a.push_back(to_json(f));
  j["faults"] = std::move(a);
  a = json::array();
  for (std::size_t i = 0; i < trials.size(); ++i) a.push_back(to_json(trials[i], first_trial + i));
  j["trials"] = std::move(a);
  a = json::array();
  for (const auto& g : gens) a.push_back(to_json(g));
  j["generations"] = std::move(a);
  a = json::array();
  for (const auto& p : gap) a.push_back(to_json(p));
  j["gap"] = std::move(a);
  return j.dump();
}

std::string Hub::snapshot() {
  std::lock_guard lock(mu_);
  json j;
  j["type"] = "snapshot";
  j["title"] = title_;
  j["status"] = status_ ? to_json(*status_) : json(nullptr);
  j["phase"] = rig::to_string(phase_);
  j["individual"] = individual_;
  json a = json::array();
  for (const auto& f : faults_) a.push_back(to_json(f));
  j["faults"] = std::move(a);
  a = json::array();
  const std::uint64_t first = trials_total_ - trials_.size() + 1;
  for (std::size_t i = 0; i < trials_.size(); ++i) a.push_back(to_json(trials_[i], first + i));
  j["trials"] = std::move(a);
  a = json::array();
  for (const auto& g : generations_) a.push_back(to_json(g));
  j["generations"] = std::move(a);
  a = json::array();
  for (const auto& p : gap_) a.push_back(to_json(p));
  j["gap"] = std::move(a);
  return j.dump();
}

HubStats Hub::stats() const {
  std::lock_guard lock(mu_);
  return stats_;
}

}  // namespace orni::console
