// The `orni` command.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <type_traits>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "apps/checks.hpp"
#include "apps/commands.hpp"
#include "apps/live_console.hpp"
#include "apps/genome_file.hpp"
#include "apps/trace_csv.hpp"
#include "apps/version.hpp"
#include "sim/evaluate.hpp"
#include "sim/presets.hpp"
#include "sim/sim_evaluator.hpp"
#include "sim/stand.hpp"

namespace {

using namespace orni;

using app::UsageError;

const char* channel_unit(const sim::Preset& p) {
  return p.model.actuation == sim::Actuation::direct ? "rad" : "m";
}

struct SimulateArgs {
  std::string preset = "direct-sine";
  std::string genome;
  std::string trace;
  std::vector<std::string> overrides;
  double stand_s = 0;
  bool json = false;
};

int run_simulate(const SimulateArgs& a) {
  const sim::Preset p = app::preset_with(a.preset, a.overrides);
  if (!a.trace.empty()) app::require_output_file("--trace", a.trace);
  evolve::Genome g = p.demo;
  if (!a.genome.empty()) {
    try {
      g = app::load_genome(a.genome, p.pattern);
    } catch (const std::runtime_error& e) {
      throw UsageError(e.what());
    }
  } else if (g.genes.size() != evolve::gene_count(p.pattern)) {
    throw UsageError("preset " + p.name + " with pattern.kind=" +
                     std::string(evolve::to_string(p.pattern)) +
                     " has no demonstration genome; give one with --genome");
  }
  evolve::Pattern pattern;
  try {
    pattern = evolve::Pattern::decode(p.pattern, g, p.ranges);
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }

  if (a.stand_s > 0) {
    sim::StandTrial t;
    try {
      t = sim::run_on_stand(p.model, p.flight, pattern, a.stand_s, std::min(1.0, a.stand_s / 4));
    } catch (const std::invalid_argument& e) {
      throw UsageError(e.what());
    }
    const double weight_N = p.model.total_mass_kg() * p.model.gravity_mps2;
    if (a.json) {
      nlohmann::json j = {{"preset", p.name},
                          {"outcome", sim::to_string(t.outcome)},
                          {"reason", t.reason},
                          {"cycles", t.cycles},
                          {"mean_force_stand_N",
                           {t.mean_force_stand_N.x(), t.mean_force_stand_N.y(),
                            t.mean_force_stand_N.z()}},
                          {"mean_lift_N", t.mean_force_stand_N.z() + weight_N},
                          {"weight_N", weight_N}};
      std::cout << j.dump(2) << "\n";
    } else {
      std::printf("preset          %s (on the test stand)\n", p.name.c_str());
      std::printf("outcome         %s%s%s\n", std::string(sim::to_string(t.outcome)).c_str(),
                  t.reason.empty() ? "" : ": ", t.reason.c_str());
      std::printf("averaged        %d cycles, %.3f s\n", t.cycles, t.averaged_s);
      std::printf("mean force      x %.4f  y %.4f  z %.4f N (stand frame, weight included)\n",
                  t.mean_force_stand_N.x(), t.mean_force_stand_N.y(), t.mean_force_stand_N.z());
      std::printf("mean lift       %.4f N against a weight of %.4f N\n",
                  t.mean_force_stand_N.z() + weight_N, weight_N);
    }
    return t.outcome == sim::Outcome::completed ? 0 : 1;
  }

  app::TraceCsv trace;
  const sim::Evaluation ev =
      sim::evaluate(p.model, p.flight, pattern, a.trace.empty() ? nullptr : &trace);
  if (!a.trace.empty()) app::write_file_atomically(a.trace, trace.text());
  const sim::Metrics& m = ev.metrics;
  if (a.json) {
    nlohmann::json j = {{"preset", p.name},
                        {"fitness", ev.fitness},
                        {"outcome", sim::to_string(ev.outcome)},
                        {"reason", ev.reason},
                        {"steps", m.steps}};
    for (const auto& [name, value] : sim::metric_pairs(m)) j[name] = value;
    std::cout << j.dump(2) << "\n";
  } else {
    const char* u = channel_unit(p);
    std::printf("preset             %s\n", p.name.c_str());
    std::printf("fitness            %.4f m (height gained in %.2f s)\n", ev.fitness,
                m.simulated_s);
    std::printf("outcome            %s%s%s\n", std::string(sim::to_string(ev.outcome)).c_str(),
                ev.reason.empty() ? "" : ": ", ev.reason.c_str());
    std::printf("max lift           %.4f N (weight %.4f N)\n", m.max_lift_N,
                p.model.total_mass_kg() * p.model.gravity_mps2);
    std::printf("max up velocity    %.4f m/s\n", m.max_up_velocity_mps);
    std::printf("flap frequency     %.4f Hz\n", m.flap_frequency_hz);
    std::printf("peak actuator      %.4f %s/s, %.1f %s/s^2\n", m.peak_actuator_speed, u,
                m.peak_actuator_accel, u);
    std::printf("power              %.4f W mean, %.4f W peak\n", m.mean_power_W, m.peak_power_W);
    std::printf("work               actuators %.4f J, air %.4f J, gravity %.4f J, joints %.4f J\n",
                m.actuator_work_J, m.aero_work_J, m.gravity_work_J, m.joint_work_J);
    std::printf("energy             kinetic %.4f J (residual %.4f J), potential %.4f J\n",
                m.kinetic_J, m.energy_residual_J, m.potential_J);
    if (!a.trace.empty()) std::printf("trace              %s\n", a.trace.c_str());
  }
  return 0;
}

int run_presets(const std::string& name, const std::vector<std::string>& overrides) {
  if (name.empty()) {
    for (const auto& n : sim::preset_names()) {
      std::printf("%-14s %s\n", n.c_str(), sim::preset(n).description.c_str());
    }
    return 0;
  }
  const sim::Preset p = app::preset_with(name, overrides);
  std::printf("# %s: %s\n", p.name.c_str(), p.description.c_str());
  for (const auto& [k, v] : sim::settings(p)) {
    const std::string domain = sim::setting_domain(k);
    std::printf("%-28s %-14s # %s%s%s%s\n", k.c_str(), v.c_str(),
                std::string(sim::setting_doc(k)).c_str(), domain.empty() ? "" : " (",
                domain.c_str(), domain.empty() ? "" : ")");
  }
  return 0;
}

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

}  // namespace

