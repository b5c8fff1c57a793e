#include "sim/evaluate.hpp"

#include <algorithm>
#include <cmath>
#include <optional>
#include <stdexcept>

#include "sim/servo_drive.hpp"

namespace orni::sim {

Evaluation begin_evaluation(const ModelSpec& model, const evolve::Pattern& pattern) {
  Evaluation ev;
  ev.metrics.actuation = model.actuation;
  ev.metrics.drive = model.drive.mode;
  ev.metrics.flap_frequency_hz = pattern.frequency_hz();
  return ev;
}

bool drive_table_for(const ModelSpec& model, const evolve::Pattern& pattern, Evaluation& ev,
                     evolve::TableBuild& table) {
  table = drive_table(model, pattern);
  ev.metrics.table_scale = table.scale;
  ev.metrics.table_clamped_samples = table.clamped_samples;
  if (!table.refused) return true;
  ev.outcome = Outcome::table_refused;
  ev.reason = table.reason;
  ev.fitness = kExplodedFitness;
  return false;
}

Evaluation evaluate(const ModelSpec& model, const FlightSpec& flight,
                    const evolve::Pattern& pattern, StepSink* sink) {
  if (!(flight.dt_s > 0) || !(flight.duration_s > 0)) {
    throw std::invalid_argument("flight needs dt_s > 0 and duration_s > 0");
  }
  if (flight.score == Score::stand) return evaluate_on_stand(model, flight, pattern);
  const long steps = std::lround(flight.duration_s / flight.dt_s);
  const double dt = flight.dt_s;

  World world(model.gravity_mps2);
  Ornithopter orn(world, model, Vec3(0, 0, flight.start_height_m), /*clamp_to_stand=*/false);

  Evaluation ev = begin_evaluation(model, pattern);
  Metrics& m = ev.metrics;
  StepState s;
  s.body_pos_m = Vec3(0, 0, flight.start_height_m);
  s.actuator_pos = {0, 0, 0};  // at rest
  s.actuator_rate = {0, 0, 0};
  ChannelValues last_rate{};

  // drive=servo-table: the stand's table, played as the firmware plays it, through the servos.
  std::optional<ServoFollower> servos;
  if (model.drive.mode == Drive::servo_table) {
    evolve::TableBuild table;
    if (!drive_table_for(model, pattern, ev, table)) return ev;
    servos.emplace(model, std::move(table), TablePlayer::kForever);
  }
  try {
    for (long step = 0; step < steps; ++step) {
      // The command of a step is the pattern at the start of the step.
      const double t = static_cast<double>(step) * dt;
      s.command = servos ? servos->velocity(t, s.actuator_pos, s.actuator_rate, dt)
                       : pattern.velocity(t);
      s.aero_force_N = orn.apply(s.command, dt);
      orn.ensure_integrable(dt);
      world.step(dt);
      ++m.steps;
      orn.after_step(dt);
      orn.observe(s);
      ev.outcome = orn.check(flight, ev.reason);
      if (ev.outcome != Outcome::completed) break;

      m.max_lift_N = std::max(m.max_lift_N, s.aero_force_N.z());
      m.max_up_velocity_mps = std::max(m.max_up_velocity_mps, s.body_vel_mps.z());
      for (std::size_t k = 0; k < evolve::kChannels; ++k) {
        m.peak_actuator_speed = std::max(m.peak_actuator_speed, std::abs(s.actuator_rate[k]));
        if (step > 0) {
          m.peak_actuator_accel =
              std::max(m.peak_actuator_accel, std::abs(s.actuator_rate[k] - last_rate[k]) / dt);
        }
      }
      last_rate = s.actuator_rate;
      for (int i = 0; i < kWings; ++i) {
        for (double force : orn.actuator_force(i)) {
          m.peak_actuator_force = std::max(m.peak_actuator_force, std::abs(force));
        }
      }
      m.peak_power_W = std::max(m.peak_power_W, s.power_W);
      if (sink) sink->on_step(t + dt, s, orn);
    }
  } catch (const OdeError& e) {
    ev.outcome = Outcome::ode_error;
    ev.reason = e.what();
  }
  m.simulated_s = static_cast<double>(m.steps) * dt;
  m.final_height_m = s.body_pos_m.z() - flight.start_height_m;
  const EnergyLedger& e = orn.energy();
  if (m.simulated_s > 0) m.mean_power_W = e.actuator_positive_J / m.simulated_s;
  m.actuator_work_J = e.actuator_J;
  m.actuator_positive_work_J = e.actuator_positive_J;
  m.aero_work_J = e.aero_J;
  m.gravity_work_J = e.gravity_J;
  m.joint_work_J = e.joint_J;
  m.kinetic_J = e.kinetic_J;
  m.potential_J = e.potential_J;
  m.energy_residual_J = e.residual_J();
  ev.fitness = ev.outcome == Outcome::completed ? m.final_height_m : kExplodedFitness;
  return ev;
}

}  // namespace orni::sim
