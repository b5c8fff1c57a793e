#include "sim/stand.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>
#include <vector>

#include "sim/evaluate.hpp"
#include "sim/servo_drive.hpp"

namespace orni::sim {

StandPlant::StandPlant(const ModelSpec& model, double dt_s, double height_m)
    : world_(model.gravity_mps2),
      orn_(world_, model, Vec3(0, 0, height_m), /*clamp_to_stand=*/true),
      dt_s_(dt_s) {
  if (!(dt_s > 0)) throw std::invalid_argument("stand needs dt_s > 0");
  orn_.observe(last_.state);
}

StandReading StandPlant::step(const ChannelValues& velocity) {
  last_.state.command = velocity;
  last_.state.aero_force_N = orn_.apply(velocity, dt_s_);
  orn_.ensure_integrable(dt_s_);
  world_.step(dt_s_);
  orn_.after_step(dt_s_);
  t_s_ += dt_s_;
  orn_.observe(last_.state);
  last_.t_s = t_s_;
  last_.force_stand_N = orn_.stand_force_N();
  last_.torque_stand_Nm = orn_.stand_torque_Nm();
  return last_;
}

StandSetup stand_setup(ModelSpec model, FlightSpec flight, const evolve::ServoLimitSet& limits,
                       int tick_us, evolve::TablePolicy policy, int ramp_in_cycles,
                       int settle_cycles, int measure_cycles, int ramp_out_cycles) {
  model.drive.mode = Drive::servo_table;
  model.drive.limits = limits;
  model.drive.tick_us = tick_us;
  model.drive.policy = policy;
  flight.score = Score::stand;
  flight.stand.ramp_in_cycles = ramp_in_cycles;
  flight.stand.settle_cycles = settle_cycles;
  flight.stand.measure_cycles = measure_cycles;
  flight.stand.ramp_out_cycles = ramp_out_cycles;
  flight.stand.force_limit_N = std::numeric_limits<double>::infinity();
  return {std::move(model), std::move(flight)};
}

StandTrial run_on_stand(const ModelSpec& model, const FlightSpec& flight,
                        const evolve::Pattern& pattern, double duration_s, double settle_s) {
  StandPlant plant(model, flight.dt_s, flight.start_height_m);
  StandTrial out;
  const double period = pattern.period_s();
  out.cycles = static_cast<int>(std::floor((duration_s - settle_s) / period));
  if (out.cycles < 1) throw std::invalid_argument("stand trial shorter than one flap period");
  const double t_begin = duration_s - out.cycles * period;
  const long steps = std::lround(duration_s / flight.dt_s);
  Vec3 sum = Vec3::Zero(), peak = Vec3::Zero();
  long n = 0;
  try {
    for (long k = 0; k < steps; ++k) {
      const StandReading& r = plant.step(pattern.velocity(static_cast<double>(k) * flight.dt_s));
      out.outcome = plant.ornithopter().check(flight, out.reason);
      if (out.outcome != Outcome::completed) break;
      if (r.t_s <= t_begin) continue;
      sum += r.force_stand_N;
      for (int a = 0; a < 3; ++a) {
        if (std::abs(r.force_stand_N[a]) > std::abs(peak[a])) peak[a] = r.force_stand_N[a];
      }
      ++n;
    }
  } catch (const OdeError& e) {
    out.outcome = Outcome::ode_error;
    out.reason = e.what();
  }
  if (n > 0) out.mean_force_stand_N = sum / static_cast<double>(n);
  out.peak_force_stand_N = peak;
  out.averaged_s = static_cast<double>(n) * flight.dt_s;
  return out;
}

}  // namespace orni::sim

