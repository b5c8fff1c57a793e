#include "evolve/repertoire.hpp"

#include <sys/stat.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <stdexcept>

#include "evolve/atomic_file.hpp"

namespace orni::evolve {

namespace {

using nlohmann::json;

constexpr const char* kFormat = "orni-repertoire";
constexpr int kVersion = 1;

std::string num(double v) {
  std::ostringstream os;
  os.precision(17);
  os << v;
  return os.str();
}

std::string spec_problem(const RepertoireSpec& s) {
  if (s.names.empty()) return "the spec has no descriptors";
  const std::size_t n = s.names.size();
  if (s.bins.size() != n || s.lo.size() != n || s.hi.size() != n) {
    return "the spec's names, bins, lo and hi differ in length";
  }
  std::set<std::string> seen;
  for (std::size_t i = 0; i < n; ++i) {
    const std::string d = "descriptor " + std::to_string(i);
    if (s.names[i].empty()) return d + " has an empty name";
    if (!seen.insert(s.names[i]).second) return d + " repeats the name \"" + s.names[i] + "\"";
    if (s.bins[i] < 1) return d + " (" + s.names[i] + ") has " + std::to_string(s.bins[i]) + " bins";
    if (!std::isfinite(s.lo[i]) || !std::isfinite(s.hi[i])) {
      return d + " (" + s.names[i] + ") has a non-finite lo or hi";
    }
    if (!(s.lo[i] < s.hi[i])) return d + " (" + s.names[i] + ") has lo >= hi";
  }
  return "";
}

std::string elite_problem(const RepertoireSpec& s, PatternKind pattern, const Elite& e) {
  const std::size_t n = s.names.size();
  if (e.cell.size() != n) return "has " + std::to_string(e.cell.size()) + " cell indices, not " + std::to_string(n);
  if (e.descriptor.size() != n) {
    return "has " + std::to_string(e.descriptor.size()) + " descriptors, not " + std::to_string(n);
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (e.cell[i] < 0 || e.cell[i] >= s.bins[i]) {
      return "cell index " + std::to_string(e.cell[i]) + " of " + s.names[i] +
             " is outside the grid (0.." + std::to_string(s.bins[i] - 1) + ")";
    }
    const double d = e.descriptor[i];
    if (!std::isfinite(d)) return "descriptor " + s.names[i] + " is not finite";
    if (d < 0.0 || d > 1.0) return "descriptor " + s.names[i] + " = " + num(d) + " is outside [0, 1]";
    if (bin_of(d, s.bins[i]) != e.cell[i]) {
      return "descriptor " + s.names[i] + " = " + num(d) + " is not in its cell's bin " +
             std::to_string(e.cell[i]);
    }
  }
  if (!std::isfinite(e.fitness)) return "fitness is not finite";
  const std::string why = validate(e.genome, gene_count(pattern));
  if (!why.empty()) return "genome: " + why;
  return "";
}

// Throws with `what` when `j` is not an array of numbers; `ints` asks for integers.
std::vector<double> numbers(const json& j, const std::string& what) {
  if (!j.is_array()) throw std::runtime_error(what + " is not an array");
  std::vector<double> out;
  for (const auto& v : j) {
    if (v.is_null()) throw std::runtime_error(what + " holds a non-finite number (null)");
    if (!v.is_number()) throw std::runtime_error(what + " holds something that is not a number");
    out.push_back(v.get<double>());
  }
  return out;
}

std::vector<int> integers(const json& j, const std::string& what) {
  if (!j.is_array()) throw std::runtime_error(what + " is not an array");
  std::vector<int> out;
  for (const auto& v : j) {
    if (!v.is_number_integer()) throw std::runtime_error(what + " holds something that is not an integer");
    const auto x = v.get<std::int64_t>();
    if (x < -1000000 || x > 1000000) throw std::runtime_error(what + " holds an integer out of range");
    out.push_back(static_cast<int>(x));
  }
  return out;
}

const json& field(const json& j, const char* name, const std::string& where) {
  if (!j.is_object()) throw std::runtime_error(where + " is not a JSON object");
  const auto it = j.find(name);
  if (it == j.end()) throw std::runtime_error(where + " has no \"" + name + "\"");
  return *it;
}

double number(const json& j, const std::string& what) {
  if (j.is_null()) throw std::runtime_error(what + " is not finite (null)");
  if (!j.is_number()) throw std::runtime_error(what + " is not a number");
  return j.get<double>();
}

Repertoire from_json(const json& j) {
  const json& format = field(j, "format", "the file");
  if (!format.is_string() || format.get<std::string>() != kFormat) {
    throw std::runtime_error("\"format\" is not \"" + std::string(kFormat) + "\"");
  }
  const json& version = field(j, "version", "the file");
  if (!version.is_number_integer() || version.get<std::int64_t>() != kVersion) {
    throw std::runtime_error("\"version\" is not " + std::to_string(kVersion));
  }
  Repertoire r;
  const json& pattern = field(j, "pattern", "the file");
  if (!pattern.is_string()) throw std::runtime_error("\"pattern\" is not a string");
  try {
    r.pattern = pattern_kind_from_string(pattern.get<std::string>());
  } catch (const std::invalid_argument&) {
    throw std::runtime_error("\"pattern\" \"" + pattern.get<std::string>() + "\" is not sine or bezier");
  }
  const json& source = field(j, "source", "the file");
  if (!source.is_string()) throw std::runtime_error("\"source\" is not a string");
  r.source = source.get<std::string>();
  const json& evals = field(j, "evaluations", "the file");
  if (!evals.is_number_integer() || evals.get<std::int64_t>() < 0) {
    throw std::runtime_error("\"evaluations\" is not a count");
  }
  r.evaluations = evals.get<std::int64_t>();

  const json& spec = field(j, "spec", "the file");
  const json& names = field(spec, "names", "\"spec\"");
  if (!names.is_array()) throw std::runtime_error("spec.names is not an array");
  for (const auto& v : names) {
    if (!v.is_string()) throw std::runtime_error("spec.names holds something that is not a string");
    r.spec.names.push_back(v.get<std::string>());
  }
  r.spec.bins = integers(field(spec, "bins", "\"spec\""), "spec.bins");
  r.spec.lo = numbers(field(spec, "lo", "\"spec\""), "spec.lo");
  r.spec.hi = numbers(field(spec, "hi", "\"spec\""), "spec.hi");

  const json& elites = field(j, "elites", "the file");
  if (!elites.is_array()) throw std::runtime_error("\"elites\" is not an array");
  for (std::size_t i = 0; i < elites.size(); ++i) {
    const std::string where = "elite " + std::to_string(i);
    const json& e = elites[i];
    Elite el;
    el.cell = integers(field(e, "cell", where), where + ": cell");
    el.descriptor = numbers(field(e, "descriptor", where), where + ": descriptor");
    el.genome.genes = numbers(field(e, "genome", where), where + ": genome");
    el.fitness = number(field(e, "fitness", where), where + ": fitness");
    r.elites.push_back(std::move(el));
  }
  return r;
}

json to_json(const Repertoire& r) {
  json elites = json::array();
  for (const Elite& e : r.elites) {
    elites.push_back(json{{"cell", e.cell},
                          {"descriptor", e.descriptor},
                          {"fitness", e.fitness},
                          {"genome", e.genome.genes}});
  }
  return json{{"format", kFormat},
              {"version", kVersion},
              {"pattern", std::string(to_string(r.pattern))},
              {"source", r.source},
              {"evaluations", r.evaluations},
              {"spec", json{{"names", r.spec.names},
                            {"bins", r.spec.bins},
                            {"lo", r.spec.lo},
                            {"hi", r.spec.hi}}},
              {"elites", std::move(elites)}};
}

}  // namespace

int bin_of(double d, int bins) {
  if (!(d > 0.0)) return 0;  // NaN too: callers validate before
  if (d >= 1.0) return bins - 1;
  return std::min(bins - 1, static_cast<int>(std::floor(d * bins)));
}

std::size_t cell_index(const RepertoireSpec& spec, const std::vector<int>& cell) {
  std::size_t at = 0;
  for (std::size_t i = 0; i < spec.bins.size(); ++i) {
    at = at * static_cast<std::size_t>(spec.bins[i]) + static_cast<std::size_t>(cell[i]);
  }
  return at;
}

std::size_t cell_count(const RepertoireSpec& spec) {
  std::size_t n = 1;
  for (const int b : spec.bins) n *= static_cast<std::size_t>(b);
  return n;
}

std::string validate(const Repertoire& r) {
  if (const std::string why = spec_problem(r.spec); !why.empty()) return why;
  if (r.evaluations < 0) return "evaluations is negative";
  std::set<std::size_t> cells;
  for (std::size_t i = 0; i < r.elites.size(); ++i) {
    const Elite& e = r.elites[i];
    if (const std::string why = elite_problem(r.spec, r.pattern, e); !why.empty()) {
      return "elite " + std::to_string(i) + ": " + why;
    }
    if (!cells.insert(cell_index(r.spec, e.cell)).second) {
      std::string c;
      for (const int x : e.cell) c += (c.empty() ? "" : ",") + std::to_string(x);
      return "elite " + std::to_string(i) + ": cell (" + c + ") is given twice";
    }
  }
  return "";
}

void save_repertoire(const std::string& path, const Repertoire& r) {
  if (const std::string why = validate(r); !why.empty()) {
    throw std::runtime_error("repertoire " + path + ": not written: " + why);
  }
  Repertoire sorted = r;
  std::sort(sorted.elites.begin(), sorted.elites.end(), [&](const Elite& a, const Elite& b) {
    return cell_index(r.spec, a.cell) < cell_index(r.spec, b.cell);
  });
  write_file_atomically(path, to_json(sorted).dump(1) + "\n");
}

Repertoire load_repertoire(const std::string& path) {
  auto fail = [&](const std::string& why) -> void {
    throw std::runtime_error("repertoire " + path + ": " + why);
  };
  // Looked at before it is opened: a FIFO or a device would block the read, or never end.
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) fail("cannot be opened");
  if (!S_ISREG(st.st_mode)) fail("is not a regular file");
  std::ifstream in(path, std::ios::binary);
  if (!in) fail("cannot be opened");
  json j;
  try {
    j = json::parse(in);
  } catch (const json::parse_error& e) {
    fail("is not valid JSON (byte " + std::to_string(e.byte) + ")");
  } catch (const json::out_of_range&) {
    fail("holds a non-finite number (a literal too large for a double)");
  }
  Repertoire r;
  try {
    r = from_json(j);
  } catch (const std::runtime_error& e) {
    fail(e.what());
  }
  if (const std::string why = validate(r); !why.empty()) fail(why);
  std::sort(r.elites.begin(), r.elites.end(), [&](const Elite& a, const Elite& b) {
    return cell_index(r.spec, a.cell) < cell_index(r.spec, b.cell);
  });
  return r;
}

}  // namespace orni::evolve
