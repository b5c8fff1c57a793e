// What calibration leaves for later: a limits file uploaded to its rig, a table checked against
// it. Servo calibration is in calibrate_servos.cpp, load-cell calibration in
// calibrate_loadcell.cpp, what they share in calibrate_shared.hpp.
#include "rig/calibrate.hpp"

#include <cmath>
#include <cstdint>
#include <optional>
#include <string>

#include "protocols/rig.hpp"
#include "rig/calibrate_shared.hpp"

namespace orni::rig {

proto::Config nominal_config(const CalibrationPlan& p) {
  proto::Config c;
  for (std::size_t a = 0; a < 3; ++a) {
    c.gain_uN_per_count[a] = p.nominal_gain_uN_per_count;
    c.offset_counts[a] = 0;
    c.force_limit_mN[a] = static_cast<std::int32_t>(std::lround(p.trial_force_limit_N * 1000));
  }
  for (std::size_t ch = 0; ch < 3; ++ch) {
    c.channel[ch] = {p.range_min_us, p.range_max_us, p.rest_us[ch], p.move_speed_us_per_s};
  }
  c.watchdog_timeout_ms = p.watchdog_timeout_ms;
  c.sample_rate_hz = p.sample_rate_hz;
  return c;
}


using namespace calibration;

void upload_limits(Session& s, const Limits& l, const std::string& path,
                   const CalibrationPlan& defaults) {
  if (s.tick_us() == 0) s.connect();
  check_limits_match(l, path, s.rig_id(), s.tick_us());
  const RigStatus st = s.status();
  if (st.state != State::idle) {
    throw CalibrationError(std::string("the rig is ") + to_string(st.state) +
                           ": limits are uploaded only to an idle rig");
  }
  const proto::Config base = rig_has_config(s) ? s.read_config() : nominal_config(defaults);
  try {
    s.configure(l.apply_to(base));
  } catch (const SessionError& e) {
    throw CalibrationError(std::string("the rig did not take the limits: ") + e.what());
  }
  const auto crc = static_cast<std::uint32_t>(s.get(ConfigKey::limits_crc32).value);
  if (crc != l.crc32()) {
    throw CalibrationError(strf("the rig reports limits_crc32 0x%08X after the upload, %s has 0x%08X",
                                crc, path.c_str(), l.crc32()));
  }
}

std::optional<std::string> table_violation(const Limits& l, const Table& t, std::uint8_t channels) {
  if (t.size() < 2 || t.size() > proto::kMaxTableSamples) {
    return strf("a table has 2..%u samples, not %zu", unsigned{proto::kMaxTableSamples}, t.size());
  }
  const proto::Config c = l.apply_to(proto::Config{});
  const proto::TableVerdict v =
      proto::check_table(reinterpret_cast<const std::uint16_t(*)[3]>(t.data()),
                      static_cast<std::uint16_t>(t.size()), channels, l.tick_us, c);
  if (v.result == proto::Reject::ok) return std::nullopt;
  std::string why = proto::to_string(v.result);
  if (v.channel != proto::kNone) {
    why += strf(" (channel %u, sample %u%s)", unsigned{v.channel}, unsigned{v.index},
                v.detail == 1 ? ", the wrap to sample 0" : "");
  }
  return why;
}

}  // namespace orni::rig
