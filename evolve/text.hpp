#pragma once

// Two text forms used across the layers, in one place: the shortest text of a double that reads
// back as the same double, and the time now as ISO 8601 UTC (the journal, the rig's trials and
// its calibration stamp their records with it).

#include <charconv>
#include <ctime>
#include <string>

namespace orni::evolve {

// The shortest text that reads back as the same double (std::to_chars: exact and
// locale-independent), so 1.0000001 is not written as "1".
inline std::string shortest_text(double v) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

// The wall clock's time now, to the second, as "YYYY-MM-DDTHH:MM:SSZ".
inline std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  const std::size_t n = std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return std::string(buf, n);
}

}  // namespace orni::evolve
