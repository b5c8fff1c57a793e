// The host session against the simulated rig in lockstep (tests/rig/lockstep_rig.hpp), over the
// in-process loopback: connect, configure with read-back, refusals with the rig's reason, table
// upload, capture of the stream, retries over a lossy link, the heartbeat keeping the rig armed.
#include <gtest/gtest.h>

#include "rig/session.hpp"
#include "rig/sim_rig.hpp"
#include "tests/rig/lockstep_host.hpp"
#include "tests/rig/lockstep_rig.hpp"

namespace orni::rig {
namespace {

using namespace std::chrono_literals;
using proto::State;

using test::LockstepRig;

SimRigConfig rig_cfg() {
  SimRigConfig c = default_sim_rig("direct-sine");
  c.identity.rig_id = 77;
  c.loadcell.noise_counts = 0;
  return c;
}

proto::Config good_config(const SimRigConfig& c) { return test::LockstepHost::config_for(c); }

TEST(Session, ConnectReadsTheRigsIdentity) {
  LockstepRig r(rig_cfg());
  r.session().connect();
  EXPECT_EQ(r.session().rig_id(), 77u);
  EXPECT_EQ(r.session().tick_us(), 1000u);
  EXPECT_EQ(r.session().status().state, State::idle);
}

TEST(Session, ConnectWithoutARigFailsWithOneLine) {
  auto [h, r] = drivers::make_loopback_pair();
  test::RigClock clock;  // no rig: time just passes
  SessionOptions o;
  o.clock = &clock;
  Session s(std::move(h), o);
  try {
    s.connect(200ms);
    FAIL() << "connected to nothing";
  } catch (const SessionError& e) {
    EXPECT_STREQ(e.what(), "no status from the rig on loopback:a within 200 ms");
    EXPECT_FALSE(e.reject.has_value());
  }
  EXPECT_EQ(clock.now().time_since_epoch(), 200ms);  // waited the whole timeout, no more
}

TEST(Session, ConfigureReadsEveryValueBack) {
  LockstepRig r(rig_cfg());
  r.session().connect();
  const proto::Config c = good_config(r.sim().config());
  r.session().configure(c);
  const proto::Config back = r.session().read_config();
  for (std::size_t ch = 0; ch < 3; ++ch) EXPECT_EQ(back.channel[ch], c.channel[ch]);
  EXPECT_EQ(back.offset_counts[2], c.offset_counts[2]);
  EXPECT_EQ(back.sample_rate_hz, 1000);
  EXPECT_TRUE(r.sim().core().limits_valid());
}

TEST(Session, RefusalsCarryTheRigsReason) {
  LockstepRig r(rig_cfg());
  r.session().connect();
  try {
    r.session().arm();
    FAIL() << "armed without limits";
  } catch (const SessionError& e) {
    EXPECT_STREQ(e.what(), "rig refused to arm: no-limits");
    EXPECT_EQ(e.reject, proto::Reject::no_limits);
  }
  proto::Config c = good_config(r.sim().config());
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
  LockstepRig r(rig_cfg());
  r.session().connect();
  r.session().configure(good_config(r.sim().config()));
  Table t(10, {1500, 1500, 1500});
  t[5][1] = 2100;  // max 2000
  try {
    r.session().upload(t);
    FAIL() << "a table outside the limits was accepted";
  } catch (const SessionError& e) {
    EXPECT_STREQ(e.what(), "rig refused the table: outside-limits (channel 1, sample 5)");
    EXPECT_EQ(e.reject, proto::Reject::outside_limits);
  }
  EXPECT_FALSE(r.sim().core().table_valid());
}

TEST(Session, ATrialPlaysAndItsStreamIsCapturedWithoutGaps) {
  LockstepRig r(rig_cfg());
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
  LockstepRig r(c, 1.0, o);
  r.session().connect(3000ms);
  r.session().configure(good_config(r.sim().config()));
  EXPECT_TRUE(r.sim().core().limits_valid());
  EXPECT_GT(r.session().stats().retries, 0u);
}

// A scripted rig, stepped in lockstep with the session: every 1 ms of host time it reads what
// the host sent and answers as the script says.
class ScriptClock final : public Clock {
 public:
  explicit ScriptClock(std::function<void(std::chrono::milliseconds)> step) : step_(std::move(step)) {}
  time_point now() const override { return time_point(t_); }
  void sleep_until(time_point t) override {
    while (time_point(t_) < t) {
      t_ += std::chrono::milliseconds(1);
      step_(std::chrono::duration_cast<std::chrono::milliseconds>(t_));
    }
  }
  bool stepped() const override { return true; }

