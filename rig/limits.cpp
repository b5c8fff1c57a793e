#include "rig/limits.hpp"

#include <sys/stat.h>

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <initializer_list>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <toml++/toml.h>

#include "evolve/atomic_file.hpp"
#include "evolve/text.hpp"
#include "firmware/core.hpp"  // validate_config: the commit rule the firmware applies
#include "protocols/codec.hpp"

namespace orni::rig {

namespace {

[[noreturn]] void bad(const std::string& path, const std::string& what) {
  throw std::invalid_argument(path + ": " + what);
}

std::string toml_float(double v);

// One value of the file, of exactly its type: an integer key takes a TOML integer only (not
// 1200.0: toml++ would convert an exact float), a number key any finite number (nan and inf are
// TOML floats, never a calibration value), a string key a string.
template <class T>
T need(const toml::table& t, const std::string& key, const std::string& path,
       const std::string& where) {
  const toml::node* n = t.get(key);
  if (n == nullptr) bad(path, where + "missing key '" + key + "'");
  if constexpr (std::is_same_v<T, std::string>) {
    if (const auto* v = n->as_string()) return v->get();
    bad(path, where + "'" + key + "' is not a string");
  } else if constexpr (std::is_floating_point_v<T>) {
    double d = 0;
    if (const auto* f = n->as_floating_point()) {
      d = f->get();
    } else if (const auto* i = n->as_integer()) {
      d = static_cast<double>(i->get());
    } else {
      bad(path, where + "'" + key + "' is not a number");
    }
    if (!std::isfinite(d)) bad(path, where + "'" + key + "' is not a finite number");
    return d;
  } else {
    const auto* i = n->as_integer();
    if (i == nullptr) bad(path, where + "'" + key + "' is not an integer");
    const std::int64_t v = i->get();
    if (v < static_cast<std::int64_t>(std::numeric_limits<T>::min()) ||
        v > static_cast<std::int64_t>(std::numeric_limits<T>::max())) {
      bad(path, where + "'" + key + "' = " + std::to_string(v) + " is out of range");
    }
    return static_cast<T>(v);
  }
}

// A number key inside [lo, hi].
double need_in(const toml::table& t, const std::string& key, const std::string& path,
               const std::string& where, double lo, double hi, const char* range) {
  const double d = need<double>(t, key, path, where);
  if (!(d >= lo && d <= hi)) {
    bad(path, where + "'" + key + "' = " + toml_float(d) + " is outside " + range);
  }
  return d;
}

// Only the keys the format has: a misspelt key is refused, and so is anything injected.
void only_keys(const toml::table& t, std::initializer_list<const char*> keys,
               const std::string& path, const std::string& where) {
  for (const auto& [k, v] : t) {
    bool known = false;
    for (const char* want : keys) known = known || k.str() == want;
    if (!known) bad(path, where + "unknown key '" + std::string(k.str()) + "'");
  }
}

std::array<std::int32_t, 3> need3(const toml::table& t, const std::string& key,
                                  const std::string& path) {
  const toml::array* a = t.get_as<toml::array>(key);
  if (a == nullptr || a->size() != 3) bad(path, "[loadcell] '" + key + "' must be 3 integers");
  std::array<std::int32_t, 3> out{};
  for (std::size_t i = 0; i < 3; ++i) {
    const auto* v = (*a)[i].as_integer();
    if (v == nullptr || v->get() < INT32_MIN || v->get() > INT32_MAX) {
      bad(path, "[loadcell] '" + key + "' must be 3 32-bit integers");
    }
    out[i] = static_cast<std::int32_t>(v->get());
  }
  return out;
}

std::array<double, 3> need3f(const toml::table& t, const std::string& key, const std::string& path,
                             const std::string& where, double lo, double hi) {
  const toml::array* a = t.get_as<toml::array>(key);
  std::array<double, 3> out{};
  for (std::size_t i = 0; a != nullptr && a->size() == 3 && i < 3; ++i) {
    const auto v = (*a)[i].value<double>();
    if (!v || !(*v >= lo && *v <= hi)) break;
    out[i] = *v;
    if (i == 2) return out;
  }
  bad(path, where + "'" + key + "' must be 3 numbers in " + toml_float(lo) + ".." + toml_float(hi));
  return out;
}

// The shortest text that reads back as the same double, as a TOML float ("0.8", "30.0").
std::string toml_float(double v) {
  std::string s = evolve::shortest_text(v);
  if (s.find_first_of(".eEni") == std::string::npos) s += ".0";
  return s;
}

// A TOML basic string holding exactly `v`, escaped by toml++'s own serializer (quotes,
// backslashes, control characters, newlines, non-ASCII as \\u escapes), and read back to make
// sure: text that is not UTF-8 has no TOML form and is refused, never written altered.
std::string toml_string(const std::string& key, const std::string& v) {
  std::ostringstream o;
  o << toml::toml_formatter(toml::value<std::string>(v), toml::format_flags::none);
  const std::string text = o.str();
  bool same = false;
  try {
    const toml::table back = toml::parse("k = " + text);
    const auto* s = back.get_as<std::string>("k");
    same = s != nullptr && s->get() == v && text.find('\n') == std::string::npos;
  } catch (const toml::parse_error&) {
  }
  if (!same) throw std::invalid_argument("limits: " + key + " is not UTF-8 text: not written");
  return text;
}

FoundBy found_by_of(const std::string& v, const std::string& path, const std::string& where) {
  const std::optional<FoundBy> f = found_by_from_string(v);
  if (!f) bad(path, where + "found_by '" + v + "' is not force, feedback or ceiling");
  return *f;
}

}  // namespace

std::string_view to_string(FoundBy f) {
  switch (f) {
    case FoundBy::force: return "force";
    case FoundBy::feedback: return "feedback";
    case FoundBy::ceiling: return "ceiling";
  }
  return "?";
}

std::optional<FoundBy> found_by_from_string(std::string_view word) {
  for (const FoundBy f : {FoundBy::force, FoundBy::feedback, FoundBy::ceiling}) {
    if (to_string(f) == word) return f;
  }
  return std::nullopt;
}

std::uint32_t Limits::crc32() const {
  proto::Config c;
  for (std::size_t ch = 0; ch < 3; ++ch) c.channel[ch] = channel[ch].limits;
  return proto::limits_crc32(c);
}

proto::Config Limits::apply_to(proto::Config base) const {
  for (std::size_t ch = 0; ch < 3; ++ch) base.channel[ch] = channel[ch].limits;
  if (loadcell) {
    for (std::size_t a = 0; a < 3; ++a) {
      base.gain_uN_per_count[a] = loadcell->gain_uN_per_count[a];
      base.offset_counts[a] = loadcell->offset_counts[a];
    }
  }
  return base;
}

namespace {
Limits limits_from(const toml::table& doc, const std::string& path);
}  // namespace

Limits load_limits(const std::string& path) {
  // Looked at before it is opened: a FIFO or a device would block the read, or never end.
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) bad(path, std::string("cannot be read: ") + std::strerror(errno));
  if (!S_ISREG(st.st_mode)) bad(path, "is not a regular file");
  toml::table doc;
  try {
    doc = toml::parse_file(path);
  } catch (const toml::parse_error& e) {
    std::ostringstream msg;
    msg << "line " << e.source().begin.line << ": " << e.description();
    bad(path, msg.str());
  }
  return limits_from(doc, path);
}

