#include "rig/rig_evaluator.hpp"

#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "drivers/link.hpp"
#include "evolve/text.hpp"
#include "rig/live.hpp"
#include "rig/rig_commands.hpp"

namespace orni::rig {

namespace {

std::array<proto::ChannelLimits, 3> channel_limits(const Limits& l) {
  return {l.channel[0].limits, l.channel[1].limits, l.channel[2].limits};
}

// A journaled trial aborted by an over-force trip of its own (the first fault the rig reported
// during it; not one latched before it started).
bool tripped_over_force(const TrialRecord& p) {
  const auto j = nlohmann::json::parse(p.summary_json, nullptr, false);
  if (!j.is_object() || !j.contains("faults") || !j["faults"].is_array() || j["faults"].empty()) {
    return false;
  }
  const auto& first = j["faults"][0];
  return first.is_object() && first.value("code", std::string()) == to_string(proto::FaultCode::over_force);
}

}  // namespace

proto::Config default_trial_base() {
  proto::Config c;
  for (std::size_t a = 0; a < 3; ++a) {
    c.gain_uN_per_count[a] = 1000;
    c.force_limit_mN[a] = 20000;
  }
  c.watchdog_timeout_ms = 250;
  c.sample_rate_hz = 1000;
  return c;
}

RigEvaluator::RigEvaluator(RigEvaluatorConfig cfg, evolve::Journal* journal,
                           std::function<void(const std::string&)> log)
    : cfg_(std::move(cfg)), journal_(journal), log_(std::move(log)) {}

RigEvaluator::~RigEvaluator() { deactivate(); }

void RigEvaluator::do_activate() {
  if (!cfg_.open_trial_link) ensure_session();
}

void RigEvaluator::do_deactivate() { drop_session(); }

void RigEvaluator::drop_session() {
  if (session_ && session_->link_up()) {
    try {
      if (session_->status().state != proto::State::idle &&
          session_->status().state != proto::State::fault) {
        session_->disarm();
      }
    } catch (const SessionError&) {
    }
  }
  session_.reset();
}

std::size_t RigEvaluator::gene_count() const { return evolve::gene_count(cfg_.pattern); }

std::string RigEvaluator::describe() const {
  return "rig " + cfg_.link_spec + " (limits " + cfg_.limits_path + ", table policy " +
         std::string(to_string(cfg_.policy)) + ")";
}

void RigEvaluator::ensure_session() {
  if (session_ && session_->link_up()) return;
  if (session_) {
    session_.reset();
    ++reconnects_;
    if (log_) log_("rig: the link is down; reconnecting to " + cfg_.link_spec);
  }
  std::string last;
  for (std::size_t attempt = 0; attempt <= cfg_.backoff.size(); ++attempt) {
    if (attempt > 0) {
      (cfg_.session.clock != nullptr ? *cfg_.session.clock : wall_clock())
          .sleep_for(cfg_.backoff[attempt - 1]);
    }
    try {
      auto link = cfg_.open_trial_link ? cfg_.open_trial_link(trial_key_)
                  : cfg_.open_link     ? cfg_.open_link()
                                       : drivers::open_link(cfg_.link_spec);
      auto s = std::make_unique<Session>(std::move(link), cfg_.session);
      s->connect();
      try {
        check_limits_match(cfg_.limits, cfg_.limits_path, s->rig_id(), s->tick_us());
      } catch (const std::invalid_argument& e) {
        throw RigPause(e.what());
      }
      try {
        prepare_trials(*s, cfg_.limits, cfg_.limits_path, cfg_.base);
      } catch (const LimitsNotEnforced& e) {
        throw RigPause(e.what());
      }
      session_ = std::move(s);
      if (log_) {
        log_("rig: connected to rig " + std::to_string(session_->rig_id()) + " on " +
             cfg_.link_spec + ", limits " + cfg_.limits_path + " uploaded and checked, tared");
      }
      return;
    } catch (const SessionError& e) {
      last = e.what();
    } catch (const std::runtime_error& e) {
      if (dynamic_cast<const RigPause*>(&e) != nullptr) throw;
      last = e.what();
    }
  }
  throw RigPause("cannot reach the rig on " + cfg_.link_spec + ": " + last);
}

void RigEvaluator::record(std::int64_t id, const TrialResult& t, const TableBuild& b,
                          const std::vector<double>& genes) {
  ++trials_run_;
  if (cfg_.session.live != nullptr) {
    cfg_.session.live->trial_ended({id, t.outcome, t.reason, t.fitness_N,
                                    t.spread_z_N, genes, b.scale});
  }
  if (log_) {
    char buf[256];
    if (t.outcome == TrialOutcome::scored) {
      std::snprintf(buf, sizeof buf,
                    "rig: individual %lld: %.4f N (spread %.4f N over %zu cycles, %llu samples lost)",
                    static_cast<long long>(id), t.fitness_N, t.spread_z_N,
                    t.cycle_mean_z_N.size(), static_cast<unsigned long long>(t.samples_lost));
    } else {
      std::snprintf(buf, sizeof buf, "rig: individual %lld: %s: %s", static_cast<long long>(id),
                    std::string(to_string(t.outcome)).c_str(), t.reason.c_str());
    }
    log_(buf);
  }
  if (journal_ == nullptr) return;
  TrialRecord r;
  r.individual = id;
  r.attempt = static_cast<int>(journal_->attempts(id).size()) + 1;
  r.outcome = t.outcome;
  r.reason = t.reason;
  r.started_utc = evolve::utc_now();
  r.duration_s = t.duration_s;
  r.summary_json = summary_json(t, b);
  r.table = encode_table(b.table);
  r.samples = encode_samples(t.samples);
  add_trial(*journal_, r);
}

std::string RigEvaluator::predicted_over_force(const evolve::Genome& g) const {
  if (!cfg_.predict_peak_N || cfg_.fixed_table) return {};
  const auto peak = cfg_.predict_peak_N(evolve::Pattern::decode(cfg_.pattern, g, cfg_.ranges));
  if (!peak) return {};
  return over_force_reason(*peak, cfg_.base);
}

std::string over_force_reason(const std::array<double, 3>& peak_N, const proto::Config& base) {
  for (std::size_t a = 0; a < 3; ++a) {
    const double limit_N = base.force_limit_mN[a] / 1000.0;
    if (std::abs(peak_N[a]) <= limit_N) continue;
    char why[200];
    std::snprintf(why, sizeof why,
                  "predicted peak stand force %+.2f N on %c is past the rig's force limit %.2f N: "
                  "the stand would trip",
                  peak_N[a], "xyz"[a], limit_N);
    return why;
  }
  return {};
}

// The table a genome plays: the fixed one, or the genome's built under the limits and policy.
// nullopt with res filled in for a genome that cannot be decoded.
std::optional<TableBuild> RigEvaluator::table_for(const evolve::Genome& g, evolve::Result& res) {
  if (cfg_.fixed_table) return cfg_.fixed_table;
  evolve::Pattern pattern;
  try {
    pattern = evolve::Pattern::decode(cfg_.pattern, g, cfg_.ranges);
  } catch (const std::invalid_argument& e) {
    res.ok = false;
    res.outcome = "invalid";
    res.reason = e.what();
    return std::nullopt;
  }
  const std::uint32_t tick = session_ ? session_->tick_us() : cfg_.limits.tick_us;
  return build_table(pattern, cfg_.map, channel_limits(cfg_.limits), tick, cfg_.policy);
}

evolve::Result RigEvaluator::evaluate_one(const evolve::Genome& g, std::int64_t id) {
  evolve::Result res;
  const std::optional<TableBuild> built = table_for(g, res);
  if (!built) return res;
  const TableBuild& b = *built;
  if (b.refused) {
    TrialResult t;
    t.outcome = TrialOutcome::refused;
    t.reason = b.reason;
    record(id, t, b, g.genes);
    res.ok = false;
    res.outcome = "refused";
    res.reason = "table refused: " + b.reason;
    return res;
  }
  if (const std::string over = predicted_over_force(g); !over.empty()) {
    TrialResult t;
    t.outcome = TrialOutcome::refused;
    t.reason = over;
    record(id, t, b, g.genes);
    res.ok = false;
    res.outcome = "refused";
    res.reason = over;
    return res;
  }
  std::vector<TrialRecord> prior;
  if (journal_ != nullptr) prior = trials(*journal_, id);
  // Scored trials already journaled for this individual (killed after a trial was journaled
  // but before its result was) count: nothing is measured twice.
  std::vector<nlohmann::json> scored;
  for (const auto& p : prior) {
    if (p.outcome != TrialOutcome::scored) continue;
    auto j = nlohmann::json::parse(p.summary_json, nullptr, false);
    if (j.is_object() && j.contains("fitness_N") && j["fitness_N"].is_number()) {
      scored.push_back(std::move(j));
    }
  }
  auto result_of = [&] {
    double fit = 0, lift = 0, spread = 0, lost = 0;
    for (const auto& j : scored) {
      fit += j["fitness_N"].get<double>();
      lift += j["mean_force_N"][2].get<double>();
      spread += j.value("spread_z_N", 0.0);
      lost += j.value("samples_lost", 0.0);
    }
    const double n = static_cast<double>(scored.size());
    double between = 0;
    for (const auto& j : scored) between += std::pow(j["fitness_N"].get<double>() - fit / n, 2);
    res.fitness = fit / n;
    res.outcome = "scored";
    res.metrics = {{"lift_N", lift / n},
                   {"spread_fz_N", spread / n},
                   {"repeat_sd_N", n > 1 ? std::sqrt(between / (n - 1)) : 0.0},
                   {"trials", n},
                   {"samples_lost", lost},
                   {"table_scale", b.scale},
                   {"table_clamped_samples", static_cast<double>(b.clamped_samples)},
                   {"table_period_s", b.period_s}};
    return res;
  };
  if (static_cast<int>(scored.size()) >= cfg_.repeats) {
    if (log_) log_("rig: individual " + std::to_string(id) + ": scored by its journaled trials");
    return result_of();
  }
  for (int transient = 0;;) {
    if (cfg_.open_trial_link) {
      // Fast mode: this attempt on a rig of its own, whatever came before it.
      drop_session();
      const std::uint64_t attempt =
          journal_ != nullptr ? journal_->attempts(id).size() + 1 : trials_run_ + 1;
      trial_key_ = static_cast<std::uint64_t>(id + 1) * 1000 + attempt;
    }
    ensure_session();
    // A transient fault left latched by an earlier attempt (watchdog, stale load cell) is
    // cleared before the next one; the others pause the run inside run_trial.
    if (const RigStatus st = session_->status(); st.state == proto::State::fault &&
        (st.fault == proto::FaultCode::watchdog || st.fault == proto::FaultCode::stale_loadcell)) {
      try {
        session_->clear_fault();
        if (log_) log_(std::string("rig: cleared the latched ") + to_string(st.fault) + " fault");
      } catch (const SessionError& e) {
        if (log_) log_(std::string("rig: cannot clear the fault yet: ") + e.what());
      }
    }
    if (cfg_.session.live != nullptr) cfg_.session.live->trial_started(id);
    const TrialResult t = run_trial(*session_, b, cfg_.trial, static_cast<std::uint32_t>(cfg_.base.sample_rate_hz),
                                    channel_limits(cfg_.limits), cfg_.sleep_cooldown);
    record(id, t, b, g.genes);
    if (t.outcome == TrialOutcome::scored) {
      scored.push_back(nlohmann::json::parse(summary_json(t, b)));
      if (static_cast<int>(scored.size()) >= cfg_.repeats) return result_of();
      transient = 0;
      continue;
    }
    if (t.pause_run) {
      if (t.fault == proto::FaultCode::over_force) {
        for (const auto& p : prior) {
          if (p.outcome == TrialOutcome::aborted && tripped_over_force(p)) {
            res.ok = false;
            res.outcome = "failed";
            res.reason = "over-force again on the same genome: " + t.reason;
            // The run goes on with the next genome: the over-force latched by this one is
            // cleared once the firmware allows it (the park has taken the force away).
            clear_over_force(t.reason);
            return res;
          }
        }
      }
      throw RigPause(t.reason);
    }
    // A lost link: ensure_session() reconnects (with back-off) before the next attempt.
    if (++transient >= cfg_.attempts) {
      throw RigPause("the trial of individual " + std::to_string(id) + " was aborted " +
                     std::to_string(transient) + " times, last: " + t.reason);
    }
    if (log_) log_("rig: running individual " + std::to_string(id) + " again");
  }
}

void RigEvaluator::clear_over_force(const std::string& why) {
  const double scale = session_->options().time_scale > 0 ? session_->options().time_scale : 1.0;
  std::string last;
  // The firmware refuses the clear while the force still reads over the limit or the park is
  // pressing on: up to 5 s of rig time.
  for (int attempt = 0; attempt < 50; ++attempt) {
    try {
      session_->clear_fault();
      if (log_) log_("rig: cleared the over-force fault; the run goes on");
      return;
    } catch (const SessionError& e) {
      last = e.what();
    }
    session_->idle(std::chrono::microseconds(std::llround(1e5 / scale)));
  }
  throw RigPause("over-force again on the same genome (" + why +
                 "), and the rig's fault cannot be cleared: " + last);
}

std::vector<evolve::Result> RigEvaluator::do_evaluate(std::span<const evolve::Candidate> batch) {
  std::vector<evolve::Result> out;
  for (const evolve::Candidate& c : batch) out.push_back(evaluate_one(c.genome, c.id));
  return out;
}

}  // namespace orni::rig
