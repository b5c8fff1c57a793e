#include "sim/servo_drive.hpp"

#include <algorithm>
#include <cmath>
#include <utility>

namespace orni::sim {

namespace {
constexpr std::int64_t kPsPerUs = 1000000;  // the firmware's pulse arithmetic: µs x µs/s
constexpr std::uint32_t kNever = std::numeric_limits<std::uint32_t>::max();
}  // namespace

evolve::ChannelMap drive_channel_map(const ModelSpec& model) {
  evolve::ChannelMap map = evolve::default_channel_map(model.actuation == Actuation::direct);
  if (model.drive.us_per_unit > 0) map.us_per_unit.fill(model.drive.us_per_unit);
  return map;
}

evolve::TableBuild drive_table(const ModelSpec& model, const evolve::Pattern& pattern) {
  return evolve::build_servo_table(pattern, drive_channel_map(model), model.drive.limits,
                                   static_cast<std::uint32_t>(model.drive.tick_us),
                                   model.drive.policy);
}

TablePlayer::TablePlayer(const evolve::ServoTable& table, std::uint16_t sample_tick_us,
                         const evolve::ServoLimitSet& limits, std::uint32_t tick_us,
                         int ramp_in_cycles, int cycles, int ramp_out_cycles)
    : table_(table),
      limits_(limits),
      tick_us_(tick_us),
      sample_tick_us_(sample_tick_us),
      n_(static_cast<std::uint32_t>(table.size())) {
  ramp_in_end_ = static_cast<std::uint32_t>(std::max(ramp_in_cycles, 0)) * n_;
  if (cycles == kForever) {
    ramp_out_begin_ = end_ = kNever;
  } else {
    ramp_out_begin_ = ramp_in_end_ + static_cast<std::uint32_t>(std::max(cycles, 0)) * n_;
    end_ = ramp_out_begin_ + static_cast<std::uint32_t>(std::max(ramp_out_cycles, 0)) * n_;
  }
  for (std::size_t c = 0; c < evolve::kChannels; ++c) {
    out_ps_[c] = target_ps_[c] = std::int64_t{limits_[c].rest_pulse_us} * kPsPerUs;
  }
}

void TablePlayer::targets() {
  std::int64_t num = 1, den = 1;
  if (k_ >= ramp_out_begin_) {
    const std::int64_t m = std::int64_t{end_} - ramp_out_begin_;
    num = 65536 * (m - 1 - (std::int64_t{k_} - ramp_out_begin_));
    den = 65536 * m;
  } else if (k_ < ramp_in_end_) {
    num = k_;
    den = ramp_in_end_;
  }
  const std::uint32_t index = k_ % n_;
  for (std::size_t c = 0; c < evolve::kChannels; ++c) {
    const std::int32_t rest = limits_[c].rest_pulse_us;
    const std::int32_t sample = table_[index][c];
    const auto target = rest + static_cast<std::int32_t>(std::int64_t{sample - rest} * num / den);
    target_ps_[c] = std::int64_t{target} * kPsPerUs;
  }
}

const std::array<std::uint16_t, evolve::kChannels>& TablePlayer::tick() {
  if (ticks_ > 0 && k_ < end_) {
    acc_us_ += tick_us_;
    const std::uint32_t adv = acc_us_ / sample_tick_us_;
    acc_us_ %= sample_tick_us_;
    k_ = adv >= end_ - k_ ? end_ : k_ + adv;
  }
  ++ticks_;
  if (k_ < end_) {
    targets();
  } else {
    for (std::size_t c = 0; c < evolve::kChannels; ++c) {
      target_ps_[c] = std::int64_t{limits_[c].rest_pulse_us} * kPsPerUs;
    }
  }
  for (std::size_t c = 0; c < evolve::kChannels; ++c) {
    const evolve::ServoLimits& l = limits_[c];
    const std::int64_t lo = std::int64_t{l.min_pulse_us} * kPsPerUs;
    const std::int64_t hi = std::int64_t{l.max_pulse_us} * kPsPerUs;
    const std::int64_t target = std::clamp(target_ps_[c], lo, hi);
    const std::int64_t budget = std::int64_t{l.max_speed_us_per_s} * tick_us_;
    out_ps_[c] = std::clamp(out_ps_[c] + std::clamp(target - out_ps_[c], -budget, budget), lo, hi);
    out_us_[c] = static_cast<std::uint16_t>(
        std::clamp<std::int64_t>((out_ps_[c] + kPsPerUs / 2) / kPsPerUs, 0, 65535));
  }
  return out_us_;
}

ServoFollower::ServoFollower(const ModelSpec& model, evolve::TableBuild table, int cycles,
                             int ramp_in, int ramp_out)
    : servo_(model.drive.servo),
      map_(drive_channel_map(model)),
      limits_(model.drive.limits),
      tick_us_(static_cast<std::uint32_t>(model.drive.tick_us)),
      build_(std::move(table)),
      player_(build_.table, build_.sample_tick_us, limits_, tick_us_, ramp_in, cycles, ramp_out) {
  for (std::size_t c = 0; c < evolve::kChannels; ++c) {
    pulses_[c] = static_cast<std::uint16_t>(limits_[c].rest_pulse_us);
  }
}

ChannelValues ServoFollower::velocity(double t_s, const ChannelValues& position,
                                      const ChannelValues& rate, double dt_s) {
  const auto t_us = static_cast<long>(std::floor(t_s * 1e6 + 1e-3));
  const long due = t_us / static_cast<long>(tick_us_);
  while (player_.ticks() < due) advance();
  return velocity(position, rate, dt_s);
}

const std::array<std::uint16_t, evolve::kChannels>& ServoFollower::advance() {
  pulses_ = player_.tick();
  return pulses_;
}

ChannelValues ServoFollower::velocity(const ChannelValues& position, const ChannelValues& rate,
                                      double dt_s) const {
  ChannelValues v{};
  for (std::size_t c = 0; c < evolve::kChannels; ++c) {
    const auto s = static_cast<std::size_t>(map_.servo[c]);
    v[c] = servo_velocity(servo_, pulses_[s], limits_[s].rest_pulse_us,
                          map_.sign[c] * map_.us_per_unit[c], position[c], rate[c], dt_s);
  }
  return v;
}

double servo_rate_us(const ServoSpec& servo, double goal_us, double position_us, double rate_us,
                     double dt_s) {
  const double a = servo.max_accel_us_per_s2;
  const double dv = a * dt_s;
  const double e = std::clamp(goal_us, servo.stop_lo_us, servo.stop_hi_us) - position_us;
  // Braking from v by dv a step covers dt (v + (v - dv) + ...) = v^2 / 2a + v dt / 2: the speed
  // that stops within |e| in whole steps.
  const double h = dv / 2;
  const double brake = std::sqrt(h * h + 2.0 * a * std::abs(e)) - h;
  const double want = std::min({std::abs(e) / servo.tau_s, brake, servo.max_speed_us_per_s});
  return std::clamp(std::copysign(want, e), rate_us - dv, rate_us + dv);
}

double servo_limp_rate_us(const ServoSpec& servo, double rate_us, double dt_s) {
  const double dv = servo.max_accel_us_per_s2 * dt_s;
  return std::clamp(0.0, rate_us - dv, rate_us + dv);
}

double servo_velocity(const ServoSpec& servo, double pulse_us, double rest_us, double us_per_unit,
                      double position, double rate, double dt_s) {
  const double pos_us = rest_us + position * us_per_unit;
  return servo_rate_us(servo, pulse_us, pos_us, rate * us_per_unit, dt_s) / us_per_unit;
}

}  // namespace orni::sim
