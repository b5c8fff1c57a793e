// How the cost of the work grows (docs/performance.md, "Cost growth"):
//
//  1. one evaluation against simulated time, for the direct, cable and literal cable models;
//  2. one evaluation against the number of blade-element strips per wing (flat plate, robofly);
//  3. one generation against population size: its evaluations on one thread, and what the
//     GA and the journal add (what rank 0 of an MPI run does per generation).
//
// Prints markdown tables and writes growth_*.csv and the figures growth_time, growth_strips and
// growth_population (SVG and PNG, drawn with the project's cairo figures) into --out.
//
//   build/bench/cost_growth [--out DIR] [--reps N]
//   build/bench/cost_growth --plot-projection DIR/projection.csv --out DIR  (bench/mpi_scaling.py)
//   build/bench/cost_growth --plot-sensitivity DIR/sensitivity.csv --out DIR  (bench/reproduce.py)
//
// Evaluation times are the thread's CPU time, the best of N repetitions (the machine is shared;
// the best is the least disturbed). Generation times are wall time (the journal's fsync is
// waiting, not computing), also the best of N generations.
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "apps/figures.hpp"
#include "evolve/ga.hpp"
#include "evolve/journal.hpp"
#include "sim/evaluate.hpp"
#include "sim/presets.hpp"
#include "sim/sim_evaluator.hpp"

