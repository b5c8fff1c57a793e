// drive=servo-table: the wings follow the genome's servo table through the servos, a table the
// limits refuse is never flown, and a servo follows its pulse as a first-order lag capped at its
// top speed, its braking speed and its acceleration (hand-computed).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "sim/evaluate.hpp"
#include "sim/presets.hpp"
#include "sim/servo_drive.hpp"

namespace orni::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;

TEST(ServoDriveSim, AServoWantsItsLagCappedByItsTopSpeedAndItsBrakingSpeed) {
  const ServoSpec s;  // tau 4 ms, 6000 us/s, 300000 us/s^2, stops 1100..1900 us
  const double per_us = 1.0 / 572.9577951308232;  // rad per us (0.1 deg)
  const double k = 572.9577951308232;
  // Each case starts already moving at the rate it wants, so the acceleration limit does not
  // bind (dt 1 ms: h = a dt / 2 = 150 us/s). 200 us short: the lag 200 / 4 ms = 50000 us/s,
  // the braking speed sqrt(150^2 + 2 * 300000 * 200) - 150 = 10805 us/s, the top speed
  // 6000 us/s: 6000.
  EXPECT_NEAR(servo_velocity(s, 1700, 1500, k, 0.0, 6000 * per_us, 1e-3), 6000 * per_us, 1e-12);
  // 10 us short: 10 / 4 ms = 2500, braking sqrt(150^2 + 6e6) - 150 = 2304.08: it brakes.
  EXPECT_NEAR(servo_velocity(s, 1510, 1500, k, 0.0, 2304.078238361605 * per_us, 1e-3),
              2304.078238361605 * per_us, 1e-9);
  // 1 us short: 1 / 4 ms = 250, braking sqrt(150^2 + 6e5) - 150 = 639: the lag, 250 us/s.
  EXPECT_NEAR(servo_velocity(s, 1501, 1500, k, 0.0, 250 * per_us, 1e-3), 250 * per_us, 1e-12);
  // A pulse past the stop drives only to the stop: 1950 -> 1900, from 1899: 1 us / 4 ms.
  EXPECT_NEAR(servo_velocity(s, 1950, 1500, k, 399 * per_us, 250 * per_us, 1e-3), 250 * per_us,
              1e-12);
  // A mirrored channel (sign -1): the same pulse moves it the other way.
  EXPECT_NEAR(servo_velocity(s, 1501, 1500, -k, 0.0, -250 * per_us, 1e-3), -250 * per_us, 1e-12);
}

TEST(ServoDriveSim, AServoChangesItsSpeedNoFasterThanItsAcceleration) {
  const ServoSpec s;  // 300000 us/s^2
  // From rest, 400 us short (wants 6000 us/s): in 0.5 ms it gains 150 us/s.
  EXPECT_DOUBLE_EQ(servo_rate_us(s, 1900, 1500, 0.0, 0.0005), 150.0);
  // At 6000 us/s with the goal reached: it loses 150 us/s, not all of it.
  EXPECT_DOUBLE_EQ(servo_rate_us(s, 1500, 1500, 6000.0, 0.0005), 5850.0);
  // A step of 1 us from rest: the lag wants 250 us/s, it gets 150.
  EXPECT_DOUBLE_EQ(servo_rate_us(s, 1501, 1500, 0.0, 0.0005), 150.0);
  // Limp, it coasts down at the same deceleration, and stays at rest.
  EXPECT_DOUBLE_EQ(servo_limp_rate_us(s, -1000.0, 0.0005), -850.0);
  EXPECT_DOUBLE_EQ(servo_limp_rate_us(s, 100.0, 0.0005), 0.0);
}

TEST(ServoDriveSim, AServoStartedFromRestStopsAtItsGoalWithoutOvershoot) {
  // Integrated by hand's rules (Euler, the horn moves at the rate it is given): a 400 us step
  // from rest. It accelerates at a to the top speed (20 ms, 60 us), cruises, brakes on the
  // sqrt(2 a e) curve, and ends on the lag: it never passes 1900 us, and arrives.
  const ServoSpec s;
  const double dt = 0.0005;
  double pos = 1500, rate = 0, peak_accel = 0, top = 0;
  for (int k = 0; k < 400; ++k) {  // 0.2 s
    const double r = servo_rate_us(s, 1900, pos, rate, dt);
    peak_accel = std::max(peak_accel, std::abs(r - rate) / dt);
    rate = r;
    pos += rate * dt;
    top = std::max(top, pos);
  }
  // The braking curve counts whole steps of dv; the last, partial one can carry it past by a
  // fraction of dv dt = 0.075 us: it stays within a fiftieth of a microsecond, well inside the
  // firmware's 1 us pulse resolution.
  EXPECT_LE(top, 1900.0 + 0.02);
  EXPECT_NEAR(pos, 1900.0, 1e-3);
  EXPECT_LE(peak_accel, s.max_accel_us_per_s2 * (1 + 1e-12));
}