int main(int argc, char** argv) {
  app::remember_command_line(argc, argv);
  CLI::App app{"Orni: evolve flapping flight in simulation and on the load-cell stand"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("orni ") + app::orni_version(),
                       "print the version (git describe at configure time) and exit");
  SimulateArgs sa;
  auto* simulate = app.add_subcommand("simulate", "fly one genome and print its metrics");
  simulate->add_option("--preset", sa.preset, "preset (orni presets lists them)");
  simulate->add_option("--genome", sa.genome, "genome JSON file; default: the demo pattern");
  simulate->add_option("--trace", sa.trace, "write a CSV trace of every step to this file");
  simulate->add_option("--set", sa.overrides, "override a setting, key=value (repeatable)");
  number(simulate, "--stand", sa.stand_s,
         "clamp to the test stand for this many seconds (at most 3600)", 0.01, app::kMaxStandS);
  simulate->add_flag("--json", sa.json, "print the result as JSON");

  std::string show;
  std::vector<std::string> show_overrides;
  auto* presets = app.add_subcommand("presets", "list the presets");
  auto* presets_show = presets->add_subcommand("show", "show every setting of a preset");
  presets_show->add_option("name", show, "preset to show")->required();
  presets_show->add_option("--set", show_overrides, "override a setting, key=value (repeatable)");

  app::EvolveArgs ea;
  auto* evolve = app.add_subcommand("evolve", "evolve a wing-beat pattern in simulation");
  evolve->add_option("--preset", ea.preset, "preset (orni presets lists them)");
  number(evolve, "--generations", ea.generations, "generations (default: the preset's)", 1,
         1000000);
  number(evolve, "--population", ea.population, "individuals (default: the preset's)", 2,
         1000000);
  number(evolve, "--seed", ea.seed, "random seed (default 1)", 0, kMaxU64);
  number(evolve, "--threads", ea.threads,
         "evaluation threads (default: all cores); with --mpi, per worker rank", 0, 4096);
  evolve->add_option("--out", ea.out, "output directory (default runs/PRESET-sSEED)");
  evolve->add_option("--resume", ea.resume, "continue the run in this journal (run.db)");
  evolve->add_option("--set", ea.overrides, "override a setting, key=value (repeatable)");
  number(evolve, "--batch", ea.batch,
         "genomes per batch and journal transaction (default 8/thread; with --mpi 2 per worker "
         "thread)",
         1, 1000000);
  evolve->add_option("--backend", ea.backend, "sim (default) or rig: trials on the load-cell stand");
  evolve->add_option("--link", ea.link, "rig: the link, e.g. serial:/dev/ttyACM0@1000000");
  evolve->add_option("--limits", ea.limits,
                     "the limits file of orni calibrate servos: a rig run's limits; in simulation, "
                     "evolve under them (drive.mode=servo-table: the table the stand will play)");
  evolve->add_option("--seed-from", ea.seed_from,
                     "rig, or --optimizer cmaes/bobyqa/dlib: start from the best of this run.db");
  evolve->add_option("--optimizer", ea.optimizer,
                     "ga (the paper's, default), cmaes (pagmo2's CMA-ES), bobyqa (NLopt's "
                     "trust-region model) or dlib (dlib's find_max_global), on either backend");
  number(evolve, "--budget", ea.budget,
         "cmaes/bobyqa/dlib: evaluations, re-measurements included (default 300)", 1, 1000000);
  number(evolve, "--remeasure-every", ea.remeasure_every,
         "cmaes/bobyqa/dlib: measure the incumbent again every N evaluations (0: never)", 0, 1000000);
  evolve->add_option("--table-policy", ea.table_policy,
                     "a table beyond the limits: refuse (default), clamp or scale (rig, or with "
                     "--limits in simulation)");
  number(evolve, "--time-scale", ea.time_scale,
         "rig: rig seconds per host second (orni rig-sim --speed)", 0.01, 100);
  number(evolve, "--repeats", ea.repeats, "rig: trials per genome, fitness their mean (default 1)",
         1, 100);
  number(evolve, "--measure-cycles", ea.measure_cycles,
         "rig: flap cycles measured per trial (default 3)", 1, 250);
  auto* mpi_flag = evolve->add_flag(
      "--mpi", ea.mpi,
      "evaluate on MPI worker processes: mpirun -np N orni evolve --mpi ... (rank 0 runs the GA "
      "and the journal; --threads is per worker)");
  evolve->add_option("--console", ea.console, app::kConsoleHelp);
  number(evolve, "--mpi-timeout", ea.mpi_timeout_s,
         "seconds of silence after which a busy MPI worker counts as dead (default 60)", 0.1,
         86400)
      ->needs(mpi_flag);

  app::ReportArgs rpa;
  auto* report = app.add_subcommand("report", "regenerate a run's files from its journal");
  report->add_option("journal", rpa.journal, "the run's run.db")->required();
  report->add_option("--out", rpa.out, "output directory (default: beside the journal)");
  report->add_option("--trials-csv", rpa.trials_csv,
                     "write every sample of every rig trial, with its phase, to this CSV file");
  report->add_flag("--trial-figures", rpa.trial_figures,
                   "draw each rig trial's force trace: OUT/trials/trial-N.svg and .png");

  std::string replay_file, replay_out;
  auto* replay = app.add_subcommand("replay", "re-simulate a best.json: strip, figures, trace");
  replay->add_option("best", replay_file, "a best.json (or any genome file with a preset)")
      ->required();
  replay->add_option("--out", replay_out, "output directory (default: beside the file)");

  app::RigSimArgs ra;
  auto* rigsim = app.add_subcommand(
      "rig-sim", "serve a simulated rig (real firmware core, simulated stand) on a link");
  rigsim->add_option("--link", ra.link,
                     "pty (COBS serial), slcan-pty (an SLCAN adapter), socketcan:IF, "
                     "serial:PATH@BAUD or slcan:PATH (default pty)");
  rigsim->add_option("--pty-link", ra.pty_link, "also make this symlink to the pty");
  rigsim->add_option("--preset", ra.preset, "the ornithopter on the stand (default direct-sine)");
  rigsim->add_option("--set", ra.preset_overrides, "override a preset setting, key=value");
  rigsim->add_option("--rig", ra.rig_settings,
                     "a simulated-rig setting, key=value (servo, load cell, faults; see --list)");
  rigsim->add_option("--gap", ra.gap,
                     "the plant's reality gap from the host's model: none (default), mild or "
                     "severe (docs/rig.md); --rig settings then change it one by one");
  number(rigsim, "--stops-seed", ra.stops_seed, "random hidden end stops from this seed", 0,
         kMaxU64);
  number(rigsim, "--speed", ra.speed, "times real time (default 1)", 0.01, 100);
  number(rigsim, "--duration", ra.duration_s,
         "stop after this much rig time, s (0: at Ctrl-C; at most 1e6)", 0, app::kMaxRigSimS);
  rigsim->add_option("--log", ra.log, "candump session log (default rig-sim-DATE.log)");
  rigsim->add_option("--console", ra.console, app::kConsoleHelp);
  rigsim->add_option("--log-iface", ra.log_iface, "interface name in the log (default orni0)");
  number(rigsim, "--log-max-mb", ra.log_max_mb,
         "rotate the log at this size, MB (default 64; 0: never, unbounded)", 0, 1e6);
  number(rigsim, "--log-keep", ra.log_keep,
         "rotated logs kept, LOG.1 .. LOG.N (default 3: at most 256 MB with the default size)", 0,
         1000);
  rigsim->add_flag("--list", ra.list, "print every --rig setting with its value and exit");
  rigsim->add_option("--firmware", ra.firmware,
                     "core: the firmware core on the simulated stand (default); qemu: the real "
                     "MCU image in QEMU's emulated STM32F405")
      ->check(CLI::IsMember({"core", "qemu"}));
  rigsim->add_option("--image", ra.image,
                     "--firmware qemu: the MCU image (default: the build's, or $ORNI_MCU_IMAGE)");
  rigsim->add_option("--flash", ra.flash,
                     "keep the firmware's committed configuration in this file (the board's "
                     "flash), so a restarted rig-sim keeps its calibration");

  app::CalibrateServosArgs cs;
  app::CalibrateLoadcellArgs cl;
  app::LimitsUploadArgs lu;
  auto* calibrate = app.add_subcommand("calibrate", "calibrate a rig: servo limits, load cell");
  calibrate->require_subcommand(1);
  auto* cal_servos = calibrate->add_subcommand(
      "servos", "find each servo channel's safe travel and speed; write a limits file");
  {
    rig::CalibrationPlan& p = cs.plan;
    cal_servos->add_option("--link", cs.link, "the rig (serial:PATH@BAUD, slcan:PATH, socketcan:IF)");
    cal_servos->add_option("--console", cs.console, app::kConsoleHelp);
    cal_servos->add_option("--out", cs.out, "the limits file to write (replaced whole, on success only)");
    cal_servos->add_option("--range", cs.range, "absolute range MIN:MAX in us (default 1000:2000)");
    cal_servos->add_option("--rest", cs.rest, "rest pulse, US or US0,US1,US2 (default mid-range)");
    number(cal_servos, "--step", p.step_us, "jog step outward, us (default 5)", 1, 100);
    number(cal_servos, "--jog-speed", p.jog_speed_us_per_s, "speed of a step, us/s (default 250)",
           1, 65535);
    number(cal_servos, "--move-speed", p.move_speed_us_per_s,
           "back to rest and within found travel, us/s (default 1000)", 1, 65535);
    number(cal_servos, "--settle-ms", p.settle_ms, "settling after a step, ms (default 20)", 0,
           60000);
    number(cal_servos, "--average-ms", p.average_ms, "averaging at a step, ms (default 10)", 0.1,
           60000);
    number(cal_servos, "--force-threshold", p.force_threshold_N,
           "end of travel: force above the baseline, N (default 0.1)", 0.001, 32);
    number(cal_servos, "--follow-tolerance", p.follow_tolerance_us,
           "end of travel: measured off the commanded by, us (default 15)", 1, 1000);
    number(cal_servos, "--margin", p.margin_us,
           "backed off from the end of travel, us (default 30)", 1, 1000);
    number(cal_servos, "--speed-fraction", p.speed_fraction,
           "slew limit as a fraction of the measured speed (default 0.8)", 0.01, 1);
    number(cal_servos, "--speed", cs.speed_us_per_s,
           "speed of servos without position feedback, us/s (their datasheet)", 1, 65535);
    number(cal_servos, "--ceiling-force", p.ceiling_force_N, "force ceiling, N (default 1)",
           0.001, 32);
    number(cal_servos, "--ceiling-speed", p.ceiling_speed_us_per_s,
           "speed ceiling, us/s (default 10000)", 1, 65535);
    number(cal_servos, "--ceiling-travel", p.ceiling_travel_us,
           "travel ceiling from rest, us (default 500)", 1, 1000);
    number(cal_servos, "--stand-rating", p.stand_rating_N,
           "the stand's load-cell rating: no trip above it, N (default 20)", 0.001, 1000);
    number(cal_servos, "--trip-headroom", p.trip_headroom,
           "trips: the force ceiling + this x the probed motion force (default 2)", 1, 100);
    number(cal_servos, "--search-trip", p.search_trip_force_N,
           "the firmware's force trip while searching, N (default: derived by a probe)", 0.001,
           1000);
    number(cal_servos, "--step-trip", p.step_trip_force_N,
           "the firmware's force trip in the step responses, N (default: derived by a probe)",
           0.001, 1000);
    number(cal_servos, "--sample-timeout-ms", p.sample_timeout_ms,
           "no load-cell sample this long aborts, ms (default 250)", 1, 600000);
    number(cal_servos, "--jog-timeout-slack-ms", p.timeout_slack_ms,
           "a jog late by this much aborts, ms (default 500)", 0, 600000);
    number(cal_servos, "--watchdog-ms", p.watchdog_timeout_ms,
           "heartbeat watchdog of a rig without configuration, ms (default 200)", 20, 5000);
    number(cal_servos, "--gain", p.nominal_gain_uN_per_count,
           "load-cell gain of a rig without configuration, uN per count (default 1000)", -1e6,
           1e6);
    number(cal_servos, "--time-scale", cs.time_scale,
           "rig seconds per second: a simulated rig run with --speed X (default 1)", 0.01, 100);
    cal_servos->add_flag("--dry-run", cs.dry_run, "print the plan and move nothing");
  }
  auto* cal_loadcell = calibrate->add_subcommand(
      "loadcell", "tare, then a known mass on each axis: gains and zero into the rig");
  cal_loadcell->add_option("--link", cl.link, "the rig (serial:PATH@BAUD, slcan:PATH, socketcan:IF)");
  cal_loadcell->add_option("--console", cl.console, app::kConsoleHelp);
  number(cal_loadcell, "--mass-g", cl.plan.mass_g, "the calibration mass, g", 0.001, 1e6)
      ->required();
  cal_loadcell->add_option("--limits", cl.limits,
                           "a limits file of this rig: committed with the gains if the rig has no "
                           "configuration, and the calibration written into it");
  number(cal_loadcell, "--settle-ms", cl.plan.settle_ms,
         "settling after each step, ms (default 1000)", 0, 600000);
  number(cal_loadcell, "--average-ms", cl.plan.average_ms, "averaging, ms (default 500)", 0.1,
         600000);
  number(cal_loadcell, "--zero-tolerance", cl.plan.zero_tolerance,
         "zero after removal, fraction of the mass's reading (default 0.02)", 0, 1);
  number(cal_loadcell, "--sample-timeout-ms", cl.plan.sample_timeout_ms,
         "no load-cell sample this long aborts, ms (default 250)", 1, 600000);
  number(cal_loadcell, "--time-scale", cl.time_scale,
         "rig seconds per second: a simulated rig run with --speed X (default 1)", 0.01, 100);
  auto* limits = app.add_subcommand("limits", "limits files and the rig");
  limits->require_subcommand(1);
  auto* limits_upload = limits->add_subcommand(
      "upload", "commit a limits file to its rig and check the rig's limits_crc32");
  limits_upload->add_option("--link", lu.link, "the rig")->required();
  limits_upload->add_option("--limits", lu.limits, "the limits file")->required();
  number(limits_upload, "--time-scale", lu.time_scale, "rig seconds per second (default 1)", 0.01,
         100);

  app::RigStatusArgs rs;
  auto* rig_cmd = app.add_subcommand(
      "rig", "a rig behind a link: status, bringup, clear-fault, tare, estop, play");
  rig_cmd->require_subcommand(1);
  auto* rig_status = rig_cmd->add_subcommand(
      "status", "the rig's state, e-stop, counters and on-target diagnostics");
  rig_status->add_option("--link", rs.link, "the rig (serial:PATH@BAUD, slcan:PATH, socketcan:IF)")
      ->required();
  number(rig_status, "--time-scale", rs.time_scale, "rig seconds per second (default 1)", 0.01,
         100);

  app::RigBringupArgs rb;
  auto* rig_bringup = rig_cmd->add_subcommand(
      "bringup", "a guided first power-up: identity, clock check, e-stop, load cell, its "
                 "calibration, servo calibration, a first play; resumable");
  rig_bringup->add_option("--link", rb.link, "the rig")->required();
  rig_bringup->add_option("--limits", rb.limits,
                          "the limits file the servo step writes: the bring-up's state "
                          "(FILE.bringup.json) and report (FILE.bringup.md) go beside it")
      ->required();
  number(rig_bringup, "--time-scale", rb.time_scale, "rig seconds per second (default 1)", 0.01,
         100);
  number(rig_bringup, "--mass-g", rb.mass_g,
         "the known mass of the load-cell calibration, g (default 200)", 1, 100000);
  number(rig_bringup, "--sample-timeout-ms", rb.sample_timeout_ms,
         "no load-cell sample this long aborts a calibration step, ms (default 250)", 1, 1e6);

  app::RigCommandArgs rcmd;
  auto* rig_clear = rig_cmd->add_subcommand(
      "clear-fault", "ask the rig to clear its latched fault (the firmware decides)");
  auto* rig_tare = rig_cmd->add_subcommand("tare", "tare the load cell at rest");
  auto* rig_estop = rig_cmd->add_subcommand("estop", "e-stop the rig: every servo cut, a fault latched");
  for (CLI::App* c : {rig_clear, rig_tare, rig_estop}) {
    c->add_option("--link", rcmd.link, "the rig")->required();
    number(c, "--time-scale", rcmd.time_scale, "rig seconds per second (default 1)", 0.01, 100);
  }
  number(rig_tare, "--samples", rcmd.tare_samples, "samples averaged (default 200)", 1, 65535);
  number(rig_estop, "--reason", rcmd.estop_reason, "reason code reported back in the fault (default 0)",
         0, 255);

  app::RigPlayArgs rp;
  auto* rig_play = rig_cmd->add_subcommand(
      "play", "one measured trial of a genome outside evolution, within the limits, journaled");
  rig_play->add_option("genome", rp.genome,
                       "a genome JSON file (a best.json too), or a table FILE.csv: one period, a "
                       "row us0,us1,us2 per sample")
      ->required();
  number(rig_play, "--sample-tick-us", rp.sample_tick_us,
         "a table's time between samples, us (default: the limits file's tick)", 1, 65535);
  rig_play->add_option("--link", rp.link, "the rig")->required();
  rig_play->add_option("--limits", rp.limits, "the rig's limits file (orni calibrate servos)")
      ->required();
  rig_play->add_option("--journal", rp.journal, "the play journal to create (a new file)")
      ->required();
  rig_play->add_option("--preset", rp.preset,
                       "the genome's preset (default: the file's \"preset\", else direct-sine)");
  number(rig_play, "--cycles", rp.cycles, "measured flap cycles (default 3)", 1, 250);
  number(rig_play, "--time-scale", rp.time_scale, "rig seconds per second (default 1)", 0.01, 100);

  if (const std::string bad = unknown_subcommand(app, argc, argv); !bad.empty()) {
    if (!secondary_mpi_rank()) std::fprintf(stderr, "orni: %s\n", bad.c_str());
    return 2;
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
    // Under mpirun every rank parses the same line: one copy of the error is enough.
    if (!secondary_mpi_rank()) std::fprintf(stderr, "orni: %s\n", e.what());
    return 2;
  }
  try {
    if (*simulate) return run_simulate(sa);
    if (*presets) return run_presets(show, show_overrides);
    if (*evolve) return app::run_evolve(ea);
    if (*report) return app::run_report(rpa);
    if (*replay) return app::run_replay(replay_file, replay_out);
    if (*rigsim) return app::run_rig_sim(ra);
    if (*cal_servos) return app::run_calibrate_servos(cs);
    if (*cal_loadcell) return app::run_calibrate_loadcell(cl);
    if (*limits_upload) return app::run_limits_upload(lu);
    if (*rig_status) return app::run_rig_status(rs);
    if (*rig_bringup) return app::run_rig_bringup(rb);
    if (*rig_clear) return app::run_rig_clear_fault(rcmd);
    if (*rig_tare) return app::run_rig_tare(rcmd);
    if (*rig_estop) return app::run_rig_estop(rcmd);
    if (*rig_play) return app::run_rig_play(rp);
  } catch (const UsageError& e) {
    std::fprintf(stderr, "orni: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "orni: %s\n", e.what());
    return 1;
  }
  return 0;
}
