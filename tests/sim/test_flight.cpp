// Whole flights: free fall, symmetry, explosions, determinism.
#include <gtest/gtest.h>

#include <cstring>
#include <thread>
#include <vector>

#include "sim/evaluate.hpp"
#include "sim/presets.hpp"
#include "sim/stand.hpp"

namespace orni::sim {
namespace {

evolve::Pattern decode(const Preset& p, const std::vector<double>& genes) {
  return evolve::Pattern::decode(p.pattern, evolve::Genome{genes}, p.ranges);
}
// Amplitude genes at -1 give A = 0: the wings hold still.
const std::vector<double> kStill = {-1, 0, -1, 0, -1, 0, 0};

TEST(Flight, FreeFallMatchesHalfGTSquared) {
  for (const char* name : {"direct-sine", "cable-sine"}) {
    Preset p = preset(name);
    p.flight.duration_s = 4.0;
    const Evaluation ev = evaluate(p.model, p.flight, decode(p, kStill));
    ASSERT_EQ(ev.outcome, Outcome::completed) << name << ": " << ev.reason;
    // 1/2 g t^2 = 78.48 m. Semi-implicit Euler falls 1/2 g t dt further (dt/t = 5e-4).
    const double expected = -0.5 * 9.81 * 16.0;
    EXPECT_NEAR(ev.fitness / expected, 1.0, 1e-3) << name;
    EXPECT_NEAR(ev.metrics.max_lift_N, 0.0, 1e-12) << name;
    EXPECT_EQ(ev.metrics.steps, 2000);
  }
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
  // The documented demonstration of direct-sine: flat downstroke, turned upstroke.
  Preset p = preset("direct-sine");
  const Evaluation ev = evaluate(p.model, p.flight, decode(p, p.demo.genes));
  ASSERT_EQ(ev.outcome, Outcome::completed) << ev.reason;
  EXPECT_GT(ev.fitness, 1.0);
  EXPECT_GT(ev.metrics.max_lift_N, p.model.total_mass_kg() * 9.81);
  EXPECT_NEAR(ev.metrics.flap_frequency_hz, 1.2, 1e-12);
  EXPECT_GT(ev.metrics.mean_power_W, 0.0);
  EXPECT_LE(ev.metrics.peak_actuator_speed, 5.0 * 1.01);  // never beyond the command's peak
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

  // Torque-saturated flapping with the paper's body-relative drag tips the light body over.
  ev = evaluate(p.model, p.flight, decode(p, {0.5, 0.5, -1.0, 0.0, -0.4, 1.0, 0.0}));
  EXPECT_EQ(ev.outcome, Outcome::body_spin);
  EXPECT_EQ(ev.fitness, 0.0);
  EXPECT_NE(ev.reason.find("rad/s"), std::string::npos);

  Preset wild = p;
  wild.model.aero.drag_coefficient = 1e308;  // forces overflow to infinity in the first step
  ev = evaluate(wild.model, wild.flight, demo);
  EXPECT_TRUE(ev.outcome == Outcome::non_finite || ev.outcome == Outcome::ode_error)
      << to_string(ev.outcome) << ": " << ev.reason;
  EXPECT_EQ(ev.fitness, 0.0);
}

bool same_bits(const Evaluation& a, const Evaluation& b) {
  return std::memcmp(&a.fitness, &b.fitness, sizeof a.fitness) == 0 &&
         std::memcmp(&a.metrics, &b.metrics, sizeof a.metrics) == 0 && a.outcome == b.outcome;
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
