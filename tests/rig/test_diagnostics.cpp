// Session::diagnostics: against the simulated rig (whose board reports no figures of its own)
// and against a scripted rig on the loopback that answers late, with a stale token first, or
// refuses the request as a firmware without it would.
#include <gtest/gtest.h>

#include <atomic>
#include <thread>

#include "drivers/link.hpp"
#include "rig/rig_status.hpp"
#include "rig/session.hpp"
#include "tests/rig/live_rig.hpp"

namespace orni::rig {
namespace {

using namespace std::chrono_literals;
namespace msg = proto::msg;

TEST(Diagnostics, TheSimulatedRigReportsNoBoardFiguresAndItsOwnCounts) {
  SimRigConfig c = default_sim_rig("direct-sine");
  test::LiveRig r(c);
  r.session().connect();  // waits for a status: at least 100 ms of rig time
  const RigDiagnostics d = r.session().diagnostics();
  EXPECT_EQ(d.step_cycles_max, 0u);  // a host-measured step would not be deterministic
  EXPECT_EQ(d.clock_source, fw::ClockSource::unknown);
  EXPECT_EQ(d.clock_check, fw::ClockVerdict::not_checked);
  EXPECT_EQ(d.clock_hz, 0u);
  EXPECT_EQ(d.serial_overruns, 0u);
  EXPECT_EQ(d.can_overruns, 0u);
  EXPECT_EQ(d.rx_lost, 0u);
  EXPECT_GE(d.uptime_ms, 100u);
}

// A rig played by the test: answers every diagnostics_get it sees with `answer`.
class ScriptedRig {
 public:
  explicit ScriptedRig(std::function<void(drivers::Link&, const msg::diagnostics_get&)> answer)
      : answer_(std::move(answer)) {
    auto [h, r] = drivers::make_loopback_pair();
    rig_ = std::move(r);
    session_ = std::make_unique<Session>(std::move(h));
    thread_ = std::thread([this] {
      while (!stop_.load()) {
        auto f = rig_->receive(5ms);
        msg::diagnostics_get g{};
        if (f && proto::decode(*f, g) == proto::Reject::ok) answer_(*rig_, g);
      }
    });
  }
  ~ScriptedRig() {
    session_.reset();
    stop_.store(true);
    thread_.join();
  }
  Session& session() { return *session_; }

 private:
  std::function<void(drivers::Link&, const msg::diagnostics_get&)> answer_;
  std::unique_ptr<drivers::LoopbackLink> rig_;
  std::unique_ptr<Session> session_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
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
  // A second call asks again, with a new token.
  EXPECT_EQ(rig.session().diagnostics().step_cycles_max, 2001u);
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