namespace {

namespace fs = std::filesystem;
using namespace orni;

double cpu_now_s() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

double wall_now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

struct FlightCost {
  double best_s = 0;  // CPU time of one sim::evaluate
  long steps = 0;
  std::string pattern;  // "demo", or "still" when the demo does not fly the whole time
};

// The preset's demonstration if it flies the whole of `p`'s duration, else the still pattern
// (amplitudes 0, as bench_sim does), so every point costs the steps it says. Chosen once per
// model, at its longest flight, so that a series is one pattern throughout.
evolve::Pattern choose_pattern(const sim::Preset& p, std::string& name) {
  evolve::Pattern pattern = evolve::Pattern::decode(p.pattern, p.demo, p.ranges);
  name = "demo";
  if (sim::evaluate(p.model, p.flight, pattern).outcome != sim::Outcome::completed) {
    const evolve::Genome still{{-1, 0, -1, 0, -1, 0, 0}};
    pattern = evolve::Pattern::decode(evolve::PatternKind::sine, still, p.ranges);
    name = "still";
  }
  return pattern;
}

FlightCost time_flight(const sim::Preset& p, const evolve::Pattern& pattern, int reps) {
  FlightCost c;
  c.best_s = INFINITY;
  for (int r = 0; r < reps; ++r) {
    const double t0 = cpu_now_s();
    const sim::Evaluation ev = sim::evaluate(p.model, p.flight, pattern);
    const double t = cpu_now_s() - t0;
    c.best_s = std::min(c.best_s, t);
    c.steps = ev.metrics.steps;
  }
  return c;
}

FlightCost time_flight(const sim::Preset& p, int reps) {
  std::string name;
  const evolve::Pattern pattern = choose_pattern(p, name);
  FlightCost c = time_flight(p, pattern, reps);
  c.pattern = name;
  return c;
}

// A preset with overrides. The speed limit is raised to 1000 m/s: a still pattern falls, and
// would reach the 100 m/s explosion threshold after 10.2 s.
sim::Preset with(const char* preset, std::vector<std::string> overrides) {
  sim::Preset p = sim::preset(preset);
  sim::apply_override(p, "flight.max_speed_mps=1000");
  if (p.pattern == evolve::PatternKind::bezier) sim::apply_override(p, "pattern.kind=sine");
  for (const auto& o : overrides) sim::apply_override(p, o);
  return p;
}

std::string num(double v, int digits = 3) {
  char b[64];
  std::snprintf(b, sizeof b, "%.*g", digits, v);
  return b;
}

void write_text(const fs::path& p, const std::string& text) {
  std::ofstream out(p, std::ios::binary);
  out << text;
  if (!out) throw std::runtime_error("cannot write " + p.string());
}

// ---- 1. simulated time ---------------------------------------------------------------------

void simulated_time(const fs::path& out, int reps) {
  struct Model {
    const char* name;
    const char* preset;
    std::vector<std::string> set;
    double max_s;
  };
  const Model models[] = {{"direct", "direct-sine", {}, 20},
                          {"direct with blade element (8 strips)",
                           "direct-sine",
                           {"aero.model=blade-element", "aero.strips=8"},
                           20},
                          {"cable", "cable-sine", {}, 20},
                          {"cable-literal", "cable-sine", {"model.actuation=cable-literal"}, 10}};
  const double durations[] = {0.5, 1, 2, 5, 10, 20};
  app::Figure fig;
  fig.title = "Cost of one evaluation against simulated time";
  fig.x_label = "simulated time (s)";
  fig.y_label = "CPU time per evaluation (ms)";
  std::string csv = "model,simulated_s,steps,pattern,cpu_ms,us_per_step\n";
  std::printf("\n### One evaluation against simulated time (dt 2 ms; best of %d, CPU time)\n\n",
              reps);
  std::printf("| model | simulated s | steps | ms per evaluation | µs per step | pattern |\n");
  std::printf("|---|---:|---:|---:|---:|---|\n");
  double y_max = 0;
  for (const Model& m : models) {
    app::Series s;
    s.label = m.name;
    std::vector<std::string> longest = m.set;
    longest.push_back("flight.duration_s=" + num(m.max_s));
    FlightCost c;
    const evolve::Pattern pattern = choose_pattern(with(m.preset, longest), c.pattern);
    for (double d : durations) {
      if (d > m.max_s) continue;
      std::vector<std::string> set = m.set;
      set.push_back("flight.duration_s=" + num(d));
      const std::string name = c.pattern;
      c = time_flight(with(m.preset, set), pattern, reps);
      c.pattern = name;
      const double us_step = 1e6 * c.best_s / static_cast<double>(std::max(1L, c.steps));
      std::printf("| %s | %s | %ld | %.2f | %.2f | %s |\n", m.name, num(d).c_str(), c.steps,
                  1e3 * c.best_s, us_step, c.pattern.c_str());
      csv += std::string(m.name) + "," + num(d) + "," + std::to_string(c.steps) + "," + c.pattern +
             "," + num(1e3 * c.best_s, 6) + "," + num(us_step, 6) + "\n";
      if (std::strcmp(m.name, "cable-literal") != 0) {  // 30x the others: in the table only
        s.x.push_back(d);
        s.y.push_back(1e3 * c.best_s);
        y_max = std::max(y_max, 1e3 * c.best_s);
      }
    }
    s.style = app::Series::Style::line;
    if (!s.x.empty()) fig.series.push_back(s);
  }
  fig.y_range = app::Range{0, 1.3 * y_max};  // room for the legend
  write_text(out / "growth_time.csv", csv);
  app::write_figure(fig, (out / "growth_time").string());
}

// ---- 2. blade-element strips ---------------------------------------------------------------

void strips(const fs::path& out, int reps) {
  const int counts[] = {1, 2, 4, 8, 16, 32, 64};
  app::Figure fig;
  fig.title = "Cost of a step against blade-element strips per wing (direct model)";
  fig.x_label = "strips per wing";
  fig.y_label = "CPU time per step (µs)";
  std::string csv = "aero,strips,steps,cpu_ms,us_per_step\n";
  std::printf(
      "\n### One evaluation against blade-element strips (direct model, 2 s flights; "
      "best of %d)\n\n",
      reps);
  const FlightCost paper = time_flight(with("direct-sine", {"flight.duration_s=2"}), reps);
  const double paper_us = 1e6 * paper.best_s / static_cast<double>(paper.steps);
  std::printf("Paper drag (no strips): %.2f µs per step.\n\n", paper_us);
  std::printf(
      "| strips | flat plate µs/step | robofly µs/step | flat plate − paper µs/step | "
      "robofly − paper µs/step |\n|---:|---:|---:|---:|---:|\n");
  app::Series flat, robo, ref;
  flat.label = "flat plate";
  robo.label = "robofly fits";
  ref.label = "paper drag (no strips)";
  for (int n : counts) {
    double us[2] = {0, 0};
    for (int robofly = 0; robofly < 2; ++robofly) {
      const FlightCost c = time_flight(
          with("direct-sine", {"flight.duration_s=2", "aero.model=blade-element",
                               "aero.strips=" + std::to_string(n),
                               std::string("aero.robofly=") + (robofly ? "true" : "false")}),
          reps);
      us[robofly] = 1e6 * c.best_s / static_cast<double>(c.steps);
      csv += std::string(robofly ? "robofly" : "flat") + "," + std::to_string(n) + "," +
             std::to_string(c.steps) + "," + num(1e3 * c.best_s, 6) + "," + num(us[robofly], 6) +
             "\n";
    }
    std::printf("| %d | %.2f | %.2f | %+.2f | %+.2f |\n", n, us[0], us[1], us[0] - paper_us,
                us[1] - paper_us);
    flat.x.push_back(n);
    flat.y.push_back(us[0]);
    robo.x.push_back(n);
    robo.y.push_back(us[1]);
    ref.x.push_back(n);
    ref.y.push_back(paper_us);
  }
  csv += "paper,0," + std::to_string(paper.steps) + "," + num(1e3 * paper.best_s, 6) + "," +
         num(paper_us, 6) + "\n";
  fig.series = {flat, robo, ref};
  fig.y_range = app::Range{0, 1.3 * *std::max_element(robo.y.begin(), robo.y.end())};
  write_text(out / "growth_strips.csv", csv);
  app::write_figure(fig, (out / "growth_strips").string());
}

// ---- 3. population -------------------------------------------------------------------------

struct GenerationCost {
  int evaluations = 0;
  double evaluate_s = 0;  // the simulator, one thread
  double plan_s = 0;      // read the last generation, next_generation, add_generation
  double record_s = 0;    // record_results, one transaction per batch of 8
  double complete_s = 0;  // complete_generation (summary)
};

GenerationCost one_generation(const sim::Preset& p, const fs::path& db, int generations) {
  if (fs::exists(db)) fs::remove(db);
  for (const char* suffix : {"-wal", "-shm"}) {
    const fs::path side = db.string() + suffix;
    if (fs::exists(side)) fs::remove(side);
  }
  evolve::Journal j = evolve::Journal::create(db.string(), {{"preset", p.name}}, 1);
  sim::SimEvaluator ev(p, 1);
  ev.activate();
  const evolve::GaConfig& ga = p.evolution.ga;
  GenerationCost best;
  best.evaluate_s = INFINITY;
  for (int g = 0; g < generations; ++g) {
    GenerationCost c;
    double t0 = wall_now_s();
    if (g == 0) {
      j.add_generation(evolve::initial_population(ga, ev.gene_count(), 1, 0));
    } else {
      j.add_generation(evolve::next_generation(ga, j.generation(g - 1), 1, j.next_id()));
    }
    std::vector<evolve::Individual> pop = j.generation(g);
    c.plan_s = wall_now_s() - t0;
    std::vector<const evolve::Individual*> pending;
    for (const auto& ind : pop) {
      if (!ind.result) pending.push_back(&ind);
    }
    c.evaluations = static_cast<int>(pending.size());
    for (std::size_t at = 0; at < pending.size(); at += 8) {
      const std::size_t end = std::min(pending.size(), at + 8);
      std::vector<evolve::Candidate> batch;
      for (std::size_t i = at; i < end; ++i) batch.push_back({pending[i]->id, pending[i]->genome});
      t0 = wall_now_s();
      std::vector<evolve::Result> results = ev.evaluate(batch);
      const double t1 = wall_now_s();
      std::vector<std::pair<std::int64_t, evolve::Result>> rows;
      for (std::size_t i = at; i < end; ++i) rows.emplace_back(pending[i]->id, results[i - at]);
      j.record_results(rows, t1 - t0);
      c.evaluate_s += t1 - t0;
      c.record_s += wall_now_s() - t1;
    }
    t0 = wall_now_s();
    j.complete_generation(g);
    c.complete_s = wall_now_s() - t0;
    // Generation 0 evaluates everyone; the later ones are the steady state: keep their best.
    if (g > 0 && c.evaluate_s + c.plan_s + c.record_s + c.complete_s <
                     best.evaluate_s + best.plan_s + best.record_s + best.complete_s) {
      best = c;
    }
  }
  return best;
}

void population(const fs::path& out, int reps) {
  const int sizes[] = {10, 30, 100, 300, 1000, 3000, 10000};
  app::Figure fig;
  fig.title = "Cost of one generation against population (direct-sine, 1 s flights, 1 thread)";
  fig.x_label = "population";
  fig.y_label = "wall time per generation (s)";
  app::Series total, evals, over;
  total.label = "whole generation";
  evals.label = "evaluations";
  over.label = "GA + journal (x 10)";
  std::string csv = "population,evaluations,evaluate_s,plan_ms,record_ms,complete_ms\n";
  std::printf(
      "\n### One generation against population (direct-sine, 1 s flights, one thread; "
      "best of %d later generations, wall time)\n\n",
      reps);
  std::printf(
      "| population | evaluations | evaluations s | plan ms | journal results ms | "
      "complete ms | GA + journal per individual µs |\n");
  std::printf("|---:|---:|---:|---:|---:|---:|---:|\n");
  const fs::path db = fs::temp_directory_path() / "orni_cost_growth.db";
  for (int n : sizes) {
    sim::Preset p = with("direct-sine", {"flight.duration_s=1"});
    p.evolution.ga.population = n;
    const GenerationCost c = one_generation(p, db, 1 + reps);
    const double over_s = c.plan_s + c.record_s + c.complete_s;
    std::printf("| %d | %d | %.3f | %.2f | %.2f | %.2f | %.0f |\n", n, c.evaluations, c.evaluate_s,
                1e3 * c.plan_s, 1e3 * c.record_s, 1e3 * c.complete_s, 1e6 * over_s / n);
    csv += std::to_string(n) + "," + std::to_string(c.evaluations) + "," + num(c.evaluate_s, 6) +
           "," + num(1e3 * c.plan_s, 6) + "," + num(1e3 * c.record_s, 6) + "," +
           num(1e3 * c.complete_s, 6) + "\n";
    total.x.push_back(n);
    total.y.push_back(c.evaluate_s + over_s);
    evals.x.push_back(n);
    evals.y.push_back(c.evaluate_s);
    over.x.push_back(n);
    over.y.push_back(10 * over_s);
  }
  for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(db.string() + suffix);
  fig.series = {total, evals, over};
  fig.y_range = app::Range{0, 1.3 * *std::max_element(total.y.begin(), total.y.end())};
  write_text(out / "growth_population.csv", csv);
  app::write_figure(fig, (out / "growth_population").string());
}

// ---- the MPI projection's figure ----------------------------------------------------------

// bench/mpi_scaling.py's projection.csv (run,workers,speedup) as a figure: log2 of the speed-up
// against log2 of the workers (the figures have linear axes only), one line per run, with the
// ideal for reference.
void plot_projection(const fs::path& csv_path, const fs::path& out) {
  std::ifstream in(csv_path);
  if (!in) throw std::runtime_error(csv_path.string() + " cannot be opened");
  std::string line;
  if (!std::getline(in, line) || line != "run,workers,speedup") {
    throw std::runtime_error(csv_path.string() + ": the header is not run,workers,speedup");
  }
  std::vector<app::Series> runs;
  double max_w = 1;
  for (int row = 2; std::getline(in, line); ++row) {
    const auto c2 = line.rfind(',');
    const auto c1 = c2 == std::string::npos || c2 == 0 ? std::string::npos : line.rfind(',', c2 - 1);
    if (c1 == std::string::npos) {
      throw std::runtime_error(csv_path.string() + ": line " + std::to_string(row) +
                               " is not run,workers,speedup");
    }
    const std::string name = line.substr(0, c1);
    const double w = std::strtod(line.c_str() + c1 + 1, nullptr);
    const double s = std::strtod(line.c_str() + c2 + 1, nullptr);
    if (!(w >= 1) || !(s > 0)) {
      throw std::runtime_error(csv_path.string() + ": line " + std::to_string(row) +
                               " needs workers >= 1 and a speed-up > 0");
    }
    if (runs.empty() || runs.back().label != name) {
      runs.emplace_back();
      runs.back().label = name;
    }
    runs.back().x.push_back(std::log2(w));
    runs.back().y.push_back(std::log2(s));
    max_w = std::max(max_w, w);
  }
  if (runs.empty()) throw std::runtime_error(csv_path.string() + " has no rows");
  app::Series ideal;
  ideal.label = "ideal (speed-up = workers)";
  ideal.colour = app::Rgb{0.6, 0.6, 0.6};
  for (double w = 1; w <= max_w; w *= 2) {
    ideal.x.push_back(std::log2(w));
    ideal.y.push_back(std::log2(w));
  }
  app::Figure fig;
  fig.title = "Projected speed-up of an MPI run against its workers";
  fig.x_label = "log2 of the workers (0: 1, 6: 64, 9: 512)";
  fig.y_label = "log2 of the speed-up over one worker";
  fig.series.push_back(ideal);
  double top = 0;
  for (auto& r : runs) {
    top = std::max(top, *std::max_element(r.y.begin(), r.y.end()));
    fig.series.push_back(std::move(r));
  }
  fig.y_range = app::Range{0, 1.15 * std::max(top, std::log2(max_w))};
  app::write_figure(fig, (out / "mpi_projection").string());
}

// ---- the sensitivity figure of bench/reproduce.py ---------------------------------------

// sensitivity.csv (preset,setting,factor,seed,max_lift_N): one figure per preset,
// sensitivity_<preset>, the best flier's max lift against log2 of the factor on one open value
// (the others at their defaults): each seed's flier a point, the median over seeds a line, one
// colour per setting.
void plot_sensitivity(const fs::path& csv_path, const fs::path& out) {
  std::ifstream in(csv_path);
  if (!in) throw std::runtime_error(csv_path.string() + " cannot be opened");
  std::string line;
  if (!std::getline(in, line) || line != "preset,setting,factor,seed,max_lift_N") {
    throw std::runtime_error(csv_path.string() +
                             ": the header is not preset,setting,factor,seed,max_lift_N");
  }
  // preset -> setting (in order of appearance) -> factor -> values
  std::map<std::string, std::vector<std::pair<std::string, std::map<double, std::vector<double>>>>>
      data;
  for (int row = 2; std::getline(in, line); ++row) {
    std::vector<std::string> f;
    std::stringstream ss(line);
    for (std::string cell; std::getline(ss, cell, ',');) f.push_back(cell);
    const double factor = f.size() == 5 ? std::strtod(f[2].c_str(), nullptr) : 0;
    if (f.size() != 5 || !(factor > 0)) {
      throw std::runtime_error(csv_path.string() + ": line " + std::to_string(row) +
                               " is not preset,setting,factor > 0,seed,max_lift_N");
    }
    auto& settings = data[f[0]];
    auto it = std::find_if(settings.begin(), settings.end(),
                           [&](const auto& e) { return e.first == f[1]; });
    if (it == settings.end()) it = settings.insert(settings.end(), {f[1], {}});
    it->second[factor].push_back(std::strtod(f[4].c_str(), nullptr));
  }
  if (data.empty()) throw std::runtime_error(csv_path.string() + " has no rows");
  for (const auto& [preset, settings] : data) {
    app::Figure fig;
    fig.title = preset + ": evolved fliers re-flown, one open value changed (line: median)";
    fig.x_label = "log2 of the factor on the value (-1: half, 0: as chosen, 1: double)";
    fig.y_label = "max lift (N)";
    int colour = 0;
    for (const auto& [setting, by_factor] : settings) {
      app::Series median, seeds;
      median.label = setting;
      median.colour = seeds.colour = app::palette_colour(colour++);
      seeds.style = app::Series::Style::points;
      for (const auto& [factor, values] : by_factor) {
        std::vector<double> finite;
        for (double v : values) {
          seeds.x.push_back(std::log2(factor));
          seeds.y.push_back(v);
          if (std::isfinite(v)) finite.push_back(v);
        }
        std::sort(finite.begin(), finite.end());
        const std::size_t n = finite.size();
        median.x.push_back(std::log2(factor));
        median.y.push_back(n == 0 ? std::nan("")
                                  : n % 2 ? finite[n / 2] : (finite[n / 2 - 1] + finite[n / 2]) / 2);
      }
      fig.series.push_back(std::move(seeds));
      fig.series.push_back(std::move(median));
    }
    app::write_figure(fig, (out / ("sensitivity_" + preset)).string());
  }
}

}  // namespace

