// The firmware core's load cell: tare, sampling and calibration to force, and the streams
// (loadcell, loadcell_time, servo, servo_measured, periodic status).
#include "firmware/core.hpp"

#include "firmware/core_internal.hpp"

namespace orni::fw {

using namespace detail;

void Core::on_tare(const Frame& f, std::uint32_t now) {
  msg::tare m{};
  if (const Reject r = proto::decode(f, m); r != Reject::ok) return reject_frame(f, r, now);
  if (state_ == State::running) return reject_frame(f, Reject::wrong_state, now);
  // The same tare again while it averages is the host's retry: carry on, do not restart.
  if (tare_target_ > 0 && tare_target_ == m.samples) return;
  tare_target_ = m.samples;
  tare_count_ = 0;
  for (std::int64_t& s : tare_sum_) s = 0;
}

void Core::sample_loadcell(std::uint32_t now) {
  std::int32_t counts[kAxes] = {};
  if (hal_.read_loadcell == nullptr || !hal_.read_loadcell(hal_.ctx, counts)) return;
  lc_alive_ = true;
  last_sample_us_ = now;
  // The tare first: the sample that completes it is reported with the new zero, like every
  // sample after it (its stream frame goes out after the tared event).
  if (tare_target_ > 0) {
    for (int a = 0; a < kAxes; ++a) tare_sum_[a] += std::int64_t{counts[a]} - active_.offset_counts[a];
    if (++tare_count_ >= tare_target_) {
      for (int a = 0; a < kAxes; ++a) tare_counts_[a] = sat32(div_round(tare_sum_[a], tare_count_));
      tared_ = true;
      send_event(EventCode::tared, 0, tare_count_, now);
      tare_target_ = 0;
      tare_count_ = 0;
    }
  }
  std::int64_t mN[kAxes] = {};
  for (int a = 0; a < kAxes; ++a) {
    const std::int64_t net = clamp64(std::int64_t{counts[a]} - active_.offset_counts[a] -
                                         tare_counts_[a],
                                     -2147483647LL, 2147483647LL);
    mN[a] = net * active_.gain_uN_per_count[a] / 1000;
    force_mN_[a] = sat32(mN[a]);
  }
  if (state_ == State::armed || state_ == State::running) {
    for (int a = 0; a < kAxes; ++a) {
      if (abs64(mN[a]) > active_.force_limit_mN[a]) {
        latch_fault(FaultCode::over_force, static_cast<std::uint8_t>(a), sat32(mN[a]), now);
        break;
      }
    }
  }
}

void Core::stream(std::uint32_t elapsed) {
  status_acc_us_ += elapsed;
  if (status_acc_us_ >= kStatusPeriodUs) {
    status_acc_us_ = status_acc_us_ - kStatusPeriodUs >= kStatusPeriodUs
                         ? 0
                         : status_acc_us_ - kStatusPeriodUs;
    send_status();
  }
  if (!limits_valid_ || sample_period_us_ == 0) return;
  stream_acc_us_ += elapsed;
  if (stream_acc_us_ < sample_period_us_) return;
  // Missed periods are dropped, not sent in a burst.
  stream_acc_us_ = (stream_acc_us_ - sample_period_us_) % sample_period_us_;
  msg::loadcell lc{};
  lc.seq = seq_;
  lc.force_x_mN = sat16(force_mN_[0]);
  lc.force_y_mN = sat16(force_mN_[1]);
  lc.force_z_mN = sat16(force_mN_[2]);
  send(proto::encode(lc));
  msg::servo sv{};
  sv.seq = seq_;
  sv.pulse0_us = out_us_[0];
  sv.pulse1_us = out_us_[1];
  sv.pulse2_us = out_us_[2];
  send(proto::encode(sv));
  if (hal_.read_servo_us != nullptr && seq_ % 10 == 5) {
    // Feedback at a tenth of the sample rate, interleaved with loadcell_time: enough to watch a
    // jog (calibration moves at tens of us per ms), and it keeps the bus load of the stream low.
    msg::servo_measured sm{};
    sm.seq = seq_;
    std::uint16_t p[kChannels] = {};
    for (int ch = 0; ch < kChannels; ++ch) {
      if (!hal_.read_servo_us(hal_.ctx, ch, &p[ch])) p[ch] = 0;
    }
    sm.pulse0_us = p[0];
    sm.pulse1_us = p[1];
    sm.pulse2_us = p[2];
    send(proto::encode(sm));
  }
  if (seq_ % 10 == 0) {
    msg::loadcell_time lt{};
    lt.seq = seq_;
    lt.t_us = last_sample_us_;
    send(proto::encode(lt));
  }
  ++seq_;
}

}  // namespace orni::fw