Preset servo_preset() {
  Preset p = preset("direct-sine");
  p.model.drive.mode = Drive::servo_table;
  p.flight.duration_s = 2.0;
  return p;
}

// Genes of a sine: amplitude A = 20 unit(g) rad/s, phase pi g, f = 0.25 + 4.75 unit(g6) Hz.
evolve::Pattern sine(const Preset& p, double a0, double f_gene) {
  return evolve::Pattern::decode(p.pattern, evolve::Genome{{a0, 0, -1, 0, -1, 0, f_gene}},
                                 p.ranges);
}

struct Recorder : StepSink {
  std::vector<double> t, pos;
  void on_step(double t_s, const StepState& s, const Ornithopter&) override {
    t.push_back(t_s);
    pos.push_back(s.actuator_pos[0]);
  }
};

TEST(ServoDriveSim, TheWingFollowsTheTableWithinTheServosLag) {
  const Preset p = servo_preset();
  // A = 20 * 0.025 = 0.5 rad/s at 0.25 + 4.75 * 0.25 = 1.4375 Hz: a stroke of 2 A / w = 0.111
  // rad (63.5 us), peak speed 0.5 rad/s = 286 us/s: inside every limit.
  const evolve::Pattern pattern = sine(p, -0.95, -0.5);
  const evolve::TableBuild table = drive_table(p.model, pattern);
  ASSERT_FALSE(table.refused) << table.reason;
  Recorder rec;
  const Evaluation ev = evaluate(p.model, p.flight, pattern, &rec);
  ASSERT_EQ(ev.outcome, Outcome::completed) << ev.reason;
  // 0.696 s is over 512 ticks: 2 ms per sample.
  EXPECT_EQ(table.sample_tick_us, 2000);
  // The commanded position is the table's (held per sample, slewed between); the servo lags it
  // by tau * speed = 4 ms * 0.5 rad/s = 2 mrad, plus a sample of hold (1 mrad), the tick the
  // servos get the firmware's pulses late (0.5 mrad) and half a us of rounding (0.9 mrad):
  // 4.4 mrad at most. The stroke is 111 mrad.
  const double per_us = kPi / 180.0 * 0.1;
  double worst = 0, stroke = 0;
  for (std::size_t i = 0; i < rec.t.size(); ++i) {
    if (rec.t[i] < 0.1) continue;  // the first lag
    const auto k = static_cast<std::size_t>(std::floor(rec.t[i] * 1e6 / table.sample_tick_us + 1e-6)) %
                   table.table.size();
    const double commanded = (table.table[k][0] - 1500) * per_us;
    worst = std::max(worst, std::abs(rec.pos[i] - commanded));
    stroke = std::max(stroke, std::abs(rec.pos[i]));
  }
  EXPECT_LT(worst, 0.0044);
  EXPECT_GT(worst, 0.002);  // the lag is there
  EXPECT_NEAR(stroke, 2 * 0.5 / (2 * kPi * 1.4375), 0.005);
  EXPECT_EQ(ev.metrics.drive, Drive::servo_table);
  EXPECT_EQ(ev.metrics.table_scale, 1.0);
}

// The largest difference, per second of step, between the rate a step commands and the rate
// the actuator had when it was commanded (the previous step's).
struct CommandAccel : StepSink {
  ChannelValues rate{};
  double prev_t = 0, peak = 0;
  void on_step(double t_s, const StepState& s, const Ornithopter&) override {
    const double dt = t_s - prev_t;
    prev_t = t_s;
    for (std::size_t c = 0; c < rate.size(); ++c) {
      peak = std::max(peak, std::abs(s.command[c] - rate[c]) / dt);
    }
    rate = s.actuator_rate;
  }
};

