// The simulator's side of a MAP-Elites repertoire (evolve/map_elites.hpp): the behaviour grid of
// a preset and each genome's descriptors, measured on the servo table the preset plays
// (drive=servo-table: the run's limits, tick and table policy, sim/servo_drive.hpp), so they
// mean the same for sine and Bezier patterns and for the stand that plays the same table.
#pragma once

#include <vector>

#include "evolve/map_elites.hpp"
#include "sim/presets.hpp"

namespace orni::sim {

// The default grid: flap_hz x stroke_us x phase_rad, 8 x 8 x 8 (docs/evolution.md, "Repertoire").
inline const std::vector<int> kRepertoireBins = {8, 8, 8};

// The preset's behaviour spec (evolve::behaviour_spec under its drive limits and channel map).
// Throws std::invalid_argument unless the preset plays a servo table (drive.mode=servo-table).
evolve::RepertoireSpec repertoire_spec(const Preset& p, std::vector<int> bins = kRepertoireBins);

// Each genome's normalised descriptors under `spec`, from the table the preset plays; nothing
// when the genome cannot be decoded or its table is refused.
evolve::DescriptorFn table_descriptors(const Preset& p, const evolve::RepertoireSpec& spec);

}  // namespace orni::sim
