#include "apps/run_files.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "apps/figures.hpp"
#include "apps/genome_file.hpp"
#include "apps/trace_csv.hpp"
#include "rig/trial_record.hpp"
#include "sim/evaluate.hpp"
#include "sim/stand.hpp"

namespace orni::app {
namespace {

namespace fs = std::filesystem;

std::string channel_name(const sim::Preset& p, std::size_t c) {
  static const char* direct[] = {"flap", "sweep", "pitch"};
  static const char* cable[] = {"actuator 0 (centre)", "actuator 1", "actuator 2"};
  return p.model.actuation == sim::Actuation::direct ? direct[c] : cable[c];
}
const char* unit(const sim::Preset& p) {
  return p.model.actuation == sim::Actuation::direct ? "rad" : "m";
}

// Records the actuator trace and the poses of chosen instants of one flight.
class ReplaySink : public sim::StepSink {
 public:
  ReplaySink(std::vector<double> frame_times, double dt)
      : frame_times_(std::move(frame_times)), dt_(dt) {}
  void on_step(double t_s, const sim::StepState& s, const sim::Ornithopter& orn) override {
    csv_.on_step(t_s, s, orn);
    t_.push_back(t_s);
    for (std::size_t c = 0; c < 3; ++c) pos_[c].push_back(s.actuator_pos[c]);
    while (next_frame_ < frame_times_.size() && t_s + 0.5 * dt_ >= frame_times_[next_frame_]) {
      frames_.push_back(capture(t_s, s, orn));
      ++next_frame_;
    }
  }
  const TraceCsv& csv() const { return csv_; }
  const std::vector<double>& t() const { return t_; }
  const std::vector<double>& pos(std::size_t c) const { return pos_[c]; }
  const std::vector<Frame>& frames() const { return frames_; }

 private:
  // The body box and the four wings, centred on the body so the strip shows the flapping.
  static Frame capture(double t_s, const sim::StepState& s, const sim::Ornithopter& orn) {
    Frame f;
    const sim::Vec3 centre = s.body_pos_m;
    auto pt = [&](const sim::Vec3& v) {
      const sim::Vec3 r = v - centre;
      return std::array<double, 3>{r.x(), r.y(), r.z()};
    };
    const sim::BodySpec& b = orn.spec().body;
    dBodyID body = orn.body();
    auto corner = [&](double sx, double sy, double sz) {
      dVector3 w;
      dBodyGetRelPointPos(body, sx * b.length_m / 2, sy * b.width_m / 2, sz * b.height_m / 2, w);
      return sim::Vec3(w[0], w[1], w[2]);
    };
    const int faces[6][4][3] = {
        {{-1, -1, 1}, {1, -1, 1}, {1, 1, 1}, {-1, 1, 1}},
        {{-1, -1, -1}, {1, -1, -1}, {1, 1, -1}, {-1, 1, -1}},
        {{-1, -1, -1}, {1, -1, -1}, {1, -1, 1}, {-1, -1, 1}},
        {{-1, 1, -1}, {1, 1, -1}, {1, 1, 1}, {-1, 1, 1}},
        {{-1, -1, -1}, {-1, 1, -1}, {-1, 1, 1}, {-1, -1, 1}},
        {{1, -1, -1}, {1, 1, -1}, {1, 1, 1}, {1, -1, 1}}};
    for (const auto& face : faces) {
      Polygon3 poly;
      for (const auto& c : face) poly.points.push_back(pt(corner(c[0], c[1], c[2])));
      poly.colour = 0;
      f.polygons.push_back(poly);
    }
    for (int i = 0; i < sim::kWings; ++i) {
      const sim::WingPose w = orn.wing_pose(i);
      const sim::Vec3 half_chord = 0.5 * w.chord_m * w.chord_dir;
      const sim::Vec3 tip = w.root + w.span_m * w.span_dir;
      Polygon3 poly;
      poly.points = {pt(w.root - half_chord), pt(w.root + half_chord), pt(tip + half_chord),
                     pt(tip - half_chord)};
      poly.colour = 1 + (i < 2 ? 0 : 1);
      f.polygons.push_back(poly);
    }
    char caption[32];
    std::snprintf(caption, sizeof caption, "t = %.3f s", t_s);
    f.caption = caption;
    return f;
  }

