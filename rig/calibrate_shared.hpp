// What servo and load-cell calibration share (rig/calibrate_servos.cpp,
// rig/calibrate_loadcell.cpp): the calibration's checked view of the load-cell stream, the rig's
// faults as one line, and small helpers. Internal to the calibration: not part of its interface
// (rig/calibrate.hpp).
#pragma once

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "protocols/rig.hpp"
#include "rig/calibrate.hpp"
#include "rig/session.hpp"

namespace orni::rig::calibration {

using proto::ConfigKey;
using proto::State;

inline constexpr const char* kAxisName[3] = {"x", "y", "z"};
inline constexpr std::int16_t kStreamFullScale = 32767;  // the loadcell frame saturates there (mN)

template <class... A>
std::string strf(const char* format, A... args) {
  char buf[512];
  std::snprintf(buf, sizeof buf, format, args...);
  return buf;
}

inline std::chrono::milliseconds ms(double v) {
  return std::chrono::milliseconds(static_cast<std::int64_t>(std::ceil(std::max(0.0, v))));
}

inline std::string describe_fault(const RigFault& f) {
  std::string s = std::string("the rig faulted: ") + to_string(f.code);
  switch (f.code) {
    case proto::FaultCode::over_force:
      s += strf(" (axis %s, %d mN)", f.channel < 3 ? kAxisName[f.channel] : "?", f.value);
      break;
    case proto::FaultCode::watchdog: s += strf(" (no heartbeat for %d ms)", f.value); break;
    case proto::FaultCode::stale_loadcell: s += strf(" (no sample for %d us)", f.value); break;
    default: break;
  }
  return s;
}

inline bool rig_has_config(Session& s) {
  try {
    s.get(ConfigKey::limits_crc32);
    return true;
  } catch (const SessionError& e) {
    // no_limits: nothing committed yet; anything else (no answer) is a real error.
    if (e.reject == proto::Reject::no_limits) return false;
    throw;
  }
}

// nominal_config: rig/calibrate.hpp (the bring-up uses it too).

// The calibration's view of the load-cell stream: every captured sample passes the anomaly
// checks (stuck readings, missing samples, the link, rig faults) on its way.
class Stream {
 public:
  Stream(Session& s, double rate_hz, double stuck_ms, double timeout_ms,
         std::function<void()> poll = {})
      : s_(s), rate_hz_(rate_hz), timeout_ms_(timeout_ms),
        stuck_n_(stuck_ms > 0 ? samples_for(stuck_ms) : 0), poll_(std::move(poll)) {}

  void start() { s_.capture(true); }
  void stop() { s_.capture(false); }
  double rate_hz() const { return rate_hz_; }
  std::size_t samples_for(double ms_) const {
    return static_cast<std::size_t>(std::max(1.0, std::round(ms_ * rate_hz_ / 1000.0)));
  }

  void check_rig() {
    if (!s_.link_up()) throw CalibrationError("lost the link to the rig");
    const auto faults = s_.take_faults();
    if (!faults.empty()) throw CalibrationError(describe_fault(faults.front()));
    const RigStatus st = s_.status();
    if (st.state == State::fault) {
      throw CalibrationError(std::string("the rig is in fault (") + to_string(st.fault) + ")");
    }
  }
  // Everything captured so far, checked, and forgotten.
  void drain() {
    for (const RigSample& x : s_.take_samples()) feed(x);
  }
  // Everything captured so far, checked.
  std::vector<RigSample> take() {
    std::vector<RigSample> v = s_.take_samples();
    for (const RigSample& x : v) feed(x);
    return v;
  }
  // The next n samples from now (fresh), or from what is already captured (not fresh).
  std::vector<RigSample> collect(std::size_t n, bool fresh = true) {
    std::vector<RigSample> got;
    if (fresh) {
      drain();
    } else {
      got = take();
    }
    while (got.size() < n) {
      if (!s_.wait_samples(1, ms(timeout_ms_))) {
        check_rig();
        throw CalibrationError(strf("no load-cell samples from the rig for %.0f ms", timeout_ms_));
      }
      for (const RigSample& x : take()) got.push_back(x);
      check_rig();
      if (poll_) poll_();
    }
    return got;
  }

 private:
  // Real noise never gives exactly the same reading on all three axes for long.
  void feed(const RigSample& x) {
    if (last_ && x.force_mN == *last_) {
      if (stuck_n_ > 0 && x.index - run_start_ >= stuck_n_) {
        throw CalibrationError(strf(
            "the load cell is stuck: the same reading (%d, %d, %d mN) for %.0f ms",
            x.force_mN[0], x.force_mN[1], x.force_mN[2],
            static_cast<double>(x.index - run_start_) * 1000.0 / rate_hz_));
      }
    } else {
      last_ = x.force_mN;
      run_start_ = x.index;
    }
  }

  Session& s_;
  double rate_hz_;
  double timeout_ms_;
  std::size_t stuck_n_;
  std::optional<std::array<std::int16_t, 3>> last_;
  std::uint32_t run_start_ = 0;
  std::function<void()> poll_;
};

inline std::array<double, 3> mean_mN(const std::vector<RigSample>& v) {
  std::array<double, 3> m = {0, 0, 0};
  for (const RigSample& x : v) {
    for (std::size_t a = 0; a < 3; ++a) m[a] += x.force_mN[a];
  }
  for (double& c : m) c /= static_cast<double>(std::max<std::size_t>(1, v.size()));
  return m;
}

// The latest position reading of a channel in `v` (0: none).
inline std::uint16_t latest_measured(const std::vector<RigSample>& v, std::size_t ch) {
  for (auto it = v.rbegin(); it != v.rend(); ++it) {
    if (it->measured_us[ch] != 0) return it->measured_us[ch];
  }
  return 0;
}

}  // namespace orni::rig::calibration
