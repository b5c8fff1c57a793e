// States and transitions: arm, disarm, clear, and every refusal with its Reject.
#include <gtest/gtest.h>

#include "harness.hpp"

namespace orni::fw::test {
namespace {

using E = proto::EventCode;

TEST(FirmwareControl, IdleDoesNotPulse) {
  Rig rig;
  rig.ready();
  rig.tick(3);
  for (int ch = 0; ch < 3; ++ch) {
    for (std::uint16_t p : rig.pulses(ch)) EXPECT_EQ(p, kNoPulse);
  }
}

TEST(FirmwareControl, ArmHoldsRestDisarmStopsPulsing) {
  Rig rig;
  rig.ready();
  const std::size_t m = rig.mark();
  rig.arm();
  EXPECT_EQ(rig.core().state(), State::armed);
  const auto changes = rig.events(E::state_changed, m);
  ASSERT_EQ(changes.size(), 1u);
  EXPECT_EQ(changes[0].arg, 1);
  const auto st = rig.last<msg::status>();
  ASSERT_TRUE(st);
  EXPECT_EQ(st->state, 1);
  EXPECT_EQ(st->flags & 1, 1);  // limits valid

  const std::size_t p = rig.pulse_mark();
  rig.tick(2);
  EXPECT_EQ(rig.pulses(0, p), (std::vector<std::uint16_t>{1500, 1500}));
  EXPECT_EQ(rig.pulses(1, p), (std::vector<std::uint16_t>{1400, 1400}));
  EXPECT_EQ(rig.pulses(2, p), (std::vector<std::uint16_t>{1500, 1500}));

  rig.arm();  // already armed: nothing happens, nothing is refused
  EXPECT_EQ(rig.last_reject(m), Reject::ok);

  rig.control(2);
  EXPECT_EQ(rig.core().state(), State::idle);
  const std::size_t q = rig.pulse_mark();
  rig.tick();
  EXPECT_EQ(rig.pulses(0, q), (std::vector<std::uint16_t>{0}));
}

TEST(FirmwareControl, ArmWithoutLimitsIsRefused) {
  Rig rig;
  rig.loadcell_on();
  rig.heartbeat();
  rig.tick();
  const std::size_t m = rig.mark();
  rig.arm();
  EXPECT_EQ(rig.last_reject(m), Reject::no_limits);
  EXPECT_EQ(rig.core().state(), State::idle);
  EXPECT_EQ(rig.core().rx_errors(), 1);
}

TEST(FirmwareControl, ArmWithoutHeartbeatIsRefused) {
  Rig rig;
  rig.settle_estop();
  rig.configure();
  rig.loadcell_on();
  rig.tick();
  const std::size_t m = rig.mark();
  rig.arm();
  EXPECT_EQ(rig.last_reject(m), Reject::not_ready);
  EXPECT_EQ(rig.core().state(), State::idle);
}

TEST(FirmwareControl, ArmNeedsAFreshHeartbeat) {
  {
    Rig rig;
    rig.ready();        // heartbeat at t = 0, now 1 ms
    rig.tick(199);      // t = 200 ms: age == timeout, still alive
    rig.arm();
    EXPECT_EQ(rig.core().state(), State::armed);
  }
  {
    Rig rig;
    rig.ready();
    rig.tick(200);      // t = 201 ms: too old
    const std::size_t m = rig.mark();
    rig.arm();
    EXPECT_EQ(rig.last_reject(m), Reject::not_ready);
    EXPECT_EQ(rig.core().state(), State::idle);
  }
}

TEST(FirmwareControl, ArmWithoutLoadCellIsRefused) {
  Rig rig;
  rig.settle_estop();
  rig.configure();
  rig.heartbeat();
  rig.tick();
  const std::size_t m = rig.mark();
  rig.arm();
  EXPECT_EQ(rig.last_reject(m), Reject::not_ready);
  // A load cell that stopped more than two sample periods ago does not count either.
  rig.loadcell_on();
  rig.tick();
  rig.loadcell_off();
  rig.tick(3);
  rig.arm();
  EXPECT_EQ(rig.last_reject(m), Reject::not_ready);
  rig.loadcell_on();
  rig.tick();
  rig.arm();
  EXPECT_EQ(rig.core().state(), State::armed);
}

TEST(FirmwareControl, BadKeyIsRefusedForEveryOp) {
  Rig rig;
  rig.ready();
  for (int op : {1, 2, 3}) {
    const std::size_t m = rig.mark();
    rig.control(static_cast<std::uint8_t>(op), 0x5A);
    EXPECT_EQ(rig.last_reject(m), Reject::bad_key) << int(op);
    EXPECT_EQ(rig.core().state(), State::idle);
  }
  rig.arm();
  const std::size_t m = rig.mark();
  rig.control(2, 0);
  EXPECT_EQ(rig.last_reject(m), Reject::bad_key);
  EXPECT_EQ(rig.core().state(), State::armed);
}

TEST(FirmwareControl, OutOfRangeOpIsRejectedByTheCodec) {
  Rig rig;
  rig.ready();
  const std::size_t m = rig.mark();
  rig.control(6);
  EXPECT_EQ(rig.last_reject(m), Reject::out_of_range);
  rig.control(0);
  EXPECT_EQ(rig.last_reject(m), Reject::out_of_range);
}

TEST(FirmwareControl, ClearOnlyInFault) {
  Rig rig;
  rig.ready();
  const std::size_t m = rig.mark();
  rig.control(3);
  EXPECT_EQ(rig.last_reject(m), Reject::wrong_state);
}

TEST(FirmwareControl, FaultRefusesArmAndDisarmUntilCleared) {
  Rig rig;
  rig.ready();
  msg::estop e;
  e.reason = 9;
  rig.send(e);
  ASSERT_EQ(rig.core().state(), State::fault);
  std::size_t m = rig.mark();
  rig.arm();
  EXPECT_EQ(rig.last_reject(m), Reject::faulted);
  m = rig.mark();
  rig.control(2);
  EXPECT_EQ(rig.last_reject(m), Reject::faulted);
  EXPECT_EQ(rig.core().state(), State::fault);
  rig.control(3);  // an e-stop message is gone once received
  EXPECT_EQ(rig.core().state(), State::idle);
  EXPECT_EQ(rig.core().fault_code(), FaultCode::none);
  rig.arm();
  EXPECT_EQ(rig.core().state(), State::armed);
}

TEST(FirmwareControl, ClearRefusedWhileEstopInputHeld) {
  Rig rig;
  rig.ready();
  rig.fake().estop = true;
  rig.tick();
  ASSERT_EQ(rig.core().state(), State::fault);
  EXPECT_EQ(rig.core().fault_code(), FaultCode::estop_input);
  const std::size_t m = rig.mark();
  rig.control(3);
  EXPECT_EQ(rig.last_reject(m), Reject::faulted);
  EXPECT_EQ(rig.core().state(), State::fault);
  // Released: refused until it has read "no stop" for the debounce time (test_estop.cpp).
  rig.fake().estop = false;
  rig.control(3);
  EXPECT_EQ(rig.core().state(), State::fault);
  rig.tick(1 + static_cast<int>(kEstopDebounceUs / 1000));
  rig.control(3);
  EXPECT_EQ(rig.core().state(), State::idle);
  // And pressed again between ticks: the input is read at the clear itself, so the clear of
  // another fault is still refused, and the press escalates it at once.
  rig.send(msg::estop{});
  rig.fake().estop = true;
  rig.control(3);
  EXPECT_EQ(rig.core().state(), State::fault);
  EXPECT_EQ(rig.core().fault_code(), FaultCode::estop_message);  // both cut: the first kept
}

TEST(FirmwareControl, ArmRefusedWhileEstopInputHeldBetweenTicks) {
  Rig rig;
  rig.ready();
  rig.fake().estop = true;
  const std::size_t m = rig.mark();
  rig.arm();
  EXPECT_EQ(rig.last_reject(m), Reject::faulted);
  // The arm's own read latched it, without waiting for the next tick.
  EXPECT_EQ(rig.core().state(), State::fault);
  EXPECT_EQ(rig.core().fault_code(), FaultCode::estop_input);
}

TEST(FirmwareControl, RunRefusals) {
  Rig rig;
  rig.ready();
  std::size_t m = rig.mark();
  rig.send(run_msg(1));
  EXPECT_EQ(rig.last_reject(m), Reject::wrong_state);  // idle
  rig.arm();
  m = rig.mark();
  rig.send(run_msg(1));
  EXPECT_EQ(rig.last_reject(m), Reject::no_table);
  EXPECT_EQ(rig.core().state(), State::armed);
  ASSERT_EQ(rig.upload({{1500, 1400, 1500}, {1550, 1400, 1500}}).result, 0);
  rig.send(run_msg(100));
  EXPECT_EQ(rig.core().state(), State::running);
  m = rig.mark();
  rig.send(run_msg(1));
  EXPECT_EQ(rig.last_reject(m), Reject::wrong_state);  // already running
  rig.send(msg::estop{});
  m = rig.mark();
  rig.send(run_msg(1));
  EXPECT_EQ(rig.last_reject(m), Reject::faulted);
  // run.cycles 0 is outside the catalogue range
  rig.control(3);
  rig.arm();
  m = rig.mark();
  rig.send(run_msg(0));
  EXPECT_EQ(rig.last_reject(m), Reject::out_of_range);
}

TEST(FirmwareControl, DisarmWhileRunningStopsPulsing) {
  Rig rig;
  armed(rig);
  ASSERT_EQ(rig.upload({{1500, 1400, 1500}, {1550, 1400, 1500}}).result, 0);
  rig.send(run_msg(100));
  rig.tick(3);
  rig.control(2);
  EXPECT_EQ(rig.core().state(), State::idle);
  const std::size_t p = rig.pulse_mark();
  rig.tick();
  EXPECT_EQ(rig.pulses(0, p), (std::vector<std::uint16_t>{0}));
}

TEST(FirmwareControl, TareRefusedWhileRunning) {
  Rig rig;
  armed(rig);
  ASSERT_EQ(rig.upload({{1500, 1400, 1500}, {1550, 1400, 1500}}).result, 0);
  rig.send(run_msg(100));
  const std::size_t m = rig.mark();
  msg::tare t;
  t.samples = 10;
  rig.send(t);
  EXPECT_EQ(rig.last_reject(m), Reject::wrong_state);
}

TEST(FirmwareControl, StopOutsideRunningIsHarmless) {
  Rig rig;
  rig.ready();
  const std::size_t m = rig.mark();
  rig.send(msg::stop{});
  EXPECT_EQ(rig.last_reject(m), Reject::ok);
  EXPECT_EQ(rig.core().state(), State::idle);
}

TEST(FirmwareFrames, RejectedFramesAreCountedAndReported) {
  Rig rig;
  proto::Frame f;
  f.id = 0x7FF;
  f.dlc = 2;
  std::size_t m = rig.mark();
  rig.ingest(f);
  auto ev = rig.events(E::frame_rejected, m);
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_EQ(ev[0].arg, static_cast<std::uint8_t>(Reject::unknown_id));
  EXPECT_EQ(ev[0].value, 0x7FF);
  // The rig's own messages are not for it.
  rig.send(msg::status{});
  EXPECT_EQ(rig.last_reject(m), Reject::unknown_id);
  // Wrong length.
  proto::Frame c = proto::encode(msg::control{1, proto::kControlKey});
  c.dlc = 1;
  m = rig.mark();
  rig.ingest(c);
  EXPECT_EQ(rig.last_reject(m), Reject::bad_length);
  EXPECT_EQ(rig.core().rx_frames(), 3);
  EXPECT_EQ(rig.core().rx_errors(), 3);
  rig.tick();
  rig.tick(100);
  const auto st = rig.last<msg::status>();
  ASSERT_TRUE(st);
  EXPECT_EQ(st->rx_frames, 3);
  EXPECT_EQ(st->rx_errors, 3);
}

TEST(FirmwareFrames, StatusEvery100ms) {
  Rig rig;
  rig.tick();  // first step: the clock starts
  const std::size_t m = rig.mark();
  rig.tick(1000);
  const auto st = rig.sent<msg::status>(m);
  EXPECT_EQ(st.size(), 10u);
  for (const auto& s : st) {
    EXPECT_EQ(s.state, 0);
    EXPECT_EQ(s.protocol_version, proto::kProtocolVersion);
  }
  std::vector<std::uint32_t> times;
  for (std::size_t i = m; i < rig.fake().frames.size(); ++i) {
    if (rig.fake().frames[i].frame.id == static_cast<std::uint16_t>(proto::MessageId::status)) {
      times.push_back(rig.fake().frames[i].t_us);
    }
  }
  for (std::size_t i = 1; i < times.size(); ++i) EXPECT_EQ(times[i] - times[i - 1], 100000u);
}

TEST(FirmwareFrames, StatusFlags) {
  Rig rig;
  armed(rig);
  ASSERT_EQ(rig.upload({{1500, 1400, 1500}, {1550, 1400, 1500}}).result, 0);
  msg::tare t;
  t.samples = 1;
  rig.send(t);
  rig.tick();
  rig.fake().estop = true;
  rig.tick();
  const auto st = rig.last<msg::status>();
  ASSERT_TRUE(st);
  EXPECT_EQ(st->state, 3);
  EXPECT_EQ(st->fault_code, static_cast<std::uint8_t>(FaultCode::estop_input));
  EXPECT_EQ(st->flags, 1 | 2 | 4 | 8 | 128);
}

TEST(FirmwareJog, MovesOneChannelAtTheJogSpeed) {
  Rig rig;
  armed(rig);
  msg::jog j;
  j.channel = 0;
  j.target_pulse_us = 1800;
  j.speed_us_per_s = 10000;  // 10 us per tick
  const std::size_t m = rig.mark();
  const std::size_t p = rig.pulse_mark();
  rig.send(j);
  rig.tick(31);
  const auto ch0 = rig.pulses(0, p);
  ASSERT_EQ(ch0.size(), 31u);
  for (std::size_t i = 0; i < 30; ++i) EXPECT_EQ(ch0[i], 1510 + 10 * i);
  EXPECT_EQ(ch0[30], 1800);
  for (std::uint16_t v : rig.pulses(1, p)) EXPECT_EQ(v, 1400);
  const auto done = rig.events(E::jog_done, m);
  ASSERT_EQ(done.size(), 1u);
  EXPECT_EQ(done[0].arg, 0);
}

TEST(FirmwareJog, SpeedCappedByTheSlewLimit) {
  Rig rig;
  armed(rig);
  msg::jog j;
  j.channel = 1;  // 50000 us/s: 50 us per tick
  j.target_pulse_us = 1600;
  j.speed_us_per_s = 65535;
  const std::size_t p = rig.pulse_mark();
  rig.send(j);
  rig.tick(5);
  EXPECT_EQ(rig.pulses(1, p), (std::vector<std::uint16_t>{1450, 1500, 1550, 1600, 1600}));
}

TEST(FirmwareJog, Refusals) {
  Rig rig;
  rig.ready();
  msg::jog j;
  j.channel = 1;
  j.target_pulse_us = 1500;
  j.speed_us_per_s = 100;
  std::size_t m = rig.mark();
  rig.send(j);
  EXPECT_EQ(rig.last_reject(m), Reject::wrong_state);  // idle
  rig.arm();
  j.target_pulse_us = 1950;  // channel 1 max is 1900
  m = rig.mark();
  rig.send(j);
  EXPECT_EQ(rig.last_reject(m), Reject::out_of_range);
  j.target_pulse_us = 1099;
  rig.send(j);
  EXPECT_EQ(rig.last_reject(m), Reject::out_of_range);
  j.channel = 3;
  j.target_pulse_us = 1500;
  rig.send(j);
  EXPECT_EQ(rig.last_reject(m), Reject::out_of_range);  // catalogue: channel 0..2
}

TEST(FirmwareJog, StopHoldsWhereItIs) {
  Rig rig;
  armed(rig);
  msg::jog j;
  j.channel = 0;
  j.target_pulse_us = 1800;
  j.speed_us_per_s = 10000;
  rig.send(j);
  rig.tick(5);
  rig.send(msg::stop{});
  const std::size_t p = rig.pulse_mark();
  rig.tick(5);
  for (std::uint16_t v : rig.pulses(0, p)) EXPECT_EQ(v, 1550);
}

}  // namespace
}  // namespace orni::fw::test
