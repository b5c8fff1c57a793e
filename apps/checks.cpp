#include "apps/checks.hpp"

#include <sys/stat.h>

#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "apps/commands.hpp"

namespace orni::app {
namespace {

std::string fmt(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.10g", v);
  return buf;
}

// What a stat() found (stat never opens the file, so a FIFO cannot block it).
const char* kind_of(const struct stat& st) {
  if (S_ISDIR(st.st_mode)) return "a directory";
  if (S_ISFIFO(st.st_mode)) return "a FIFO";
  if (S_ISSOCK(st.st_mode)) return "a socket";
  if (S_ISCHR(st.st_mode)) return "a character device";
  if (S_ISBLK(st.st_mode)) return "a block device";
  if (S_ISREG(st.st_mode)) return "a regular file";
  return "not a regular file";
}

}  // namespace

std::string number_problem(const std::string& text, double lo, double hi) {
  double v = 0;
  const char* b = text.data();
  const char* e = b + text.size();
  const auto [p, ec] = std::from_chars(b, e, v);
  if (text.empty() || ec != std::errc() || p != e || !std::isfinite(v)) {
    return "'" + text + "' is not a finite number";
  }
  if (!(v >= lo && v <= hi)) return text + " is outside " + fmt(lo) + ".." + fmt(hi);
  return "";
}

std::string whole_problem(const std::string& text, std::int64_t lo, std::uint64_t hi) {
  const bool negative = !text.empty() && text[0] == '-';
  const std::string digits = negative ? text.substr(1) : text;
  const bool all_digits =
      !digits.empty() && digits.find_first_not_of("0123456789") == std::string::npos;
  const std::string range = std::to_string(lo) + ".." + std::to_string(hi);
  if (!all_digits) return "'" + text + "' is not a whole number (decimal digits)";
  std::uint64_t m = 0;
  const auto [p, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), m);
  if (ec != std::errc() || p != digits.data() + digits.size()) {
    return "'" + text + "' is outside " + range;
  }
  if (negative) {
    // -m >= lo, with lo < 0: m <= -lo (as unsigned, so that INT64_MIN works too).
    const std::uint64_t lim = lo < 0 ? static_cast<std::uint64_t>(-(lo + 1)) + 1 : 0;
    if (m != 0 && (lo >= 0 || m > lim)) return "'" + text + "' is outside " + range;
    return "";
  }
  if ((lo > 0 && m < static_cast<std::uint64_t>(lo)) || m > hi) {
    return "'" + text + "' is outside " + range;
  }
  return "";
}

std::string canonical_whole(const std::string& text) {
  const bool negative = !text.empty() && text[0] == '-';
  std::string digits = text.substr(negative ? 1 : 0);
  const auto first = digits.find_first_not_of('0');
  digits = first == std::string::npos ? "0" : digits.substr(first);
  return (negative && digits != "0" ? "-" : "") + digits;
}

double checked_number(const std::string& what, const std::string& text, double lo, double hi) {
  const std::string why = number_problem(text, lo, hi);
  if (!why.empty()) throw UsageError(what + ": " + why);
  double v = 0;
  std::from_chars(text.data(), text.data() + text.size(), v);
  return v;
}

std::uint64_t checked_whole(const std::string& what, const std::string& text, std::uint64_t lo,
                            std::uint64_t hi) {
  const std::string why = whole_problem(text, static_cast<std::int64_t>(lo), hi);
  if (!why.empty()) throw UsageError(what + ": " + why);
  std::uint64_t v = 0;
  std::from_chars(text.data(), text.data() + text.size(), v);
  return v;
}

void require_input_file(const std::string& what, const std::string& path) {
  struct stat st {};
  if (path.empty()) throw UsageError(what + ": an empty path");
  if (::stat(path.c_str(), &st) != 0) {
    throw UsageError(what + " " + path + ": " + std::strerror(errno));
  }
  if (!S_ISREG(st.st_mode)) {
    throw UsageError(what + " " + path + " is " + kind_of(st) + ", not a regular file");
  }
}

void require_output_file(const std::string& what, const std::string& path) {
  namespace fs = std::filesystem;
  if (path.empty()) throw UsageError(what + ": an empty path");
  const fs::path p(path);
  const fs::path dir = p.has_parent_path() ? p.parent_path() : fs::path(".");
  struct stat st {};
  if (::stat(dir.c_str(), &st) != 0 || !S_ISDIR(st.st_mode)) {
    throw UsageError(what + " " + path + ": " + dir.string() + " is not a directory");
  }
  if (::stat(path.c_str(), &st) == 0 && !S_ISREG(st.st_mode)) {
    throw UsageError(what + " " + path + " is " + kind_of(st) + ", not a file to write");
  }
}

void require_output_dir(const std::string& what, const std::string& path) {
  namespace fs = std::filesystem;
  if (path.empty()) throw UsageError(what + ": an empty path");
  fs::path p(path);
  struct stat st {};
  if (::stat(p.c_str(), &st) == 0) {
    if (!S_ISDIR(st.st_mode)) throw UsageError(what + " " + path + " is " + kind_of(st) + ", not a directory");
    return;
  }
  // Absent: it will be created; whatever exists nearest above it must be a directory.
  for (fs::path up = p.parent_path(); !up.empty(); up = up.parent_path()) {
    if (::stat(up.c_str(), &st) == 0) {
      if (!S_ISDIR(st.st_mode)) {
        throw UsageError(what + " " + path + ": " + up.string() + " is " + kind_of(st) +
                         ", not a directory");
      }
      return;
    }
    if (up == up.parent_path()) break;
  }
}

void require_log_iface(const std::string& what, const std::string& name) {
  bool ok = !name.empty() && name.size() <= 15;
  bool digits_only = true;
  for (const char c : name) {
    const auto u = static_cast<unsigned char>(c);
    if (!(std::isalnum(u) || c == '_' || c == '-' || c == '.')) ok = false;
    if (!std::isdigit(u)) digits_only = false;
  }
  if (!ok || digits_only) {
    throw UsageError(what + ": '" + name + "' is not an interface name (1..15 of A-Z a-z 0-9 _ - ., "
                     "not only digits)");
  }
}

}  // namespace orni::app
