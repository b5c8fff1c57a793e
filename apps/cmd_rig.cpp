// `orni rig status`: connects, reads the rig's status and its diagnostics, prints them
// (rig/rig_status.hpp formats them). `orni rig bringup`: rig/bringup.hpp with the operator on
// stdin and stdout. `orni rig clear-fault`, `tare`, `estop`: rig/rig_commands.hpp. `orni rig
// play`: one trial through rig::RigEvaluator, journaled.
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>

#include "apps/checks.hpp"
#include "apps/commands.hpp"
#include "apps/genome_file.hpp"
#include "apps/run_files.hpp"
#include "apps/version.hpp"
#include "drivers/link.hpp"
#include "evolve/journal.hpp"
#include "rig/bringup.hpp"
#include "rig/limits.hpp"
#include "rig/rig_commands.hpp"
#include "rig/rig_evaluator.hpp"
#include "rig/rig_status.hpp"
#include "rig/session.hpp"
#include "rig/trial_table.hpp"
#include "sim/evaluate.hpp"

namespace orni::app {
namespace {

class StdinOperator final : public rig::BringupOperator {
 public:
  std::string ask(const std::string& question) override {
    std::printf("%s\n", question.c_str());
    std::fflush(stdout);
    std::string line;
    if (!std::getline(std::cin, line)) {
      throw rig::BringupStopped("no answer (input ended) to: " + question);
    }
    return line;
  }
  void say(const std::string& line) override {
    std::printf("%s\n", line.c_str());
    std::fflush(stdout);
  }
};

std::atomic<bool> g_bringup_stop{false};

extern "C" void on_bringup_sigint(int) {
  g_bringup_stop.store(true);
  std::signal(SIGINT, SIG_DFL);
}

}  // namespace

int run_rig_bringup(const RigBringupArgs& a) {
  if (a.limits.empty()) throw UsageError("--limits is required");
  require_output_file("--limits", a.limits);
  require_output_file("--limits", a.limits + ".bringup.json");
  require_output_file("--limits", a.limits + ".bringup.md");
  rig::BringupOptions o;
  o.state_path = a.limits + ".bringup.json";
  o.report_path = a.limits + ".bringup.md";
  o.limits_path = a.limits;
  o.loadcell.mass_g = a.mass_g;
  o.loadcell.sample_timeout_ms = o.servos.sample_timeout_ms = a.sample_timeout_ms;
  o.interrupt = &g_bringup_stop;
  auto s = open_rig_session(a.link, a.time_scale);
  StdinOperator op;
  // Ctrl-C: the servo calibration brings the servos back to rest and writes nothing; a second
  // Ctrl-C kills (the firmware's watchdog then parks the servos).
  g_bringup_stop.store(false);
  std::signal(SIGINT, on_bringup_sigint);
  try {
    rig::run_bringup(*s, op, o);
  } catch (const rig::BringupStopped& e) {
    std::signal(SIGINT, SIG_DFL);
    std::fprintf(stderr, "orni: bringup stopped: %s\n", e.what());
    return 1;
  } catch (...) {
    std::signal(SIGINT, SIG_DFL);
    throw;
  }
  std::signal(SIGINT, SIG_DFL);
  op.say("bringup: report in " + o.report_path);
  return 0;
}

int run_rig_status(const RigStatusArgs& a) {
  auto s = open_rig_session(a.link, a.time_scale);
  const rig::RigDiagnostics d = s->diagnostics();
  for (const std::string& line : rig::status_lines(s->rig_id(), s->tick_us(), s->status(), d)) {
    std::printf("%s\n", line.c_str());
  }
  std::fflush(stdout);
  return 0;
}

namespace {

int report(const rig::CommandOutcome& o) {
  if (o.ok) {
    std::printf("%s\n", o.line.c_str());
    std::fflush(stdout);
    return 0;
  }
  std::fprintf(stderr, "orni: %s\n", o.line.c_str());
  return 1;
}

// The preset a genome file names ("preset", as best.json has it), or "" when it names none or
// is not JSON (load_genome then says what is wrong with it).
std::string preset_of_file(const std::string& path) {
  std::ifstream in(path);
  const auto j = nlohmann::json::parse(in, nullptr, false);
  if (!j.is_object() || !j.contains("preset") || !j["preset"].is_string()) return "";
  return j["preset"].get<std::string>();
}

}  // namespace

int run_rig_clear_fault(const RigCommandArgs& a) {
  auto s = open_rig_session(a.link, a.time_scale);
  return report(rig::clear_fault(*s));
}

int run_rig_tare(const RigCommandArgs& a) {
  auto s = open_rig_session(a.link, a.time_scale);
  return report(rig::tare(*s, static_cast<std::uint16_t>(a.tare_samples)));
}

int run_rig_estop(const RigCommandArgs& a) {
  auto s = open_rig_session(a.link, a.time_scale);
  return report(rig::estop(*s, static_cast<std::uint8_t>(a.estop_reason)));
}

namespace {

// Everything `orni rig play` checks before it writes or moves anything.
struct PlayPlan {
  sim::Preset preset;
  evolve::Genome genome;  // empty for a table
  rig::Limits limits;
  std::optional<rig::TableBuild> table;  // a table file's, played as it is
};

bool is_table_file(const std::string& path) {
  return path.size() > 4 && path.compare(path.size() - 4, 4, ".csv") == 0;
}

// A table file: one period, a row of three whole pulses (us) per sample, "#" comments and
// blank lines skipped. UsageError naming the file and line of anything else.
rig::TableBuild load_table_file(const std::string& path, std::uint32_t sample_tick_us) {
  std::ifstream in(path);
  if (!in) throw UsageError(path + ": cannot be read");
  rig::TableBuild b;
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    if (line.empty() || line[0] == '#') continue;
    std::array<std::uint16_t, 3> row{};
    std::stringstream ss(line);
    std::string cell;
    std::size_t k = 0;
    for (; std::getline(ss, cell, ','); ++k) {
      if (k >= 3) break;
      const std::string why = whole_problem(cell, 1, 65535);
      if (!why.empty()) {
        throw UsageError(path + " line " + std::to_string(n) + ": a pulse (us) " + why);
      }
      row[k] = static_cast<std::uint16_t>(std::stoul(cell));
    }
    if (k != 3) {
      throw UsageError(path + " line " + std::to_string(n) + ": not three pulses us0,us1,us2");
    }
    b.table.push_back(row);
  }
  if (b.table.size() < 2 || b.table.size() > proto::kMaxTableSamples) {
    throw UsageError(path + ": a table has 2.." + std::to_string(proto::kMaxTableSamples) +
                     " samples, not " + std::to_string(b.table.size()));
  }
  b.sample_tick_us = static_cast<std::uint16_t>(sample_tick_us);
  b.period_s = b.pattern_period_s = static_cast<double>(b.table.size()) * sample_tick_us * 1e-6;
  return b;
}

PlayPlan plan_play(const RigPlayArgs& a) {
  if (a.link.empty()) throw UsageError("--link is required (e.g. serial:/dev/ttyACM0@1000000)");
  if (a.limits.empty()) throw UsageError("--limits is required (orni calibrate servos)");
  if (a.journal.empty()) throw UsageError("--journal is required (the play journal to create)");
  require_input_file("genome", a.genome);
  require_output_file("--journal", a.journal);
  if (std::filesystem::exists(std::filesystem::symlink_status(a.journal))) {
    throw UsageError("--journal " + a.journal + " exists: a play journal is always a new file");
  }
  PlayPlan pl;
  const bool table = is_table_file(a.genome);
  std::string preset = a.preset.empty() && !table ? preset_of_file(a.genome) : a.preset;
  pl.preset = preset_with(preset.empty() ? "direct-sine" : preset, {});
  try {
    drivers::parse_link_spec(a.link);
    pl.limits = rig::load_limits(a.limits);
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
  std::array<proto::ChannelLimits, 3> ch{};
  for (std::size_t c = 0; c < 3; ++c) ch[c] = pl.limits.channel[c].limits;
  if (table) {
    const std::uint32_t tick = a.sample_tick_us > 0 ? static_cast<std::uint32_t>(a.sample_tick_us)
                                                    : pl.limits.tick_us;
    if (tick % pl.limits.tick_us != 0 || tick > 65535) {
      throw UsageError("--sample-tick-us " + std::to_string(tick) + " is not a whole number of " +
                       a.limits + "'s " + std::to_string(pl.limits.tick_us) + " us ticks");
    }
    pl.table = load_table_file(a.genome, tick);
    if (const std::string why = rig::check_table_against(pl.table->table, ch, tick); !why.empty()) {
      throw UsageError("play refused: " + a.genome + " breaks the limits of " + a.limits + ": " +
                       why);
    }
    return pl;
  }
  if (a.sample_tick_us != 0) throw UsageError("--sample-tick-us is for a table (FILE.csv)");
  try {
    pl.genome = load_genome(a.genome, pl.preset.pattern);
  } catch (const std::runtime_error& e) {
    throw UsageError(e.what());
  }
  evolve::Pattern pattern;
  try {
    pattern = evolve::Pattern::decode(pl.preset.pattern, pl.genome, pl.preset.ranges);
  } catch (const std::invalid_argument& e) {
    throw UsageError(a.genome + ": " + e.what());
  }
  const rig::TableBuild b =
      rig::build_table(pattern, rig::default_channel_map(pl.preset.model.actuation ==
                                                         sim::Actuation::direct),
                       ch, pl.limits.tick_us, rig::TablePolicy::refuse);
  if (b.refused) {
    throw UsageError("play refused: " + a.genome + " breaks the limits of " + a.limits + ": " +
                     b.reason);
  }
  // Its whole-run peak stand force, predicted on the simulated stand as the rig will play it:
  // past the rig's force limit, refused before anything is written or moves.
  rig::TrialSpec trial;
  trial.measure_cycles = a.cycles;
  const sim::StandSetup stand = rig::predicted_stand(pl.preset, pl.limits, rig::TablePolicy::refuse, trial);
  const sim::Evaluation ev = sim::evaluate_on_stand(stand.model, stand.flight, pattern);
  if (ev.outcome == sim::Outcome::completed) {
    const std::string why =
        rig::over_force_reason(ev.metrics.stand_run_peak_force_N, rig::default_trial_base());
    if (!why.empty()) throw UsageError("play refused: " + a.genome + ": " + why);
  }
  return pl;
}

}  // namespace

int run_rig_play(const RigPlayArgs& a) {
  const PlayPlan pl = plan_play(a);
  const sim::Preset& p = pl.preset;
  rig::RigEvaluatorConfig rc;
  rc.link_spec = a.link;
  rc.limits_path = a.limits;
  rc.limits = pl.limits;
  rc.pattern = p.pattern;
  rc.ranges = p.ranges;
  rc.map = rig::default_channel_map(p.model.actuation == sim::Actuation::direct);
  rc.base = rig::default_trial_base();
  rc.trial.measure_cycles = a.cycles;
  rc.fixed_table = pl.table;
  rc.session.time_scale = a.time_scale;
  rc.session.reply_timeout =
      std::chrono::milliseconds(static_cast<std::int64_t>(250 * std::max(1.0, a.time_scale)));
  evolve::Journal journal = [&] {
    try {
      return evolve::Journal::create(
          a.journal, config_pairs(p), 0,
          {{"backend", "rig"}, {"kind", "play"}, {"rig.link", a.link}, {"rig.limits", a.limits},
           {"rig.limits_toml", rig::format_limits(pl.limits)}, {"rig.table_policy", "refuse"},
           {"rig.measure_cycles", std::to_string(a.cycles)}, {"rig.repeats", "1"},
           {"rig.time_scale", std::to_string(a.time_scale)}, {"play.genome", a.genome},
           {"orni.version", orni_version()}, {"orni.command_line", command_line()}});
    } catch (const evolve::JournalError& e) {
      throw UsageError(e.what());
    }
  }();
  evolve::Individual ind;
  ind.id = 0;
  ind.genome = pl.genome;
  ind.origin = evolve::Origin::seeded;
  journal.add_generation(std::span<const evolve::Individual>(&ind, 1));
  journal.set_meta("status", "running");
  rig::RigEvaluator ev(rc, &journal,
                       [](const std::string& line) { std::fprintf(stderr, "%s\n", line.c_str()); });
  const evolve::Candidate cand{0, pl.genome};
  const auto t0 = std::chrono::steady_clock::now();
  evolve::Result res;
  try {
    ev.activate();
    res = ev.evaluate(std::span<const evolve::Candidate>(&cand, 1)).at(0);
  } catch (const rig::RigPause& e) {
    ev.deactivate();
    journal.set_meta("status", "paused");
    std::fprintf(stderr, "orni: play stopped: %s; the servos are stopped (journal %s)\n",
                 e.what(), a.journal.c_str());
    return 3;
  }
  ev.deactivate();
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const std::pair<std::int64_t, evolve::Result> r[] = {{0, res}};
  journal.record_results(r, wall_s);
  journal.complete_generation(0);
  journal.set_meta("status", "finished");
  if (!res.ok) {
    std::fprintf(stderr, "orni: play: %s: %s (journal %s)\n", res.outcome.c_str(),
                 res.reason.c_str(), a.journal.c_str());
    return 1;
  }
  double spread = 0;
  for (const auto& [k, v] : res.metrics) {
    if (k == "spread_fz_N") spread = v;
  }
  std::printf("play: %.4f N mean vertical force (spread %.4f N over %d cycles); journal %s\n",
              res.fitness, spread, a.cycles, a.journal.c_str());
  return 0;
}

}  // namespace orni::app
