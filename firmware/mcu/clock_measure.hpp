// The measurement of the board's clock check: HSE counted against HSI by TIM11's input capture
// (board.cpp, "clock check", sets TIM11 up), written over an accessor to the timer so that a
// host test can drive it with a model of TIM11 (tests/scripts/test_clock_measure.cpp).
//
// TIM11 counts HSI ticks (16 MHz, APB2 undivided at reset); its CH1 input is HSE_RTC = HSE /
// kRtcPre, captured on every kIcPrescale-th rising edge, so one capture interval is
// kRtcPre x kIcPrescale = 248 HSE cycles (496 HSI ticks at 8 MHz). kIntervals of them give
// HSE = 16 MHz x 248 x kIntervals / ticks. Every wait is bounded (kCapturePolls polls per
// capture): an HSE that stops, or a TIM11 that never captures, gives 0, never a hung boot.
//
// Timer: bool captured()          CC1IF: a capture is waiting in CCR1
//        std::uint32_t capture()  reads CCR1 (16 bits; the read clears CC1IF)
//        bool overcaptured()      CC1OF: a capture came while one was waiting (one was lost)
//        void clear_overcapture() clears CC1OF only (never CC1IF, which would lose a capture)
#pragma once

#include <cstdint>

namespace orni::mcu::clock_measure {

inline constexpr std::uint32_t kHsiKhz = 16000;
inline constexpr std::uint32_t kRtcPre = 31;      // RCC_CFGR.RTCPRE: HSE_RTC <= 839 kHz (26 MHz)
inline constexpr std::uint32_t kIcPrescale = 8;   // TIM11 IC1PSC = /8
inline constexpr std::uint32_t kIntervals = 64;   // 2 ms at 8 MHz
inline constexpr std::uint32_t kCapturePolls = 20000;  // a capture comes every <= ~1000 ticks
// HSE in kHz = kNumKhz / ticks; the numerator fits 32 bits, so no 64-bit division.
inline constexpr std::uint32_t kNumKhz = kHsiKhz * kRtcPre * kIcPrescale * kIntervals;
static_assert(kNumKhz == 253952000u);

template <class Timer>
bool wait_capture(Timer& t) {
  for (std::uint32_t i = 0; i < kCapturePolls; ++i)
    if (t.captured()) return true;
  return false;
}

// HSE in kHz, 0 when no measurement could be made (no capture in time, or one lost).
template <class Timer>
std::uint32_t hse_khz(Timer& t) {
  if (!wait_capture(t)) return 0;
  std::uint32_t prev = t.capture();
  t.clear_overcapture();  // whatever came before the first interval
  std::uint32_t ticks = 0;
  for (std::uint32_t i = 0; i < kIntervals; ++i) {
    if (!wait_capture(t)) return 0;
    const std::uint32_t now = t.capture();
    ticks += (now - prev) & 0xFFFFu;  // the 16-bit counter wraps between captures
    prev = now;
  }
  // A lost capture would hide an interval inside another: the measurement is void then.
  if (t.overcaptured() || ticks == 0) return 0;
  return (kNumKhz + ticks / 2) / ticks;
}

// Whether a measured HSE is the board's: within `tolerance_percent` of `want_khz`.
constexpr bool matches(std::uint32_t measured_khz, std::uint32_t want_khz,
                       std::uint32_t tolerance_percent) {
  const std::uint32_t diff =
      measured_khz > want_khz ? measured_khz - want_khz : want_khz - measured_khz;
  return measured_khz != 0 && diff * 100 <= want_khz * tolerance_percent;
}

}  // namespace orni::mcu::clock_measure
