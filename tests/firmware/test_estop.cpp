// The fail-safe, debounced e-stop input: a demand cuts at the read that sees it; a release counts
// only after kEstopDebounceUs of steps that all read "no stop" (each counting at most a tick),
// from start-up too. Adversarial: bounces, re-presses inside the window, arm and clear frames
// between bounces, late steps, the circuit opening mid-run.
#include <gtest/gtest.h>

#include <cstdint>
#include <random>

#include "harness.hpp"

namespace orni::fw::test {
namespace {

constexpr std::uint8_t kFlagEstop = 8, kFlagEstopHeld = 128;
constexpr int kDebounceTicks = static_cast<int>(kEstopDebounceUs / 1000);  // at the 1 ms tick

// Configured, load cell on, heartbeat fresh, but the e-stop not settled: nothing ticked yet.
void unsettled(Rig& rig) {
  rig.configure();
  rig.loadcell_on();
  rig.heartbeat();
}

std::uint8_t status_flags(Rig& rig) {
  const std::size_t m = rig.mark();
  rig.tick(100);  // a periodic status
  const auto st = rig.sent<msg::status>(m);
  EXPECT_FALSE(st.empty());
  return st.empty() ? 0 : st.back().flags;
}

TEST(FirmwareEstop, StartUpHoldsTheRigForTheDebounceTime) {
  Rig rig;
  unsettled(rig);
  EXPECT_TRUE(rig.core().estop_held());
  // The first step measures nothing (no time has passed); then 20 ticks of "no stop".
  rig.tick(1 + kDebounceTicks - 1);
  std::size_t m = rig.mark();
  rig.arm();
  EXPECT_EQ(rig.last_reject(m), Reject::faulted);
  EXPECT_EQ(rig.core().state(), State::idle);  // nothing was demanded: no fault
  rig.tick();
  EXPECT_FALSE(rig.core().estop_held());
  m = rig.mark();
  rig.arm();
  EXPECT_EQ(rig.last_reject(m), Reject::ok);
  EXPECT_EQ(rig.core().state(), State::armed);
}

TEST(FirmwareEstop, StatusCarriesTheInputAndTheHold) {
  Rig rig;
  unsettled(rig);
  rig.tick();
  // Pressed: demanded and held, in the status sent at the state change.
  std::size_t m = rig.mark();
  rig.fake().estop = true;
  rig.tick();
  auto st = rig.sent<msg::status>(m);
  ASSERT_EQ(st.size(), 1u);
  EXPECT_EQ(st[0].flags & (kFlagEstop | kFlagEstopHeld), kFlagEstop | kFlagEstopHeld);
  // Released five ticks ago: held, not demanded (calibration mode answers with a status).
  rig.fake().estop = false;
  rig.tick(5);
  m = rig.mark();
  rig.control(4);
  st = rig.sent<msg::status>(m);
  ASSERT_EQ(st.size(), 1u);
  EXPECT_EQ(st[0].flags & (kFlagEstop | kFlagEstopHeld), kFlagEstopHeld);
  rig.control(5);
  // Released for good: neither, in the periodic status.
  EXPECT_EQ(status_flags(rig) & (kFlagEstop | kFlagEstopHeld), 0);
}

TEST(FirmwareEstop, TheCircuitOpeningMidRunCutsAtThatStep) {
  Rig rig;
  armed(rig);
  ASSERT_EQ(rig.upload({{1500, 1400, 1500}, {1600, 1450, 1700}}).result, 0);
  rig.send(run_msg(1000));
  tick_hb(rig, 30);
  ASSERT_EQ(rig.core().state(), State::running);
  const std::size_t m = rig.mark();
  const std::size_t p = rig.pulse_mark();
  rig.fake().estop = true;  // NC circuit open: the board reads a demand
  rig.tick();
  EXPECT_EQ(rig.core().state(), State::fault);
  EXPECT_EQ(rig.core().fault_code(), FaultCode::estop_input);
  for (int ch = 0; ch < 3; ++ch) {
    const auto v = rig.pulses(ch, p);
    ASSERT_FALSE(v.empty());
    for (std::uint16_t x : v) EXPECT_EQ(x, 0);
  }
  const auto f = rig.sent<msg::fault>(m);
  ASSERT_EQ(f.size(), 1u);
  EXPECT_EQ(f[0].state, static_cast<std::uint8_t>(State::running));
  EXPECT_EQ(f[0].value, 1);
  // The circuit closes again a tick later: still cut, the clear waits for the debounce.
  rig.fake().estop = false;
  rig.tick();
  for (int ch = 0; ch < 3; ++ch) {
    for (std::uint16_t x : rig.pulses(ch, p)) EXPECT_EQ(x, 0);
  }
  const std::size_t m2 = rig.mark();
  rig.control(3);
  EXPECT_EQ(rig.last_reject(m2), Reject::faulted);
}

// Released at one step; each of the next steps adds a tick of "no stop". The clear is refused
// until exactly kDebounceTicks steps after the first quiet read, then taken.
TEST(FirmwareEstop, ClearIsRefusedUntilTheDebounceTimeHasPassed) {
  Rig rig;
  rig.ready();
  rig.fake().estop = true;
  rig.tick();
  ASSERT_EQ(rig.core().fault_code(), FaultCode::estop_input);
  rig.fake().estop = false;
  rig.tick();  // the first quiet read counts nothing
  for (int i = 1; i < kDebounceTicks; ++i) {
    rig.tick();
    if (i % 5 == 0) rig.heartbeat();
    const std::size_t m = rig.mark();
    rig.control(3);
    ASSERT_EQ(rig.last_reject(m), Reject::faulted) << "after " << i << " quiet ticks";
    ASSERT_EQ(rig.core().state(), State::fault);
  }
  rig.tick();
  rig.control(3);
  EXPECT_EQ(rig.core().state(), State::idle);
  rig.arm();
  EXPECT_EQ(rig.core().state(), State::armed);
}

TEST(FirmwareEstop, ARepressInsideTheWindowRestartsTheCount) {
  Rig rig;
  rig.ready();
  rig.fake().estop = true;
  rig.tick();
  rig.fake().estop = false;
  rig.tick(1 + kDebounceTicks - 2);  // one tick short
  const std::size_t m = rig.mark();
  rig.fake().estop = true;  // a re-press, seen by one step
  rig.tick();
  rig.fake().estop = false;
  EXPECT_TRUE(rig.sent<msg::fault>(m).empty());  // already cut: no second fault
  rig.tick(1 + kDebounceTicks - 1);
  rig.heartbeat();
  std::size_t mm = rig.mark();
  rig.control(3);
  EXPECT_EQ(rig.last_reject(mm), Reject::faulted);
  rig.tick();
  mm = rig.mark();
  rig.control(3);
  EXPECT_EQ(rig.last_reject(mm), Reject::ok);
  EXPECT_EQ(rig.core().state(), State::idle);
}

// A late step (50 ms) counts one tick: the release is measured in reads, not in clock jumps.
TEST(FirmwareEstop, ALateStepCountsOneTick) {
  Rig rig;
  rig.ready();
  rig.fake().estop = true;
  rig.tick();
  rig.fake().estop = false;
  rig.tick();
  rig.step_by(50000);
  rig.heartbeat();
  std::size_t m = rig.mark();
  rig.control(3);
  EXPECT_EQ(rig.last_reject(m), Reject::faulted);
  rig.tick(kDebounceTicks - 2);
  m = rig.mark();
  rig.control(3);
  EXPECT_EQ(rig.last_reject(m), Reject::faulted);
  rig.tick();
  rig.control(3);
  EXPECT_EQ(rig.core().state(), State::idle);
}

// Reads made by arm and clear themselves count nothing towards the release: a hundred clears
// between two steps do not buy it, and a demand they see latches at once.
TEST(FirmwareEstop, ArmAndClearReadsNeitherReleaseNorMissADemand) {
  Rig rig;
  rig.ready();
  rig.fake().estop = true;
  const std::size_t p = rig.pulse_mark();
  std::size_t m = rig.mark();
  rig.arm();  // pressed between ticks: refused and latched now, not at the next tick
  EXPECT_EQ(rig.last_reject(m), Reject::faulted);
  EXPECT_EQ(rig.core().state(), State::fault);
  EXPECT_EQ(rig.core().fault_code(), FaultCode::estop_input);
  EXPECT_EQ(rig.sent<msg::fault>(m).size(), 1u);
  rig.fake().estop = false;  // released before any step saw it
  rig.tick();
  for (int i = 0; i < 100; ++i) {
    m = rig.mark();
    rig.control(3);
    ASSERT_EQ(rig.last_reject(m), Reject::faulted);
  }
  for (int ch = 0; ch < 3; ++ch) {
    for (std::uint16_t v : rig.pulses(ch, p)) EXPECT_EQ(v, 0);
  }
}

// A contact bouncing at random, never quiet for the debounce time, with arm and clear frames
// between the reads at random: the rig never leaves the fault and never drives a servo.
TEST(FirmwareEstop, ABouncingContactNeverLetsTheRigArm) {
  std::mt19937 rng(19);
  for (int trial = 0; trial < 20; ++trial) {
    Rig rig;
    rig.ready();
    rig.fake().estop = true;
    rig.tick();
    const std::size_t p = rig.pulse_mark();
    for (int burst = 0; burst < 40; ++burst) {
      // Quiet for 0..19 reads, then bouncing (pressed) for 1..3 reads.
      const int quiet = std::uniform_int_distribution<int>(0, kDebounceTicks - 1)(rng);
      const int bounce = std::uniform_int_distribution<int>(1, 3)(rng);
      for (int i = 0; i < quiet + bounce; ++i) {
        rig.fake().estop = i >= quiet;
        if (i % 4 == 0) rig.heartbeat();
        const int frames = std::uniform_int_distribution<int>(0, 3)(rng);
        for (int k = 0; k < frames; ++k) rig.control(k % 2 == 0 ? 3 : 1);
        rig.tick();
        ASSERT_EQ(rig.core().state(), State::fault) << "trial " << trial << " burst " << burst;
      }
    }
    for (int ch = 0; ch < 3; ++ch) {
      for (std::uint16_t v : rig.pulses(ch, p)) ASSERT_EQ(v, 0);
    }
    // Then a clean release of the full time: the clear and the arm are taken.
    rig.fake().estop = false;
    rig.tick(1 + kDebounceTicks);
    rig.heartbeat();
    rig.control(3);
    rig.arm();
    EXPECT_EQ(rig.core().state(), State::armed);
  }
}

TEST(FirmwareEstop, NoInputNeverHolds) {
  FakeHal fake;
  Hal h = fake.hal();
  h.estop_input = nullptr;
  Core core(h, Identity{1, 1000});
  EXPECT_FALSE(core.estop_held());
  core.step(0);
  EXPECT_FALSE(core.estop_held());
  EXPECT_FALSE(core.estop_demanded());
}

}  // namespace
}  // namespace orni::fw::test
