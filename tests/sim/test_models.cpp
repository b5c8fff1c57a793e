// The two actuation models: joints, limits, and the fast cable model against the literal one.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "sim/evaluate.hpp"
#include "sim/presets.hpp"
#include "sim/stand.hpp"

namespace orni::sim {
namespace {

TEST(Direct, WingTurnedAtConstantRateGetsHandIntegratedDrag) {
  // On the stand the body is still, so both readings of the drag see the same velocities.
  for (AeroFrame frame : {AeroFrame::body, AeroFrame::world}) {
    Preset p = preset("direct-sine");
    p.model.gravity_mps2 = 0;
    p.model.aero.frame = frame;
    StandPlant stand(p.model, p.flight.dt_s);
    // Flap at 3 rad/s: each wing turns about its root, v_perp(s) = 3 s, so each gets
    // 0.5 * 1.2 * 1.28 * 0.21 * 9 * 0.49 / 3 = 0.2370816 N along its normal whatever its
    // angle; tilted by the flap angle, the four sum to 4 * 0.2370816 * cos(angle), straight
    // down. In still air the root's drift velocity (ODE's correction of the ball joint's error,
    // ~1e-4 m/s) counts too.
    const double tol = frame == AeroFrame::body ? 1e-6 : 5e-4;
    double angle = 0;
    for (int k = 0; k < 150; ++k) {
      const StandReading r = stand.step({3.0, 0, 0});
      if (k >= 2) {  // the first step spins the wings up; the force is from the step's start
        EXPECT_NEAR(r.state.actuator_rate[0], 3.0, 1e-6) << k;
        EXPECT_NEAR(r.state.aero_force_N.z(), -4 * 0.2370816 * std::cos(angle), tol) << k;
        EXPECT_NEAR(r.state.aero_force_N.head<2>().norm(), 0.0, 1e-9) << k;
      }
      angle = r.state.actuator_pos[0];
    }
    // 148 steps at 3 rad/s after the spin-up: about 0.89 rad up.
    EXPECT_NEAR(stand.last().state.actuator_pos[0], 3.0 * 0.3, 0.02);
  }
}

TEST(Direct, WingSpunOnAClimbingBodyGetsTheHandIntegralInEachReading) {
  // The body driven up at a constant 1 m/s (an ODE kinematic body: no force moves it), the
  // wings flapping up at 3 rad/s about their roots. At flap angle a the root moves along the
  // wing normal at cos(a) m/s, so in still air v_perp(s) = cos(a) + 3 s and each wing gets
  // k mean(v^2) = k (cos^2 a + 3 * 0.7 cos a + 9 * 0.49 / 3), k = 0.5 * 1.2 * 1.28 * 0.21; the
  // body reading sees the flapping only, k * 1.47. Four wings, each tilted by a: times 4 cos a.
  constexpr double k = 0.16128;
  for (AeroFrame frame : {AeroFrame::body, AeroFrame::world}) {
    Preset p = preset("direct-sine");
    p.model.gravity_mps2 = 0;
    p.model.aero.frame = frame;
    World world(0.0);
    Ornithopter orn(world, p.model, Vec3(0, 0, 10), false);
    dBodySetKinematic(orn.body());
    dBodySetLinearVel(orn.body(), 0, 0, 1.0);
    const double dt = p.flight.dt_s;
    StepState s;
    double angle = 0, worst = 0;
    int checked = 0;
    for (int step = 0; step < 150; ++step) {
      s.aero_force_N = orn.apply({3.0, 0, 0});
      world.step(dt);
      orn.after_step(dt);
      // The first steps bring the wings, at rest, up to the body's 1 m/s and the flap rate.
      if (step >= 10) {
        const double c = std::cos(angle);
        const double mean_v2 = frame == AeroFrame::world ? c * c + 2.1 * c + 1.47 : 1.47;
        const double expected = -4 * k * mean_v2 * c;
        worst = std::max(worst, std::abs(s.aero_force_N.z() / expected - 1));
        EXPECT_NEAR(s.aero_force_N.head<2>().norm(), 0.0, 1e-9) << step;
        ++checked;
      }
      orn.observe(s);
      EXPECT_NEAR(s.body_vel_mps.z(), 1.0, 1e-12);
      if (step >= 2) {
        EXPECT_NEAR(s.actuator_rate[0], 3.0, 1e-6) << step;
      }
      angle = s.actuator_pos[0];
    }
    EXPECT_EQ(checked, 140);
    EXPECT_LT(worst, 1e-4) << to_string(frame);
  }
}

TEST(Direct, EveryAxisStaysInsideItsLimit) {
  Preset p = preset("direct-sine");
  p.model.gravity_mps2 = 0;
  for (int axis = 0; axis < 3; ++axis) {
    for (double sign : {1.0, -1.0}) {
      StandPlant stand(p.model, p.flight.dt_s);
      evolve::ChannelValues cmd{};
      cmd[axis] = sign * 10.0;  // reaches the 88 deg stop in about 0.15 s
      double extreme = 0;
      for (int k = 0; k < 500; ++k) {
        extreme = std::max(extreme, std::abs(stand.step(cmd).state.actuator_pos[axis]));
      }
      // The hinge brakes ahead of its end of travel within its rating and stops at it.
      EXPECT_LT(extreme, p.model.direct.angle_limit_rad + 1e-3) << axis << " " << sign;
      EXPECT_GT(extreme, p.model.direct.angle_limit_rad - 1e-3) << axis << " " << sign;
    }
  }
}

// The largest |actuator force| of any wing over the last step, in units of the rating.
double worst_force_ratio(const Ornithopter& o, double rating) {
  double worst = 0;
  for (int i = 0; i < kWings; ++i) {
    for (double f : o.actuator_force(i)) worst = std::max(worst, std::abs(f) / rating);
  }
  return worst;
}

TEST(Direct, AnOverloadedEndStopYieldsAtItsRatingAndComesBack) {
  // Wing 0 flapped up into its 88 deg end of travel, then pushed further by 1.5 N m for
  // 10 steps: a 1 N m servo cannot hold that, so the wing goes past its end (an ODE stop
  // would have held it with whatever torque it took), its hinge pushing back at exactly its
  // rating; once the load goes it brings the wing back to 88 deg.
  Preset p = preset("direct-sine");
  p.model.gravity_mps2 = 0;
  World world(0.0);
  Ornithopter orn(world, p.model, Vec3(0, 0, 1), /*clamp_to_stand=*/true);
  const double dt = p.flight.dt_s, limit = p.model.direct.angle_limit_rad;
  StepState s;
  double worst = 0, beyond = 0, pushing_back = 0;
  for (int k = 0; k < 400; ++k) {
    orn.apply({20.0, 0, 0}, dt);
    const bool loaded = k >= 200 && k < 210;
    if (loaded) dBodyAddTorque(orn.wing(0), 1.5, 0, 0);  // about +x: lifts wing 0's tip
    world.step(dt);
    orn.after_step(dt);
    orn.observe(s);
    worst = std::max(worst, worst_force_ratio(orn, 1.0));
    beyond = std::max(beyond, s.actuator_pos[0] - limit);
    if (loaded) pushing_back = std::min(pushing_back, orn.actuator_force(0)[0]);
    if (k == 199) {
      EXPECT_NEAR(s.actuator_pos[0], limit, 1e-3);  // held at the end unloaded
    }
  }
  EXPECT_LE(worst, 1.0 + 1e-9);
  EXPECT_GT(beyond, 0.01);  // it yielded
  EXPECT_NEAR(pushing_back, -1.0, 1e-6);  // against the load, with all it has
  EXPECT_NEAR(s.actuator_pos[0], limit, 1e-3);  // and came back
}

TEST(Direct, ASweepPushedPastItsEndEndsTheFlightInGimbalLock) {
  // Near 90 deg of sweep the flap and pitch hinges align and their rates stop meaning the
  // wing's motion (hinge rates of 100-140 rad/s against commands of 20 were measured): a sweep
  // overpowered past 89 deg ends the flight with a reason.
  Preset p = preset("direct-sine");
  World world(0.0);
  Ornithopter orn(world, p.model, Vec3(0, 0, 1), /*clamp_to_stand=*/true);
  const double dt = p.flight.dt_s;
  std::string reason;
  Outcome out = Outcome::completed;
  StepState s;
  int k = 0;
  for (; k < 400 && out == Outcome::completed; ++k) {
    orn.apply({0, 20.0, 0}, dt);
    if (k >= 100) dBodyAddTorque(orn.wing(0), 0, 0, -1.2);  // along wing 0's sweep hinge
    world.step(dt);
    orn.after_step(dt);
    orn.observe(s);
    if (k < 100) {
      EXPECT_LT(s.actuator_pos[1], p.model.direct.angle_limit_rad + 1e-3);
    }
    out = orn.check(p.flight, reason);
  }
  EXPECT_EQ(out, Outcome::gimbal_lock);
  EXPECT_GT(k, 100);
  EXPECT_NE(reason.find("wing 0's sweep was pushed to 89"), std::string::npos) << reason;
  EXPECT_NEAR(orn.gimbal_lock_rad(), 89.0 * M_PI / 180, 1e-4);
}

TEST(Direct, TorqueLimitBoundsTheSpinUp) {
  Preset p = preset("direct-sine");
  p.model.gravity_mps2 = 0;
  StandPlant stand(p.model, p.flight.dt_s);
  // Asked for 1000 rad/s, the 1 N m flap motor can give one step's worth of acceleration:
  // the wing about its root, I = m (L^2/3 + t^2/12) = 0.005 (0.49/3 + 0.004^2/12)
  // = 8.1667e-4 kg m^2, so omega = 1 * 0.002 / I = 2.449 rad/s.
  const StandReading r = stand.step({1000.0, 0, 0});
  EXPECT_NEAR(r.state.actuator_rate[0], 0.002 / 8.1667e-4, 0.01);
}

TEST(Cable, ExtensionStaysInsideTheRange) {
  Preset p = preset("cable-bezier");
  p.model.gravity_mps2 = 0;
  for (double sign : {1.0, -1.0}) {
    StandPlant stand(p.model, p.flight.dt_s);
    double extreme[3] = {0, 0, 0};
    for (int k = 0; k < 300; ++k) {
      const StandReading r = stand.step({sign * 0.5, sign * 0.5, sign * 0.5});
      for (int a = 0; a < 3; ++a) {
        extreme[a] = std::max(extreme[a], std::abs(r.state.actuator_pos[a]));
      }
    }
    for (int a = 0; a < 3; ++a) {
      EXPECT_LT(extreme[a], 0.03 + 5e-4) << a;
      EXPECT_GT(extreme[a], 0.03 - 5e-4) << a;
    }
  }
}

TEST(Cable, ForceLimitBoundsTheSpinUp) {
  // The same step asked of 6 N and of 50 N actuators: the speed reached in one step scales
  // with the force limit while neither reaches the command.
  double rate[2];
  int i = 0;
  for (double force : {6.0, 50.0}) {
    Preset p = preset("cable-sine");
    p.model.gravity_mps2 = 0;
    p.model.cable.max_force_N = force;
    StandPlant stand(p.model, p.flight.dt_s);
    rate[i++] = stand.step({100.0, 0, 0}).state.actuator_rate[0];
  }
  EXPECT_LT(rate[1], 100.0);
  EXPECT_NEAR(rate[1] / rate[0], 50.0 / 6.0, 0.05 * 50.0 / 6.0);
}

// Checks every step of a flight: each actuator of each wing within its rating.
class RatingCheck : public StepSink {
 public:
  explicit RatingCheck(double rating) : rating_(rating) {}
  void on_step(double, const StepState&, const Ornithopter& orn) override {
    worst = std::max(worst, worst_force_ratio(orn, rating_));
  }
  double worst = 0;

