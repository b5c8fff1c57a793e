// Session::diagnostics: against the simulated rig in lockstep (whose board reports no figures of
// its own) and against a scripted rig on the loopback, stepped by the session's own waits, that
// answers with a stale token first, leaves a reply out, or refuses the request as a firmware
// without it would.
#include <gtest/gtest.h>

#include <chrono>
#include <functional>

#include "drivers/link.hpp"
#include "rig/clock.hpp"
#include "rig/rig_status.hpp"
#include "rig/session.hpp"
#include "tests/rig/lockstep_rig.hpp"

namespace orni::rig {
namespace {

using namespace std::chrono_literals;
namespace msg = proto::msg;

TEST(Diagnostics, TheSimulatedRigReportsNoBoardFiguresAndItsOwnCounts) {
  test::LockstepRig r(default_sim_rig("direct-sine"));
  r.session().connect();  // waits for a status: 100 ms of rig time
  const std::uint64_t before_ms = r.sim().time_us() / 1000;
  const RigDiagnostics d = r.session().diagnostics();
  EXPECT_EQ(d.step_cycles_max, 0u);  // a host-measured step would not be deterministic
  EXPECT_EQ(d.clock_source, fw::ClockSource::unknown);
  EXPECT_EQ(d.clock_check, fw::ClockVerdict::not_checked);
  EXPECT_EQ(d.clock_hz, 0u);
  EXPECT_EQ(d.serial_overruns, 0u);
  EXPECT_EQ(d.can_overruns, 0u);
  EXPECT_EQ(d.rx_lost, 0u);
  // The rig's uptime is its step time: the first step counts none.
  EXPECT_GE(d.uptime_ms, before_ms - 1);
  EXPECT_LE(d.uptime_ms, r.sim().time_us() / 1000);
}

// A rig played by the test: each sleep of the session's stepped clock hands every frame the
// rig received to `answer` (one thread, no wall clock).
class ScriptedRig {
 public:
  using Answer = std::function<void(drivers::Link&, const msg::diagnostics_get&)>;
  explicit ScriptedRig(Answer answer) : clock_(this), answer_(std::move(answer)) {
    auto [h, r] = drivers::make_loopback_pair();
    rig_ = std::move(r);
    SessionOptions o;
    o.clock = &clock_;
    session_ = std::make_unique<Session>(std::move(h), o);
  }
  Session& session() { return *session_; }
  int requests() const { return requests_; }

 private:
  class StepClock final : public Clock {
   public:
    explicit StepClock(ScriptedRig* rig) : rig_(rig) {}
    time_point now() const override { return t_; }
    void sleep_until(time_point t) override {
      if (t > t_) t_ = t;
      rig_->serve();
    }
    bool stepped() const override { return true; }

