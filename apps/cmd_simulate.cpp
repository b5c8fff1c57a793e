// `orni simulate` and `orni presets`: one genome flown (free or on the stand), the presets
// listed and shown.
#include <algorithm>
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

#include "apps/checks.hpp"
#include "apps/commands.hpp"
#include "apps/genome_file.hpp"
#include "apps/trace_csv.hpp"
#include "sim/evaluate.hpp"
#include "sim/presets.hpp"
#include "sim/sim_evaluator.hpp"
#include "sim/stand.hpp"

namespace orni::app {
namespace {

const char* channel_unit(const sim::Preset& p) {
  return p.model.actuation == sim::Actuation::direct ? "rad" : "m";
}

// The genome --genome names, or the preset's demonstration, decoded into its pattern.
evolve::Pattern simulated_pattern(const sim::Preset& p, const std::string& genome_file) {
  evolve::Genome g = p.demo;
  if (!genome_file.empty()) {
    try {
      g = load_genome(genome_file, p.pattern);
    } catch (const std::runtime_error& e) {
      throw UsageError(e.what());
    }
  } else if (g.genes.size() != evolve::gene_count(p.pattern)) {
    throw UsageError("preset " + p.name + " with pattern.kind=" +
                     std::string(evolve::to_string(p.pattern)) +
                     " has no demonstration genome; give one with --genome");
  }
  try {
    return evolve::Pattern::decode(p.pattern, g, p.ranges);
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
}

int simulate_on_stand(const SimulateArgs& a, const sim::Preset& p,
                      const evolve::Pattern& pattern) {
  sim::StandTrial t;
  try {
    t = sim::run_on_stand(p.model, p.flight, pattern, a.stand_s, std::min(1.0, a.stand_s / 4));
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
  const double weight_N = p.model.total_mass_kg() * p.model.gravity_mps2;
  if (a.json) {
    nlohmann::json j = {{"preset", p.name},
                        {"outcome", sim::to_string(t.outcome)},
                        {"reason", t.reason},
                        {"cycles", t.cycles},
                        {"mean_force_stand_N",
                         {t.mean_force_stand_N.x(), t.mean_force_stand_N.y(),
                          t.mean_force_stand_N.z()}},
                        {"mean_lift_N", t.mean_force_stand_N.z() + weight_N},
                        {"weight_N", weight_N}};
    std::cout << j.dump(2) << "\n";
  } else {
    std::printf("preset          %s (on the test stand)\n", p.name.c_str());
    std::printf("outcome         %s%s%s\n", std::string(sim::to_string(t.outcome)).c_str(),
                t.reason.empty() ? "" : ": ", t.reason.c_str());
    std::printf("averaged        %d cycles, %.3f s\n", t.cycles, t.averaged_s);
    std::printf("mean force      x %.4f  y %.4f  z %.4f N (stand frame, weight included)\n",
                t.mean_force_stand_N.x(), t.mean_force_stand_N.y(), t.mean_force_stand_N.z());
    std::printf("mean lift       %.4f N against a weight of %.4f N\n",
                t.mean_force_stand_N.z() + weight_N, weight_N);
  }
  return t.outcome == sim::Outcome::completed ? 0 : 1;
}

void print_flight(const SimulateArgs& a, const sim::Preset& p, const sim::Evaluation& ev) {
  const sim::Metrics& m = ev.metrics;
  const char* u = channel_unit(p);
  std::printf("preset             %s\n", p.name.c_str());
  std::printf("fitness            %.4f m (height gained in %.2f s)\n", ev.fitness,
              m.simulated_s);
  std::printf("outcome            %s%s%s\n", std::string(sim::to_string(ev.outcome)).c_str(),
              ev.reason.empty() ? "" : ": ", ev.reason.c_str());
  std::printf("max lift           %.4f N (weight %.4f N)\n", m.max_lift_N,
              p.model.total_mass_kg() * p.model.gravity_mps2);
  std::printf("max up velocity    %.4f m/s\n", m.max_up_velocity_mps);
  std::printf("flap frequency     %.4f Hz\n", m.flap_frequency_hz);
  std::printf("peak actuator      %.4f %s/s, %.1f %s/s^2\n", m.peak_actuator_speed, u,
              m.peak_actuator_accel, u);
  std::printf("power              %.4f W mean, %.4f W peak\n", m.mean_power_W, m.peak_power_W);
  std::printf("work               actuators %.4f J, air %.4f J, gravity %.4f J, joints %.4f J\n",
              m.actuator_work_J, m.aero_work_J, m.gravity_work_J, m.joint_work_J);
  std::printf("energy             kinetic %.4f J (residual %.4f J), potential %.4f J\n",
              m.kinetic_J, m.energy_residual_J, m.potential_J);
  if (!a.trace.empty()) std::printf("trace              %s\n", a.trace.c_str());
}

}  // namespace

int run_simulate(const SimulateArgs& a) {
  const sim::Preset p = preset_with(a.preset, a.overrides);
  if (!a.trace.empty()) require_output_file("--trace", a.trace);
  const evolve::Pattern pattern = simulated_pattern(p, a.genome);
  if (a.stand_s > 0) return simulate_on_stand(a, p, pattern);

  TraceCsv trace;
  const sim::Evaluation ev =
      sim::evaluate(p.model, p.flight, pattern, a.trace.empty() ? nullptr : &trace);
  if (!a.trace.empty()) write_file_atomically(a.trace, trace.text());
  if (a.json) {
    nlohmann::json j = {{"preset", p.name},
                        {"fitness", ev.fitness},
                        {"outcome", sim::to_string(ev.outcome)},
                        {"reason", ev.reason},
                        {"steps", ev.metrics.steps}};
    for (const auto& [name, value] : sim::metric_pairs(ev.metrics)) j[name] = value;
    std::cout << j.dump(2) << "\n";
  } else {
    print_flight(a, p, ev);
  }
  return 0;
}

int run_presets(const std::string& name, const std::vector<std::string>& overrides) {
  if (name.empty()) {
    for (const auto& n : sim::preset_names()) {
      std::printf("%-14s %s\n", n.c_str(), sim::preset(n).description.c_str());
    }
    return 0;
  }
  const sim::Preset p = preset_with(name, overrides);
  std::printf("# %s: %s\n", p.name.c_str(), p.description.c_str());
  for (const auto& [k, v] : sim::settings(p)) {
    const std::string domain = sim::setting_domain(k);
    std::printf("%-28s %-14s # %s%s%s%s\n", k.c_str(), v.c_str(),
                std::string(sim::setting_doc(k)).c_str(), domain.empty() ? "" : " (",
                domain.c_str(), domain.empty() ? "" : ")");
  }
  return 0;
}

}  // namespace orni::app
