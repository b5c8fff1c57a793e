// The `orni` command: each subcommand's options set up by a function of its own, parsed by
// CLI11, and the subcommand the line named run (apps/commands.hpp).
#include <CLI/CLI.hpp>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

#include "apps/checks.hpp"
#include "apps/commands.hpp"
#include "apps/live_console.hpp"
#include "apps/version.hpp"

namespace {

using namespace orni;

using app::UsageError;

// True in a process that mpirun started as rank 1 or more (its environment says so before MPI
// is initialised).
bool secondary_mpi_rank() {
  for (const char* v : {"OMPI_COMM_WORLD_RANK", "PMIX_RANK", "PMI_RANK"}) {
    const char* r = std::getenv(v);
    if (r != nullptr) return std::string(r) != "0";
  }
  return false;
}

// The one way a numeric option is added: its text must be a finite number (floating-point
// options) or a decimal whole number (integer options) inside [lo, hi], checked before CLI11
// converts it. CLI11's own Range/PositiveNumber let NaN through (every comparison with NaN is
// false) and its integer conversion takes "-1" for 2^64-1 and "010" for 8.
template <class T>
CLI::Option* number(CLI::App* sub, const std::string& name, T& var, const std::string& desc,
                    double lo, double hi) {
  CLI::Option* o = sub->add_option(name, var, desc);
  char range[96];
  if constexpr (std::is_floating_point_v<T>) {
    std::snprintf(range, sizeof range, "a number in %.10g..%.10g", lo, hi);
    o->check(CLI::Validator(
        [lo, hi](std::string& text) { return app::number_problem(text, lo, hi); }, range));
  } else {
    static_assert(std::is_integral_v<T>);
    const auto ilo = static_cast<std::int64_t>(std::max<double>(lo, static_cast<double>(std::numeric_limits<T>::min())));
    const std::uint64_t ihi = hi >= static_cast<double>(std::numeric_limits<T>::max())
                                  ? static_cast<std::uint64_t>(std::numeric_limits<T>::max())
                                  : static_cast<std::uint64_t>(hi);
    std::snprintf(range, sizeof range, "a whole number in %lld..%llu",
                  static_cast<long long>(ilo), static_cast<unsigned long long>(ihi));
    o->check(CLI::Validator(
        [ilo, ihi](std::string& text) {
          std::string why = app::whole_problem(text, ilo, ihi);
          if (why.empty()) text = app::canonical_whole(text);  // what CLI11 then converts
          return why;
        },
        range));
  }
  return o;
}

// An option whose unset value stands for something else (0: the preset's, all cores, derived):
// no value shown, its help says what is used.
CLI::Option* unset_means(CLI::Option* o) { return o->default_str(""); }

// CLI11's help, each option's default (captured from its argument struct by
// always_capture_default, or set where the struct holds 0 for "not given") at the end of its
// description as "(default X)". CLI11 2.1 would print it after the validator's range
// ("FLOAT:a number in 0.01..100=1"), where it reads as part of the range. A required option, an
// empty list and an empty string show none.
class Help : public CLI::Formatter {
 public:
  std::string make_option_opts(const CLI::Option* o) const override {
    std::string opts = CLI::Formatter::make_option_opts(o);
    const std::string shown = " " + get_label(o->get_type_name()) + "=" + o->get_default_str();
    if (o->get_type_size() != 0 && !o->get_type_name().empty() && !o->get_default_str().empty() &&
        opts.compare(0, shown.size(), shown) == 0) {
      opts.erase(1 + get_label(o->get_type_name()).size(), 1 + o->get_default_str().size());
    }
    return opts;
  }
  std::string make_option_desc(const CLI::Option* o) const override {
    const std::string d = o->get_default_str();
    if (d.empty() || d == "[]" || o->get_required()) return o->get_description();
    return o->get_description() + " (default " + d + ")";
  }
};

constexpr double kMaxU64 = 18446744073709551615.0;  // rounds up to 2^64: clamped to the type

// The first word that is not a subcommand where one is required ("orni frobnicate", "orni rig
// sttus"), as one line naming it and what it could be; "" when there is none. CLI11 alone would
// say "A subcommand is required" or that the word was not expected. Words after the first
// option are not looked at (they may be an option's value).
std::string unknown_subcommand(const CLI::App& app, int argc, char** argv) {
  const CLI::App* cur = &app;
  std::string where = "orni";
  for (int i = 1; i < argc; ++i) {
    const std::string w = argv[i];
    if (w.empty() || w[0] == '-') return "";
    const auto subs = cur->get_subcommands([](const CLI::App*) { return true; });
    if (subs.empty() || cur->get_require_subcommand_min() == 0) return "";
    const CLI::App* next = nullptr;
    std::string names;
    for (const CLI::App* s : subs) {
      if (s->get_name() == w) next = s;
      names += (names.empty() ? "" : ", ") + s->get_name();
    }
    if (next == nullptr) {
      return "unknown subcommand '" + w + "' of " + where + " (one of: " + names + ")";
    }
    where += " " + w;
    cur = next;
  }
  return "";
}

// A subcommand as set up: CLI11's, and what runs it when the line named it. Each setup function
// owns its arguments (shared with the runner), so the setups stand alone.
struct Command {
  CLI::App* sub;
  std::function<int()> run;
};
using Commands = std::vector<Command>;

void add_simulate(CLI::App& app, Commands& cmds) {
  auto a = std::make_shared<app::SimulateArgs>();
  auto* s = app.add_subcommand("simulate", "fly one genome and print its metrics");
  s->add_option("--preset", a->preset, "preset (orni presets lists them)");
  s->add_option("--genome", a->genome, "genome JSON file; default: the demo pattern");
  s->add_option("--trace", a->trace, "write a CSV trace of every step to this file");
  s->add_option("--set", a->overrides, "override a setting, key=value (repeatable)");
  unset_means(number(s, "--stand", a->stand_s,
                     "clamp to the test stand for this many seconds (at most 3600)", 0.01,
                     app::kMaxStandS));
  s->add_flag("--json", a->json, "print the result as JSON");
  cmds.push_back({s, [a] { return app::run_simulate(*a); }});
}

void add_presets(CLI::App& app, Commands& cmds) {
  struct Args {
    std::string show;
    std::vector<std::string> overrides;
  };
  auto a = std::make_shared<Args>();
  auto* presets = app.add_subcommand("presets", "list the presets");
  auto* show = presets->add_subcommand("show", "show every setting of a preset");
  show->add_option("name", a->show, "preset to show")->required();
  show->add_option("--set", a->overrides, "override a setting, key=value (repeatable)");
  cmds.push_back({presets, [a] { return app::run_presets(a->show, a->overrides); }});
}

// `orni evolve`'s options for a rig run and for the optimisers other than the GA.
void add_evolve_rig_options(CLI::App* e, app::EvolveArgs& a) {
  e->add_option("--backend", a.backend, "sim or rig: trials on the load-cell stand");
  e->add_option("--link", a.link, "rig: the link, e.g. serial:/dev/ttyACM0@1000000");
  e->add_option("--limits", a.limits,
                "the limits file of orni calibrate servos: a rig run's limits; in simulation, "
                "evolve under them (drive.mode=servo-table: the table the stand will play)");
  e->add_option("--seed-from", a.seed_from,
                "rig, or --optimizer cmaes/bobyqa/dlib: start from the best of this run.db");
  e->add_option("--optimizer", a.optimizer,
                "ga (the paper's), cmaes (pagmo2's CMA-ES), bobyqa (NLopt's "
                "trust-region model), dlib (dlib's find_max_global), ite (Intelligent Trial and "
                "Error over --repertoire) or ite-bobyqa (ite, then bobyqa from its best), on "
                "either backend");
  e->add_option("--repertoire", a.repertoire,
                "ite, ite-bobyqa: the repertoire of orni repertoire build to search");
  number(e, "--budget", a.budget, "not the GA: evaluations, re-measurements included",
         1, 1000000)
      ->default_str(std::to_string(app::kDefaultBudget));
  number(e, "--remeasure-every", a.remeasure_every,
         "not the GA: measure the incumbent again every N evaluations (0: never)", 0,
         1000000);
  e->add_option("--table-policy", a.table_policy,
                "a table beyond the limits: refuse (default), clamp or scale (rig, or with "
                "--limits in simulation)");
  number(e, "--time-scale", a.time_scale, "rig: rig seconds per host second (orni rig-sim --speed)",
         0.01, 100)
      ->default_str(app::kDefaultRigTimeScale);
  number(e, "--repeats", a.repeats, "rig: trials per genome, fitness their mean", 1, 100)
      ->default_str(std::to_string(app::kDefaultRepeats));
  number(e, "--measure-cycles", a.measure_cycles, "rig: flap cycles measured per trial", 1, 250)
      ->default_str(std::to_string(app::kDefaultMeasureCycles));
}

void add_evolve(CLI::App& app, Commands& cmds) {
  auto a = std::make_shared<app::EvolveArgs>();
  auto* e = app.add_subcommand("evolve", "evolve a wing-beat pattern in simulation");
  e->add_option("--preset", a->preset, "preset (orni presets lists them)");
  unset_means(
      number(e, "--generations", a->generations, "generations (default: the preset's)", 1, 1000000));
  unset_means(
      number(e, "--population", a->population, "individuals (default: the preset's)", 2, 1000000));
  number(e, "--seed", a->seed, "random seed", 0, kMaxU64);
  unset_means(number(e, "--threads", a->threads,
                     "evaluation threads (default: all cores); with --mpi, per worker rank", 0,
                     4096));
  e->add_option("--out", a->out, "output directory (default runs/PRESET-sSEED)");
  e->add_option("--resume", a->resume, "continue the run in this journal (run.db)");
  e->add_option("--set", a->overrides, "override a setting, key=value (repeatable)");
  unset_means(number(e, "--batch", a->batch,
         "genomes per batch and journal transaction (default 8/thread; with --mpi 2 per worker "
         "thread)",
         1, 1000000));
  add_evolve_rig_options(e, *a);
  auto* mpi_flag = e->add_flag(
      "--mpi", a->mpi,
      "evaluate on MPI worker processes: mpirun -np N orni evolve --mpi ... (rank 0 runs the GA "
      "and the journal; --threads is per worker)");
  e->add_option("--console", a->console, app::kConsoleHelp);
  number(e, "--mpi-timeout", a->mpi_timeout_s,
         "seconds of silence after which a busy MPI worker counts as dead", 0.1,
         86400)
      ->needs(mpi_flag);
  cmds.push_back({e, [a] { return app::run_evolve(*a); }});
}

void add_repertoire(CLI::App& app, Commands& cmds) {
  auto a = std::make_shared<app::RepertoireArgs>();
  auto* rep = app.add_subcommand("repertoire", "a repertoire of diverse patterns (MAP-Elites)");
  rep->require_subcommand(1);
  auto* b = rep->add_subcommand(
      "build", "MAP-Elites in simulation: DIR/run.db and DIR/repertoire.json (docs/evolution.md)");
  b->add_option("--preset", a->preset, "preset (orni presets lists them)")
      ->default_str("direct-sine");
  b->add_option("--set", a->overrides, "override a setting, key=value (repeatable)");
  b->add_option("--limits", a->limits,
                "the stand's limits file (orni calibrate servos): play the servo table under it");
  b->add_option("--table-policy", a->table_policy, "with --limits: refuse, clamp or scale");
  number(b, "--budget", a->budget, "simulator evaluations", 1, 1e9)
      ->default_str(std::to_string(app::kRepertoireBudget));
  auto* seed = number(b, "--seed", a->seed, "random seed", 0, kMaxU64);
  b->add_option("--bins", a->bins, "bins of flap_hz,stroke_us,phase_rad")->default_str("8,8,8");
  number(b, "--batch", a->batch, "genomes per MAP-Elites batch and journal generation", 1, 100000)
      ->default_str(std::to_string(app::kRepertoireBatch));
  number(b, "--initial", a->initial, "random genomes before variation, rounded up to whole batches",
         0, 1e9)
      ->default_str(std::to_string(app::kRepertoireInitial));
  b->add_option("--out", a->out, "the build's directory")->required();
  unset_means(number(b, "--threads", a->threads,
                     "evaluation threads (default: all cores); with --mpi, per worker rank", 0,
                     4096));
  b->add_flag("--resume", a->resume, "continue the build in --out (its journal's settings)");
  auto* mpi_flag = b->add_flag("--mpi", a->mpi,
                               "evaluate on MPI worker processes: mpirun -np N orni repertoire build --mpi ... (rank 0 runs MAP-Elites and the journal)");
  number(b, "--mpi-timeout", a->mpi_timeout_s,
         "seconds of silence after which a busy MPI worker counts as dead", 0.1, 86400)
      ->needs(mpi_flag);
  cmds.push_back({b, [a, seed] {
                    a->seed_given = seed->count() > 0;
                    return app::run_repertoire_build(*a);
                  }});
}

void add_report_replay(CLI::App& app, Commands& cmds) {
  auto ra = std::make_shared<app::ReportArgs>();
  auto* report = app.add_subcommand("report", "regenerate a run's files from its journal");
  report->add_option("journal", ra->journal, "the run's run.db")->required();
  report->add_option("--out", ra->out, "output directory (default: beside the journal)");
  report->add_option("--trials-csv", ra->trials_csv,
                     "write every sample of every rig trial, with its phase, to this CSV file");
  report->add_flag("--trial-figures", ra->trial_figures,
                   "draw each rig trial's force trace: OUT/trials/trial-N.svg and .png");
  cmds.push_back({report, [ra] { return app::run_report(*ra); }});

  auto files = std::make_shared<std::pair<std::string, std::string>>();  // best, out
  auto* replay = app.add_subcommand("replay", "re-simulate a best.json: strip, figures, trace");
  replay->add_option("best", files->first, "a best.json (or any genome file with a preset)")
      ->required();
  replay->add_option("--out", files->second, "output directory (default: beside the file)");
  cmds.push_back({replay, [files] { return app::run_replay(files->first, files->second); }});
}

// `orni rig-sim`'s session log and the firmware it runs.
void add_rig_sim_log_firmware(CLI::App* r, app::RigSimArgs& a) {
  r->add_option("--log", a.log, "candump session log (default rig-sim-DATE.log)");
  r->add_option("--console", a.console, app::kConsoleHelp);
  r->add_option("--log-iface", a.log_iface, "interface name in the log");
  number(r, "--log-max-mb", a.log_max_mb,
         "rotate the log at this size, MB (0: never, unbounded)", 0, 1e6);
  number(r, "--log-keep", a.log_keep,
         "rotated logs kept, LOG.1 .. LOG.N (with the defaults at most 256 MB on disk)", 0,
         1000);
  r->add_flag("--list", a.list, "print every --rig setting with its value and exit");
  r->add_option("--firmware", a.firmware,
                "core: the firmware core on the simulated stand; qemu: the real "
                "MCU image in QEMU's emulated STM32F405")
      ->check(CLI::IsMember({"core", "qemu"}));
  r->add_option("--image", a.image,
                "--firmware qemu: the MCU image (default: the build's, or $ORNI_MCU_IMAGE)");
  r->add_option("--flash", a.flash,
                "keep the firmware's committed configuration in this file (the board's "
                "flash), so a restarted rig-sim keeps its calibration");
}

void add_rig_sim(CLI::App& app, Commands& cmds) {
  auto a = std::make_shared<app::RigSimArgs>();
  auto* r = app.add_subcommand(
      "rig-sim", "serve a simulated rig (real firmware core, simulated stand) on a link");
  r->add_option("--link", a->link,
                "pty (COBS serial), slcan-pty (an SLCAN adapter), socketcan:IF, "
                "serial:PATH@BAUD or slcan:PATH");
  r->add_option("--pty-link", a->pty_link, "also make this symlink to the pty");
  r->add_option("--preset", a->preset, "the ornithopter on the stand");
  r->add_option("--set", a->preset_overrides, "override a preset setting, key=value");
  r->add_option("--rig", a->rig_settings,
                "a simulated-rig setting, key=value (servo, load cell, faults; see --list)");
  r->add_option("--gap", a->gap,
                "the plant's reality gap from the host's model: none, mild or "
                "severe (docs/rig.md); --rig settings then change it one by one");
  number(r, "--stops-seed", a->stops_seed,
         "random hidden end stops from this seed (0: the configured stops)", 0, kMaxU64);
  number(r, "--speed", a->speed, "times real time", 0.01, 100);
  number(r, "--duration", a->duration_s,
         "stop after this much rig time, s (0: at Ctrl-C; at most 1e6)", 0, app::kMaxRigSimS);
  add_rig_sim_log_firmware(r, *a);
  cmds.push_back({r, [a] { return app::run_rig_sim(*a); }});
}

// `orni calibrate servos`' search: jogs, end of travel, speed, timeouts.
void add_servo_search_options(CLI::App* c, rig::CalibrationPlan& p) {
  number(c, "--step", p.step_us, "jog step outward, us", 1, 100);
  number(c, "--jog-speed", p.jog_speed_us_per_s, "speed of a step, us/s", 1, 65535);
  number(c, "--move-speed", p.move_speed_us_per_s,
         "back to rest and within found travel, us/s", 1, 65535);
  number(c, "--settle-ms", p.settle_ms, "settling after a step, ms", 0, 60000);
  number(c, "--average-ms", p.average_ms, "averaging at a step, ms", 0.1, 60000);
  number(c, "--force-threshold", p.force_threshold_N,
         "end of travel: force above the baseline, N", 0.001, 32);
  number(c, "--follow-tolerance", p.follow_tolerance_us,
         "end of travel: measured off the commanded by, us", 1, 1000);
  number(c, "--margin", p.margin_us, "backed off from the end of travel, us", 1,
         1000);
  number(c, "--speed-fraction", p.speed_fraction,
         "slew limit as a fraction of the measured speed", 0.01, 1);
  number(c, "--sample-timeout-ms", p.sample_timeout_ms,
         "no load-cell sample this long aborts, ms", 1, 600000);
  number(c, "--jog-timeout-slack-ms", p.timeout_slack_ms,
         "a jog late by this much aborts, ms", 0, 600000);
}

// `orni calibrate servos`' ceilings and trips, and what it assumes of a rig without
// configuration.
void add_servo_safety_options(CLI::App* c, rig::CalibrationPlan& p) {
  number(c, "--ceiling-force", p.ceiling_force_N, "force ceiling, N", 0.001, 32);
  number(c, "--ceiling-speed", p.ceiling_speed_us_per_s, "speed ceiling, us/s", 1,
         65535);
  number(c, "--ceiling-travel", p.ceiling_travel_us, "travel ceiling from rest, us",
         1, 1000);
  number(c, "--stand-rating", p.stand_rating_N,
         "the stand's load-cell rating: no trip above it, N", 0.001, 1000);
  number(c, "--trip-headroom", p.trip_headroom,
         "trips: the force ceiling + this x the probed motion force", 1, 100);
  unset_means(number(c, "--search-trip", p.search_trip_force_N,
         "the firmware's force trip while searching, N (default: derived by a probe)",
         0.001, 1000));
  unset_means(number(c, "--step-trip", p.step_trip_force_N,
         "the firmware's force trip in the step responses, N (default: derived by a probe)",
         0.001, 1000));
  number(c, "--watchdog-ms", p.watchdog_timeout_ms,
         "heartbeat watchdog of a rig without configuration, ms", 20, 5000);
  number(c, "--gain", p.nominal_gain_uN_per_count,
         "load-cell gain of a rig without configuration, uN per count", -1e6, 1e6);
}

void add_calibrate_servos(CLI::App* calibrate, Commands& cmds) {
  auto a = std::make_shared<app::CalibrateServosArgs>();
  auto* c = calibrate->add_subcommand(
      "servos", "find each servo channel's safe travel and speed; write a limits file");
  c->add_option("--link", a->link, "the rig (serial:PATH@BAUD, slcan:PATH, socketcan:IF)");
  c->add_option("--console", a->console, app::kConsoleHelp);
  c->add_option("--out", a->out, "the limits file to write (replaced whole, on success only)");
  c->add_option("--range", a->range, "absolute range MIN:MAX in us")
      ->default_str(std::to_string(a->plan.range_min_us) + ":" +
                    std::to_string(a->plan.range_max_us));
  c->add_option("--rest", a->rest, "rest pulse, US or US0,US1,US2 (default: mid-range)");
  add_servo_search_options(c, a->plan);
  unset_means(number(c, "--speed", a->speed_us_per_s,
                     "speed of servos without position feedback, us/s (their datasheet)", 1,
                     65535));
  add_servo_safety_options(c, a->plan);
  number(c, "--time-scale", a->time_scale,
         "rig seconds per second: a simulated rig run with --speed X", 0.01, 100);
  c->add_flag("--dry-run", a->dry_run, "print the plan and move nothing");
  cmds.push_back({c, [a] { return app::run_calibrate_servos(*a); }});
}

void add_calibrate_loadcell(CLI::App* calibrate, Commands& cmds) {
  auto a = std::make_shared<app::CalibrateLoadcellArgs>();
  auto* c = calibrate->add_subcommand(
      "loadcell", "tare, then a known mass on each axis: gains and zero into the rig");
  c->add_option("--link", a->link, "the rig (serial:PATH@BAUD, slcan:PATH, socketcan:IF)");
  c->add_option("--console", a->console, app::kConsoleHelp);
  number(c, "--mass-g", a->plan.mass_g, "the calibration mass, g", 0.001, 1e6)->required();
  c->add_option("--limits", a->limits,
                "a limits file of this rig: committed with the gains if the rig has no "
                "configuration, and the calibration written into it");
  number(c, "--settle-ms", a->plan.settle_ms, "settling after each step, ms", 0,
         600000);
  number(c, "--average-ms", a->plan.average_ms, "averaging, ms", 0.1, 600000);
  number(c, "--zero-tolerance", a->plan.zero_tolerance,
         "zero after removal, fraction of the mass's reading", 0, 1);
  number(c, "--sample-timeout-ms", a->plan.sample_timeout_ms,
         "no load-cell sample this long aborts, ms", 1, 600000);
  number(c, "--time-scale", a->time_scale,
         "rig seconds per second: a simulated rig run with --speed X", 0.01, 100);
  cmds.push_back({c, [a] { return app::run_calibrate_loadcell(*a); }});
}

void add_calibrate_limits(CLI::App& app, Commands& cmds) {
  auto* calibrate = app.add_subcommand("calibrate", "calibrate a rig: servo limits, load cell");
  calibrate->require_subcommand(1);
  add_calibrate_servos(calibrate, cmds);
  add_calibrate_loadcell(calibrate, cmds);

  auto a = std::make_shared<app::LimitsUploadArgs>();
  auto* limits = app.add_subcommand("limits", "limits files and the rig");
  limits->require_subcommand(1);
  auto* upload = limits->add_subcommand(
      "upload", "commit a limits file to its rig and check the rig's limits_crc32");
  upload->add_option("--link", a->link, "the rig")->required();
  upload->add_option("--limits", a->limits, "the limits file")->required();
  number(upload, "--time-scale", a->time_scale, "rig seconds per second", 0.01, 100);
  cmds.push_back({upload, [a] { return app::run_limits_upload(*a); }});
}

void add_rig_status_bringup(CLI::App* rig_cmd, Commands& cmds) {
  auto rs = std::make_shared<app::RigStatusArgs>();
  auto* status = rig_cmd->add_subcommand(
      "status", "the rig's state, e-stop, counters and on-target diagnostics");
  status->add_option("--link", rs->link, "the rig (serial:PATH@BAUD, slcan:PATH, socketcan:IF)")
      ->required();
  number(status, "--time-scale", rs->time_scale, "rig seconds per second", 0.01, 100);
  cmds.push_back({status, [rs] { return app::run_rig_status(*rs); }});

  auto rb = std::make_shared<app::RigBringupArgs>();
  auto* bringup = rig_cmd->add_subcommand(
      "bringup", "a guided first power-up: identity, clock check, e-stop, load cell, its "
                 "calibration, servo calibration, a first play; resumable");
  bringup->add_option("--link", rb->link, "the rig")->required();
  bringup->add_option("--limits", rb->limits,
                      "the limits file the servo step writes: the bring-up's state "
                      "(FILE.bringup.json) and report (FILE.bringup.md) go beside it")
      ->required();
  number(bringup, "--time-scale", rb->time_scale, "rig seconds per second", 0.01, 100);
  number(bringup, "--mass-g", rb->mass_g,
         "the known mass of the load-cell calibration, g", 1, 100000);
  number(bringup, "--sample-timeout-ms", rb->sample_timeout_ms,
         "no load-cell sample this long aborts a calibration step, ms", 1, 1e6);
  cmds.push_back({bringup, [rb] { return app::run_rig_bringup(*rb); }});
}

// `orni rig clear-fault`, `tare` and `estop`: one request each, one set of arguments.
void add_rig_requests(CLI::App* rig_cmd, Commands& cmds) {
  auto a = std::make_shared<app::RigCommandArgs>();
  auto* clear = rig_cmd->add_subcommand(
      "clear-fault", "ask the rig to clear its latched fault (the firmware decides)");
  auto* tare = rig_cmd->add_subcommand("tare", "tare the load cell at rest");
  auto* estop =
      rig_cmd->add_subcommand("estop", "e-stop the rig: every servo cut, a fault latched");
  for (CLI::App* c : {clear, tare, estop}) {
    c->add_option("--link", a->link, "the rig")->required();
    number(c, "--time-scale", a->time_scale, "rig seconds per second", 0.01, 100);
  }
  number(tare, "--samples", a->tare_samples, "samples averaged", 1, 65535);
  number(estop, "--reason", a->estop_reason,
         "reason code reported back in the fault", 0, 255);
  cmds.push_back({clear, [a] { return app::run_rig_clear_fault(*a); }});
  cmds.push_back({tare, [a] { return app::run_rig_tare(*a); }});
  cmds.push_back({estop, [a] { return app::run_rig_estop(*a); }});
}

void add_rig_play(CLI::App* rig_cmd, Commands& cmds) {
  auto a = std::make_shared<app::RigPlayArgs>();
  auto* p = rig_cmd->add_subcommand(
      "play", "one measured trial of a genome outside evolution, within the limits, journaled");
  p->add_option("genome", a->genome,
                "a genome JSON file (a best.json too), or a table FILE.csv: one period, a "
                "row us0,us1,us2 per sample")
      ->required();
  unset_means(number(p, "--sample-tick-us", a->sample_tick_us,
                     "a table's time between samples, us (default: the limits file's tick)", 1,
                     65535));
  p->add_option("--link", a->link, "the rig")->required();
  p->add_option("--limits", a->limits, "the rig's limits file (orni calibrate servos)")
      ->required();
  p->add_option("--journal", a->journal, "the play journal to create (a new file)")->required();
  p->add_option("--preset", a->preset,
                "the genome's preset (default: the file's \"preset\", else direct-sine)");
  number(p, "--cycles", a->cycles, "measured flap cycles", 1, 250);
  number(p, "--time-scale", a->time_scale, "rig seconds per second", 0.01, 100);
  cmds.push_back({p, [a] { return app::run_rig_play(*a); }});
}

void add_rig(CLI::App& app, Commands& cmds) {
  auto* rig_cmd = app.add_subcommand(
      "rig", "a rig behind a link: status, bringup, clear-fault, tare, estop, play");
  rig_cmd->require_subcommand(1);
  add_rig_status_bringup(rig_cmd, cmds);
  add_rig_requests(rig_cmd, cmds);
  add_rig_play(rig_cmd, cmds);
}

// The exit code of a usage error. Under mpirun every rank parses the same line, so rank 0 alone
// says so and fails; the others leave quietly with 0. Were they to fail too, mpirun would kill
// the job at the first failed rank, and under load that can be before rank 0 has printed
// (MpiCli.MpiWithoutMpirunAndBadFlagsAreOneLineUsageErrors once saw no line at all); mpirun's
// status is still rank 0's 2.
int usage_error(const char* what) {
  if (secondary_mpi_rank()) return 0;
  std::fprintf(stderr, "orni: %s\n", what);
  return 2;
}

// The line parsed: -1 to go on, else the exit code (help, version, or a usage error printed).
int parse(CLI::App& app, int argc, char** argv) {
  if (const std::string bad = unknown_subcommand(app, argc, argv); !bad.empty()) {
    return usage_error(bad.c_str());
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    return usage_error(e.what());
  }
  return -1;
}

}  // namespace

int main(int argc, char** argv) {
  app::remember_command_line(argc, argv);
  CLI::App app{"Orni: evolve flapping flight in simulation and on the load-cell stand"};
  app.require_subcommand(1);
  app.formatter(std::make_shared<Help>());
  app.option_defaults()->always_capture_default();
  app.set_version_flag("--version", std::string("orni ") + app::orni_version(),
                       "print the version (git describe at configure time) and exit");
  Commands cmds;
  add_simulate(app, cmds);
  add_presets(app, cmds);
  add_evolve(app, cmds);
  add_repertoire(app, cmds);
  add_report_replay(app, cmds);
  add_rig_sim(app, cmds);
  add_calibrate_limits(app, cmds);
  add_rig(app, cmds);

  if (const int code = parse(app, argc, argv); code >= 0) return code;
  try {
    for (const Command& c : cmds) {
      if (*c.sub) return c.run();
    }
  } catch (const UsageError& e) {
    std::fprintf(stderr, "orni: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "orni: %s\n", e.what());
    return 1;
  }
  return 0;
}