   private:
    ScriptedRig* rig_;
    time_point t_{};
  };
  void serve() {
    while (auto f = rig_->receive(0us)) {
      msg::diagnostics_get g{};
      if (proto::decode(*f, g) == proto::Reject::ok) {
        ++requests_;
        answer_(*rig_, g);
      }
    }
  }
  StepClock clock_;
  Answer answer_;
  std::unique_ptr<drivers::LoopbackLink> rig_;
  std::unique_ptr<Session> session_;
  int requests_ = 0;
};

void reply(drivers::Link& l, std::uint8_t token, std::uint32_t base) {
  l.send(proto::encode(msg::diagnostics_timing{token, base + 1, base + 2}));
  l.send(proto::encode(msg::diagnostics_clock{token, 3, 1, base + 3}));
  l.send(proto::encode(msg::diagnostics_links{token, base + 4, 5, 6}));
}

TEST(Diagnostics, RepliesOfAnotherTokenAreNotMixedIn) {
  ScriptedRig rig([](drivers::Link& l, const msg::diagnostics_get& g) {
    reply(l, static_cast<std::uint8_t>(g.token - 1), 1000);  // a late answer to an older request
    reply(l, g.token, 2000);
  });
  const RigDiagnostics d = rig.session().diagnostics();
  EXPECT_EQ(d.step_cycles_max, 2001u);
  EXPECT_EQ(d.uptime_ms, 2002u);
  EXPECT_EQ(d.clock_source, fw::ClockSource::hse_pll);
  EXPECT_EQ(d.clock_check, fw::ClockVerdict::ok);
  EXPECT_EQ(d.clock_hz, 2003u);
  EXPECT_EQ(d.rx_lost, 2004u);
  EXPECT_EQ(d.serial_overruns, 5u);
  EXPECT_EQ(d.can_overruns, 6u);
  EXPECT_EQ(rig.requests(), 1);
  // A second call asks again, with a new token.
  EXPECT_EQ(rig.session().diagnostics().step_cycles_max, 2001u);
  EXPECT_EQ(rig.requests(), 2);
}

TEST(Diagnostics, AFirmwareWithoutItRefusesWithUnknownId) {
  ScriptedRig rig([](drivers::Link& l, const msg::diagnostics_get&) {
    msg::event e{};
    e.code = static_cast<std::uint8_t>(proto::EventCode::frame_rejected);
    e.arg = static_cast<std::uint8_t>(proto::Reject::unknown_id);
    e.value = static_cast<std::uint16_t>(proto::MessageId::diagnostics_get);
    l.send(proto::encode(e));
  });
  try {
    rig.session().diagnostics();
    FAIL() << "diagnostics from a rig that refused them";
  } catch (const SessionError& e) {
    EXPECT_STREQ(e.what(), "rig refused diagnostics: unknown-id");
  }
  EXPECT_EQ(rig.requests(), 1);  // a refusal is not retried
}

TEST(Diagnostics, AnIncompleteAnswerIsNoAnswer) {
  ScriptedRig rig([](drivers::Link& l, const msg::diagnostics_get& g) {
    l.send(proto::encode(msg::diagnostics_timing{g.token, 1, 2}));
    l.send(proto::encode(msg::diagnostics_clock{g.token, 0, 0, 0}));
  });
  try {
    rig.session().diagnostics();
    FAIL() << "diagnostics without their third frame";
  } catch (const SessionError& e) {
    EXPECT_STREQ(e.what(), "no answer from the rig to diagnostics");
  }
  EXPECT_EQ(rig.requests(), 3);  // SessionOptions::attempts
}

TEST(RigStatusLines, EveryFigureInItsLine) {
  RigStatus s;
  s.state = proto::State::fault;
  s.fault = proto::FaultCode::clock_mismatch;
  s.flags = 1 | 128;
  s.rx_frames = 300;
  s.rx_errors = 2;
  RigDiagnostics d;
  d.step_cycles_max = 16800;  // 100 us at 168 MHz
  d.uptime_ms = 61234;
  d.clock_source = fw::ClockSource::hse_pll;
  d.clock_check = fw::ClockVerdict::mismatch;
  d.clock_hz = 168000000;
  d.rx_lost = 3;
  d.serial_overruns = 2;
  d.can_overruns = 1;
  EXPECT_EQ(status_lines(7, 1000, s, d),
            (std::vector<std::string>{
                "rig 7, tick 1000 us", "state: fault, fault clock_mismatch",
                "e-stop: released, settling (arm refused for 20 ms)",
                "flags: limits valid, e-stop holds", "frames: 300 received, 2 rejected (16-bit counters)",
                "uptime: 61.234 s", "worst step: 16800 cycles (100 us)",
                "clock: PLL from HSE at 168.000000 MHz, MISMATCH (fault clock_mismatch)",
                "lost on receive: 3 frames (serial overruns 2, CAN overruns 1)"}));
  EXPECT_EQ(estop_text(8 | 128), "demanded (pressed, or the circuit open)");
  EXPECT_EQ(estop_text(0), "released");
}

}  // namespace
}  // namespace orni::rig
