#include "sim/repertoire.hpp"

#include <stdexcept>

#include "sim/servo_drive.hpp"

namespace orni::sim {

evolve::RepertoireSpec repertoire_spec(const Preset& p, std::vector<int> bins) {
  if (p.model.drive.mode != Drive::servo_table) {
    throw std::invalid_argument("a repertoire's descriptors are measured on the servo table as "
                                "played: needs drive.mode=servo-table (or --limits)");
  }
  return evolve::behaviour_spec(p.pattern, p.ranges, p.model.drive.limits,
                                drive_channel_map(p.model),
                                p.model.actuation == Actuation::direct, std::move(bins));
}

evolve::DescriptorFn table_descriptors(const Preset& p, const evolve::RepertoireSpec& spec) {
  return [p, spec](const evolve::Genome& g) -> std::optional<std::vector<double>> {
    std::optional<evolve::Pattern> pattern;
    try {
      pattern = evolve::Pattern::decode(p.pattern, g, p.ranges);
    } catch (const std::invalid_argument&) {
      return std::nullopt;
    }
    const evolve::TableBuild t = drive_table(p.model, *pattern);
    const auto b = evolve::table_behaviour(t, drive_channel_map(p.model), p.model.drive.limits,
                                           p.model.actuation == Actuation::direct);
    if (!b) return std::nullopt;
    return evolve::normalise(spec, *b);
  };
}

}  // namespace orni::sim
