// What the board tells the core about itself: the boot clock check (Hal::clock_check, fault
// clock_mismatch) and the diagnostics message (Hal::board_diagnostics and the core's counts).
#include <gtest/gtest.h>

#include <cstdint>

#include "harness.hpp"

namespace orni::fw::test {
namespace {

FakeHal with_clock(bool ok, bool checked = true) {
  FakeHal f;
  f.clock = ClockCheck{ClockSource::hse_pll, 168000000, ok ? 168000000u : 252000000u, ok};
  f.clock_checked = checked;
  return f;
}

msg::diagnostics_get diag(std::uint8_t token) { return msg::diagnostics_get{.token = token}; }

// A 12 MHz crystal on a board defined for 8 MHz: SYSCLK 252 MHz where 168 was promised.
TEST(FirmwareClock, AWrongCrystalLatchesClockMismatchForGood) {
  Rig rig(with_clock(false));
  EXPECT_EQ(rig.core().state(), State::fault);
  EXPECT_EQ(rig.core().fault_code(), FaultCode::clock_mismatch);
  EXPECT_EQ(rig.core().clock_verdict(), ClockVerdict::mismatch);
  EXPECT_TRUE(rig.fake().frames.empty());  // nothing sent from the constructor
  rig.tick();
  // Announced at the first step, once.
  const auto f = rig.sent<msg::fault>();
  ASSERT_EQ(f.size(), 1u);
  EXPECT_EQ(f[0].code, static_cast<std::uint8_t>(FaultCode::clock_mismatch));
  EXPECT_EQ(f[0].state, static_cast<std::uint8_t>(State::idle));
  EXPECT_EQ(f[0].channel, kNone);
  EXPECT_EQ(f[0].value, 252000000);
  // Configured, heartbeats and load cell alive: arm and clear are refused, whatever comes.
  rig.ready();
  for (int i = 0; i < 5; ++i) {
    std::size_t m = rig.mark();
    rig.arm();
    EXPECT_EQ(rig.last_reject(m), Reject::faulted);
    m = rig.mark();
    rig.control(3);
    EXPECT_EQ(rig.last_reject(m), Reject::faulted);
    rig.send(msg::estop{});  // an e-stop does not replace it (both cut)
    tick_hb(rig, 150);
  }
  EXPECT_EQ(rig.core().state(), State::fault);
  EXPECT_EQ(rig.core().fault_code(), FaultCode::clock_mismatch);
  EXPECT_EQ(rig.sent<msg::fault>().size(), 1u);
  const auto st = rig.last<msg::status>();
  ASSERT_TRUE(st);
  EXPECT_EQ(st->state, static_cast<std::uint8_t>(State::fault));
  EXPECT_EQ(st->fault_code, static_cast<std::uint8_t>(FaultCode::clock_mismatch));
  for (const auto& p : rig.fake().pulses) ASSERT_EQ(p.pulse_us, 0);
}

TEST(FirmwareClock, ARightClockOrNoCheckIsNormal) {
  struct Case {
    FakeHal fake;
    ClockVerdict verdict;
  };
  Case cases[] = {{with_clock(true), ClockVerdict::ok},
                  {with_clock(false, /*checked=*/false), ClockVerdict::not_checked},
                  {FakeHal{}, ClockVerdict::not_checked}};
  for (Case& c : cases) {
    Rig rig(c.fake);
    EXPECT_EQ(rig.core().state(), State::idle);
    EXPECT_EQ(rig.core().clock_verdict(), c.verdict);
    armed(rig);
    EXPECT_EQ(rig.core().state(), State::armed);
    EXPECT_TRUE(rig.sent<msg::fault>().empty());
  }
}

TEST(FirmwareDiagnostics, TheBoardsFiguresAndTheCoresOwnInThreeFrames) {
  FakeHal f = with_clock(true);
  f.board = BoardDiagnostics{12345, 7, 3, ClockSource::hse_pll, 167998000};
  f.rx_lost = 9;
  Rig rig(f);
  rig.tick(1 + 1234);  // uptime 1.234 s
  rig.step_by(500);    // and half a tick
  const std::size_t m = rig.mark();
  rig.send(diag(0x5A));
  ASSERT_EQ(rig.fake().frames.size(), m + 3);
  EXPECT_EQ(rig.fake().frames[m].frame.id, 0x231);
  EXPECT_EQ(rig.fake().frames[m + 1].frame.id, 0x232);
  EXPECT_EQ(rig.fake().frames[m + 2].frame.id, 0x233);
  EXPECT_EQ(rig.sent<msg::diagnostics_timing>(m).at(0),
            (msg::diagnostics_timing{.token = 0x5A, .step_cycles_max = 12345, .uptime_ms = 1234}));
  EXPECT_EQ(rig.sent<msg::diagnostics_clock>(m).at(0),
            (msg::diagnostics_clock{.token = 0x5A, .clock_source = 3, .clock_check = 1,
                                    .clock_hz = 167998000}));
  EXPECT_EQ(rig.sent<msg::diagnostics_links>(m).at(0),
            (msg::diagnostics_links{.token = 0x5A, .rx_lost = 9, .serial_overruns = 7,
                                    .can_overruns = 3}));
  EXPECT_EQ(rig.core().rx_errors(), 0);
}

TEST(FirmwareDiagnostics, CountsSaturateAndAnUnknownSourceReadsUnknown) {
  FakeHal f;
  f.board = BoardDiagnostics{0x01000000u, 70000, 65536, static_cast<ClockSource>(9), 1};
  f.rx_lost = 0x01000005u;
  Rig rig(f);
  const std::size_t m = rig.mark();
  rig.send(diag(1));
  EXPECT_EQ(rig.sent<msg::diagnostics_timing>(m).at(0).step_cycles_max, 0xFFFFFFu);
  EXPECT_EQ(rig.sent<msg::diagnostics_clock>(m).at(0),
            (msg::diagnostics_clock{.token = 1, .clock_source = 0, .clock_check = 0, .clock_hz = 1}));
  EXPECT_EQ(rig.sent<msg::diagnostics_links>(m).at(0),
            (msg::diagnostics_links{.token = 1, .rx_lost = 0xFFFFFFu, .serial_overruns = 65535,
                                    .can_overruns = 65535}));
}

TEST(FirmwareDiagnostics, WithoutABoardHookZerosAndTheCoresCounts) {
  Rig rig;
  rig.fake().rx_lost = 4;
  rig.tick(11);
  const std::size_t m = rig.mark();
  rig.send(diag(200));
  EXPECT_EQ(rig.sent<msg::diagnostics_timing>(m).at(0),
            (msg::diagnostics_timing{.token = 200, .step_cycles_max = 0, .uptime_ms = 10}));
  EXPECT_EQ(rig.sent<msg::diagnostics_clock>(m).at(0),
            (msg::diagnostics_clock{.token = 200, .clock_source = 0, .clock_check = 0, .clock_hz = 0}));
  EXPECT_EQ(rig.sent<msg::diagnostics_links>(m).at(0),
            (msg::diagnostics_links{.token = 200, .rx_lost = 4, .serial_overruns = 0,
                                    .can_overruns = 0}));
}

TEST(FirmwareDiagnostics, AnsweredWhileRunningAndInFaultWithoutChangingAnything) {
  Rig rig;
  armed(rig);
  ASSERT_EQ(rig.upload({{1500, 1400, 1500}, {1600, 1450, 1700}}).result, 0);
  rig.send(run_msg(100));
  tick_hb(rig, 20);
  for (State expect : {State::running, State::fault}) {
    ASSERT_EQ(rig.core().state(), expect);
    const std::size_t m = rig.mark();
    rig.send(diag(7));
    EXPECT_EQ(rig.fake().frames.size(), m + 3);
    EXPECT_EQ(rig.core().state(), expect);
    rig.send(msg::estop{});
  }
}

TEST(FirmwareDiagnostics, AMalformedRequestIsRefusedAndNotAnswered) {
  Rig rig;
  proto::Frame f = proto::encode(diag(1));
  f.dlc = 2;
  const std::size_t m = rig.mark();
  rig.ingest(f);
  EXPECT_EQ(rig.last_reject(m), Reject::bad_length);
  EXPECT_TRUE(rig.sent<msg::diagnostics_timing>(m).empty());
  EXPECT_EQ(rig.core().rx_errors(), 1);
}

}  // namespace
}  // namespace orni::fw::test
