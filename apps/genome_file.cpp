#include "apps/genome_file.hpp"

#include <sys/stat.h>

#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

namespace orni::app {

evolve::Genome load_genome(const std::string& path, evolve::PatternKind pattern) {
  auto fail = [&](const std::string& why) {
    throw std::runtime_error("genome file " + path + ": " + why);
  };
  // Looked at before it is opened: a FIFO or a device would block the read, or never end.
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) fail("cannot be opened");
  if (!S_ISREG(st.st_mode)) fail("is not a regular file");
  std::ifstream in(path);
  if (!in) fail("cannot be opened");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const nlohmann::json::parse_error& e) {
    fail("is not valid JSON (byte " + std::to_string(e.byte) + ")");
  }
  if (!j.is_object()) fail("must be a JSON object with a \"genes\" array");
  if (j.contains("pattern")) {
    if (!j["pattern"].is_string()) fail("\"pattern\" must be a string");
    const std::string kind = j["pattern"].get<std::string>();
    if (kind != evolve::to_string(pattern)) {
      fail("holds a " + kind + " pattern, the preset needs " +
           std::string(evolve::to_string(pattern)));
    }
  }
  if (!j.contains("genes") || !j["genes"].is_array()) fail("has no \"genes\" array");
  evolve::Genome g;
  for (const auto& v : j["genes"]) {
    if (!v.is_number()) fail("gene " + std::to_string(g.genes.size()) + " is not a number");
    g.genes.push_back(v.get<double>());
  }
  const std::string why = evolve::validate(g, evolve::gene_count(pattern));
  if (!why.empty()) fail(why);
  return g;
}


}  // namespace orni::app