 private:
  double rating_;
};

TEST(Actuators, NoEndStopEverExceedsTheRatingInViolentFlights) {
  // Random genomes of every preset: the cable-sine ones drive their 6 N struts at up to 50 m/s
  // into their ends, where ODE stops took up to 16x the rating. Every actuator of every wing,
  // every step, within its rating; the books close as well.
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> u(-1, 1);
  for (const auto& name : preset_names()) {
    Preset p = preset(name);
    p.flight.duration_s = 1.0;
    const double rating = p.model.actuation == Actuation::direct ? p.model.direct.max_torque_Nm
                                                                 : p.model.cable.max_force_N;
    double at_rating = 0;
    for (int k = 0; k < 8; ++k) {
      evolve::Genome g;
      for (std::size_t i = 0; i < evolve::gene_count(p.pattern); ++i) g.genes.push_back(u(rng));
      RatingCheck check(rating);
      const Evaluation ev =
          evaluate(p.model, p.flight, evolve::Pattern::decode(p.pattern, g, p.ranges), &check);
      EXPECT_LE(check.worst, 1.0 + 1e-9) << name << " " << k;
      EXPECT_NEAR(ev.metrics.peak_actuator_force / rating, check.worst, 1e-12) << name;
      at_rating = std::max(at_rating, check.worst);
      const Metrics& m = ev.metrics;
      const double flow = std::abs(m.actuator_work_J) + std::abs(m.aero_work_J) +
                          std::abs(m.gravity_work_J) + std::abs(m.joint_work_J);
      EXPECT_LT(std::abs(m.energy_residual_J), 0.01 * flow) << name << " " << k;
    }
    EXPECT_GT(at_rating, 0.999) << name;  // these flights do drive their actuators to the limit
  }
}

TEST(Cable, BodyCounts) {
  Preset p = preset("cable-sine");
  World w1(9.81), w2(9.81);
  Ornithopter fast(w1, p.model, Vec3::Zero(), false);
  p.model.actuation = Actuation::cable_literal;
  Ornithopter literal(w2, p.model, Vec3::Zero(), false);
  EXPECT_EQ(fast.body_count(), 5);
  EXPECT_EQ(literal.body_count(), 29);
}

// Wing 0's tip relative to the body, in the body frame.
Vec3 tip_in_body(const Ornithopter& o) {
  const WingPose w = o.wing_pose(0);
  const dReal* R = dBodyGetRotation(o.body());
  Mat3 Rb;
  Rb << R[0], R[1], R[2], R[4], R[5], R[6], R[8], R[9], R[10];
  const dReal* b = dBodyGetPosition(o.body());
  return Rb.transpose() * (w.root + w.span_m * w.span_dir - Vec3(b[0], b[1], b[2]));
}

TEST(Cable, FastModelMatchesTheLiteralStrutsWithinFivePercent) {
  // Reference pattern: 3 Hz, strokes of +-2.1, 1.6, 1.6 cm (inside the +-3 cm range), the third
  // actuator in antiphase (cable-bezier: 50 N); flown free for one second, the literal struts of
  // 0.1 g halves. Both are discretisations of one mechanism and differ by O(dt): at 2 ms the
  // literal model's wing tip is 4.4 cm from its dt -> 0 limit, the fast model's 0.8 cm, and the
  // two 12.5 % of the travel apart; at 0.25 ms 1.5 % (1.1 mm, 0.4 %, at 0.0625 ms). Compared
  // at 0.25 ms.
  Preset p = preset("cable-bezier");
  p.pattern = evolve::PatternKind::sine;
  p.ranges.amplitude_max = 1.0;
  p.ranges.freq_min_hz = 3.0;
  p.ranges.freq_max_hz = 3.0;
  p.model.cable.strut_mass_kg = 1e-4;
  const evolve::Pattern pat = evolve::Pattern::decode(
      p.pattern, evolve::Genome{{-0.2, 0.5, -0.4, 0.5, -0.4, -0.5, 0.0}}, p.ranges);

  ModelSpec literal_spec = p.model;
  literal_spec.actuation = Actuation::cable_literal;
  World wf(p.model.gravity_mps2), wl(p.model.gravity_mps2);
  Ornithopter fast(wf, p.model, Vec3(0, 0, 10), false);
  Ornithopter literal(wl, literal_spec, Vec3(0, 0, 10), false);
  const double dt = 0.00025;
  Vec3 lo = Vec3::Constant(1e9), hi = Vec3::Constant(-1e9);
  double worst = 0;
  double worst_ext = 0, ext_range = 0;
  for (int k = 0; k < 4000; ++k) {
    const auto cmd = pat.velocity(k * dt);
    fast.apply(cmd, dt);
    literal.apply(cmd, dt);
    wf.step(dt);
    wl.step(dt);
    const Vec3 a = tip_in_body(fast), b = tip_in_body(literal);
    lo = lo.cwiseMin(b);
    hi = hi.cwiseMax(b);
    worst = std::max(worst, (a - b).norm());
    StepState sf, sl;
    fast.observe(sf);
    literal.observe(sl);
    for (int c = 0; c < 3; ++c) {
      worst_ext = std::max(worst_ext, std::abs(sf.actuator_pos[c] - sl.actuator_pos[c]));
      ext_range = std::max(ext_range, std::abs(sl.actuator_pos[c]));
    }
  }
  const double travel = (hi - lo).norm();
  EXPECT_GT(travel, 0.2);  // the wing really moves
  RecordProperty("tip_error_fraction", std::to_string(worst / travel));
  RecordProperty("extension_error_fraction", std::to_string(worst_ext / ext_range));
  EXPECT_LT(worst / travel, 0.05) << "tip error " << worst << " m over " << travel << " m";
  EXPECT_LT(worst_ext / ext_range, 0.05) << worst_ext << " of " << ext_range;
}

}  // namespace
}  // namespace orni::sim