TEST(ServoDriveSim, TheWingsAccelerateNoFasterThanTheServosDoOnEveryPreset) {
  // Random genomes of every preset, scaled into the limits, flown through the servos. Each step
  // the servo commands a rate within a dt of 300000 us/s^2 of the horn's rate, in channel units
  // (direct 0.1 deg per us: 523.6 rad/s^2; cable 60 um per us: 18 m/s^2), exactly; the
  // actuators' measured rate (from the bodies' point velocities: peak_actuator_accel) follows
  // within the plant's constraint slack, 12 % on the soft cable struts. Before the servos had inertia a 1 us step
  // was a rate step within one plant step: on the cable-Bezier stand that jolted the cell by up
  // to 24 N from one tick to the next (6.5 N now).
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  for (const auto& name : preset_names()) {
    SCOPED_TRACE(name);
    Preset p = preset(name);
    p.model.drive.mode = Drive::servo_table;
    p.model.drive.policy = evolve::TablePolicy::scale;
    p.flight.duration_s = 1.0;
    const bool direct = p.model.actuation == Actuation::direct;
    const double per_us = direct ? kPi / 180.0 * 0.1 : 60e-6;
    const double bound = p.model.drive.servo.max_accel_us_per_s2 * per_us;
    int flown = 0;
    double binding = 0;  // the limit binds: some genome asks for all of it
    for (int k = 0; k < 6; ++k) {
      evolve::Genome g;
      for (std::size_t i = 0; i < evolve::gene_count(p.pattern); ++i) g.genes.push_back(u(rng));
      CommandAccel rec;
      const Evaluation ev = evaluate(p.model, p.flight,
                                     evolve::Pattern::decode(p.pattern, g, p.ranges), &rec);
      if (ev.outcome != Outcome::completed) continue;
      ++flown;
      EXPECT_LE(rec.peak, bound * (1 + 1e-9)) << "genome " << k;
      binding = std::max(binding, rec.peak);
      EXPECT_LE(ev.metrics.peak_actuator_accel, (direct ? 1.01 : 1.12) * bound) << "genome " << k;
    }
    EXPECT_GE(flown, 3);
    EXPECT_GT(binding, 0.99 * bound);
  }
}

TEST(ServoDriveSim, ATableTheLimitsRefuseIsNeverFlown) {
  const Preset p = servo_preset();
  // A = 20 rad/s at 0.25 Hz: a stroke of 25 rad, far outside 1125..1875 us.
  const Evaluation ev = evaluate(p.model, p.flight, sine(p, 1, -1));
  EXPECT_EQ(ev.outcome, Outcome::table_refused);
  EXPECT_EQ(ev.fitness, kExplodedFitness);
  EXPECT_EQ(ev.metrics.steps, 0);
  EXPECT_NE(ev.reason.find("is outside 1125..1875 us"), std::string::npos) << ev.reason;
}

TEST(ServoDriveSim, TheScalePolicyFliesTheScaledTableAndSaysByHowMuch) {
  Preset p = servo_preset();
  p.model.drive.policy = evolve::TablePolicy::scale;
  const Evaluation ev = evaluate(p.model, p.flight, sine(p, 1, -1));
  ASSERT_EQ(ev.outcome, Outcome::completed) << ev.reason;
  EXPECT_GT(ev.metrics.table_scale, 0.0);
  EXPECT_LT(ev.metrics.table_scale, 0.1);
  // What flew is the scaled motion: never beyond the limits (375 us = 37.5 deg from rest).
  EXPECT_GT(ev.metrics.steps, 0);
}

TEST(ServoDriveSim, VelocityDriveIsUnchangedByTheDriveSettings) {
  Preset a = preset("direct-sine"), b = preset("direct-sine");
  a.flight.duration_s = b.flight.duration_s = 1.0;
  b.model.drive.limits[0].max_pulse_us = 1600;  // ignored under drive=velocity
  b.model.drive.policy = evolve::TablePolicy::clamp;
  const evolve::Pattern pattern = sine(a, 0.3, 0.1);
  EXPECT_EQ(evaluate(a.model, a.flight, pattern).fitness,
            evaluate(b.model, b.flight, pattern).fitness);
}

