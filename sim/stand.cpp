#include "sim/stand.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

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
  world_.step(dt_s_);
  orn_.after_step(dt_s_);
  t_s_ += dt_s_;
  orn_.observe(last_.state);
  last_.t_s = t_s_;
  last_.force_stand_N = orn_.stand_force_N();
  last_.torque_stand_Nm = orn_.stand_torque_Nm();
  return last_;
}

ChannelValues StandPlant::velocity_toward(const ChannelValues& target,
                                          const ChannelValues& max_rate, double tau_s) const {
  ChannelValues v{};
  for (std::size_t k = 0; k < v.size(); ++k) {
    const double want = (target[k] - last_.state.actuator_pos[k]) / tau_s;
    v[k] = std::clamp(want, -max_rate[k], max_rate[k]);
  }
  return v;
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