Limits parse_limits(const std::string& text, const std::string& name) {
  toml::table doc;
  try {
    doc = toml::parse(text, name);
  } catch (const toml::parse_error& e) {
    std::ostringstream msg;
    msg << "line " << e.source().begin.line << ": " << e.description();
    bad(name, msg.str());
  }
  return limits_from(doc, name);
}

namespace {

Limits limits_from(const toml::table& doc, const std::string& path) {
  Limits l;
  only_keys(doc, {"rig", "channel", "loadcell", "loadcell_noise"}, path, "");
  const toml::table* rig = doc.get_as<toml::table>("rig");
  if (rig == nullptr) bad(path, doc.contains("rig") ? "[rig] is not a table" : "missing [rig] table");
  only_keys(*rig, {"id", "tick_us", "calibrated_utc", "limits_crc32"}, path, "[rig] ");
  l.rig_id = need<std::uint32_t>(*rig, "id", path, "[rig] ");
  l.tick_us = need<std::uint32_t>(*rig, "tick_us", path, "[rig] ");
  l.calibrated_utc = need<std::string>(*rig, "calibrated_utc", path, "[rig] ");
  const auto crc = need<std::uint32_t>(*rig, "limits_crc32", path, "[rig] ");

  const toml::array* chans = doc.get_as<toml::array>("channel");
  if (chans == nullptr || chans->size() != 3) bad(path, "needs exactly 3 [[channel]] tables");
  for (std::size_t ch = 0; ch < 3; ++ch) {
    const toml::table* t = (*chans)[ch].as_table();
    const std::string where = "channel " + std::to_string(ch) + ": ";
    if (t == nullptr) bad(path, where + "not a table");
    only_keys(*t,
              {"min_pulse_us", "max_pulse_us", "rest_pulse_us", "max_speed_us_per_s", "margin_us",
               "speed_fraction", "min_found_by", "max_found_by", "end_min_us", "end_max_us",
               "measured_speed_us_per_s"},
              path, where);
    ChannelCalibration& c = l.channel[ch];
    c.limits.min_pulse_us = need<std::int32_t>(*t, "min_pulse_us", path, where);
    c.limits.max_pulse_us = need<std::int32_t>(*t, "max_pulse_us", path, where);
    c.limits.rest_pulse_us = need<std::int32_t>(*t, "rest_pulse_us", path, where);
    c.limits.max_speed_us_per_s = need<std::int32_t>(*t, "max_speed_us_per_s", path, where);
    c.margin_us = need_in(*t, "margin_us", path, where, 0, 2000, "0..2000");
    c.speed_fraction = need_in(*t, "speed_fraction", path, where, 1e-9, 1, "(0, 1]");
    c.min_found_by =
        found_by_of(need<std::string>(*t, "min_found_by", path, where), path, where + "min_");
    c.max_found_by =
        found_by_of(need<std::string>(*t, "max_found_by", path, where), path, where + "max_");
    c.end_min_us = need<std::int32_t>(*t, "end_min_us", path, where);
    c.end_max_us = need<std::int32_t>(*t, "end_max_us", path, where);
    c.measured_speed_us_per_s =
        need_in(*t, "measured_speed_us_per_s", path, where, 0, 1e7, "0..1e7");
  }
  if (doc.contains("loadcell") && doc.get_as<toml::table>("loadcell") == nullptr) {
    bad(path, "[loadcell] is not a table");
  }
  if (const toml::table* lc = doc.get_as<toml::table>("loadcell")) {
    only_keys(*lc, {"gain_uN_per_count", "offset_counts", "mass_g"}, path, "[loadcell] ");
    LoadCellCalibration cal;
    cal.gain_uN_per_count = need3(*lc, "gain_uN_per_count", path);
    cal.offset_counts = need3(*lc, "offset_counts", path);
    cal.mass_g = need_in(*lc, "mass_g", path, "[loadcell] ", 1e-3, 1e6, "0.001..1e6 g");
    l.loadcell = cal;
  }
  if (doc.contains("loadcell_noise") && doc.get_as<toml::table>("loadcell_noise") == nullptr) {
    bad(path, "[loadcell_noise] is not a table");
  }
  if (const toml::table* n = doc.get_as<toml::table>("loadcell_noise")) {
    const std::string where = "[loadcell_noise] ";
    only_keys(*n, {"samples", "mean_counts", "sd_counts"}, path, where);
    LoadCellNoise noise;
    noise.samples = need<std::uint32_t>(*n, "samples", path, where);
    if (noise.samples < 1 || noise.samples > 1000000000) bad(path, where + "'samples' must be 1..1e9");
    noise.mean_counts = need3f(*n, "mean_counts", path, where, -1.7e7, 1.7e7);
    noise.sd_counts = need3f(*n, "sd_counts", path, where, 0, 1e7);
    l.loadcell_noise = noise;
  }

  // The limits the firmware would accept: check them as a whole, with a placeholder for
  // everything else, exactly as a commit will.
  proto::Config probe;
  for (std::size_t a = 0; a < 3; ++a) {
    probe.gain_uN_per_count[a] = 1;
    probe.force_limit_mN[a] = 1000;
  }
  probe.watchdog_timeout_ms = 200;
  probe.sample_rate_hz = 1;
  probe = l.apply_to(probe);
  if (l.tick_us == 0 || l.tick_us > 65535) bad(path, "[rig] tick_us must be 1..65535");
  if (const proto::Reject r = fw::validate_config(probe, l.tick_us); r != proto::Reject::ok) {
    bad(path, std::string("the firmware would refuse these limits: ") + proto::to_string(r) +
                  " (each channel needs 500 <= min < rest < max <= 2500 and a max speed)");
  }
  if (crc != l.crc32()) {
    char buf[160];
    std::snprintf(buf, sizeof buf,
                  "limits_crc32 0x%08X does not match the limits (0x%08X): damaged or edited; "
                  "calibrate again",
                  crc, l.crc32());
    bad(path, buf);
  }
  return l;
}

}  // namespace