namespace orni::sim {

namespace {

// The measured window's bookkeeping, as rig::run_trial keeps it.
struct Window {
  long begin = 0, end = 0, per_cycle = 0;
  std::array<double, 3> sum{};
  std::vector<double> cycle_sum;
  std::vector<long> cycle_n;
  double lateral = 0;
  long n = 0;
};

// One firmware tick of the plant, following the servos' pulses: the load cell's sample is the
// force averaged over the tick's plant steps, as the simulated rig's cell converts it (an ADC
// integrates over its conversion; a sample of the last step alone aliases the step-to-step
// ripple of the servo loop into the mean).
Vec3 tick_force(StandPlant& plant, const ServoFollower& servos, long substeps) {
  Vec3 sum = Vec3::Zero();
  for (long k = 0; k < substeps; ++k) {
    const StepState& s = plant.last().state;
    sum += plant.step(servos.velocity(s.actuator_pos, s.actuator_rate, plant.dt_s())).force_stand_N;
  }
  return sum / static_cast<double>(substeps);
}

}  // namespace

Evaluation evaluate_on_stand(const ModelSpec& model, const FlightSpec& flight,
                             const evolve::Pattern& pattern) {
  if (model.drive.mode != Drive::servo_table) {
    throw std::invalid_argument("flight.score=stand needs drive.mode=servo-table: the stand plays "
                                "a servo table");
  }
  const StandScoreSpec& sp = flight.stand;
  const auto tick_us = static_cast<long>(model.drive.tick_us);
  const double tick_s = model.drive.tick_us * 1e-6;
  const long substeps = std::lround(tick_s / sp.dt_s);
  if (substeps < 1 || std::abs(static_cast<double>(substeps) * sp.dt_s - tick_s) > 1e-12) {
    throw std::invalid_argument("flight.stand.dt_s must divide the firmware tick");
  }
  Evaluation ev = begin_evaluation(model, pattern);
  Metrics& m = ev.metrics;
  m.score = Score::stand;
  evolve::TableBuild table;
  if (!drive_table_for(model, pattern, ev, table)) return ev;
  const long per_cycle = static_cast<long>(table.table.size()) * table.sample_tick_us / tick_us;
  StandPlant plant(model, sp.dt_s, sp.height_m);
  ServoFollower servos(model, std::move(table), sp.settle_cycles + sp.measure_cycles,
                       sp.ramp_in_cycles, sp.ramp_out_cycles);
  Vec3 baseline = Vec3::Zero();
  Window w;
  w.per_cycle = per_cycle;
  w.cycle_sum.assign(static_cast<std::size_t>(sp.measure_cycles), 0.0);
  w.cycle_n.assign(static_cast<std::size_t>(sp.measure_cycles), 0);
  std::array<double, 3> peak{}, run_peak{};
  long steady = -1;
  try {
    // The rest reading: the servos hold rest.
    for (long j = 0; j < sp.baseline_ticks; ++j) {
      baseline += tick_force(plant, servos, substeps);
      ++m.steps;
    }
    if (sp.baseline_ticks > 0) baseline /= static_cast<double>(sp.baseline_ticks);
    // The run: tick j's sample is the force after the plant followed tick j - 1's pulses.
    const long ramp_in_end = static_cast<long>(sp.ramp_in_cycles) * per_cycle;
    for (long j = 0; !servos.player().done() || j == 0; ++j) {
      const Vec3 f = tick_force(plant, servos, substeps) - baseline;
      ++m.steps;
      ev.outcome = plant.ornithopter().check(flight, ev.reason);
      if (ev.outcome != Outcome::completed) break;
      m.max_lift_N = std::max(m.max_lift_N, plant.last().state.aero_force_N.z());
      for (int a = 0; a < 3; ++a) {
        if (std::abs(f[a]) > std::abs(run_peak[a])) run_peak[a] = f[a];
      }
      servos.advance();
      if (steady < 0 && j >= ramp_in_end) {
        steady = j;
        w.begin = steady + 1 + sp.settle_cycles * per_cycle;
        w.end = w.begin + sp.measure_cycles * per_cycle;
      }
      if (steady < 0 || j < w.begin || j >= w.end) continue;
      for (int a = 0; a < 3; ++a) {
        w.sum[a] += f[a];
        if (std::abs(f[a]) > std::abs(peak[a])) peak[a] = f[a];
      }
      w.lateral += std::hypot(f[0], f[1]);
      const auto c = static_cast<std::size_t>((j - w.begin) / per_cycle);
      w.cycle_sum[c] += f[2];
      ++w.cycle_n[c];
      ++w.n;
    }
  } catch (const OdeError& e) {
    ev.outcome = Outcome::ode_error;
    ev.reason = e.what();
  }
  m.simulated_s = static_cast<double>(m.steps) * tick_s;
  m.stand_peak_force_N = peak;
  m.stand_run_peak_force_N = run_peak;
  if (ev.outcome == Outcome::completed) {
    for (int a = 0; a < 3; ++a) {
      if (std::abs(run_peak[a]) <= sp.force_limit_N) continue;
      char why[160];
      std::snprintf(why, sizeof why,
                    "predicted peak stand force %+.2f N on %c is past the stand's force limit "
                    "%.2f N: the stand would trip",
                    run_peak[a], "xyz"[a], sp.force_limit_N);
      ev.outcome = Outcome::table_refused;
      ev.reason = why;
      ev.fitness = kExplodedFitness;
      return ev;
    }
  }
  if (ev.outcome != Outcome::completed || w.n == 0) {
    if (ev.outcome == Outcome::completed) {
      ev.outcome = Outcome::non_finite;
      ev.reason = "no measured cycle";
    }
    ev.fitness = kExplodedFitness;
    return ev;
  }
  for (int a = 0; a < 3; ++a) m.stand_mean_force_N[a] = w.sum[a] / static_cast<double>(w.n);
  double mean = 0, m2 = 0;
  for (std::size_t c = 0; c < w.cycle_sum.size(); ++c) {
    const double v = w.cycle_n[c] > 0 ? w.cycle_sum[c] / static_cast<double>(w.cycle_n[c]) : 0.0;
    mean += v;
    m2 += v * v;
  }
  const double k = static_cast<double>(w.cycle_sum.size());
  m.stand_spread_z_N = k > 1 ? std::sqrt(std::max(0.0, (m2 - mean * mean / k) / (k - 1))) : 0.0;
  m.stand_cycles = sp.measure_cycles;
  ev.fitness = m.stand_mean_force_N[2] - sp.lateral_penalty * w.lateral / static_cast<double>(w.n);
  return ev;
}

}  // namespace orni::sim
