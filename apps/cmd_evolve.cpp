#include <algorithm>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>

#include "apps/checks.hpp"
#include "apps/commands.hpp"
#include "apps/evolve_run.hpp"
#include "apps/genome_file.hpp"
#include "apps/live_console.hpp"
#include "apps/progress.hpp"
#include "apps/run_files.hpp"
#include "evolve/optimizer.hpp"
#include "evolve/repertoire.hpp"
#include "evolve/run.hpp"
#include "evolve/seeding.hpp"
#include "evolve/servo_table.hpp"
#include "apps/trial_export.hpp"
#include "apps/version.hpp"
#include "rig/fast_stand.hpp"
#include "rig/rig_evaluator.hpp"
#include "rig/trial_record.hpp"
#include "sim/evaluate.hpp"
#include "sim/sim_evaluator.hpp"
#include "sim/stand.hpp"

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

namespace {

// The seeds --seed-from names (evolve::best_of_last_generation), from a run of this pattern.
std::vector<evolve::Genome> best_of(const std::string& path, std::size_t n, const sim::Preset& p) {
  std::optional<evolve::Journal> j;
  try {
    j.emplace(evolve::Journal::open_read_only(path));
  } catch (const std::exception& e) {
    throw UsageError(std::string("--seed-from: ") + e.what());
  }
  const sim::Preset seeded = preset_from_config(j->config());
  if (seeded.pattern != p.pattern) {
    throw UsageError("--seed-from " + path + " evolved " + std::string(evolve::to_string(seeded.pattern)) +
                     " patterns, this run needs " + std::string(evolve::to_string(p.pattern)));
  }
  try {
    return evolve::best_of_last_generation(*j, n, p.pattern);
  } catch (const std::invalid_argument& e) {
    throw UsageError(std::string("--seed-from ") + e.what());
  }
}

// What the stand's limits and policy make of the seeds, in one line: a seeding from a simulation
// run made under the same limits (orni evolve --limits) plays every seed whole; from one made
// without, it says how many fit and what the policy does to the rest.
void report_seeding(const std::vector<evolve::Genome>& seeds, const EvolveArgs& a,
                    const sim::Preset& p) {
  try {
    const rig::Limits lim = rig::load_limits(a.limits);
    std::array<proto::ChannelLimits, 3> ch{};
    for (std::size_t c = 0; c < 3; ++c) ch[c] = lim.channel[c].limits;
    const rig::TablePolicy policy = rig::table_policy_from_string(
        a.table_policy.empty() ? std::string("refuse") : a.table_policy);
    const rig::SeedFit f =
        rig::fit_seeds(seeds, p.pattern, p.ranges,
                       rig::default_channel_map(p.model.actuation == sim::Actuation::direct), ch,
                       lim.tick_us, policy);
    std::fprintf(stderr, "orni: seeding from %s under %s: %s\n", a.seed_from.c_str(),
                 a.limits.c_str(), f.describe(policy).c_str());
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
}

std::string meta_or(const evolve::Journal& j, const std::string& key, const std::string& dflt) {
  const auto v = j.meta(key);
  return v ? *v : dflt;
}

}  // namespace

bool run_is_rig(const EvolveArgs& a) { return a.backend == "rig"; }

namespace {

// The repertoire an ite run searches: loaded (a malformed file is one line naming it) and refused
// when it does not fit the run's pattern; `what` names where its path came from.
std::shared_ptr<const evolve::Repertoire> load_run_repertoire(const std::string& what,
                                                              const std::string& path,
                                                              evolve::PatternKind pattern) {
  evolve::Repertoire r;
  try {
    r = evolve::load_repertoire(path);
  } catch (const std::exception& e) {
    throw UsageError(what + ": " + e.what());
  }
  const std::string why = evolve::repertoire_mismatch(r, pattern, evolve::gene_count(pattern));
  if (!why.empty()) throw UsageError(what + ": repertoire " + path + ": " + why);
  return std::make_shared<const evolve::Repertoire>(std::move(r));
}

// An optimizer run's settings as journal meta, so that a resume replays the very same one:
// the kind, budget, seed, step, population, re-measuring, the start genomes (JSON) and the
// repertoire's absolute path (ite: a resume reads it again; replaying, the journal refuses one
// whose elites changed at the first trial that differs).
std::vector<std::pair<std::string, std::string>> optimizer_meta(const evolve::OptimizerSettings& o,
                                                                const std::string& repertoire) {
  nlohmann::json start = nlohmann::json::array();
  for (const evolve::Genome& g : o.start) start.push_back(g.genes);
  char step[32];
  std::snprintf(step, sizeof step, "%.17g", o.step);
  return {{"optimizer", std::string(evolve::to_string(o.kind))},
          {"optimizer.budget", std::to_string(o.budget)},
          {"optimizer.step", step},
          {"optimizer.population", std::to_string(o.population)},
          {"optimizer.remeasure_every", std::to_string(o.remeasure_every)},
          {"optimizer.start", start.dump()},
          {"optimizer.repertoire", repertoire}};
}

std::optional<evolve::OptimizerSettings> stored_optimizer(const evolve::Journal& j,
                                                        evolve::PatternKind pattern) {
  const auto kind = j.meta("optimizer");
  if (!kind || *kind == "ga") return std::nullopt;
  evolve::OptimizerSettings o;
  try {
    o.kind = evolve::optimizer_from_string(*kind);
    o.seed = j.seed();
    o.budget = static_cast<int>(checked_whole("the journal's optimizer.budget",
                                              meta_or(j, "optimizer.budget", ""), 1, 1e9));
    o.step = checked_number("the journal's optimizer.step", meta_or(j, "optimizer.step", ""),
                            1e-9, 2);
    o.population = static_cast<int>(checked_whole("the journal's optimizer.population",
                                                  meta_or(j, "optimizer.population", ""), 5, 1e6));
    o.remeasure_every = static_cast<int>(checked_whole(
        "the journal's optimizer.remeasure_every", meta_or(j, "optimizer.remeasure_every", "0"),
        0, 1e9));
    const auto start = nlohmann::json::parse(meta_or(j, "optimizer.start", "[]"));
    for (const auto& g : start) o.start.push_back(evolve::Genome{g.get<std::vector<double>>()});
    o.pattern = pattern;
  } catch (const std::exception& e) {
    throw UsageError(j.path() + ": " + e.what());
  }
  if (const std::string rep = meta_or(j, "optimizer.repertoire", ""); !rep.empty()) {
    o.repertoire = load_run_repertoire(j.path() + "'s optimizer.repertoire", rep, pattern);
  }
  try {
    evolve::validate(o);
  } catch (const std::exception& e) {
    throw UsageError(j.path() + ": " + e.what());
  }
  return o;
}

}  // namespace

// `orni evolve --limits F` in simulation: the servo table under the calibrated limits, speed and
// slew of F, played as the stand plays it (drive.mode=servo-table), with F's tick, and the table
// policy of --table-policy (else the preset's). They become the run's drive.* settings, so the
// journal holds them and a resume needs no file.
void under_limits(sim::Preset& p, const EvolveArgs& a) {
  try {
    const rig::Limits lim = rig::load_limits(a.limits);
    std::array<proto::ChannelLimits, 3> ch{};
    for (std::size_t c = 0; c < 3; ++c) ch[c] = lim.channel[c].limits;
    p.model.drive.mode = sim::Drive::servo_table;
    p.model.drive.limits = rig::servo_limits(ch);
    p.model.drive.tick_us = static_cast<int>(lim.tick_us);
    if (!a.table_policy.empty()) p.model.drive.policy = rig::table_policy_from_string(a.table_policy);
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
}

PreparedRun prepare_run(const EvolveArgs& a) {
  PreparedRun run;
  sim::Preset& p = run.preset;
  if (a.backend != "sim" && a.backend != "rig") {
    throw UsageError("--backend " + a.backend + " is not sim or rig");
  }
  evolve::OptimizerKind kind;
  try {
    kind = evolve::optimizer_from_string(a.optimizer);
  } catch (const std::invalid_argument& e) {
    throw UsageError(std::string("--optimizer: ") + e.what());
  }
  const bool ga = kind == evolve::OptimizerKind::ga;
  if (ga && (a.budget != 0 || a.remeasure_every != 0)) {
    throw UsageError("--budget and --remeasure-every are for an --optimizer other than ga");
  }
  if (!ga && (a.generations != 0 || a.population != 0)) {
    throw UsageError("--generations and --population are the GA's; --optimizer " + a.optimizer +
                     " takes --budget");
  }
  if (!ga && a.mpi) throw UsageError("--mpi runs the GA's generations; drop it for --optimizer " + a.optimizer);
  if (!a.resume.empty() && (a.optimizer != "ga" || a.budget != 0 || a.remeasure_every != 0)) {
    throw UsageError("--resume continues with the journal's optimizer; drop --optimizer, "
                     "--budget and --remeasure-every");
  }
  // Resuming, the backend is the journal's: its rig flags are checked once it is open.
  // Simulation takes --seed-from only as a start for an optimizer other than the GA.
  if (a.resume.empty() && a.backend != "rig" &&
      (!a.link.empty() || (ga && !a.seed_from.empty()) || a.time_scale != 0 ||
       a.repeats != 0 || a.measure_cycles != 0)) {
    throw UsageError("--link, --seed-from, --time-scale, --repeats and --measure-cycles need "
                     "--backend rig (--seed-from: or --optimizer cmaes, bobyqa or dlib)");
  }
  const bool ite = kind == evolve::OptimizerKind::ite || kind == evolve::OptimizerKind::ite_bobyqa;
  if (a.resume.empty() && ite && a.repertoire.empty()) {
    throw UsageError("--optimizer " + a.optimizer + " needs --repertoire FILE (orni repertoire build)");
  }
  if (!a.repertoire.empty() && (!ite || !a.resume.empty())) {
    throw UsageError(a.resume.empty() ? "--repertoire is for --optimizer ite or ite-bobyqa"
                                      : "--resume reads the journal's repertoire; drop --repertoire");
  }
  if (ite && !a.seed_from.empty()) {
    throw UsageError("--seed-from is not for --optimizer " + a.optimizer + ": it starts from its repertoire");
  }
  if (a.resume.empty() && !ga && !a.seed_from.empty()) require_input_file("--seed-from", a.seed_from);
  if (a.resume.empty() && ite) require_input_file("--repertoire", a.repertoire);
  if (a.resume.empty() && a.backend == "sim" && !a.table_policy.empty() && a.limits.empty()) {
    throw UsageError("--table-policy in simulation goes with --limits (or --set drive.policy=)");
  }
  // A new rig run's settings are checked before its journal exists: a bad flag leaves nothing.
  if (a.resume.empty() && a.backend == "rig") {
    if (a.link.empty()) throw UsageError("--backend rig needs --link");
    if (a.limits.empty()) throw UsageError("--backend rig needs --limits (orni calibrate servos)");
    try {
      if (rig::is_fast_stand_spec(a.link)) {
        rig::parse_fast_stand_spec(a.link);
      } else {
        drivers::parse_link_spec(a.link);
      }
      rig::load_limits(a.limits);
      if (!a.table_policy.empty()) rig::table_policy_from_string(a.table_policy);
    } catch (const std::invalid_argument& e) {
      throw UsageError(e.what());
    }
    if (!a.seed_from.empty()) require_input_file("--seed-from", a.seed_from);
  }
  if (!a.resume.empty()) {
    if (!a.overrides.empty() || a.generations || a.population) {
      throw UsageError("--resume continues the journal's own config; drop --set/--generations/"
                       "--population");
    }
    require_input_file("--resume", a.resume);
    try {
      run.journal.emplace(evolve::Journal::open(a.resume));
      p = preset_from_config(run.journal->config());
    } catch (const std::exception& e) {
      throw UsageError(e.what());
    }
    run.resuming = true;
    run.rig = meta_or(*run.journal, "backend", "sim") == "rig";
    if (!run.rig && (!a.link.empty() || !a.limits.empty() || !a.seed_from.empty() ||
                     !a.table_policy.empty() || a.time_scale != 0 || a.repeats != 0 ||
                     a.measure_cycles != 0)) {
      throw UsageError(a.resume + " is a simulation run: --link, --limits, --seed-from, "
                       "--table-policy, --time-scale, --repeats and --measure-cycles are for "
                       "rig runs");
    }
    if (!a.seed_from.empty()) {
      throw UsageError("--seed-from seeds a new run; " + a.resume + " has its population");
    }
    if (a.mpi && run.rig) {
      throw UsageError(a.resume + " is a rig run (one stand): resume it without --mpi");
    }
    run.dir = fs::path(a.resume).parent_path().string();
    if (run.dir.empty()) run.dir = ".";
    run.optimizer = stored_optimizer(*run.journal, p.pattern);
  } else {
    p = preset_with(a.preset, a.overrides);
    if (!run_is_rig(a) && !a.limits.empty()) under_limits(p, a);
    if (a.generations) p.evolution.generations = a.generations;
    if (a.population) p.evolution.ga.population = a.population;
    try {
      evolve::validate(p.evolution.ga);
    } catch (const std::invalid_argument& e) {
      throw UsageError(e.what());
    }
    run.rig = a.backend == "rig";
    run.dir = a.out.empty() ? "runs/" + p.name + "-s" + std::to_string(a.seed) : a.out;
    require_output_dir("--out", run.dir);
    const std::string db = run.dir + "/run.db";
    if (fs::exists(fs::symlink_status(db))) {
      throw UsageError(db + " exists: continue it with --resume " + db +
                       ", or choose another --out");
    }
    // The seeds are read before the journal exists: a seeding that fails (another pattern, no
    // complete generation) leaves no run.db holding a config nobody asked for.
    if (ga && run.rig && !a.seed_from.empty()) {
      run.initial_genomes =
          best_of(a.seed_from, static_cast<std::size_t>(p.evolution.ga.population), p);
      report_seeding(run.initial_genomes, a, p);
    }
    std::vector<std::pair<std::string, std::string>> meta = {
        {"backend", run.rig ? "rig" : "sim"},
        {"orni.version", orni_version()},
        {"orni.command_line", command_line()}};
    if (!ga) {
      evolve::OptimizerSettings os;
      os.kind = kind;
      os.budget = a.budget > 0 ? a.budget : kDefaultBudget;
      os.seed = a.seed;
      os.remeasure_every = a.remeasure_every;
      os.pattern = p.pattern;
      if (ite) {
        os.repertoire = load_run_repertoire("--repertoire",
                                            fs::absolute(a.repertoire).string(), p.pattern);
      }
      if (!a.seed_from.empty()) {
        // Folded into the box the optimiser searches: the same patterns (a direct-sine genome
        // may leave [-1, 1]; clipping it would play another pattern).
        for (const evolve::Genome& g : best_of(a.seed_from, static_cast<std::size_t>(os.population), p)) {
          os.start.push_back(evolve::in_unit_box(p.pattern, g));
        }
      }
      try {
        evolve::validate(os);
      } catch (const std::invalid_argument& e) {
        throw UsageError(e.what());
      }
      run.optimizer = os;
      for (auto& kv : optimizer_meta(os, ite ? fs::absolute(a.repertoire).string() : "")) {
        meta.push_back(std::move(kv));
      }
    }
    std::error_code ec;
    fs::create_directories(run.dir, ec);
    if (ec) throw UsageError("--out " + run.dir + ": cannot create it: " + ec.message());
    try {
      // The backend goes in with the config, in the same atomic creation: a rig run killed
      // before its evaluator stored its settings must not resume as a simulation.
      run.journal.emplace(evolve::Journal::create(db, config_pairs(p), a.seed, meta));
    } catch (const evolve::JournalError& e) {
      throw UsageError(e.what());
    }
  }
  return run;
}

namespace {

// The rig backend's evaluator, its settings from the flags or (resuming) the journal, stored
// in the journal so that --resume knows them.
std::unique_ptr<evolve::Evaluator> make_rig_evaluator(const EvolveArgs& a, PreparedRun& run,
                                                      std::unique_ptr<rig::FastStand>& fast) {
  evolve::Journal& journal = *run.journal;
  const sim::Preset& p = run.preset;
  rig::RigEvaluatorConfig rc;
  const bool stored_link = a.link.empty();
  rc.link_spec = !stored_link ? a.link : meta_or(journal, "rig.link", "");
  // Fast mode: the stand in-process (rig/fast_stand.hpp). Its spec holds the plant's settings,
  // which the host is never told: the journal keeps only "sim:", and a resume names the stand
  // again with --link.
  if (rig::is_fast_stand_spec(rc.link_spec)) {
    if (stored_link) {
      throw UsageError("this run was on an in-process sim: stand, whose settings the journal "
                       "does not keep: give --link sim:... again to resume it");
    }
    try {
      fast = std::make_unique<rig::FastStand>(rc.link_spec);
    } catch (const std::invalid_argument& e) {
      throw UsageError(std::string("--link: ") + e.what());
    }
    rc.open_trial_link = [f = fast.get()](std::uint64_t key) { return f->open(key); };
    rc.session.clock = &fast->clock();
    rc.sleep_cooldown = false;  // journaled with each trial, counted in the stand time
  }
  rc.limits_path = !a.limits.empty() ? a.limits : meta_or(journal, "rig.limits", "");
  if (rc.link_spec.empty()) throw UsageError("--backend rig needs --link");
  if (rc.limits_path.empty()) throw UsageError("--backend rig needs --limits (orni calibrate servos)");
  drivers::LinkSpec spec;
  try {
    if (!fast) spec = drivers::parse_link_spec(rc.link_spec);
    // Resuming without --limits: the limits the run was made with, as the journal holds them
    // (from any directory, and whatever became of the file since); --limits names a new file.
    const std::string stored = meta_or(journal, "rig.limits_toml", "");
    rc.limits = run.resuming && a.limits.empty() && !stored.empty()
                    ? rig::parse_limits(stored, "the journal's copy of " + rc.limits_path)
                    : rig::load_limits(rc.limits_path);
    rc.policy = rig::table_policy_from_string(
        !a.table_policy.empty() ? a.table_policy : meta_or(journal, "rig.table_policy", "refuse"));
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
  // A journal is data, not a command: what it says about where to send frames is taken only for
  // a link on this machine. A network link (tcp:, whatever the host, loopback included: any
  // service may listen on a port) must be named again on the command line. unix: is local: a
  // socket in this machine's file system, reached only through its permissions, like the
  // serial and CAN devices.
  if (!fast && stored_link && spec.kind == drivers::LinkSpec::Kind::tcp) {
    throw UsageError("the journal's rig.link " + rc.link_spec +
                     " is a network link; a journal does not choose where frames go: give "
                     "--link to resume on it (or on another)");
  }
  // The journal's numbers go through the same checks as the options they came from.
  const double scale =
      a.time_scale > 0
          ? a.time_scale
          : checked_number("the journal's rig.time_scale", meta_or(journal, "rig.time_scale", kDefaultRigTimeScale),
                           0.01, 100);
  rc.session.time_scale = fast ? 1.0 : scale;
  rc.pattern = p.pattern;
  rc.ranges = p.ranges;
  rc.map = rig::default_channel_map(p.model.actuation == sim::Actuation::direct);
  rc.base = rig::default_trial_base();
  rc.repeats = a.repeats > 0 ? a.repeats
                             : static_cast<int>(checked_whole("the journal's rig.repeats",
                                                              meta_or(journal, "rig.repeats", std::to_string(kDefaultRepeats)),
                                                              1, 100));
  rc.trial.measure_cycles =
      a.measure_cycles > 0
          ? a.measure_cycles
          : static_cast<int>(checked_whole("the journal's rig.measure_cycles",
                                           meta_or(journal, "rig.measure_cycles", std::to_string(kDefaultMeasureCycles)), 1, 250));
  // Each genome's peak stand force, predicted on the simulated stand as this rig will play it
  // (its limits, tick, policy and trial cycles): past the rig's force limit, it is refused
  // before any trial. The console's reality gap predicts the mean on the same stand.
  const sim::StandSetup stand = rig::predicted_stand(p, rc.limits, rc.policy, rc.trial);
  rc.predict_peak_N = [stand](const evolve::Pattern& pattern)
      -> std::optional<std::array<double, 3>> {
    const sim::Evaluation ev = sim::evaluate_on_stand(stand.model, stand.flight, pattern);
    if (ev.outcome != sim::Outcome::completed) return std::nullopt;
    return ev.metrics.stand_run_peak_force_N;
  };
  if (run.resuming) {
    std::fprintf(stderr, "orni: rig link %s (%s)\n", rc.link_spec.c_str(),
                 stored_link ? "stored in the journal" : "from --link");
  }
  journal.set_meta("rig.repeats", std::to_string(rc.repeats));
  journal.set_meta("rig.measure_cycles", std::to_string(rc.trial.measure_cycles));
  journal.set_meta("backend", "rig");
  journal.set_meta("rig.link", fast ? std::string("sim:") : rc.link_spec);
  journal.set_meta("rig.limits", rc.limits_path);
  journal.set_meta("rig.table_policy", std::string(rig::to_string(rc.policy)));
  journal.set_meta("rig.time_scale", std::to_string(scale));
  journal.set_meta("rig.limits_toml", rig::format_limits(rc.limits));
  if (!a.seed_from.empty() && !run.resuming) journal.set_meta("rig.seed_from", a.seed_from);
  if (run.console != nullptr) {
    rc.session.live = &run.console->hub;
    // The reality gap as it grows: each scored trial's genome on the simulated stand, computed
    // on the console's own thread.
    run.console->hub.set_predictor([stand, p = run.preset](const rig::TrialReport& r) {
      return rig::predicted_stand_force_N(stand, p, evolve::Genome{r.genes});
    });
  }
  return std::make_unique<rig::RigEvaluator>(
      rc, &journal, [](const std::string& line) { std::fprintf(stderr, "%s\n", line.c_str()); });
}

}  // namespace

int drive_run(PreparedRun& run, evolve::Evaluator& evaluator, int batch) {
  evolve::Journal& journal = *run.journal;
  const sim::Preset& p = run.preset;
  evolve::RunSettings rs;
  rs.ga = p.evolution.ga;
  rs.generations = p.evolution.generations;
  rs.seed = journal.seed();
  rs.batch_size = batch;
  rs.initial_genomes = run.initial_genomes;

  if (run.optimizer) {
    std::fprintf(stderr, "orni: %s %s: %s, %d evaluations, seed %llu, %zu start genomes, %s\n",
                 run.resuming ? "resuming" : "evolving", journal.path().c_str(),
                 std::string(evolve::to_string(run.optimizer->kind)).c_str(),
                 run.optimizer->budget, static_cast<unsigned long long>(rs.seed),
                 run.optimizer->start.size(), evaluator.describe().c_str());
  } else {
    std::fprintf(stderr, "orni: %s %s: %d generations of %d, seed %llu, %s\n",
                 run.resuming ? "resuming" : "evolving", journal.path().c_str(), rs.generations,
                 rs.ga.population, static_cast<unsigned long long>(rs.seed),
                 evaluator.describe().c_str());
  }
  // Who resumed it last (the creating version and command line stay as they were); only now,
  // every flag and the backend checked: a refused resume writes nothing.
  if (run.resuming) {
    journal.set_meta("orni.resumed_version", orni_version());
    journal.set_meta("orni.resumed_command_line", command_line());
  }
  journal.set_meta("status", "running");
  ProgressPrinter progress(stderr);
  g_stop.store(false);
  std::signal(SIGINT, on_sigint);
  evolve::RunStatus status;
  if (run.console != nullptr) {
    for (const auto& g : journal.summaries()) run.console->hub.generation(g);  // resumed: so far
  }
  auto report = [&](const evolve::Progress& pr) {
    progress(pr);
    if (run.console != nullptr && pr.generation_finished) run.console->hub.generation(pr.summary);
  };
  try {
    status = run.optimizer ? evolve::run_optimizer(journal, evaluator, *run.optimizer, report, g_stop)
                           : evolve::run_evolution(journal, evaluator, rs, report, g_stop);
  } catch (const rig::RigPause& e) {
    std::signal(SIGINT, SIG_DFL);
    progress.finish();
    evaluator.deactivate();
    journal.set_meta("status", "paused");
    std::fprintf(stderr, "orni: run paused: %s; the servos are stopped. Check the rig, then: "
                 "orni evolve --resume %s\n", e.what(), journal.path().c_str());
    return 3;
  } catch (...) {
    std::signal(SIGINT, SIG_DFL);
    progress.finish();
    throw;
  }
  std::signal(SIGINT, SIG_DFL);
  progress.finish();
  if (status == evolve::RunStatus::stopped) {
    journal.set_meta("status", "stopped");
    std::fprintf(stderr, "orni: stopped after generation %d's batch in flight; continue with "
                 "orni evolve --resume %s\n", journal.last_generation() + 1,
                 journal.path().c_str());
    return 130;
  }
  evaluator.deactivate();
  journal.set_meta("status", "finished");
  const auto files = write_run_outputs(journal, run.dir);
  std::printf("run finished: %lld evaluations in %s\n",
              static_cast<long long>(journal.evaluations()), journal.path().c_str());
  for (const auto& f : files) std::printf("  %s\n", f.c_str());
  if (run.rig) {
    // A stand run that measured nothing is no result: say so, and exit non-zero.
    std::size_t scored = 0, refused = 0;
    std::string first_refusal;
    for (const rig::TrialRecord& t : rig::trials(journal)) {
      if (t.outcome == rig::TrialOutcome::scored) ++scored;
      if (t.outcome == rig::TrialOutcome::refused) {
        if (refused++ == 0) first_refusal = t.reason;
      }
    }
    if (scored == 0) {
      std::fprintf(stderr, "orni: no trial was scored: %zu tables refused%s%s\n", refused,
                   refused > 0 ? ", the first: " : "", first_refusal.c_str());
      return 4;
    }
  }
  return 0;
}

int run_evolve(const EvolveArgs& a) {
  if (a.mpi && a.backend == "rig") {
    throw UsageError("--mpi spreads simulations over processes; a rig run has one stand: drop --mpi");
  }
  if (a.mpi) return run_evolve_mpi(a);
  // Bound before the journal is made: a port that cannot be had leaves nothing behind.
  const auto live = start_console(a.console, "orni evolve");
  PreparedRun run = prepare_run(a);
  run.console = live.get();
  if (live) live->hub.set_title("orni evolve " + run.journal->path() + (run.rig ? " (rig)" : ""));
  std::unique_ptr<rig::FastStand> fast;  // a sim: link's stand: outlives the evaluator
  std::unique_ptr<evolve::Evaluator> evaluator;
  int batch = 1;  // rig: every result journaled the moment its trial ends
  if (run.rig) {
    evaluator = make_rig_evaluator(a, run, fast);
  } else {
    auto se = std::make_unique<sim::SimEvaluator>(run.preset, a.threads);
    batch = a.batch > 0 ? a.batch : 8 * se->threads();
    evaluator = std::move(se);
  }
  const int code = drive_run(run, *evaluator, batch);
  evaluator->deactivate();  // stopped by Ctrl-C too: the rig session disarms and lets go
  return code;
}

int run_report(const ReportArgs& a) {
  const std::string& path = a.journal;
  require_input_file("report", path);
  std::string dir = a.out;
  if (dir.empty()) dir = fs::path(path).parent_path().string();
  if (dir.empty()) dir = ".";
  require_output_dir("--out", dir);
  if (!a.trials_csv.empty()) require_output_file("--trials-csv", a.trials_csv);
  std::optional<evolve::Journal> journal;
  try {
    journal.emplace(evolve::Journal::open_read_only(path));
    preset_from_config(journal->config());
  } catch (const std::exception& e) {
    throw UsageError(e.what());
  }
  std::vector<std::string> files = write_run_outputs(*journal, dir);
  if (!a.trials_csv.empty()) {
    write_file_atomically(a.trials_csv, trials_csv(*journal));
    files.push_back(a.trials_csv);
  }
  if (a.trial_figures) {
    for (auto& f : write_trial_figures(*journal, dir)) files.push_back(f);
  }
  for (const auto& f : files) std::printf("%s\n", f.c_str());
  return 0;
}

int run_replay(const std::string& best, const std::string& out) {
  require_input_file("replay", best);
  std::string dir = out;
  if (dir.empty()) dir = fs::path(best).parent_path().string();
  if (dir.empty()) dir = ".";
  require_output_dir("--out", dir);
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
  for (const auto& f : write_replay(p, genome, dir)) std::printf("%s\n", f.c_str());
  return 0;
}

}  // namespace orni::app