 private:
  std::chrono::nanoseconds t_{0};
  std::function<void(std::chrono::milliseconds)> step_;
};

TEST(Session, ARetriedTareReturnsOnlyOnceNoTareIsRunning) {
  // A scripted rig: it takes its time over the first tare, so the session sends it again; the
  // first tare's event then crosses the retry, which (an older firmware) starts averaging
  // anew. The session must not return on that event while the status still says "taring":
  // the zero would shift under the next measurement.
  auto [host, rig] = drivers::make_loopback_pair();
  int tares = 0;
  bool taring = false;
  auto next_status = 0ms;
  auto clear_at = std::chrono::milliseconds::max();
  auto cleared = std::chrono::milliseconds::max();
  const auto tared = [link = rig.get()] {
    msg::event e{};
    e.code = static_cast<std::uint8_t>(proto::EventCode::tared);
    e.value = 10;
    link->send(proto::encode(e));
  };
  ScriptClock clock([&, link = rig.get()](std::chrono::milliseconds now) {
    while (auto f = link->receive(std::chrono::microseconds{0})) {
      if (f->id == static_cast<std::uint16_t>(proto::MessageId::tare) && ++tares == 2) {
        tared();  // the first try's: it crosses the retry
        clear_at = now + 300ms;  // the retry's averaging
      }
      if (tares >= 1) taring = true;
    }
    if (now >= clear_at) {
      taring = false;
      cleared = now;
      tared();
      clear_at = std::chrono::milliseconds::max();
    }
    if (now >= next_status) {
      msg::status st{};
      st.protocol_version = proto::kProtocolVersion;
      st.flags = static_cast<std::uint8_t>(taring ? kStatusTaring : kStatusTared);
      link->send(proto::encode(st));
      next_status = now + 20ms;
    }
  });
  SessionOptions o;
  o.reply_timeout = 100ms;
  o.clock = &clock;
  Session s(std::move(host), o);
  s.tare(10);
  const auto returned = clock.now().time_since_epoch();
  EXPECT_EQ(tares, 2);
  EXPECT_EQ(s.stats().retries, 1u);
  // The first try waits 120 ms (twice the averaging time and 100 ms, over the 100 ms reply
  // timeout); the script takes the retry at 121 ms and ends its averaging 300 ms later, with a
  // status that says so (one every 20 ms from 1 ms): the session returns on that status.
  EXPECT_EQ(cleared, 421ms);
  EXPECT_EQ(returned, 421ms);
  EXPECT_EQ(s.status().flags & kStatusTaring, 0);
}

TEST(Session, TheHeartbeatKeepsTheRigArmedAndItsAbsenceTripsTheWatchdog) {
  LockstepRig r(rig_cfg());
  r.session().connect();
  r.session().configure(good_config(r.sim().config()));
  r.session().arm();
  const auto sent = r.session().stats().heartbeats_sent;
  r.session().idle(600ms);  // three watchdog timeouts
  EXPECT_EQ(r.sim().core().state(), State::armed);
  EXPECT_EQ(r.session().stats().heartbeats_sent - sent, 12u);  // one every 50 ms
  EXPECT_EQ(r.session().stats().longest_heartbeat_gap, 50ms);
  // The host goes; its last heartbeat was at most 50 ms before. The watchdog is 200 ms.
  r.end_session();
  r.advance(149ms);
  EXPECT_EQ(r.sim().core().state(), State::armed);
  r.advance(52ms);
  EXPECT_EQ(r.sim().core().state(), State::fault);
  EXPECT_EQ(r.sim().core().fault_code(), proto::FaultCode::watchdog);
}

TEST(Session, AFasterRigAndAScaledHostStayConsistent) {
  // The rig at 4x real time; the session scales its heartbeat and timeouts by the same factor,
  // so the firmware sees 50 ms heartbeats in its own time and never trips.
  LockstepRig r(rig_cfg(), 4.0);
  r.session().connect();
  r.session().configure(good_config(r.sim().config()));
  r.session().arm();
  const double t0 = r.sim().time_s();
  const auto sent = r.session().stats().heartbeats_sent;
  r.session().idle(500ms);  // 2 s of rig time
  EXPECT_DOUBLE_EQ(r.sim().time_s() - t0, 2.0);
  EXPECT_EQ(r.session().stats().heartbeats_sent - sent, 40u);  // every 50 ms of rig time
  EXPECT_EQ(r.session().stats().longest_heartbeat_gap, 12500us);  // 50 ms / 4 of host time
  EXPECT_EQ(r.sim().core().state(), State::armed);
}

}  // namespace
}  // namespace orni::rig
