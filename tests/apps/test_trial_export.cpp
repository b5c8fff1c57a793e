// A rig run's journal written before the trial record left evolve/ (tests/apps/data/
// rig-run-schema3.db: `orni evolve --backend rig --link sim:preset=direct-sine,seed=3,
// faults.stuck_loadcell_into_run_s=0.3 --limits L --population 5 --generations 1
// --measure-cycles 1`, paused by the stuck cell, resumed without it; L from `orni calibrate
// servos` on the same stand) reads the same through rig::trials, and `orni report
// --trials-csv` makes the same bytes of it as the orni that wrote it did: CRC-64 and size of
// that CSV, and some of its rows, as that orni printed them.
#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "apps/trial_export.hpp"
#include "evolve/journal.hpp"
#include "rig/trial_record.hpp"

namespace orni::app {
namespace {

namespace fs = std::filesystem;

// The fixture, copied: a journal opened read-only still wants its directory writable (WAL).
std::string fixture_copy() {
  const fs::path dir = fs::temp_directory_path() / "orni_trial_export";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path to = dir / "run.db";
  fs::copy_file(fs::path(ORNI_TEST_DATA) / "rig-run-schema3.db", to);
  return to.string();
}

std::string line(const std::string& csv, std::size_t n) {  // 1-based
  std::size_t at = 0;
  for (std::size_t i = 1; i < n; ++i) at = csv.find('\n', at) + 1;
  return csv.substr(at, csv.find('\n', at) - at);
}

TEST(TrialExport, AJournalWrittenBeforeReadsTheSameAndGivesTheSameCsv) {
  const evolve::Journal j = evolve::Journal::open_read_only(fixture_copy());
  const std::vector<rig::TrialRecord> t = rig::trials(j);
  ASSERT_EQ(t.size(), 6u);
  using O = rig::TrialOutcome;
  const O outcomes[] = {O::refused, O::refused, O::aborted, O::scored, O::refused, O::refused};
  const std::int64_t individuals[] = {0, 1, 2, 2, 3, 4};
  const int attempts[] = {1, 1, 1, 2, 1, 1};
  for (std::size_t i = 0; i < t.size(); ++i) {
    EXPECT_EQ(t[i].outcome, outcomes[i]) << i;
    EXPECT_EQ(t[i].individual, individuals[i]) << i;
    EXPECT_EQ(t[i].attempt, attempts[i]) << i;
  }
  EXPECT_EQ(t[0].reason, "channel 2 sample 50 at 1877 us is outside 1125..1875 us");
  EXPECT_EQ(t[2].reason, "the load cell is stuck: 457 identical samples from 0.000 s into the "
                         "measured window; the trial is not scored");
  EXPECT_EQ(t[3].reason, "");
  EXPECT_EQ(t[2].table.size(), 1368u);  // 228 samples x 3 pulses x 2 bytes
  EXPECT_EQ(t[2].samples.size(), 21912u);  // 913 samples x 24 bytes
  EXPECT_TRUE(t[0].table.empty());
  EXPECT_EQ(rig::trials(j, 2).size(), 2u);
  EXPECT_TRUE(rig::trials(j, 5).empty());

  const std::string csv = trials_csv(j);
  EXPECT_EQ(csv.size(), 124199u);
  EXPECT_EQ(evolve::crc64(csv), 0xe0211a77e8150005ULL);
  EXPECT_EQ(line(csv, 1), "trial,individual,attempt,outcome,index,seq,phase,fx_N,fy_N,fz_N,"
                          "cmd0_us,cmd1_us,cmd2_us,meas0_us,meas1_us,meas2_us");
  EXPECT_EQ(line(csv, 2), "3,2,1,aborted,0,328,ramp-in,-0.007,-0.005,-0.003,1500,1500,1500,,,");
  EXPECT_EQ(line(csv, 459), "3,2,1,aborted,457,785,measured,0.002,0.000,1.027,1502,1500,1500,"
                            "1494,1500,1500");
  EXPECT_EQ(line(csv, 915), "4,2,2,scored,0,328,ramp-in,0.002,-0.004,0.000,1500,1500,1500,,,");
  EXPECT_EQ(line(csv, 1827), "4,2,2,scored,912,1240,done,-0.006,0.001,0.086,1500,1500,1500,,,");
}

// An outcome no trial has (a journal edited, or written by something else) is refused in one
// line naming the trial, not read as some default.
TEST(TrialExport, AnOutcomeThatIsNotATrialsIsRefused) {
  evolve::AttemptRecord a;
  a.individual = 4;
  a.attempt = 2;
  a.outcome = "failed";
  try {
    rig::trial_of(a, "run.db");
    FAIL() << "read as a trial";
  } catch (const evolve::JournalError& e) {
    EXPECT_STREQ(e.what(), "journal run.db: the trial of individual 4, attempt 2 has outcome "
                           "'failed', not scored, refused or aborted");
  }
  a.outcome = "scored";
  EXPECT_EQ(rig::trial_of(a, "run.db").outcome, rig::TrialOutcome::scored);
  for (const rig::TrialOutcome o :
       {rig::TrialOutcome::scored, rig::TrialOutcome::refused, rig::TrialOutcome::aborted}) {
    rig::TrialRecord t;
    t.outcome = o;
    t.table = std::string("\x00\x01", 2);
    t.samples = std::string(24, '\x07');
    const evolve::AttemptRecord back = rig::attempt_of(t);
    EXPECT_EQ(back.input, t.table);
    EXPECT_EQ(back.output, t.samples);
    EXPECT_EQ(rig::trial_of(back, "x").outcome, o);
  }
  EXPECT_EQ(rig::attempt_of(rig::TrialRecord{}).outcome, "aborted");
}

}  // namespace
}  // namespace orni::app
