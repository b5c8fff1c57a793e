// Waveform table upload: sequence, CRC, limits, slew (including the wrap), tick, state.
#include <gtest/gtest.h>

#include "harness.hpp"

namespace orni::fw::test {
namespace {

std::uint8_t res(Reject r) { return static_cast<std::uint8_t>(r); }

// Inside the standard limits, every step within slew at a 1 ms tick.
const Table kGood = {{1600, 1370, 1500}, {1700, 1390, 1600}, {1600, 1410, 1500}, {1500, 1400, 1400}};

TEST(FirmwareTable, GoodTableIsAccepted) {
  Rig rig;
  rig.ready();
  const auto ack = rig.upload(kGood, 3, 1000, 42);
  EXPECT_EQ(ack.result, res(Reject::ok));
  EXPECT_EQ(ack.table_id, 42);
  EXPECT_EQ(ack.channel, kNone);
  EXPECT_TRUE(rig.core().table_valid());
  rig.tick(100);
  EXPECT_EQ(rig.last<msg::status>()->flags & 2, 2);
  // And while armed.
  rig.heartbeat();
  rig.arm();
  EXPECT_EQ(rig.upload(kGood).result, res(Reject::ok));
}

TEST(FirmwareTable, CrcMatchesTheCoreHelper) {
  std::uint16_t s[4][3];
  for (int k = 0; k < 4; ++k) {
    for (int c = 0; c < 3; ++c) s[k][c] = kGood[static_cast<std::size_t>(k)][static_cast<std::size_t>(c)];
  }
  EXPECT_EQ(table_crc32(s, 4, 3), Rig::crc_of(kGood, 3));
  EXPECT_EQ(table_crc32(s, 4, 2), Rig::crc_of(kGood, 2));
  EXPECT_NE(table_crc32(s, 4, 2), table_crc32(s, 4, 3));
}

TEST(FirmwareTable, BadCrc) {
  Rig rig;
  rig.ready();
  const auto ack = rig.upload(kGood, 3, 1000, 1, Rig::crc_of(kGood, 3) ^ 1u);
  EXPECT_EQ(ack.result, res(Reject::crc_mismatch));
  EXPECT_FALSE(rig.core().table_valid());
}

TEST(FirmwareTable, SampleOutsideLimits) {
  Rig rig;
  rig.ready();
  Table t = kGood;
  t[2][1] = 1950;  // channel 1 max 1900
  auto ack = rig.upload(t);
  EXPECT_EQ(ack.result, res(Reject::outside_limits));
  EXPECT_EQ(ack.channel, 1);
  EXPECT_EQ(ack.index, 2);
  t = kGood;
  t[0][2] = 899;  // channel 2 min 900
  ack = rig.upload(t);
  EXPECT_EQ(ack.result, res(Reject::outside_limits));
  EXPECT_EQ(ack.channel, 2);
  EXPECT_EQ(ack.index, 0);
  EXPECT_FALSE(rig.core().table_valid());
}

TEST(FirmwareTable, SlewExceeded) {
  Rig rig;
  rig.ready();
  // Channel 0 allows 100 us per 1 ms.
  Table t = {{1500, 1400, 1500}, {1601, 1400, 1500}, {1550, 1400, 1500}};
  auto ack = rig.upload(t);
  EXPECT_EQ(ack.result, res(Reject::slew_exceeded));
  EXPECT_EQ(ack.channel, 0);
  EXPECT_EQ(ack.index, 1);
  EXPECT_EQ(ack.detail, 0);
  // At a 2 ms table tick the same step is fine.
  EXPECT_EQ(rig.upload(t, 3, 2000).result, res(Reject::ok));
  // Exactly at the limit is fine.
  t[1][0] = 1600;
  EXPECT_EQ(rig.upload(t).result, res(Reject::ok));
}

TEST(FirmwareTable, WrapFromLastToFirstIsASlewStepToo) {
  Rig rig;
  rig.ready();
  const Table t = {{1500, 1400, 1500}, {1550, 1400, 1500}, {1600, 1400, 1500}, {1650, 1400, 1500}};
  const auto ack = rig.upload(t);
  EXPECT_EQ(ack.result, res(Reject::slew_exceeded));
  EXPECT_EQ(ack.channel, 0);
  EXPECT_EQ(ack.index, 0);
  EXPECT_EQ(ack.detail, 1);
}

// The samples are checked as they arrive and the verdict is decided at table_end, in the
// documented order: CRC, then any sample outside its limits, then steps in order, then the wrap.
TEST(FirmwareTable, OrderOfChecksHoldsWhateverComesFirstInTheTable) {
  Rig rig;
  rig.ready();
  // Channel 0 allows 100 us per 1 ms: a step over it at sample 1 (150 us), channel 1 (max 1900)
  // outside at sample 3, and a wrap (1650 -> 1450) over it too.
  Table t = {{1450, 1400, 1500}, {1600, 1400, 1500}, {1600, 1400, 1500}, {1650, 1950, 1500}};
  auto ack = rig.upload(t, 3, 1000, 1, Rig::crc_of(t, 3) ^ 1u);
  EXPECT_EQ(ack.result, res(Reject::crc_mismatch));
  EXPECT_EQ(ack.channel, kNone);
  ack = rig.upload(t);
  EXPECT_EQ(ack.result, res(Reject::outside_limits));
  EXPECT_EQ(ack.channel, 1);
  EXPECT_EQ(ack.index, 3);
  t[3][1] = 1400;
  ack = rig.upload(t);
  EXPECT_EQ(ack.result, res(Reject::slew_exceeded));
  EXPECT_EQ(ack.channel, 0);
  EXPECT_EQ(ack.index, 1);
  EXPECT_EQ(ack.detail, 0);
  t[0][0] = 1520;  // the step 0 -> 1 now 80 us, the wrap 130 us
  ack = rig.upload(t);
  EXPECT_EQ(ack.result, res(Reject::slew_exceeded));
  EXPECT_EQ(ack.channel, 0);
  EXPECT_EQ(ack.index, 0);
  EXPECT_EQ(ack.detail, 1);
  t[3][0] = 1600;
  EXPECT_EQ(rig.upload(t).result, res(Reject::ok));
}

// An upload is judged against the limits active at its table_end, also when a commit changes
// them after some of its samples arrived (and were checked against the old ones).
TEST(FirmwareTable, CommitDuringAnUploadJudgesItsSamplesByTheNewLimits) {
  // Inside the standard limits of channel 0 (max 2000, 100 us per 1 ms tick).
  const Table t = {{1950, 1400, 1500}, {1900, 1400, 1500}, {1900, 1400, 1500}};
  // Uploads t with `c` committed between samples 1 and 2.
  auto upload_with_commit = [&](Rig& rig, const Config& c) {
    const proto::TableUpload up = Rig::upload_of(t);
    rig.send(up.begin());
    for (std::uint16_t k = 0; k < 3; ++k) {
      if (k == 2) {
        EXPECT_EQ(rig.configure(c), Reject::ok);
      }
      rig.send(up.data(k));
    }
    rig.send(up.end());
    return *rig.last<msg::table_ack>();
  };
  Config narrow = standard_config();
  narrow.channel[0].max_pulse_us = 1920;  // sample 0 outside
  Config slow = standard_config();
  slow.channel[0].max_speed_us_per_s = 10000;  // 10 us per tick: the step 0 -> 1 too fast
  {
    Rig rig;
    rig.ready();
    const auto ack = upload_with_commit(rig, narrow);
    EXPECT_EQ(ack.result, res(Reject::outside_limits));
    EXPECT_EQ(ack.channel, 0);
    EXPECT_EQ(ack.index, 0);
  }
  {
    Rig rig;
    rig.ready();
    const auto ack = upload_with_commit(rig, slow);
    EXPECT_EQ(ack.result, res(Reject::slew_exceeded));
    EXPECT_EQ(ack.channel, 0);
    EXPECT_EQ(ack.index, 1);
    EXPECT_EQ(ack.detail, 0);
  }
  {
    Rig rig;
    rig.ready(narrow);
    EXPECT_EQ(upload_with_commit(rig, standard_config()).result, res(Reject::ok));
    EXPECT_TRUE(rig.core().table_valid());
  }
}

TEST(FirmwareTable, OutOfOrderOrMissingSegments) {
  Rig rig;
  rig.ready();
  const proto::TableUpload up = Rig::upload_of(kGood, 3, 1000, 3);
  rig.send(up.begin());
  for (std::uint16_t k : {std::uint16_t{0}, std::uint16_t{2}, std::uint16_t{1}, std::uint16_t{3}}) {
    rig.send(up.data(k));
  }
  rig.send(up.end());
  auto ack = *rig.last<msg::table_ack>();
  EXPECT_EQ(ack.result, res(Reject::incomplete_table));
  EXPECT_EQ(ack.table_id, 3);
  EXPECT_EQ(ack.index, 1);  // the first one missing

  // Too few samples sent.
  rig.send(up.begin());
  for (std::uint16_t k : {std::uint16_t{0}, std::uint16_t{1}, std::uint16_t{2}}) rig.send(up.data(k));
  rig.send(up.end());
  ack = *rig.last<msg::table_ack>();
  EXPECT_EQ(ack.result, res(Reject::incomplete_table));
  EXPECT_EQ(ack.index, 3);

  // table_end counting other samples than table_begin announced.
  msg::table_end e3 = up.end();
  e3.samples = 3;
  std::size_t m = rig.mark();
  rig.send(up.begin());
  for (std::uint16_t k = 0; k < 4; ++k) rig.send(up.data(k));
  rig.send(e3);
  EXPECT_EQ(rig.last<msg::table_ack>()->result, res(Reject::incomplete_table));
  EXPECT_EQ(rig.sent<msg::table_ack>(m).size(), 1u);  // one answer per upload
  EXPECT_FALSE(rig.core().table_valid());
}

TEST(FirmwareTable, DataOrEndWithoutBegin) {
  Rig rig;
  rig.ready();
  const std::size_t m = rig.mark();
  msg::table_data d;
  d.pulse0_us = 1500;
  rig.send(d);
  EXPECT_EQ(rig.last_reject(m), Reject::wrong_state);
  msg::table_end e;
  e.samples = 2;
  rig.send(e);
  EXPECT_EQ(rig.last<msg::table_ack>()->result, res(Reject::incomplete_table));
}

TEST(FirmwareTable, TickMustBeAMultipleOfTheFirmwareTick) {
  Rig rig;
  rig.ready();
  EXPECT_EQ(rig.upload(kGood, 3, 1500).result, res(Reject::inconsistent));
  EXPECT_EQ(rig.upload(kGood, 3, 3000).result, res(Reject::ok));
}

TEST(FirmwareTable, AtMost512Samples) {
  Rig rig;
  rig.ready();
  Table t(513, {1500, 1400, 1500});
  EXPECT_EQ(rig.upload(t).result, res(Reject::out_of_range));
  t.resize(512);
  EXPECT_EQ(rig.upload(t).result, res(Reject::ok));
}

TEST(FirmwareTable, NeedsLimits) {
  Rig rig;
  EXPECT_EQ(rig.upload(kGood).result, res(Reject::no_limits));
}

TEST(FirmwareTable, FewerChannelsIgnoreTheRest) {
  Rig rig;
  rig.ready();
  Table t = kGood;
  for (auto& s : t) s[2] = 0;  // not in the table: not checked, not in the CRC
  EXPECT_EQ(rig.upload(t, 2).result, res(Reject::ok));
  EXPECT_EQ(rig.upload(t, 3).result, res(Reject::outside_limits));
}

TEST(FirmwareTable, RefusedWhileRunningAndThePlayingTableSurvives) {
  Rig rig;
  armed(rig);
  ASSERT_EQ(rig.upload(kGood).result, res(Reject::ok));
  rig.send(run_msg(1000));
  rig.tick();
  const auto ack = rig.upload(kGood, 3, 1000, 9);
  EXPECT_EQ(ack.result, res(Reject::wrong_state));
  EXPECT_EQ(ack.table_id, 9);
  EXPECT_TRUE(rig.core().table_valid());
  EXPECT_EQ(rig.core().state(), State::running);
}

TEST(FirmwareTable, RefusedInFault) {
  Rig rig;
  rig.ready();
  rig.send(msg::estop{});
  EXPECT_EQ(rig.upload(kGood).result, res(Reject::faulted));
}

TEST(FirmwareTable, BeginDiscardsTheOldTable) {
  Rig rig;
  rig.ready();
  ASSERT_EQ(rig.upload(kGood).result, res(Reject::ok));
  rig.send(Rig::upload_of(kGood).begin());
  EXPECT_FALSE(rig.core().table_valid());
  rig.heartbeat();
  rig.arm();
  const std::size_t m = rig.mark();
  rig.send(run_msg(1));
  EXPECT_EQ(rig.last_reject(m), Reject::no_table);
}

TEST(FirmwareTable, CheckTableDirectly) {
  const Config c = standard_config();
  std::uint16_t s[2][3] = {{1500, 1400, 1500}, {1600, 1450, 1700}};
  EXPECT_EQ(check_table(s, 2, 3, 1000, c).result, Reject::ok);
  s[1][2] = 1701;  // 201 us at 200 us per tick
  const TableVerdict v = check_table(s, 2, 3, 1000, c);
  EXPECT_EQ(v.result, Reject::slew_exceeded);
  EXPECT_EQ(v.channel, 2);
  EXPECT_EQ(v.index, 1);
}

}  // namespace
}  // namespace orni::fw::test
