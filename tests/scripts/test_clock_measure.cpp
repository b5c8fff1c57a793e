// The clock check's measurement (firmware/mcu/clock_measure.hpp) against a model of TIM11:
// a 16-bit counter at HSI's 16 MHz, an input capture every 248 HSE cycles (HSE_RTC = HSE / 31,
// /8 prescaler), latched into CCR1 with CC1IF, CC1OF when one comes while another waits. Time
// advances by a fixed number of HSI ticks per poll of the flags and per CCR1 read, as the
// polling loop on the MCU takes them. Expected values are hand-computed: ticks per interval
// = 16e6 x 248 / HSE.
#include "firmware/mcu/clock_measure.hpp"

#include <gtest/gtest.h>

#include <cstdint>

namespace {

namespace cm = orni::mcu::clock_measure;

class ModelTim11 {
 public:
  // hse_hz 0: no crystal (never a capture). Captures stop after `captures_until` of them.
  ModelTim11(double hse_hz, std::uint32_t counter_start, std::uint32_t ticks_per_poll,
             std::uint64_t captures_until = ~0ull)
      : period_(hse_hz > 0 ? 16e6 * 248 / hse_hz : 0), start_(counter_start),
        per_poll_(ticks_per_poll), until_(captures_until), next_(period_) {}

  bool captured() { advance(per_poll_); ++polls_; return pending_; }
  std::uint32_t capture() { advance(2); pending_ = false; return latched_; }
  bool overcaptured() const { return over_; }
  void clear_overcapture() { over_ = false; }
  std::uint64_t polls() const { return polls_; }

 private:
  void advance(std::uint32_t ticks) {
    now_ += ticks;
    while (period_ > 0 && count_ < until_ && next_ <= static_cast<double>(now_)) {
      if (pending_) over_ = true;
      latched_ = static_cast<std::uint32_t>(start_ + static_cast<std::uint64_t>(next_)) & 0xFFFFu;
      pending_ = true;
      ++count_;
      next_ += period_;
    }
  }
  double period_;
  std::uint32_t start_, per_poll_;
  std::uint64_t until_, count_ = 0, now_ = 0, polls_ = 0;
  double next_;
  std::uint32_t latched_ = 0;
  bool pending_ = false, over_ = false;
};

TEST(ClockMeasure, MeasuresTheUsualCrystalsToOneTickInTheWhole) {
  // 8 MHz: 496 ticks an interval, 31744 for 64: 253952000 / 31744 = 8000 kHz exactly. The
  // captures latch whole ticks, so the total is off by at most one: HSE / total ticks (0.25 kHz
  // at 8 MHz, 2.7 kHz at 26 MHz, where 64 intervals are 9767.4 ticks), plus the kHz rounding.
  EXPECT_EQ([] { ModelTim11 t(8e6, 0, 5); return cm::hse_khz(t); }(), 8000u);
  for (double hse : {4e6, 8e6, 12e6, 16e6, 25e6, 26e6}) {
    ModelTim11 t(hse, 0, 5);
    const double total_ticks = 16e6 * 248 * 64 / hse;
    EXPECT_NEAR(cm::hse_khz(t), hse / 1000, hse / 1000 / total_ticks + 0.5) << hse;
  }
}

TEST(ClockMeasure, TheCounterWrappingBetweenCapturesChangesNothing) {
  // 4 MHz: 992 ticks an interval, 63488 in all; started 20 ticks before the wrap, the counter
  // wraps inside the first interval and once more near the end.
  for (std::uint32_t start : {0u, 0xFFECu, 0x8000u}) {
    ModelTim11 t(4e6, start, 5);
    EXPECT_EQ(cm::hse_khz(t), 4000u) << start;
  }
}

TEST(ClockMeasure, NoCrystalGivesZeroWithinItsPollBound) {
  ModelTim11 t(0, 0, 5);
  EXPECT_EQ(cm::hse_khz(t), 0u);
  EXPECT_EQ(t.polls(), cm::kCapturePolls);  // one wait for the first capture, then it gives up
}

TEST(ClockMeasure, AnHseThatStopsHalfwayGivesZeroWithinItsPollBound) {
  ModelTim11 t(8e6, 0, 5, 30);  // 30 captures, then nothing
  EXPECT_EQ(cm::hse_khz(t), 0u);
  // 30 captures at ~100 polls each (496 ticks, 5 a poll), then one full wait.
  EXPECT_LE(t.polls(), 30u * 100u + cm::kCapturePolls);
  EXPECT_GE(t.polls(), cm::kCapturePolls);
}

TEST(ClockMeasure, ALostCaptureVoidsTheMeasurement) {
  // Polled every 300 ticks against captures every 152 (26 MHz): captures pile up in CCR1 and
  // CC1OF is set; without the check the intervals would add up to a crystal half as fast.
  ModelTim11 t(26e6, 0, 300);
  EXPECT_EQ(cm::hse_khz(t), 0u);
}

TEST(ClockMeasure, TheToleranceTellsTwelveFromEightMegahertz) {
  EXPECT_FALSE(cm::matches(12000, 8000, 5));  // issue 19: a Feather's crystal, an 8 MHz table
  EXPECT_FALSE(cm::matches(8000, 12000, 5));
  EXPECT_TRUE(cm::matches(8000, 8000, 5));
  EXPECT_TRUE(cm::matches(8400, 8000, 5));   // exactly 5 %
  EXPECT_FALSE(cm::matches(8401, 8000, 5));
  EXPECT_TRUE(cm::matches(7600, 8000, 5));
  EXPECT_FALSE(cm::matches(7599, 8000, 5));
  EXPECT_FALSE(cm::matches(0, 8000, 5));     // nothing measured is never a match
}

}  // namespace
