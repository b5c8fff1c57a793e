#include "rig/stand_prediction.hpp"

#include <array>
#include <cmath>
#include <exception>
#include <string>

#include "sim/evaluate.hpp"

namespace orni::rig {

sim::StandSetup predicted_stand(const sim::Preset& p, const Limits& limits, TablePolicy policy,
                                const TrialSpec& trial) {
  std::array<proto::ChannelLimits, 3> ch{};
  for (std::size_t c = 0; c < 3; ++c) ch[c] = limits.channel[c].limits;
  return sim::stand_setup(p.model, p.flight, servo_limits(ch), static_cast<int>(limits.tick_us),
                          policy, trial.ramp_in_cycles, trial.settle_cycles, trial.measure_cycles,
                          trial.ramp_out_cycles);
}

std::optional<sim::StandSetup> predicted_stand(const evolve::Journal& journal,
                                               const sim::Preset& p) {
  const auto toml = journal.meta("rig.limits_toml");
  if (!toml) return std::nullopt;
  const Limits limits = parse_limits(*toml, journal.path() + " (rig.limits_toml)");
  const TablePolicy policy =
      table_policy_from_string(journal.meta("rig.table_policy").value_or("refuse"));
  TrialSpec trial;
  if (const auto m = journal.meta("rig.measure_cycles")) trial.measure_cycles = std::stoi(*m);
  return predicted_stand(p, limits, policy, trial);
}

double predicted_stand_force_N(const sim::StandSetup& stand, const sim::Preset& p,
                               const evolve::Genome& genome) {
  try {
    const sim::Evaluation ev = sim::evaluate_on_stand(
        stand.model, stand.flight, evolve::Pattern::decode(p.pattern, genome, p.ranges));
    if (ev.outcome == sim::Outcome::completed) return ev.fitness;
  } catch (const std::exception&) {
  }
  return NAN;
}

}  // namespace orni::rig