std::string format_limits(const Limits& l) {
  std::ostringstream o;
  char crc[16];
  std::snprintf(crc, sizeof crc, "0x%08X", l.crc32());
  o << "# Orni servo limits: written by `orni calibrate`; the firmware checks the same CRC.\n";
  o << "[rig]\n";
  o << "id = " << l.rig_id << "\n";
  o << "tick_us = " << l.tick_us << "\n";
  o << "calibrated_utc = " << toml_string("calibrated_utc", l.calibrated_utc) << "\n";
  o << "limits_crc32 = " << crc << "\n";
  for (std::size_t ch = 0; ch < 3; ++ch) {
    const ChannelCalibration& c = l.channel[ch];
    o << "\n[[channel]]  # " << ch << "\n";
    o << "min_pulse_us = " << c.limits.min_pulse_us << "\n";
    o << "max_pulse_us = " << c.limits.max_pulse_us << "\n";
    o << "rest_pulse_us = " << c.limits.rest_pulse_us << "\n";
    o << "max_speed_us_per_s = " << c.limits.max_speed_us_per_s << "\n";
    o << "margin_us = " << toml_float(c.margin_us) << "\n";
    o << "speed_fraction = " << toml_float(c.speed_fraction) << "\n";
    o << "min_found_by = " << toml_string("min_found_by", std::string(to_string(c.min_found_by))) << "\n";
    o << "max_found_by = " << toml_string("max_found_by", std::string(to_string(c.max_found_by))) << "\n";
    o << "end_min_us = " << c.end_min_us << "\n";
    o << "end_max_us = " << c.end_max_us << "\n";
    o << "measured_speed_us_per_s = " << toml_float(c.measured_speed_us_per_s) << "\n";
  }
  if (l.loadcell) {
    const LoadCellCalibration& c = *l.loadcell;
    o << "\n[loadcell]\n";
    o << "gain_uN_per_count = [" << c.gain_uN_per_count[0] << ", " << c.gain_uN_per_count[1]
      << ", " << c.gain_uN_per_count[2] << "]\n";
    o << "offset_counts = [" << c.offset_counts[0] << ", " << c.offset_counts[1] << ", "
      << c.offset_counts[2] << "]\n";
    o << "mass_g = " << toml_float(c.mass_g) << "\n";
  }
  if (l.loadcell_noise) {
    const LoadCellNoise& n = *l.loadcell_noise;
    const auto three = [](const std::array<double, 3>& v) {
      return "[" + toml_float(v[0]) + ", " + toml_float(v[1]) + ", " + toml_float(v[2]) + "]";
    };
    o << "\n[loadcell_noise]\n";
    o << "samples = " << n.samples << "\n";
    o << "mean_counts = " << three(n.mean_counts) << "\n";
    o << "sd_counts = " << three(n.sd_counts) << "\n";
  }
  return o.str();
}

void save_limits(const std::string& path, const Limits& l) {
  evolve::write_file_atomically(path, format_limits(l));
}

void check_limits_match(const Limits& l, const std::string& path, std::uint32_t rig_id,
                        std::uint32_t tick_us) {
  if (l.rig_id != rig_id) {
    bad(path, "is for rig " + std::to_string(l.rig_id) + ", but this is rig " +
                  std::to_string(rig_id));
  }
  if (l.tick_us != tick_us) {
    bad(path, "was calibrated at a " + std::to_string(l.tick_us) + " us tick, this rig ticks at " +
                  std::to_string(tick_us) + " us");
  }
}

}  // namespace orni::rig
