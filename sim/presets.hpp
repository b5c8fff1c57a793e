// The paper's experiments as named presets (section 3), and the flat `section.key=value`
// settings through which every chosen value can be overridden (`orni ... --set key=value`).
#pragma once

#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "evolve/ga.hpp"
#include "evolve/genome.hpp"
#include "evolve/pattern.hpp"
#include "sim/model.hpp"

namespace orni::sim {

// The GA's numbers from the paper, carried by the preset for `orni evolve`.
struct EvolutionSpec {
  evolve::GaConfig ga;  // population, fractions, rates, mutation range
  int generations = 200;
};

struct Preset {
  std::string name;
  std::string description;
  evolve::PatternKind pattern = evolve::PatternKind::sine;
  evolve::PatternRanges ranges;
  ModelSpec model;
  FlightSpec flight;
  EvolutionSpec evolution;
  evolve::Genome demo;  // the documented demonstration pattern of `orni simulate`
};

std::vector<std::string> preset_names();
// Throws std::invalid_argument("unknown preset 'x' (known: ...)").
Preset preset(std::string_view name);

// Every setting of a preset as (key, value text), in a stable order.
std::vector<std::pair<std::string, std::string>> settings(const Preset& p);
// One line of documentation per key (unit and meaning).
std::string_view setting_doc(std::string_view key);
// The values a numeric key takes, e.g. "> 0, <= 3600" ("" for the others). Every number has
// a finite maximum.
std::string setting_domain(std::string_view key);
// Sets one setting from text; throws std::invalid_argument with a one-line reason for an unknown
// key, an unparsable value or a value outside the setting's domain.
void set_setting(Preset& p, std::string_view key, std::string_view value);
// "key=value" form of set_setting.
void apply_override(Preset& p, std::string_view assignment);

// A run's config as the journal keeps it: ("preset", name) then every setting.
using ConfigPairs = std::vector<std::pair<std::string, std::string>>;
ConfigPairs config_pairs(const Preset& p);
// Rebuilds the preset from a journal's config; throws std::runtime_error naming an unknown
// setting or value (a journal from another version of orni).
Preset preset_from_config(const ConfigPairs& config);

}  // namespace orni::sim
