#include "sim/sim_evaluator.hpp"

#include <algorithm>
#include <atomic>
#include <exception>
#include <stdexcept>
#include <thread>

#include "sim/evaluate.hpp"

namespace orni::sim {

SimEvaluator::SimEvaluator(const Preset& preset, int threads) : preset_(preset) {
  if (threads < 0) throw std::invalid_argument("threads must be >= 0");
  threads_ = threads > 0 ? threads : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  ensure_ode_ready();  // dInitODE2 before any worker starts
}

std::size_t SimEvaluator::gene_count() const { return evolve::gene_count(preset_.pattern); }

std::string SimEvaluator::describe() const {
  return "simulator " + preset_.name + ", " + std::string(to_string(preset_.model.actuation)) +
         " model, " + std::string(to_string(preset_.model.aero.model)) + " aero, " +
         std::to_string(threads_) + (threads_ == 1 ? " thread" : " threads");
}

std::vector<std::pair<std::string, double>> metric_pairs(const Metrics& m) {
  // Hinges turn (direct), struts extend (cable): the actuator metrics' names carry their unit.
  const bool hinges = m.actuation == Actuation::direct;
  std::vector<std::pair<std::string, double>> out{{"max_lift_N", m.max_lift_N},
          {"max_up_velocity_mps", m.max_up_velocity_mps},
          {"flap_frequency_hz", m.flap_frequency_hz},
          {hinges ? "peak_actuator_speed_radps" : "peak_actuator_speed_mps", m.peak_actuator_speed},
          {hinges ? "peak_actuator_accel_radps2" : "peak_actuator_accel_mps2",
           m.peak_actuator_accel},
          {hinges ? "peak_actuator_torque_Nm" : "peak_actuator_force_N", m.peak_actuator_force},
          {"mean_power_W", m.mean_power_W},
          {"peak_power_W", m.peak_power_W},
          {"final_height_m", m.final_height_m},
          {"simulated_s", m.simulated_s},
          {"actuator_work_J", m.actuator_work_J},
          {"actuator_positive_work_J", m.actuator_positive_work_J},
          {"aero_work_J", m.aero_work_J},
          {"gravity_work_J", m.gravity_work_J},
          {"joint_work_J", m.joint_work_J},
          {"kinetic_J", m.kinetic_J},
          {"potential_J", m.potential_J},
          {"energy_residual_J", m.energy_residual_J}};
  if (m.score == Score::stand) {
    const char* axis[3] = {"x", "y", "z"};
    for (int a = 0; a < 3; ++a) {
      out.emplace_back(std::string("stand_mean_force_") + axis[a] + "_N", m.stand_mean_force_N[a]);
    }
    for (int a = 0; a < 3; ++a) {
      out.emplace_back(std::string("stand_peak_force_") + axis[a] + "_N", m.stand_peak_force_N[a]);
    }
    for (int a = 0; a < 3; ++a) {
      out.emplace_back(std::string("stand_run_peak_force_") + axis[a] + "_N",
                       m.stand_run_peak_force_N[a]);
    }
    out.emplace_back("stand_spread_z_N", m.stand_spread_z_N);
    out.emplace_back("stand_cycles", m.stand_cycles);
  }
  if (m.drive == Drive::servo_table) {
    out.emplace_back("table_scale", m.table_scale);
    out.emplace_back("table_clamped_samples", m.table_clamped_samples);
  }
  return out;
}

evolve::Result SimEvaluator::evaluate_one(const evolve::Genome& genome) const {
  evolve::Result r;
  evolve::Pattern pattern;
  try {
    pattern = evolve::Pattern::decode(preset_.pattern, genome, preset_.ranges);
  } catch (const std::invalid_argument& e) {
    r.ok = false;
    r.outcome = "invalid-genome";
    r.reason = e.what();
    return r;
  }
  const Evaluation ev = sim::evaluate(preset_.model, preset_.flight, pattern);
  r.fitness = ev.fitness;
  r.ok = ev.outcome == Outcome::completed;
  r.outcome = std::string(to_string(ev.outcome));
  r.reason = ev.reason;
  r.metrics = metric_pairs(ev.metrics);
  return r;
}

std::vector<evolve::Result> SimEvaluator::do_evaluate(std::span<const evolve::Candidate> batch) {
  std::vector<evolve::Result> out(batch.size());
  std::atomic<std::size_t> next{0};
  std::exception_ptr failure;
  std::atomic<bool> failed{false};
  auto work = [&] {
    try {
      for (std::size_t i; (i = next.fetch_add(1)) < batch.size();) out[i] = evaluate_one(batch[i].genome);
    } catch (...) {
      if (!failed.exchange(true)) failure = std::current_exception();
    }
  };
  const int n = std::min<int>(threads_, static_cast<int>(batch.size()));
  if (n <= 1) {
    work();
  } else {
    std::vector<std::jthread> pool;
    for (int t = 0; t < n; ++t) pool.emplace_back(work);
  }
  if (failure) std::rethrow_exception(failure);
  return out;
}

}  // namespace orni::sim