Preset stand_preset() {
  Preset p = servo_preset();
  p.flight.score = Score::stand;
  p.model.drive.policy = evolve::TablePolicy::scale;
  return p;
}

TEST(ServoDriveSim, StandScoreNeedsTheServoTable) {
  Preset p = stand_preset();
  p.model.drive.mode = Drive::velocity;
  EXPECT_THROW(evaluate(p.model, p.flight, sine(p, 0, 0)), std::invalid_argument);
}

// Without air a periodic motion moves no mean momentum: over whole cycles the stand reads its
// rest reading, whatever the wings' inertial forces do within a cycle (hand-computed: the mean of
// d(momentum)/dt over a period is zero). With air the same motion reads a mean force.
TEST(ServoDriveSim, WithoutAirTheMeanStandForceOverWholeCyclesIsZero) {
  Preset p = stand_preset();
  p.model.aero.air_density_kg_m3 = 0;
  const evolve::Pattern pattern = sine(p, 0.2, 0.5);  // 12 rad/s at 3.8 Hz, scaled to fit
  const Evaluation still = evaluate(p.model, p.flight, pattern);
  ASSERT_EQ(still.outcome, Outcome::completed) << still.reason;
  EXPECT_EQ(still.metrics.stand_cycles, 3);
  EXPECT_GT(std::abs(still.metrics.stand_peak_force_N[2]), 0.05);  // inertia within a cycle
  EXPECT_LT(std::abs(still.fitness), 0.002);
  EXPECT_LT(std::abs(still.metrics.stand_mean_force_N[0]), 0.002);
  EXPECT_EQ(still.metrics.max_lift_N, 0.0);
  p.model.aero.air_density_kg_m3 = 1.2;
  const Evaluation air = evaluate(p.model, p.flight, pattern);
  ASSERT_EQ(air.outcome, Outcome::completed) << air.reason;
  EXPECT_GT(std::abs(air.fitness), 20 * std::abs(still.fitness));
  EXPECT_GT(air.metrics.max_lift_N, 0.0);
}

// The stand trips on any axis past its force limit, from the tare at rest, anywhere in the run
// (ramps included): a genome predicted past it is refused with the peak named, and one just
// under it is scored. The peak is the whole run's, so the refusal sits exactly at |peak|.
TEST(ServoDriveSim, AGenomePredictedPastTheStandsForceLimitIsRefused) {
  Preset p = stand_preset();
  const evolve::Pattern pattern = sine(p, 0.2, 0.5);
  p.flight.stand.force_limit_N = 1e6;
  const Evaluation free = evaluate(p.model, p.flight, pattern);
  ASSERT_EQ(free.outcome, Outcome::completed) << free.reason;
  const auto& pk = free.metrics.stand_run_peak_force_N;
  int axis = 0;
  for (int a = 1; a < 3; ++a) {
    if (std::abs(pk[a]) > std::abs(pk[axis])) axis = a;
  }
  const double peak = std::abs(pk[axis]);
  ASSERT_GT(peak, 0.05);
  p.flight.stand.force_limit_N = 1.001 * peak;
  const Evaluation under = evaluate(p.model, p.flight, pattern);
  EXPECT_EQ(under.outcome, Outcome::completed) << under.reason;
  EXPECT_EQ(under.fitness, free.fitness);
  p.flight.stand.force_limit_N = 0.999 * peak;
  const Evaluation over = evaluate(p.model, p.flight, pattern);
  EXPECT_EQ(over.outcome, Outcome::table_refused);
  EXPECT_EQ(over.fitness, kExplodedFitness);
  char want[160];
  std::snprintf(want, sizeof want,
                "predicted peak stand force %+.2f N on %c is past the stand's force limit %.2f N: "
                "the stand would trip",
                pk[axis], "xyz"[axis], 0.999 * peak);
  EXPECT_EQ(over.reason, want);
}

TEST(ServoDriveSim, AWingAtRestReadsNothing) {
  const Preset p = stand_preset();
  const Evaluation ev = evaluate(p.model, p.flight, sine(p, -1, 0));  // zero amplitude
  ASSERT_EQ(ev.outcome, Outcome::completed) << ev.reason;
  EXPECT_LT(std::abs(ev.fitness), 1e-9);
  EXPECT_LT(std::abs(ev.metrics.stand_peak_force_N[2]), 1e-9);
}

}  // namespace
}  // namespace orni::sim
