// Prints sample frames of every message, encoded with our codec, for canmatrix_check.py:
//   # message <id hex> <name> <dlc> <host|rig>
//   # field <id hex> <name> <start_bit> <bits> <s|u> <min> <max> <unit, "-" when none>
//   # values <id hex> <field> <value>=<name> ...   (a field that carries an enumeration; a
//   name may hold spaces: a pair ends where the next " <digits>=" begins)
//   <id hex> <data hex, "-" when empty> <field>=<raw value> ...
// Values: every field at min, at max, at 0 and -1 where allowed; each field alone at its min
// with the others at max and the other way round (so a field bleeding into a neighbour shows);
// then random in-range values from a fixed seed.
#include <cstdint>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "protocols/codec.hpp"
#include "tools/dbc.hpp"

namespace {

using orni::proto::FieldInfo;
using orni::proto::Frame;
using orni::proto::MessageInfo;

std::int64_t clamp(const FieldInfo& f, std::int64_t v) {
  return v < f.min ? f.min : v > f.max ? f.max : v;
}

bool print(const MessageInfo& m, const std::vector<std::int64_t>& v) {
  Frame f;
  if (!orni::proto::encode_raw(m.id, v.data(), v.size(), f)) {
    std::fprintf(stderr, "sample_frames: encode_raw refused a sample of %s\n", m.name);
    return false;
  }
  std::printf("%03X ", static_cast<unsigned>(f.id));
  if (f.dlc == 0) std::printf("-");
  for (int i = 0; i < f.dlc; ++i) std::printf("%02X", static_cast<unsigned>(f.data[i]));
  for (std::size_t i = 0; i < v.size(); ++i)
    std::printf(" %s=%lld", m.fields[i].name, static_cast<long long>(v[i]));
  std::printf("\n");
  return true;
}

}  // namespace

int main() {
  std::size_t count = 0;
  const MessageInfo* messages = orni::proto::all_messages(count);
  std::mt19937 rng(20240601);
  bool ok = true;
  for (std::size_t k = 0; k < count; ++k) {
    const MessageInfo& m = messages[k];
    std::printf("# message %03X %s %d %s\n", static_cast<unsigned>(m.id), m.name,
                static_cast<int>(m.dlc), m.from_host ? "host" : "rig");
    for (std::size_t i = 0; i < m.field_count; ++i) {
      const FieldInfo& f = m.fields[i];
      const std::string unit = orni::tools::unit_of(f.name);
      std::printf("# field %03X %s %d %d %c %lld %lld %s\n", static_cast<unsigned>(m.id), f.name,
                  static_cast<int>(f.start_bit), static_cast<int>(f.bits), f.is_signed ? 's' : 'u',
                  static_cast<long long>(f.min), static_cast<long long>(f.max),
                  unit.empty() ? "-" : unit.c_str());
    }
    for (const orni::tools::SignalValues& sv : orni::tools::signal_values()) {
      if (std::string(sv.message) != m.name) continue;
      std::printf("# values %03X %s", static_cast<unsigned>(m.id), sv.field);
      for (const orni::tools::EnumValue& v : sv.type->values)
        std::printf(" %lld=%s", static_cast<long long>(v.value), v.text);
      std::printf("\n");
    }
    const std::size_t n = m.field_count;
    std::vector<std::int64_t> lo(n), hi(n), zero(n), minus_one(n), one(n);
    for (std::size_t i = 0; i < n; ++i) {
      lo[i] = m.fields[i].min;
      hi[i] = m.fields[i].max;
      zero[i] = clamp(m.fields[i], 0);
      minus_one[i] = clamp(m.fields[i], -1);
      one[i] = clamp(m.fields[i], 1);
    }
    ok = print(m, lo) && print(m, hi) && print(m, zero) && print(m, minus_one) && print(m, one) && ok;
    for (std::size_t i = 0; i < n; ++i) {
      std::vector<std::int64_t> a = hi;
      a[i] = m.fields[i].min;
      std::vector<std::int64_t> b = lo;
      b[i] = m.fields[i].max;
      ok = print(m, a) && print(m, b) && ok;
    }
    for (int r = 0; r < 25; ++r) {
      std::vector<std::int64_t> v(n);
      for (std::size_t i = 0; i < n; ++i)
        v[i] = std::uniform_int_distribution<std::int64_t>(m.fields[i].min, m.fields[i].max)(rng);
      ok = print(m, v) && ok;
    }
  }
  if (std::fflush(stdout) != 0) ok = false;
  return ok ? 0 : 1;
}
