#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "apps/commands.hpp"
#include "apps/genome_file.hpp"
#include "apps/progress.hpp"
#include "apps/run_files.hpp"
#include "evolve/run.hpp"
#include "sim/sim_evaluator.hpp"

namespace orni::app {
namespace {

namespace fs = std::filesystem;

std::atomic<bool> g_stop{false};

// First Ctrl-C: finish the batch in flight, journal it, stop. Second: the default (die); the
// journal is consistent either way.
extern "C" void on_sigint(int) {
  g_stop.store(true);
  std::signal(SIGINT, SIG_DFL);
}

}  // namespace

sim::Preset preset_with(const std::string& name, const std::vector<std::string>& overrides) {
  try {
    sim::Preset p = sim::preset(name);
    for (const auto& o : overrides) sim::apply_override(p, o);
    return p;
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
}

int run_evolve(const EvolveArgs& a) {
  sim::Preset p;
  std::string dir;
  std::optional<evolve::Journal> journal;
  if (!a.resume.empty()) {
    if (!a.overrides.empty() || a.generations || a.population) {
      throw UsageError("--resume continues the journal's own config; drop --set/--generations/"
                       "--population");
    }
    try {
      journal.emplace(evolve::Journal::open(a.resume));
      p = preset_from_config(journal->config());
    } catch (const std::exception& e) {
      throw UsageError(e.what());
    }
    dir = fs::path(a.resume).parent_path().string();
    if (dir.empty()) dir = ".";
  } else {
    p = preset_with(a.preset, a.overrides);
    if (a.generations) p.evolution.generations = a.generations;
    if (a.population) p.evolution.ga.population = a.population;
    try {
      evolve::validate(p.evolution.ga);
    } catch (const std::invalid_argument& e) {
      throw UsageError(e.what());
    }
    dir = a.out.empty() ? "runs/" + p.name + "-s" + std::to_string(a.seed) : a.out;
    const std::string db = dir + "/run.db";
    if (fs::exists(db)) {
      throw UsageError(db + " exists: continue it with --resume " + db +
                       ", or choose another --out");
    }
    fs::create_directories(dir);
    try {
      journal.emplace(evolve::Journal::create(db, config_pairs(p), a.seed));
    } catch (const evolve::JournalError& e) {
      throw UsageError(e.what());
    }
  }

  sim::SimEvaluator evaluator(p, a.threads);
  evolve::RunSettings rs;
  rs.ga = p.evolution.ga;
  rs.generations = p.evolution.generations;
  rs.seed = journal->seed();
  rs.batch_size = a.batch > 0 ? a.batch : 8 * evaluator.threads();

  std::fprintf(stderr, "orni: %s %s: %d generations of %d, seed %llu, %s\n",
               a.resume.empty() ? "evolving" : "resuming", journal->path().c_str(),
               rs.generations, rs.ga.population, static_cast<unsigned long long>(rs.seed),
               evaluator.describe().c_str());
  journal->set_meta("status", "running");
  ProgressPrinter progress(stderr);
  g_stop.store(false);
  std::signal(SIGINT, on_sigint);
  const evolve::RunStatus status = evolve::run_evolution(
      *journal, evaluator, rs, [&](const evolve::Progress& pr) { progress(pr); }, g_stop);
  std::signal(SIGINT, SIG_DFL);
  progress.finish();
  if (status == evolve::RunStatus::stopped) {
    journal->set_meta("status", "stopped");
    std::fprintf(stderr, "orni: stopped after generation %d's batch in flight; continue with "
                 "orni evolve --resume %s\n", journal->last_generation() + 1,
                 journal->path().c_str());
    return 130;
  }
  journal->set_meta("status", "finished");
  const auto files = write_run_outputs(*journal, dir);
  std::printf("run finished: %lld evaluations in %s\n",
              static_cast<long long>(journal->evaluations()), journal->path().c_str());
  for (const auto& f : files) std::printf("  %s\n", f.c_str());
  return 0;
}

int run_report(const std::string& path, const std::string& out) {
  std::optional<evolve::Journal> journal;
  try {
    journal.emplace(evolve::Journal::open_read_only(path));
    preset_from_config(journal->config());
  } catch (const std::exception& e) {
    throw UsageError(e.what());
  }
  std::string dir = out;
  if (dir.empty()) dir = fs::path(path).parent_path().string();
  if (dir.empty()) dir = ".";
  for (const auto& f : write_run_outputs(*journal, dir)) std::printf("%s\n", f.c_str());
  return 0;
}

int run_replay(const std::string& best, const std::string& out) {
  sim::Preset p;
  evolve::Genome genome;
  try {
    std::ifstream in(best);
    if (!in) throw std::runtime_error("cannot be opened");
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(in);
    } catch (const nlohmann::json::parse_error&) {
      throw std::runtime_error("is not valid JSON");
    }
    if (!j.is_object() || !j.contains("preset") || !j["preset"].is_string()) {
      throw std::runtime_error("has no \"preset\"");
    }
    p = sim::preset(j["preset"].get<std::string>());
    if (j.contains("settings")) {
      if (!j["settings"].is_object()) throw std::runtime_error("\"settings\" is not an object");
      for (const auto& [k, v] : j["settings"].items()) {
        if (!v.is_string()) throw std::runtime_error("setting " + k + " is not a string");
        sim::set_setting(p, k, v.get<std::string>());
      }
    }
  } catch (const std::exception& e) {
    throw UsageError("replay file " + best + ": " + e.what());
  }
  try {
    genome = load_genome(best, p.pattern);
  } catch (const std::runtime_error& e) {
    throw UsageError(e.what());
  }
  std::string dir = out;
  if (dir.empty()) dir = fs::path(best).parent_path().string();
  if (dir.empty()) dir = ".";
  for (const auto& f : write_replay(p, genome, dir)) std::printf("%s\n", f.c_str());
  return 0;
}

}  // namespace orni::app
