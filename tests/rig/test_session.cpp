// The host session against the simulated rig running in real time in its own thread, over the
// in-process loopback: connect, configure with read-back, refusals with the rig's reason, table
// upload, capture of the stream, retries over a lossy link, the heartbeat keeping the rig armed.
#include <gtest/gtest.h>

#include <atomic>
#include <thread>

#include "rig/session.hpp"
#include "rig/sim_rig.hpp"
#include "tests/rig/live_rig.hpp"
#include "tests/rig/lockstep_host.hpp"

namespace orni::rig {
namespace {

using namespace std::chrono_literals;
using proto::State;

using test::LiveRig;

SimRigConfig rig_cfg() {
  SimRigConfig c = default_sim_rig("direct-sine");
  c.identity.rig_id = 77;
  c.loadcell.noise_counts = 0;
  return c;
}

fw::Config good_config(const SimRigConfig& c) { return test::LockstepHost::config_for(c); }

TEST(Session, ConnectReadsTheRigsIdentity) {
  LiveRig r(rig_cfg());
  r.session().connect();
  EXPECT_EQ(r.session().rig_id(), 77u);
  EXPECT_EQ(r.session().tick_us(), 1000u);
  EXPECT_EQ(r.session().status().state, State::idle);
}

TEST(Session, ConnectWithoutARigFailsWithOneLine) {
  auto [h, r] = drivers::make_loopback_pair();
  Session s(std::move(h));
  try {
    s.connect(200ms);
    FAIL() << "connected to nothing";
  } catch (const SessionError& e) {
    EXPECT_NE(std::string(e.what()).find("no status from the rig"), std::string::npos) << e.what();
  }
}

TEST(Session, ConfigureReadsEveryValueBack) {
  LiveRig r(rig_cfg());
  r.session().connect();
  const fw::Config c = good_config(r.sim().config());
  r.session().configure(c);
  const fw::Config back = r.session().read_config();
  for (std::size_t ch = 0; ch < 3; ++ch) EXPECT_EQ(back.channel[ch], c.channel[ch]);
  EXPECT_EQ(back.offset_counts[2], c.offset_counts[2]);
  EXPECT_EQ(back.sample_rate_hz, 1000);
  EXPECT_TRUE(r.sim().core().limits_valid());
}

TEST(Session, RefusalsCarryTheRigsReason) {
  LiveRig r(rig_cfg());
  r.session().connect();
  try {
    r.session().arm();
    FAIL() << "armed without limits";
  } catch (const SessionError& e) {
    EXPECT_STREQ(e.what(), "rig refused to arm: no-limits");
  }
  fw::Config c = good_config(r.sim().config());
  c.channel[1].rest_pulse_us = 2500;  // outside [min, max]: the commit is refused
  try {
    r.session().configure(c);
    FAIL() << "an inconsistent configuration was committed";
  } catch (const SessionError& e) {
    EXPECT_NE(std::string(e.what()).find("inconsistent"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(r.sim().core().limits_valid());
}

TEST(Session, ATableOutsideTheLimitsIsRefusedWithWhereItIsWrong) {
  LiveRig r(rig_cfg());
  r.session().connect();
  r.session().configure(good_config(r.sim().config()));
  Table t(10, {1500, 1500, 1500});
  t[5][1] = 2100;  // max 2000
  try {
    r.session().upload(t);
    FAIL() << "a table outside the limits was accepted";
  } catch (const SessionError& e) {
    EXPECT_STREQ(e.what(), "rig refused the table: outside-limits (channel 1, sample 5)");
  }
  EXPECT_FALSE(r.sim().core().table_valid());
}

TEST(Session, ATrialPlaysAndItsStreamIsCapturedWithoutGaps) {
  LiveRig r(rig_cfg());
  Session& s = r.session();
  s.connect();
  s.configure(good_config(r.sim().config()));
  s.tare(50);
  Table t;
  for (int k = 0; k < 100; ++k) {
    const double a = std::sin(2 * M_PI * k / 100.0);
    t.push_back({static_cast<std::uint16_t>(std::lround(1500 + 60 * a)), 1500, 1500});
  }
  s.upload(t);
  s.arm();
  s.capture(true);
  s.run(3, 1, 1);  // 5 periods of 100 ms
  ASSERT_TRUE(s.wait_state(State::armed, 2000ms));
  s.capture(false);
  const auto samples = s.take_samples();
  ASSERT_GE(samples.size(), 450u);
  EXPECT_EQ(s.stats().samples_missed, 0u);
  for (std::size_t i = 1; i < samples.size(); ++i) {
    EXPECT_EQ(samples[i].index, samples[i - 1].index + 1);
  }
  // The commanded pulses went through the whole table amplitude during the steady cycles.
  std::uint16_t hi = 0;
  for (const auto& x : samples) hi = std::max(hi, x.commanded_us[0]);
  EXPECT_EQ(hi, 1560);
  s.disarm();
  EXPECT_EQ(r.sim().core().state(), State::idle);
}

TEST(Session, RetriesGetThroughALossyLink) {
  SimRigConfig c = rig_cfg();
  c.faults.drop_every = 10;  // every 10th frame lost, each way
  SessionOptions o;
  o.attempts = 8;
  LiveRig r(c, 1.0, o);
  r.session().connect(3000ms);
  r.session().configure(good_config(r.sim().config()));
  EXPECT_TRUE(r.sim().core().limits_valid());
  EXPECT_GT(r.session().stats().retries, 0u);
}

TEST(Session, ARetriedTareReturnsOnlyOnceNoTareIsRunning) {
  // A scripted rig: it takes its time over the first tare, so the session sends it again; the
  // first tare's event then crosses the retry, which (an older firmware) starts averaging
  // anew. The session must not return on that event while the status still says "taring":
  // the zero would shift under the next measurement.
  auto [host, rig] = drivers::make_loopback_pair();
  SessionOptions o;
  o.reply_timeout = 100ms;
  Session s(std::move(host), o);
  std::atomic<bool> done{false};
  std::atomic<int> tares{0};
  using Clock = std::chrono::steady_clock;
  Clock::time_point cleared{};
  std::thread script([&, link = rig.get()] {
    bool taring = false;
    auto next_status = Clock::now();
    auto clear_at = Clock::time_point::max();
    while (!done.load()) {
      if (auto f = link->receive(std::chrono::milliseconds(2))) {
        if (f->id == static_cast<std::uint16_t>(proto::MessageId::tare) && ++tares == 2) {
          msg::event e{};
          e.code = static_cast<std::uint8_t>(proto::EventCode::tared);
          e.value = 10;
          link->send(proto::encode(e));  // the first try's: it crosses the retry
          clear_at = Clock::now() + 300ms;  // the retry's averaging
        }
        if (tares.load() >= 1) taring = true;
      }
      const auto now = Clock::now();
      if (now >= clear_at) {
        msg::event e{};
        e.code = static_cast<std::uint8_t>(proto::EventCode::tared);
        e.value = 10;
        taring = false;
        cleared = now;
        link->send(proto::encode(e));
        clear_at = Clock::time_point::max();
      }
      if (now >= next_status) {
        msg::status st{};
        st.protocol_version = proto::kProtocolVersion;
        st.flags = static_cast<std::uint8_t>(taring ? kStatusTaring : kStatusTared);
        link->send(proto::encode(st));
        next_status = now + 20ms;
      }
    }
  });
  s.tare(10);
  const auto returned = Clock::now();
  done = true;
  script.join();
  EXPECT_EQ(tares.load(), 2);
  EXPECT_GE(s.stats().retries, 1u);
  ASSERT_NE(cleared, Clock::time_point{}) << "returned before the rig finished the retried tare";
  EXPECT_GE(returned, cleared);
  EXPECT_EQ(s.status().flags & kStatusTaring, 0);
}

TEST(Session, TheHeartbeatKeepsTheRigArmedAndItsAbsenceTripsTheWatchdog) {
  LiveRig r(rig_cfg());
  r.session().connect();
  r.session().configure(good_config(r.sim().config()));
  r.session().arm();
  std::this_thread::sleep_for(600ms);  // three watchdog timeouts
  EXPECT_EQ(r.sim().core().state(), State::armed);
  EXPECT_LT(r.session().stats().longest_heartbeat_gap, 150ms);
  r.end_session();
  std::this_thread::sleep_for(500ms);
  EXPECT_EQ(r.sim().core().fault_code(), proto::FaultCode::watchdog);
}

TEST(Session, AFasterRigAndAScaledHostStayConsistent) {
  // The rig at 4x real time; the session scales its heartbeat and timeouts by the same factor,
  // so the firmware sees 50 ms heartbeats in its own time and never trips.
  LiveRig r(rig_cfg(), 4.0);
  r.session().connect();
  r.session().configure(good_config(r.sim().config()));
  r.session().arm();
  const double t0 = r.sim().time_s();
  std::this_thread::sleep_for(500ms);  // 2 s of rig time
  EXPECT_GT(r.sim().time_s() - t0, 1.5);
  EXPECT_EQ(r.sim().core().state(), State::armed);
}

}  // namespace
}  // namespace orni::rig
