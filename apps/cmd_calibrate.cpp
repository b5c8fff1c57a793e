// `orni calibrate servos`, `orni calibrate loadcell` and `orni limits upload`: the calibrations
// of rig/calibrate.hpp on a rig behind a link, with plain progress lines on stdout.
#include <algorithm>
#include <atomic>
#include <csignal>
#include <chrono>
#include <cstdio>
#include <iostream>
#include <memory>
#include <string>

#include "apps/checks.hpp"
#include "apps/commands.hpp"
#include "drivers/link.hpp"
#include "rig/fast_stand.hpp"
#include "rig/calibrate.hpp"
#include "rig/limits.hpp"
#include "rig/session.hpp"
#include "apps/live_console.hpp"

namespace orni::app {
namespace {

std::atomic<bool> g_cal_stop{false};

extern "C" void on_cal_sigint(int) {
  g_cal_stop.store(true);
  std::signal(SIGINT, SIG_DFL);
}

// A pulse width of --range or --rest: decimal digits, 0..65535 (what every number goes through).
std::int32_t parse_us(const std::string& what, const std::string& v) {
  if (!whole_problem(v, 0, 65535).empty()) {
    throw UsageError(what + ": '" + v + "' is not a pulse width in us");
  }
  return static_cast<std::int32_t>(std::stol(canonical_whole(v)));
}

// A sim: link's in-process stand (fast mode): it lives as long as the command.
std::unique_ptr<rig::FastStand> g_fast_stand;

std::unique_ptr<rig::Session> open_session(const std::string& link, double time_scale,
                                           rig::LiveSink* live = nullptr) {
  if (link.empty()) throw UsageError("--link is required (e.g. serial:/dev/ttyACM0@1000000)");
  if (link == "loopback") throw UsageError("--link loopback has no rig behind it");
  if (rig::is_fast_stand_spec(link)) {
    try {
      g_fast_stand = std::make_unique<rig::FastStand>(link);
    } catch (const std::invalid_argument& e) {
      throw UsageError(std::string("--link: ") + e.what());
    }
    rig::SessionOptions opt;
    opt.clock = &g_fast_stand->clock();
    opt.live = live;
    auto s = std::make_unique<rig::Session>(g_fast_stand->open(), opt);
    s->connect();
    return s;
  }
  try {
    drivers::parse_link_spec(link);
  } catch (const std::invalid_argument& e) {
    throw UsageError(std::string("--link: ") + e.what());
  }
  rig::SessionOptions opt;
  opt.time_scale = time_scale;
  opt.live = live;
  // A faster simulated rig does not answer faster: replies keep their wait in host time.
  opt.reply_timeout = std::chrono::milliseconds(
      static_cast<std::int64_t>(250 * std::max(1.0, time_scale)));
  auto s = std::make_unique<rig::Session>(drivers::open_link(link), opt);
  s->connect();
  return s;
}

void say(const std::string& line) {
  std::printf("%s\n", line.c_str());
  std::fflush(stdout);
}

// A limits file, or a one-line usage error naming what is wrong with it.
rig::Limits load_limits_file(const std::string& path) {
  try {
    return rig::load_limits(path);
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
}

void check_match(const rig::Limits& l, const std::string& path, const rig::Session& s) {
  try {
    rig::check_limits_match(l, path, s.rig_id(), s.tick_us());
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
}

}  // namespace

int run_calibrate_servos(CalibrateServosArgs a) {
  rig::CalibrationPlan& p = a.plan;
  if (!a.range.empty()) {
    const auto colon = a.range.find(':');
    if (colon == std::string::npos) throw UsageError("--range: '" + a.range + "' is not MIN:MAX");
    p.range_min_us = parse_us("--range", a.range.substr(0, colon));
    p.range_max_us = parse_us("--range", a.range.substr(colon + 1));
    if (a.rest.empty()) p.rest_us.fill((p.range_min_us + p.range_max_us) / 2);
  }
  if (!a.rest.empty()) {
    std::vector<std::string> parts;
    std::size_t from = 0;
    for (;;) {
      const auto comma = a.rest.find(',', from);
      parts.push_back(a.rest.substr(from, comma == std::string::npos ? comma : comma - from));
      if (comma == std::string::npos) break;
      from = comma + 1;
    }
    if (parts.size() != 1 && parts.size() != 3) {
      throw UsageError("--rest: '" + a.rest + "' is not US or US0,US1,US2");
    }
    for (std::size_t ch = 0; ch < 3; ++ch) {
      p.rest_us[ch] = parse_us("--rest", parts[parts.size() == 1 ? 0 : ch]);
    }
  }
  if (a.speed_us_per_s > 0) p.given_speed_us_per_s.fill(a.speed_us_per_s);
  try {
    rig::check_plan(p);
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
  if (a.dry_run) {
    for (const std::string& line : rig::describe_plan(p)) say(line);
    say("plan: dry run: nothing was moved");
    return 0;
  }
  if (a.out.empty()) throw UsageError("--out is required (the limits file to write)");
  // Fail before anything moves if the file cannot be written where it is asked for.
  require_output_file("--out", a.out);
  const auto live = start_console(a.console, "orni calibrate servos " + a.link);
  auto s = open_session(a.link, a.time_scale, live ? &live->hub : nullptr);
  // Ctrl-C: the calibration brings the servos back to rest, puts the rig's previous
  // configuration back and writes nothing; a second Ctrl-C kills (the firmware's watchdog then
  // parks the servos).
  g_cal_stop.store(false);
  std::signal(SIGINT, on_cal_sigint);
  rig::Limits l;
  try {
    l = rig::calibrate_servos(*s, p, say, &g_cal_stop);
  } catch (const rig::CalibrationInterrupted& e) {
    std::signal(SIGINT, SIG_DFL);
    std::fprintf(stderr, "orni: %s; nothing was written\n", e.what());
    return 130;
  } catch (...) {
    std::signal(SIGINT, SIG_DFL);
    throw;
  }
  std::signal(SIGINT, SIG_DFL);
  rig::save_limits(a.out, l);
  say("calibrate: wrote " + a.out);
  return 0;
}

int run_calibrate_loadcell(const CalibrateLoadcellArgs& a) {
  rig::LoadcellPlan p = a.plan;
  if (!(p.mass_g > 0)) throw UsageError("--mass-g must be > 0");
  std::optional<rig::Limits> limits;
  if (!a.limits.empty()) {
    limits = load_limits_file(a.limits);
  }
  const auto live = start_console(a.console, "orni calibrate loadcell " + a.link);
  auto s = open_session(a.link, a.time_scale, live ? &live->hub : nullptr);
  if (limits) {
    check_match(*limits, a.limits, *s);
    rig::CalibrationPlan defaults;
    proto::Config base;
    for (std::size_t i = 0; i < 3; ++i) {
      base.gain_uN_per_count[i] = defaults.nominal_gain_uN_per_count;
      base.force_limit_mN[i] = static_cast<std::int32_t>(defaults.trial_force_limit_N * 1000);
    }
    base.watchdog_timeout_ms = defaults.watchdog_timeout_ms;
    base.sample_rate_hz = defaults.sample_rate_hz;
    p.base = limits->apply_to(base);
  }
  // The operator at the terminal: one prompt per step, Enter when done. Nothing else counts:
  // an input that has ended (stdin closed) aborts, so nothing is calibrated unattended.
  const rig::Operator op = [](int axis, int sign, rig::LoadStep step, double mass_g) {
    const char* names[3] = {"x", "y", "z"};
    const std::string where = std::string(sign > 0 ? "+" : "-") + names[axis];
    char buf[160];
    if (step == rig::LoadStep::place) {
      std::snprintf(buf, sizeof buf, "calibrate: hang %g g on %s%s, then press Enter", mass_g,
                    where.c_str(),
                    axis == 2 ? " (from the stand)" : " (over a pulley, pulling the stand that way)");
    } else {
      std::snprintf(buf, sizeof buf, "calibrate: remove the mass from %s, then press Enter",
                    where.c_str());
    }
    say(buf);
    std::string line;
    if (!std::getline(std::cin, line)) {
      throw rig::CalibrationError("no operator: the input ended before the mass was " +
                                  std::string(step == rig::LoadStep::place ? "placed on "
                                                                            : "removed from ") +
                                  where);
    }
  };
  const rig::LoadCellCalibration c = rig::calibrate_loadcell(*s, p, op, say);
  if (limits) {
    limits->loadcell = c;
    rig::save_limits(a.limits, *limits);
    say("calibrate: wrote the load-cell calibration into " + a.limits);
  }
  return 0;
}

std::unique_ptr<rig::Session> open_rig_session(const std::string& link, double time_scale) {
  return open_session(link, time_scale);
}

int run_limits_upload(const LimitsUploadArgs& a) {
  if (a.limits.empty()) throw UsageError("--limits is required");
  const rig::Limits l = load_limits_file(a.limits);
  auto s = open_session(a.link, a.time_scale);
  // Which rig this is, before anything is committed to it: the operator sees it, whatever
  // the file says (a stale path can lead to another rig; check_match then refuses it).
  say("limits: connected to rig " + std::to_string(s->rig_id()) + " (tick " +
      std::to_string(s->tick_us()) + " us) on " + a.link);
  check_match(l, a.limits, *s);
  rig::upload_limits(*s, l, a.limits);
  char crc[16];
  std::snprintf(crc, sizeof crc, "0x%08X", l.crc32());
  say("limits: rig " + std::to_string(s->rig_id()) + " enforces " + a.limits +
      " (limits_crc32 " + crc + ")");
  return 0;
}

}  // namespace orni::app