int main(int argc, char** argv) {
  fs::path out = ".";
  int reps = 3;
  fs::path projection, sensitivity;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--out" && i + 1 < argc) {
      out = argv[++i];
    } else if (a == "--plot-projection" && i + 1 < argc) {
      projection = argv[++i];
    } else if (a == "--plot-sensitivity" && i + 1 < argc) {
      sensitivity = argv[++i];
    } else if (a == "--reps" && i + 1 < argc) {
      reps = std::max(1, std::atoi(argv[++i]));
    } else {
      std::fprintf(stderr, "usage: cost_growth [--out DIR] [--reps N] [--plot-projection CSV] "
                   "[--plot-sensitivity CSV]\n");
      return 2;
    }
  }
  try {
    fs::create_directories(out);
    if (!projection.empty()) {
      plot_projection(projection, out);
      std::printf("%s\n", (out / "mpi_projection.png").string().c_str());
      return 0;
    }
    if (!sensitivity.empty()) {
      plot_sensitivity(sensitivity, out);
      std::printf("%s\n", (out / "sensitivity_*.png").string().c_str());
      return 0;
    }
    simulated_time(out, reps);
    strips(out, reps);
    population(out, reps);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "cost_growth: %s\n", e.what());
    return 1;
  }
  std::printf("\nfigures and CSV in %s\n", out.string().c_str());
  return 0;
}