  TraceCsv csv_;
  std::vector<double> frame_times_;
  double dt_;
  std::size_t next_frame_ = 0;
  std::vector<double> t_;
  std::array<std::vector<double>, 3> pos_;
  std::vector<Frame> frames_;
};

nlohmann::json decoded_json(const sim::Preset& p, const evolve::Pattern& pat) {
  nlohmann::json j;
  j["kind"] = std::string(evolve::to_string(pat.kind()));
  j["channel_unit"] = std::string(unit(p)) + "/s";
  j["frequency_hz"] = pat.frequency_hz();
  j["period_s"] = pat.period_s();
  nlohmann::json channels = nlohmann::json::array();
  for (std::size_t c = 0; c < 3; ++c) {
    nlohmann::json ch;
    ch["name"] = channel_name(p, c);
    if (pat.kind() == evolve::PatternKind::sine) {
      ch["amplitude"] = pat.amplitude()[c];
      ch["phase_rad"] = pat.phase_rad()[c];
    } else {
      ch["control_points"] = pat.control_points()[c];
    }
    channels.push_back(ch);
  }
  j["channels"] = channels;
  return j;
}

}  // namespace

bool best_individual(const evolve::Journal& journal, evolve::Individual& out) {
  bool found = false;
  for (int g = 0; g <= journal.last_generation(); ++g) {
    for (auto& ind : journal.generation(g)) {
      if (!ind.result || !ind.result->ok || ind.inherited) continue;
      if (!found || ind.result->fitness > out.result->fitness) {
        out = std::move(ind);
        found = true;
      }
    }
  }
  return found;
}

std::string best_json(const sim::Preset& p, const evolve::Individual& ind) {
  const evolve::Pattern pat = evolve::Pattern::decode(p.pattern, ind.genome, p.ranges);
  nlohmann::json j;
  j["preset"] = p.name;
  j["pattern"] = std::string(evolve::to_string(p.pattern));
  j["genes"] = ind.genome.genes;
  j["id"] = ind.id;
  j["generation"] = ind.generation;
  if (ind.result) {
    j["fitness"] = ind.result->fitness;
    j["outcome"] = ind.result->outcome;
    nlohmann::json m = nlohmann::json::object();
    for (const auto& [k, v] : ind.result->metrics) m[k] = v;
    j["metrics"] = m;
  }
  j["decoded"] = decoded_json(p, pat);
  nlohmann::json settings = nlohmann::json::object();
  for (const auto& [k, v] : sim::settings(p)) settings[k] = v;
  j["settings"] = settings;
  return j.dump(2) + "\n";
}

std::vector<std::string> write_replay(const sim::Preset& p, const evolve::Genome& genome,
                                      const std::string& dir) {
  fs::create_directories(dir);
  const evolve::Pattern pat = evolve::Pattern::decode(p.pattern, genome, p.ranges);
  const double T = pat.period_s();
  // One cycle after about a second of flight (the start-up transient), eight frames.
  const double start = std::min(std::ceil(1.0 / T) * T, std::max(0.0, p.flight.duration_s - T));
  std::vector<double> times;
  for (int k = 0; k < 8; ++k) times.push_back(start + k * T / 8);
  ReplaySink sink(times, p.flight.dt_s);
  const sim::Evaluation ev = sim::evaluate(p.model, p.flight, pat, &sink);
  std::vector<std::string> files;

  write_file_atomically(dir + "/trace.csv", sink.csv().text());
  files.push_back(dir + "/trace.csv");

  // The commands over one period (paper Fig. 1 / 4 top).
  Figure f;
  f.title = "Best pattern: velocity commands over one period";
  f.x_label = "time in period (s)";
  f.y_label = std::string("velocity command (") + unit(p) + "/s)";
  for (std::size_t c = 0; c < 3; ++c) {
    Series s;
    s.label = channel_name(p, c);
    for (int k = 0; k <= 400; ++k) {
      const double t = T * k / 400.0;
      s.x.push_back(t);
      s.y.push_back(pat.velocity(t)[c]);
    }
    f.series.push_back(std::move(s));
  }
  write_figure(f, dir + "/pattern");
  files.push_back(dir + "/pattern.svg");
  files.push_back(dir + "/pattern.png");

  // The actuator positions the commands produce (paper Fig. 4 bottom): the first two seconds.
  Figure a;
  a.title = std::string("Best pattern: actuator positions (") + std::string(sim::to_string(ev.outcome)) + ")";
  a.x_label = "time (s)";
  a.y_label = p.model.actuation == sim::Actuation::direct ? "hinge angle (rad)"
                                                         : "extension from rest (m)";
  for (std::size_t c = 0; c < 3; ++c) {
    Series s;
    s.label = channel_name(p, c);
    for (std::size_t k = 0; k < sink.t().size() && sink.t()[k] <= 2.0 + 1e-9; ++k) {
      s.x.push_back(sink.t()[k]);
      s.y.push_back(sink.pos(c)[k]);
    }
    a.series.push_back(std::move(s));
  }
  write_figure(a, dir + "/actuators");
  files.push_back(dir + "/actuators.svg");
  files.push_back(dir + "/actuators.png");

  if (!sink.frames().empty()) {
    // The colours ReplaySink gives the body and the wings (palette 0, 1, 2).
    write_strip(sink.frames(), "One flap cycle of the best flier (" + p.name + ")", dir + "/strip",
                {{0, "body"}, {1, "front wings"}, {2, "back wings"}});
    files.push_back(dir + "/strip.svg");
    files.push_back(dir + "/strip.png");
  }
  return files;
}

std::vector<std::string> write_reality_gap(const evolve::Journal& journal, const sim::Preset& p,
                                           const std::string& dir) {
  std::string csv =
      "individual,generation,attempt,measured_N,spread_N,predicted_N,gap_N,policy_note\n";
  Series points, diagonal;
  points.label = "scored trial, bar: spread over its cycles";
  points.style = Series::Style::points;
  diagonal.label = "prediction = measurement";
  double lo = INFINITY, hi = -INFINITY;
  std::map<std::int64_t, evolve::Individual> by_id;
  for (int g = 0; g <= journal.last_generation(); ++g) {
    for (auto& ind : journal.generation(g)) by_id[ind.id] = ind;
  }
  const std::optional<sim::StandSetup> stand = rig::predicted_stand(journal, p);
  for (const auto& t : rig::trials(journal)) {
    if (t.outcome != rig::TrialOutcome::scored) continue;
    const auto it = by_id.find(t.individual);
    if (it == by_id.end()) continue;
    const auto j = nlohmann::json::parse(t.summary_json, nullptr, false);
    if (!j.is_object()) continue;
    const double measured = j.value("fitness_N", NAN);
    const double spread = j.value("spread_z_N", NAN);
    std::string note;
    if (j.contains("table") && j["table"].is_object()) {
      note = j["table"].value("policy_note", "");
    }
    // The simulator's stand as the rig played this genome: its table under the run's limits and
    // policy, the same whole cycles (ramp-in, settle, measured) as the trial protocol.
    const double predicted =
        stand ? rig::predicted_stand_force_N(*stand, p, it->second.genome) : NAN;
    char row[512];
    std::string quoted = note;
    for (auto& c : quoted) {
      if (c == '"') c = '\'';
    }
    std::snprintf(row, sizeof row, "%lld,%d,%d,%.9g,%.9g,%.9g,%.9g,\"%s\"\n",
                  static_cast<long long>(t.individual), it->second.generation, t.attempt, measured,
                  spread, predicted, measured - predicted, quoted.c_str());
    csv += row;
    if (std::isfinite(measured) && std::isfinite(predicted)) {
      points.x.push_back(predicted);
      points.y.push_back(measured);
      // The trial's spread: the standard deviation of its measured cycles' means.
      points.y_err.push_back(std::isfinite(spread) ? spread : 0.0);
      lo = std::min({lo, predicted, measured});
      hi = std::max({hi, predicted, measured});
    }
  }
  write_file_atomically(dir + "/reality_gap.csv", csv);
  Figure f;
  f.title = "Reality gap: measured on the stand against simulated (" + p.name + ")";
  f.x_label = "predicted mean vertical force, simulated stand (N)";
  f.y_label = "measured mean vertical force (N)";
  if (std::isfinite(lo) && hi > lo) {
    diagonal.x = {lo, hi};
    diagonal.y = {lo, hi};
  }
  f.series = {points, diagonal};
  write_figure(f, dir + "/reality_gap");
  return {dir + "/reality_gap.csv", dir + "/reality_gap.svg", dir + "/reality_gap.png"};
}

std::vector<std::string> write_run_outputs(const evolve::Journal& journal,
                                           const std::string& dir) {
  fs::create_directories(dir);
  const sim::Preset p = preset_from_config(journal.config());
  std::vector<std::string> files;

  std::string csv = "generation,evaluated,failed,best,mean,median,worst,wall_s\n";
  for (const auto& s : journal.summaries()) {
    char row[256];
    std::snprintf(row, sizeof row, "%d,%d,%d,%.17g,%.17g,%.17g,%.17g,%.6f\n", s.generation,
                  s.evaluated, s.failed, s.best, s.mean, s.median, s.worst, s.wall_s);
    csv += row;
  }
  write_file_atomically(dir + "/generations.csv", csv);
  files.push_back(dir + "/generations.csv");

  const bool rig_run = journal.meta("backend").value_or("sim") == "rig";
  // Every individual against its generation (paper Fig. 2 / 5).
  Figure f;
  f.title = "Fitness of every individual (" + p.name + (rig_run ? ", on the stand)" : ")");
  f.x_label = "generation";
  f.x_whole = true;
  f.y_label = rig_run ? "fitness: mean vertical force on the stand (N)"
                      : "fitness: height gained (m)";
  Series flew, failed, best;
  flew.label = "individual";
  flew.style = Series::Style::points;
  failed.label = rig_run ? "failed or refused" : "exploded (fitness 0)";
  failed.style = Series::Style::points;
  best.label = "best of generation";
  for (int g = 0; g <= journal.last_generation(); ++g) {
    double top = -INFINITY;
    for (const auto& ind : journal.generation(g)) {
      if (!ind.result) continue;
      Series& s = ind.result->ok ? flew : failed;
      s.x.push_back(g);
      s.y.push_back(ind.result->fitness);
      if (ind.result->ok) top = std::max(top, ind.result->fitness);
    }
    if (std::isfinite(top)) {
      best.x.push_back(g);
      best.y.push_back(top);
    }
  }
  f.series = {flew, failed, best};
  write_figure(f, dir + "/fitness");
  files.push_back(dir + "/fitness.svg");
  files.push_back(dir + "/fitness.png");

  if (rig_run) {
    for (auto& file : write_reality_gap(journal, p, dir)) files.push_back(file);
  }

  evolve::Individual champion;
  // A played table's individual has no genes: nothing to fly again.
  if (best_individual(journal, champion) &&
      champion.genome.genes.size() == evolve::gene_count(p.pattern)) {
    write_file_atomically(dir + "/best.json", best_json(p, champion));
    files.push_back(dir + "/best.json");
    for (auto& file : write_replay(p, champion.genome, dir)) files.push_back(file);
  }
  return files;
}

}  // namespace orni::app
