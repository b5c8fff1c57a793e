// The report's reality gap predicts each scored trial as the rig played it: the genome on the
// simulated stand under the journal's own limits, table policy and trial cycles (the journal
// holds the limits file whole), not the velocity-driven model the run was configured with.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "apps/run_files.hpp"
#include "evolve/journal.hpp"
#include "evolve/servo_table.hpp"
#include "rig/limits.hpp"
#include "rig/trial.hpp"
#include "rig/trial_record.hpp"
#include "sim/evaluate.hpp"
#include "sim/presets.hpp"
#include "sim/stand.hpp"

namespace orni::app {
namespace {

namespace fs = std::filesystem;

std::vector<std::string> csv_rows(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::string> rows;
  for (std::string line; std::getline(in, line);) rows.push_back(line);
  return rows;
}

std::string field(const std::string& row, int k) {
  std::stringstream ss(row);
  std::string cell;
  for (int i = 0; i <= k; ++i) std::getline(ss, cell, ',');
  return cell;
}

TEST(RealityGap, PredictsTheTrialAsTheRigPlayedItUnderTheJournalsLimitsAndPolicy) {
  const fs::path dir = fs::temp_directory_path() / "orni_reality_gap_test";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const sim::Preset p = sim::preset("direct-sine");
  rig::Limits lim;
  lim.rig_id = 7;
  lim.calibrated_utc = "2026-12-18T00:00:00Z";
  for (auto& c : lim.channel) {
    c.limits = {1300, 1700, 1500, 4000};  // narrow: the demo's table must be scaled to fit
    c.margin_us = 30;
    c.speed_fraction = 0.8;
  }
  evolve::Journal j = evolve::Journal::create(
      (dir / "run.db").string(), config_pairs(p), 1,
      {{"backend", "rig"}, {"rig.limits_toml", rig::format_limits(lim)},
       {"rig.table_policy", "scale"}, {"rig.measure_cycles", "2"}});
  evolve::Individual ind;
  ind.id = 0;
  ind.genome = p.demo;
  j.add_generation(std::span<const evolve::Individual>(&ind, 1));
  rig::TrialRecord t;
  t.individual = 0;
  t.attempt = 1;
  t.outcome = rig::TrialOutcome::scored;
  t.summary_json = R"({"fitness_N": 0.25, "spread_z_N": 0.001, "table": {"scale": 0.5}})";
  rig::add_trial(j, t);

  const auto files = write_reality_gap(j, p, dir.string());
  ASSERT_EQ(files.size(), 3u);
  const auto rows = csv_rows(dir / "reality_gap.csv");
  ASSERT_EQ(rows.size(), 2u);
  const double predicted = std::stod(field(rows[1], 5));

  // The same, computed here: the stand with these limits, scale policy, the trial's cycles.
  rig::TrialSpec trial;
  trial.measure_cycles = 2;
  std::array<proto::ChannelLimits, 3> ch{};
  for (std::size_t c = 0; c < 3; ++c) ch[c] = lim.channel[c].limits;
  const sim::StandSetup st = sim::stand_setup(
      p.model, p.flight, rig::servo_limits(ch), 1000, evolve::TablePolicy::scale,
      trial.ramp_in_cycles, trial.settle_cycles, trial.measure_cycles, trial.ramp_out_cycles);
  const evolve::Pattern demo = evolve::Pattern::decode(p.pattern, p.demo, p.ranges);
  const sim::Evaluation ev = sim::evaluate_on_stand(st.model, st.flight, demo);
  ASSERT_EQ(ev.outcome, sim::Outcome::completed) << ev.reason;
  ASSERT_LT(ev.metrics.table_scale, 1.0);  // the policy did act: the test is not vacuous
  EXPECT_NEAR(predicted, ev.fitness, 1e-8 * (1 + std::abs(ev.fitness)));
  EXPECT_NEAR(std::stod(field(rows[1], 6)), 0.25 - ev.fitness, 1e-8);
  // The velocity-driven flight's stand force (what the report predicted before) is another
  // number: the prediction follows the servo table.
  const sim::StandTrial velocity = sim::run_on_stand(p.model, p.flight, demo, 4 * demo.period_s(),
                                                     2 * demo.period_s());
  EXPECT_GT(std::abs(predicted - (velocity.mean_force_stand_N.z() +
                                  p.model.total_mass_kg() * p.model.gravity_mps2)),
            1e-3);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace orni::app
