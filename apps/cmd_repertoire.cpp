// `orni repertoire build`: MAP-Elites in simulation (evolve/map_elites.hpp) on the simulator's
// threads, the journal and the repertoire in --out. Parse, wire, print: the algorithm is
// evolve's, the descriptors sim's.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <unistd.h>

#include <csignal>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <memory>

#include "apps/checks.hpp"
#include "apps/evolve_run.hpp"
#include "apps/figures.hpp"
#include "apps/progress.hpp"
#include "apps/repertoire_run.hpp"
#include "apps/run_files.hpp"
#include "apps/version.hpp"
#include "evolve/repertoire.hpp"
#include "sim/repertoire.hpp"
#include "sim/sim_evaluator.hpp"

namespace orni::app {
namespace {

namespace fs = std::filesystem;


std::atomic<bool> g_stop{false};
extern "C" void on_sigint_repertoire(int) {
  g_stop.store(true);
  std::signal(SIGINT, SIG_DFL);
}

std::vector<int> parse_bins(const std::string& text) {
  std::vector<int> bins;
  std::size_t at = 0;
  for (;;) {
    const std::size_t comma = text.find(',', at);
    const std::string part = text.substr(at, comma - at);
    const std::string why = whole_problem(part, 1, 100);
    if (!why.empty()) throw UsageError("--bins " + text + ": '" + part + "' is not " + why);
    bins.push_back(std::stoi(canonical_whole(part)));
    if (comma == std::string::npos) break;
    at = comma + 1;
  }
  if (bins.size() != 3) {
    throw UsageError("--bins " + text + ": three bin counts (flap_hz,stroke_us,phase_rad), not " +
                     std::to_string(bins.size()));
  }
  return bins;
}

// The one-line `source` of a repertoire: what it was built with.
std::string source_line(const sim::Preset& p, const evolve::Journal& j) {
  std::string s = "orni repertoire build: preset " + p.name + ", seed " + std::to_string(j.seed());
  for (const auto& [k, v] : config_pairs(p)) {
    if (k == "flight.score" || k == "drive.policy" || k == "drive.mode" || k == "drive.tick_us") {
      s += ", " + k + "=" + v;
    }
  }
  const auto& l = p.model.drive.limits;
  for (std::size_t c = 0; c < l.size(); ++c) {
    s += ", ch" + std::to_string(c) + " " + std::to_string(l[c].min_pulse_us) + ".." +
         std::to_string(l[c].max_pulse_us) + " us rest " + std::to_string(l[c].rest_pulse_us) +
         " at " + std::to_string(l[c].max_speed_us_per_s) + " us/s";
  }
  if (const auto f = j.meta("repertoire.limits")) s += ", limits file " + *f;
  return s;
}

void check_resume_flags(const RepertoireArgs& a) {
  if (!a.preset.empty() || !a.overrides.empty() || !a.limits.empty() || !a.table_policy.empty() ||
      a.budget != 0 || a.seed_given || !a.bins.empty() || a.batch != 0 || a.initial >= 0) {
    throw UsageError("--resume continues the journal's own build; drop --preset, --set, --limits, "
                     "--table-policy, --budget, --seed, --bins, --batch and --initial");
  }
}

}  // namespace

PreparedRepertoire prepare_repertoire(const RepertoireArgs& a) {
  PreparedRepertoire run;
  if (a.out.empty()) throw UsageError("repertoire build needs --out DIR (the journal and repertoire.json)");
  run.dir = a.out;
  const std::string db = run.dir + "/run.db";
  if (a.resume) {
    check_resume_flags(a);
    require_input_file("--resume: " + db, db);
    try {
      run.journal.emplace(evolve::Journal::open(db));
      run.preset = preset_from_config(run.journal->config());
      run.settings = evolve::map_elites_from_meta(*run.journal);
    } catch (const std::exception& e) {
      throw UsageError(e.what());
    }
    run.resuming = true;
    return run;
  }
  EvolveArgs ea;
  ea.limits = a.limits;
  ea.table_policy = a.table_policy;
  run.preset = preset_with(a.preset.empty() ? "direct-sine" : a.preset, a.overrides);
  if (!a.table_policy.empty() && a.limits.empty()) {
    throw UsageError("--table-policy goes with --limits (or --set drive.policy=)");
  }
  if (!a.limits.empty()) {
    require_input_file("--limits", a.limits);
    under_limits(run.preset, ea);
  }
  evolve::MapElitesSettings& s = run.settings;
  try {
    s.spec = sim::repertoire_spec(run.preset, a.bins.empty() ? sim::kRepertoireBins : parse_bins(a.bins));
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
  s.pattern = run.preset.pattern;
  s.budget = a.budget > 0 ? a.budget : kRepertoireBudget;
  s.seed = a.seed;
  s.batch_size = a.batch > 0 ? a.batch : kRepertoireBatch;
  const int initial = a.initial >= 0 ? a.initial : kRepertoireInitial;
  s.initial_batches = std::max(1, (initial + s.batch_size - 1) / s.batch_size);
  try {
    evolve::validate(s);
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
  require_output_dir("--out", run.dir);
  if (fs::exists(fs::symlink_status(db))) {
    throw UsageError(db + " exists: continue it with --resume, or choose another --out");
  }
  std::error_code ec;
  fs::create_directories(run.dir, ec);
  if (ec) throw UsageError("--out " + run.dir + ": cannot create it: " + ec.message());
  auto meta = evolve::map_elites_meta(s);
  meta.push_back({"kind", "repertoire"});
  meta.push_back({"backend", "sim"});
  meta.push_back({"orni.version", orni_version()});
  meta.push_back({"orni.command_line", command_line()});
  if (!a.limits.empty()) meta.push_back({"repertoire.limits", a.limits});
  try {
    run.journal.emplace(evolve::Journal::create(db, config_pairs(run.preset), s.seed, meta));
  } catch (const evolve::JournalError& e) {
    throw UsageError(e.what());
  }
  return run;
}

namespace {

// The map's figure: fitness over flap frequency (x) and stroke (y), the best over the phase bins.
std::vector<std::string> write_map(const evolve::Repertoire& r, const std::string& dir) {
  const evolve::RepertoireSpec& s = r.spec;
  HeatMap m;
  m.title = "repertoire: " + std::to_string(r.elites.size()) + " of " +
            std::to_string(evolve::cell_count(s)) + " cells, best over " + s.names[2];
  m.x_label = "flap frequency as played (Hz)";
  m.y_label = "stroke, first harmonic (us)";
  m.colour_label = "fitness (the stand's score)";
  m.cols = s.bins[0];
  m.rows = s.bins[1];
  m.x = {s.lo[0], s.hi[0]};
  m.y = {s.lo[1], s.hi[1]};
  m.values.assign(static_cast<std::size_t>(m.cols * m.rows), std::numeric_limits<double>::quiet_NaN());
  for (const evolve::Elite& e : r.elites) {
    double& v = m.values[static_cast<std::size_t>(e.cell[1] * m.cols + e.cell[0])];
    if (!std::isfinite(v) || e.fitness > v) v = e.fitness;
  }
  const std::string stem = dir + "/repertoire";
  write_heat_map(m, stem);
  return {stem + ".png", stem + ".svg"};
}

}  // namespace

int drive_repertoire(PreparedRepertoire& run, evolve::Evaluator& evaluator, int eval_batch) {
  evolve::Journal& journal = *run.journal;
  const evolve::MapElitesSettings& s = run.settings;
  std::string grid;
  for (const int b : s.spec.bins) grid += (grid.empty() ? "" : "x") + std::to_string(b);
  std::fprintf(stderr, "orni: %s repertoire %s: %lld evaluations in batches of %d, grid %s, seed %llu, %s\n",
               run.resuming ? "resuming" : "building", journal.path().c_str(),
               static_cast<long long>(s.budget), s.batch_size, grid.c_str(),
               static_cast<unsigned long long>(s.seed), evaluator.describe().c_str());
  if (run.resuming) {
    journal.set_meta("orni.resumed_version", orni_version());
    journal.set_meta("orni.resumed_command_line", command_line());
  }
  journal.set_meta("status", "running");
  ProgressPrinter progress(stderr);
  const bool terminal = isatty(fileno(stderr)) == 1;
  const std::size_t cells = evolve::cell_count(s.spec);
  g_stop.store(false);
  std::signal(SIGINT, on_sigint_repertoire);
  evolve::Repertoire rep;
  evolve::RunStatus status;
  try {
    status = evolve::run_map_elites(journal, evaluator, s, sim::table_descriptors(run.preset, s.spec),
                                    eval_batch, [&](const evolve::MapElitesProgress& p) {
                                      progress(p.run);
                                      // Off a terminal, the map's growth too (bench/ reads it).
                                      if (p.run.generation_finished && !terminal) {
                                        std::fprintf(stderr, "repertoire: %zu of %zu cells after %lld evaluations, best %.6g\n",
                                                     p.filled, cells, static_cast<long long>(journal.evaluations()), p.best);
                                      }
                                    },
                                    g_stop, &rep);
  } catch (...) {
    std::signal(SIGINT, SIG_DFL);
    progress.finish();
    throw;
  }
  std::signal(SIGINT, SIG_DFL);
  progress.finish();
  if (status == evolve::RunStatus::stopped) {
    journal.set_meta("status", "stopped");
    std::fprintf(stderr, "orni: stopped after %lld evaluations; continue with orni repertoire build "
                 "--out %s --resume\n", static_cast<long long>(journal.evaluations()), run.dir.c_str());
    return 130;
  }
  evaluator.deactivate();
  rep.source = source_line(run.preset, journal);
  const std::string path = run.dir + "/repertoire.json";
  evolve::save_repertoire(path, rep);
  const std::vector<std::string> figures = write_map(rep, run.dir);
  journal.set_meta("status", "finished");
  double best = rep.elites.empty() ? 0 : rep.elites.front().fitness;
  for (const auto& e : rep.elites) best = std::max(best, e.fitness);
  std::printf("repertoire finished: %zu of %zu cells filled (%.1f %%), best %.6g, %lld evaluations\n",
              rep.elites.size(), cells, 100.0 * static_cast<double>(rep.elites.size()) / static_cast<double>(cells),
              best, static_cast<long long>(rep.evaluations));
  std::printf("  %s\n", path.c_str());
  for (const auto& f : figures) std::printf("  %s\n", f.c_str());
  return 0;
}

int run_repertoire_build(const RepertoireArgs& a) {
  if (a.mpi) return run_repertoire_build_mpi(a);
  PreparedRepertoire run = prepare_repertoire(a);
  sim::SimEvaluator ev(run.preset, a.threads);
  const int code = drive_repertoire(run, ev, std::min(run.settings.batch_size, 8 * ev.threads()));
  ev.deactivate();
  return code;
}

}  // namespace orni::app
