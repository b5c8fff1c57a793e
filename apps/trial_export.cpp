#include "apps/trial_export.hpp"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "apps/figures.hpp"
#include "rig/trial.hpp"
#include "rig/trial_record.hpp"

namespace orni::app {

namespace {

// What a trial record's summary says about its phases: the phase events and the scored window.
struct TrialPhases {
  std::vector<rig::RigEvent> events;
  std::int64_t measured_from = -1, measured_to = -1;
};

TrialPhases phases_of(const rig::TrialRecord& t) {
  TrialPhases p;
  const auto j = nlohmann::json::parse(t.summary_json, nullptr, false);
  if (!j.is_object()) return p;
  p.measured_from = j.value("measured_samples_from", std::int64_t{-1});
  p.measured_to = j.value("measured_samples_to", std::int64_t{-1});
  if (!j.contains("events") || !j["events"].is_array()) return p;
  for (const auto& e : j["events"]) {
    if (!e.is_object()) continue;
    rig::RigEvent ev;
    ev.code = static_cast<proto::EventCode>(e.value("code", 0));
    ev.arg = static_cast<std::uint8_t>(e.value("arg", 0));
    ev.sample_index = e.value("sample_index", std::int64_t{-1});
    p.events.push_back(ev);
  }
  return p;
}

std::vector<rig::RigSample> samples_of(const rig::TrialRecord& t, std::size_t number) {
  try {
    return rig::decode_samples(t.samples);
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error("trial " + std::to_string(number) + ": " + e.what());
  }
}

std::string pulse(std::uint16_t us) { return us == 0 ? std::string() : std::to_string(us); }

}  // namespace

std::string trials_csv(const evolve::Journal& journal) {
  std::string csv =
      "trial,individual,attempt,outcome,index,seq,phase,fx_N,fy_N,fz_N,cmd0_us,cmd1_us,cmd2_us,"
      "meas0_us,meas1_us,meas2_us\n";
  const auto trials = rig::trials(journal);
  for (std::size_t n = 0; n < trials.size(); ++n) {
    const rig::TrialRecord& t = trials[n];
    const TrialPhases ph = phases_of(t);
    for (const rig::RigSample& x : samples_of(t, n + 1)) {
      char row[256];
      std::snprintf(row, sizeof row, "%zu,%lld,%d,%s,%u,%u,%s,%.3f,%.3f,%.3f,", n + 1,
                    static_cast<long long>(t.individual), t.attempt, std::string(rig::to_string(t.outcome)).c_str(),
                    static_cast<unsigned>(x.index), static_cast<unsigned>(x.seq),
                    std::string(rig::sample_phase(x, ph.events, ph.measured_from, ph.measured_to)).c_str(),
                    x.force_mN[0] * 1e-3, x.force_mN[1] * 1e-3, x.force_mN[2] * 1e-3);
      csv += row;
      csv += pulse(x.commanded_us[0]) + "," + pulse(x.commanded_us[1]) + "," +
             pulse(x.commanded_us[2]) + "," + pulse(x.measured_us[0]) + "," +
             pulse(x.measured_us[1]) + "," + pulse(x.measured_us[2]) + "\n";
    }
  }
  return csv;
}

std::vector<std::string> write_trial_figures(const evolve::Journal& journal,
                                             const std::string& dir) {
  std::vector<std::string> files;
  const auto trials = rig::trials(journal);
  const std::string sub = dir + "/trials";
  bool made = false;
  for (std::size_t n = 0; n < trials.size(); ++n) {
    const rig::TrialRecord& t = trials[n];
    const auto samples = samples_of(t, n + 1);
    if (samples.empty()) continue;
    if (!made) {
      std::filesystem::create_directories(sub);
      made = true;
    }
    const TrialPhases ph = phases_of(t);
    Figure f;
    f.title = "Trial " + std::to_string(n + 1) + ": individual " + std::to_string(t.individual) +
              ", attempt " + std::to_string(t.attempt) + " (" + std::string(rig::to_string(t.outcome)) + ")";
    f.x_label = "time since capture started (s)";
    f.y_label = "force on the stand (N)";
    Series axis[3], window;
    const char* names[3] = {"fx", "fy", "fz"};
    for (int a = 0; a < 3; ++a) axis[a].label = names[a];
    window.label = "fz, measured cycles";
    window.colour = Rgb{0, 0, 0};
    for (const rig::RigSample& x : samples) {
      const double t_s = x.index * 1e-3;
      for (std::size_t a = 0; a < 3; ++a) {
        axis[a].x.push_back(t_s);
        axis[a].y.push_back(x.force_mN[a] * 1e-3);
      }
      const bool in = static_cast<std::int64_t>(x.index) >= ph.measured_from &&
                      static_cast<std::int64_t>(x.index) < ph.measured_to;
      window.x.push_back(t_s);
      window.y.push_back(in ? x.force_mN[2] * 1e-3 : NAN);
    }
    f.series = {axis[0], axis[1], axis[2], window};
    const std::string stem = sub + "/trial-" + std::to_string(n + 1);
    write_figure(f, stem);
    files.push_back(stem + ".svg");
    files.push_back(stem + ".png");
  }
  return files;
}

}  // namespace orni::app
