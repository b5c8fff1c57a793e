// Whole flights: free fall, symmetry, explosions, determinism.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>
#include <thread>
#include <vector>

#include "sim/evaluate.hpp"
#include "sim/presets.hpp"
#include "sim/sim_evaluator.hpp"
#include "sim/stand.hpp"

namespace orni::sim {
namespace {

evolve::Pattern decode(const Preset& p, const std::vector<double>& genes) {
  return evolve::Pattern::decode(p.pattern, evolve::Genome{genes}, p.ranges);
}
// Amplitude genes at -1 give A = 0: the wings hold still.
const std::vector<double> kStill = {-1, 0, -1, 0, -1, 0, 0};

TEST(Flight, FreeFallInVacuumMatchesHalfGTSquared) {
  for (const char* name : {"direct-sine", "cable-sine"}) {
    Preset p = preset(name);
    p.flight.duration_s = 4.0;
    p.model.aero.air_density_kg_m3 = 0;  // no air: the body's fall meets nothing
    const Evaluation ev = evaluate(p.model, p.flight, decode(p, kStill));
    ASSERT_EQ(ev.outcome, Outcome::completed) << name << ": " << ev.reason;
    // 1/2 g t^2 = 78.48 m. Semi-implicit Euler falls 1/2 g t dt further (dt/t = 5e-4).
    const double expected = -0.5 * 9.81 * 16.0;
    EXPECT_NEAR(ev.fitness / expected, 1.0, 1e-3) << name;
    EXPECT_NEAR(ev.metrics.max_lift_N, 0.0, 1e-12) << name;
    EXPECT_EQ(ev.metrics.steps, 2000);
  }
}

// The last step a flight reports to its sink.
class LastStep : public StepSink {
 public:
  void on_step(double t_s, const StepState& s, const Ornithopter&) override {
    t = t_s;
    state = s;
    ++steps;
  }
  double t = 0;
  long steps = 0;
  StepState state;
};

TEST(Flight, StillWingsFallAtTheHandComputedTerminalVelocity) {
  // Still air (the default): wings held flat, the machine falls until the drag of its four
  // wings, 1/2 rho Cd (4 A) v^2, carries its weight: v_t = sqrt(2 m g / (rho Cd 4 A)).
  // direct-sine, 50 g: sqrt(0.981 / (1.2 * 1.28 * 0.84)) = 0.8720 m/s; cable-sine, 250 g:
  // 1.9498 m/s. The body-relative reading has no such limit: the fall meets no air.
  for (const char* name : {"direct-sine", "cable-sine"}) {
    Preset p = preset(name);
    p.flight.duration_s = 4.0;
    const double m = p.model.total_mass_kg();
    const double v_t = std::sqrt(2 * m * 9.81 / (1.2 * 1.28 * 4 * 0.70 * 0.30));
    LastStep last;
    const Evaluation ev = evaluate(p.model, p.flight, decode(p, kStill), &last);
    ASSERT_EQ(ev.outcome, Outcome::completed) << name << ": " << ev.reason;
    EXPECT_NEAR(last.state.body_vel_mps.z(), -v_t, 1e-3 * v_t) << name;
    EXPECT_NEAR(ev.metrics.kinetic_J, 0.5 * m * v_t * v_t, 3e-3 * 0.5 * m * v_t * v_t) << name;

    p.model.aero.frame = AeroFrame::body;
    const Evaluation literal = evaluate(p.model, p.flight, decode(p, kStill));
    EXPECT_NEAR(literal.fitness, -0.5 * 9.81 * 16.0, 0.1) << name;
  }
}

// |residual| of the books against the work that was done.
double books_error(const Metrics& m) {
  const double flow = std::abs(m.actuator_work_J) + std::abs(m.aero_work_J) +
                      std::abs(m.gravity_work_J) + std::abs(m.joint_work_J);
  return std::abs(m.energy_residual_J) / flow;
}

TEST(Energy, BooksCloseOnAFlierAndOnAFaller) {
  Preset p = preset("direct-sine");
  // The demonstration climbs: the actuators' work goes into height, kinetic energy and air.
  const Evaluation flier = evaluate(p.model, p.flight, decode(p, p.demo.genes));
  ASSERT_EQ(flier.outcome, Outcome::completed) << flier.reason;
  const Metrics& f = flier.metrics;
  EXPECT_GT(f.potential_J, 1.0);
  EXPECT_GT(f.actuator_work_J, f.potential_J);
  EXPECT_LT(f.aero_work_J, 0.0);
  EXPECT_LT(books_error(f), 0.01) << f.energy_residual_J;
  // Gravity's work is the potential energy lost, to O(dt).
  EXPECT_NEAR(f.gravity_work_J, -f.potential_J, 1e-3 * f.potential_J);
  // The body's height gain times the whole mass, but for the wings' flap angle at the end.
  EXPECT_NEAR(f.potential_J, p.model.total_mass_kg() * 9.81 * f.final_height_m,
              4 * p.model.wing.mass_kg * 9.81 * p.model.wing.span_m / 2);
  EXPECT_NEAR(f.mean_power_W, f.actuator_positive_work_J / f.simulated_s, 1e-12);

  // Wings held still: the actuators do no work, gravity's goes into the air and the fall.
  const Evaluation faller = evaluate(p.model, p.flight, decode(p, kStill));
  ASSERT_EQ(faller.outcome, Outcome::completed) << faller.reason;
  const Metrics& d = faller.metrics;
  EXPECT_LT(d.potential_J, -1.0);
  EXPECT_NEAR(d.actuator_work_J, 0.0, 1e-9);
  EXPECT_NEAR(d.aero_work_J, d.potential_J + d.kinetic_J, 0.01 * std::abs(d.potential_J));
  EXPECT_LT(books_error(d), 0.01) << d.energy_residual_J;
}

TEST(Energy, StillAirNeverDoesNetPositiveWork) {
  // Random genomes of every preset under the default drag: the air takes energy, never gives
  // it. The body-relative reading gives a climber energy from nowhere (the demonstration's
  // climb meets no air, so the downstroke's drag pushes the body up for free).
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  for (const auto& name : preset_names()) {
    Preset p = preset(name);
    p.flight.duration_s = 1.0;
    for (int k = 0; k < 12; ++k) {
      evolve::Genome g;
      for (std::size_t i = 0; i < evolve::gene_count(p.pattern); ++i) g.genes.push_back(u(rng));
      const Evaluation ev = evaluate(p.model, p.flight, evolve::Pattern::decode(p.pattern, g,
                                                                                p.ranges));
      EXPECT_LE(ev.metrics.aero_work_J, 0.0) << name << " " << k;
    }
  }
  Preset p = preset("direct-sine");
  p.model.aero.frame = AeroFrame::body;
  p.flight.duration_s = 0.5;
  const Evaluation literal = evaluate(p.model, p.flight, decode(p, p.demo.genes));
  EXPECT_GT(literal.metrics.aero_work_J, 1.0);
  EXPECT_LT(books_error(literal.metrics), 0.01);
}

TEST(Energy, TheSinkSeesTheBooksStepByStep) {
  Preset p = preset("direct-sine");
  p.flight.duration_s = 1.0;
  LastStep last;
  const Evaluation ev = evaluate(p.model, p.flight, decode(p, p.demo.genes), &last);
  EXPECT_EQ(last.steps, ev.metrics.steps);
  EXPECT_EQ(last.state.energy.actuator_J, ev.metrics.actuator_work_J);
  EXPECT_EQ(last.state.energy.aero_J, ev.metrics.aero_work_J);
  EXPECT_EQ(last.state.energy.kinetic_J, ev.metrics.kinetic_J);
  EXPECT_EQ(last.state.energy.residual_J(), ev.metrics.energy_residual_J);
}

TEST(Flight, MirrorSymmetricPatternGivesNoLateralForceOrYawOnTheStand) {
  for (const char* name : {"direct-sine", "cable-sine", "cable-bezier"}) {
    Preset p = preset(name);
    const evolve::Pattern pat = evolve::Pattern::decode(p.pattern, p.demo, p.ranges);
    StandPlant stand(p.model, p.flight.dt_s);
    double max_fz = 0, max_lateral = 0, max_yaw = 0, max_roll = 0;
    for (int k = 0; k < 500; ++k) {
      const StandReading r = stand.step(pat.velocity(k * p.flight.dt_s));
      max_fz = std::max(max_fz, std::abs(r.force_stand_N.z()));
      max_lateral = std::max({max_lateral, std::abs(r.force_stand_N.x()),
                              std::abs(r.force_stand_N.y())});
      max_yaw = std::max(max_yaw, std::abs(r.torque_stand_Nm.z()));
      max_roll = std::max(max_roll, std::abs(r.torque_stand_Nm.x()));
    }
    EXPECT_GT(max_fz, 0.1) << name;  // the wings do load the stand
    EXPECT_LT(max_lateral, 1e-9 * max_fz) << name;
    EXPECT_LT(max_yaw, 1e-9 * max_fz) << name;
    EXPECT_LT(max_roll, 1e-9 * max_fz) << name;
  }
}

TEST(Flight, StandAtRestReadsTheWeight) {
  Preset p = preset("direct-sine");
  StandPlant stand(p.model, p.flight.dt_s);
  StandReading r;
  for (int k = 0; k < 10; ++k) r = stand.step({0, 0, 0});
  // 30 g body + 4 x 5 g wings = 50 g: 0.4905 N down on the stand.
  EXPECT_NEAR(r.force_stand_N.z(), -0.4905, 1e-6);
  EXPECT_NEAR(r.force_stand_N.x(), 0.0, 1e-9);
  EXPECT_NEAR(r.force_stand_N.y(), 0.0, 1e-9);
}

TEST(Flight, DemoPatternClimbs) {
  // The documented demonstration of direct-sine: flat downstroke, edge-on upstroke.
  Preset p = preset("direct-sine");
  const Evaluation ev = evaluate(p.model, p.flight, decode(p, p.demo.genes));
  ASSERT_EQ(ev.outcome, Outcome::completed) << ev.reason;
  EXPECT_GT(ev.fitness, 10.0);
  EXPECT_GT(ev.metrics.max_lift_N, p.model.total_mass_kg() * 9.81);
  EXPECT_NEAR(ev.metrics.flap_frequency_hz, 2.625, 1e-12);
  EXPECT_GT(ev.metrics.mean_power_W, 0.0);
  EXPECT_LE(ev.metrics.peak_actuator_speed, 20.0 * 1.01);  // never beyond the command's peak
}

TEST(Explosion, EachCriterionStopsTheFlightWithItsReason) {
  Preset p = preset("direct-sine");
  const evolve::Pattern demo = decode(p, p.demo.genes);

  Preset slow = p;
  slow.flight.max_speed_mps = 2.0;  // the demo climbs faster than this
  Evaluation ev = evaluate(slow.model, slow.flight, demo);
  EXPECT_EQ(ev.outcome, Outcome::too_fast);
  EXPECT_EQ(ev.fitness, 0.0);
  EXPECT_NE(ev.reason.find("faster than 2 m/s"), std::string::npos) << ev.reason;
  EXPECT_LT(ev.metrics.simulated_s, p.flight.duration_s);

  Preset tight = p;
  tight.flight.max_joint_gap_m = 1e-12;  // ODE's joint error is always larger
  ev = evaluate(tight.model, tight.flight, demo);
  EXPECT_EQ(ev.outcome, Outcome::joint_separated);
  EXPECT_EQ(ev.metrics.steps, 1);

  // Flapping, sweeping and pitching out of step tips the light body over.
  ev = evaluate(p.model, p.flight, decode(p, {0.498, -0.0838, -0.3876, -0.3565, -0.7737, -0.7613,
                                             -0.8618}));
  EXPECT_EQ(ev.outcome, Outcome::body_spin);
  EXPECT_EQ(ev.fitness, 0.0);
  EXPECT_NE(ev.reason.find("rad/s"), std::string::npos);

  // At rest the drag is zero; after one step it is ~5e307 N, which would overflow ODE's second
  // step (its quaternion normalisation asserts). The step is refused before ODE is called:
  // nothing is thrown through ODE's frames, nothing leaked (the ASan run checks that).
  Preset wild = p;
  wild.model.aero.drag_coefficient = 1e308;
  ev = evaluate(wild.model, wild.flight, demo);
  EXPECT_EQ(ev.outcome, Outcome::ode_error) << to_string(ev.outcome) << ": " << ev.reason;
  EXPECT_EQ(ev.reason.rfind("step not taken: the forces on body ", 0), 0u) << ev.reason;
  EXPECT_NE(ev.reason.find("beyond what ODE integrates (1e+08)"), std::string::npos) << ev.reason;
  EXPECT_EQ(ev.metrics.steps, 1);
  EXPECT_EQ(ev.fitness, 0.0);
}

TEST(Explosion, TheSpeedLimitIsTheWholeModelsNotAWingTips) {
  // In vacuum nothing outside the machine pushes on it, so its centre of mass falls at exactly
  // g t (v = g dt n after n steps) whatever the wings do: with a 10 m/s limit every pattern
  // trips at step 510 (9.81 * 0.002 * 509 = 9.987 m/s, * 510 = 10.006 m/s), the flapping
  // demonstration (wing tips 14 m/s faster than the body) as late as the still wings.
  Preset p = preset("direct-sine");
  p.model.aero.air_density_kg_m3 = 0;
  p.flight.max_speed_mps = 10.0;
  for (const auto& genes : {kStill, p.demo.genes}) {
    const Evaluation ev = evaluate(p.model, p.flight, decode(p, genes));
    EXPECT_EQ(ev.outcome, Outcome::too_fast);
    EXPECT_EQ(ev.metrics.steps, 510);
    EXPECT_NE(ev.reason.find("centre of mass moved at 10.01 m/s, faster than 10 m/s"),
              std::string::npos)
        << ev.reason;
  }
}

// A free flight at step dt_s with the body given a roll rate `seed_radps` at the start: when it
// explodes (or -1), why, and the body's height at `probe_s`.
struct SpinOut {
  double t_s = -1;
  double z_at_probe_m = 0;
  std::string reason;
};
SpinOut fly_seeded(const Preset& p, const evolve::Pattern& pattern, double dt_s,
                   double seed_radps, double probe_s) {
  World world(p.model.gravity_mps2);
  Ornithopter orn(world, p.model, Vec3(0, 0, p.flight.start_height_m), false);
  dBodySetAngularVel(orn.body(), seed_radps, 0, 0);
  SpinOut out;
  const long steps = std::lround(p.flight.duration_s / dt_s);
  for (long k = 0; k < steps; ++k) {
    orn.apply(pattern.velocity(static_cast<double>(k) * dt_s), dt_s);
    world.step(dt_s);
    orn.after_step(dt_s);
    const double t = static_cast<double>(k + 1) * dt_s;
    if (std::abs(t - probe_s) < dt_s / 2) out.z_at_probe_m = dBodyGetPosition(orn.body())[2];
    if (orn.check(p.flight, out.reason) != Outcome::completed) {
      out.t_s = t;
      break;
    }
  }
  return out;
}

TEST(Instability, CableSpinOutAppearsAtEveryDtButItsMomentIsNotConverged) {
  // A cable-sine genome whose mirror-symmetric flight is unstable (2 of 150 random ones are).
  // Its symmetric motion converges as dt shrinks (the height at 0.5 s, before the body turns,
  // agrees to 1.5 mm from 0.5 ms down to 0.125 ms, to 1.2 cm at 2 ms), and at every dt the
  // symmetry breaks into a body spin within 4 s. But the moment it spins out is no converged
  // quantity: the asymmetry starts from round-off and from end-of-travel and force-limit events
  // that a step resolves only to within dt, on the two sides at slightly different times;
  // measured 2.78, 3.38, 2.86, 3.12, 2.86 s at 2, 1, 0.5, 0.25, 0.125 ms (the docs used to say it
  // did not depend on dt).
  Preset p = preset("cable-sine");
  const evolve::Pattern pat = decode(p, {0.53, -0.77, 0.24, 0.63, -0.24, 0.55, 0.14});
  std::vector<SpinOut> runs;
  for (double dt : {0.002, 0.001, 0.0005, 0.00025, 0.000125}) {
    runs.push_back(fly_seeded(p, pat, dt, 0.0, 0.5));
  }
  double lo = 1e9, hi = -1e9;
  for (std::size_t i = 0; i < runs.size(); ++i) {
    EXPECT_GT(runs[i].t_s, 1.0) << i;  // well after the probe: still symmetric at 0.5 s
    EXPECT_NE(runs[i].reason.find("body spun"), std::string::npos) << i << ": " << runs[i].reason;
    RecordProperty("spin_out_s_" + std::to_string(i), std::to_string(runs[i].t_s));
    if (i >= 2) {
      lo = std::min(lo, runs[i].z_at_probe_m);
      hi = std::max(hi, runs[i].z_at_probe_m);
    }
  }
  EXPECT_LT(hi - lo, 1.5e-3);
  EXPECT_NEAR(runs[0].z_at_probe_m, runs[4].z_at_probe_m, 0.02);  // 2 ms: within 2 cm
}

bool same_bits(const Evaluation& a, const Evaluation& b) {
  // Metric by metric (Metrics ends with an enum, so memcmp would read its padding).
  const auto ma = metric_pairs(a.metrics), mb = metric_pairs(b.metrics);
  bool same = ma.size() == mb.size() && a.metrics.steps == b.metrics.steps;
  for (std::size_t i = 0; same && i < ma.size(); ++i) {
    same = ma[i].first == mb[i].first &&
           std::memcmp(&ma[i].second, &mb[i].second, sizeof(double)) == 0;
  }
  return same && std::memcmp(&a.fitness, &b.fitness, sizeof a.fitness) == 0 &&
         a.outcome == b.outcome;
}

TEST(Determinism, SameGenomeBitIdenticalInOneAndManyThreads) {
  for (const char* name : {"direct-sine", "cable-bezier"}) {
    Preset p = preset(name);
    p.flight.duration_s = 1.0;
    p.model.aero.model = AeroModel::blade_element;  // exercise the heavier path too
    const evolve::Pattern pat = evolve::Pattern::decode(p.pattern, p.demo, p.ranges);
    const Evaluation alone = evaluate(p.model, p.flight, pat);
    std::vector<Evaluation> results(4);
    std::vector<std::thread> threads;
    for (auto& r : results) threads.emplace_back([&] { r = evaluate(p.model, p.flight, pat); });
    for (auto& t : threads) t.join();
    for (const auto& r : results) EXPECT_TRUE(same_bits(alone, r)) << name;
  }
}

}  // namespace
}  // namespace orni::sim
