// Aerodynamics against hand-computed values.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "sim/aero.hpp"

namespace orni::sim {
namespace {

// A horizontal wing of the paper's size with its root at the origin, span along +y.
WingPose flat_wing() {
  return {Vec3::Zero(), Vec3::UnitY(), Vec3::UnitX(), Vec3::UnitZ(), 0.70, 0.30};
}

TEST(MeanSignedSquare, FlappingOnlyIsThePapersMeanSquare) {
  // v = p*sigma over sigma in [0, 1]: mean(v|v|) = p|p|/3.
  EXPECT_DOUBLE_EQ(mean_signed_square(3.0, 0.0), 3.0);
  EXPECT_DOUBLE_EQ(mean_signed_square(-3.0, 0.0), -3.0);
  EXPECT_DOUBLE_EQ(mean_signed_square(0.0, 0.0), 0.0);
}

TEST(MeanSignedSquare, FeatheringOnlyCancels) {
  EXPECT_DOUBLE_EQ(mean_signed_square(0.0, 5.0), 0.0);
  EXPECT_DOUBLE_EQ(mean_signed_square(0.0, -5.0), 0.0);
}

TEST(MeanSignedSquare, MatchesNumericalQuadratureAndIsContinuous) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-4, 4);
  for (int trial = 0; trial < 50; ++trial) {
    const double p = u(rng), q = u(rng);
    // Midpoint rule on a 400 x 400 grid of sigma in [0,1], gamma in [-1,1].
    const int n = 400;
    double sum = 0;
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < n; ++j) {
        const double v = p * (i + 0.5) / n + q * (-1.0 + 2.0 * (j + 0.5) / n);
        sum += v * std::abs(v);
      }
    }
    EXPECT_NEAR(mean_signed_square(p, q), sum / (n * n), 1e-4 * (p * p + q * q)) << p << " " << q;
  }
  // The two branches meet at |p| = |q|: 7 p|p| / 12.
  EXPECT_NEAR(mean_signed_square(2.0, 2.0), 7.0 * 4.0 / 12.0, 1e-12);
  EXPECT_NEAR(mean_signed_square(2.0, 2.0 + 1e-9), mean_signed_square(2.0, 2.0 - 1e-9), 1e-8);
}

TEST(MeanSignedSquare, WithAnOffsetMatchesQuadratureAndHasTheSignOfTheMean) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-4, 4);
  for (int trial = 0; trial < 200; ++trial) {
    const double d = u(rng), p = u(rng), q = trial % 4 == 0 ? 0.0 : u(rng);
    const int n = 400;
    double sum = 0;
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < n; ++j) {
        const double v = d + p * (i + 0.5) / n + q * (-1.0 + 2.0 * (j + 0.5) / n);
        sum += v * std::abs(v);
      }
    }
    const double m = mean_signed_square(d, p, q);
    EXPECT_NEAR(m, sum / (n * n), 1e-4 * (d * d + p * p + q * q)) << d << " " << p << " " << q;
    // v is symmetric about its mean d + p/2 and v|v| is odd and increasing, so the mean of v|v|
    // has the sign of the mean of v: still-air drag always opposes the wing centre's motion.
    EXPECT_GE(m * (d + p / 2), 0.0) << d << " " << p << " " << q;
  }
  // Without an offset it is the closed form of the body-relative reading.
  for (double p : {-3.0, -0.5, 0.0, 2.0}) {
    for (double q : {-2.0, 0.0, 0.7, 5.0}) {
      EXPECT_NEAR(mean_signed_square(0.0, p, q), mean_signed_square(p, q), 1e-14) << p << " " << q;
    }
  }
  // Pure translation: v|v|; translation and a symmetric spread: (d^2 + q^2/3) when |d| >= |q|.
  EXPECT_DOUBLE_EQ(mean_signed_square(-1.5, 0.0, 0.0), -2.25);
  EXPECT_NEAR(mean_signed_square(2.0, 0.0, 1.0), 4.0 + 1.0 / 3.0, 1e-14);
}

TEST(PaperDrag, WingTurningAboutItsRootGetsTheHandIntegratedForce) {
  AeroSpec aero;  // rho 1.2, Cd 1.28
  // Flapping up at 3 rad/s about the chord axis through the root: v_perp(s) = 3 s, so
  // mean(v^2) = 9 * 0.49 / 3 = 1.47 and F = 0.5 * 1.2 * 1.28 * 0.21 * 1.47 = 0.2370816 N,
  // downwards (against the upward motion).
  const Vec3 f = paper_drag_N(aero, flat_wing(), Vec3(3.0, 0, 0));
  EXPECT_NEAR(f.z(), -0.2370816, 1e-12);
  EXPECT_DOUBLE_EQ(f.x(), 0.0);
  EXPECT_DOUBLE_EQ(f.y(), 0.0);
  // Flapping down gives the same force upwards.
  EXPECT_NEAR(paper_drag_N(aero, flat_wing(), Vec3(-3.0, 0, 0)).z(), 0.2370816, 1e-12);
}

// k = 1/2 rho Cd A = 0.5 * 1.2 * 1.28 * 0.21 = 0.16128 N s^2/m^2.
constexpr double kHalfRhoCdA = 0.16128;

TEST(PaperDrag, StillAirSeesTheRootsMotionTheBodyReadingDoesNot) {
  AeroSpec aero;
  const Vec3 flap(3.0, 0, 0);  // v_perp from the flapping alone: 3 s, s in [0, 0.7]
  // Root at rest: both readings give the hand integral of the body-relative test above.
  EXPECT_NEAR(paper_drag_world_N(aero, flat_wing(), Vec3::Zero(), flap).z(), -0.2370816, 1e-12);
  // Root (the body) climbing at 1 m/s: v = 1 + 3 s > 0, mean(v^2) = 1 + 3 * 0.7 + 9 * 0.49 / 3
  // = 4.57; F = 0.16128 * 4.57 = 0.7370496 N down. The body reading ignores the climb.
  EXPECT_NEAR(paper_drag_world_N(aero, flat_wing(), Vec3(0, 0, 1.0), flap).z(),
              -kHalfRhoCdA * 4.57, 1e-12);
  EXPECT_NEAR(paper_drag_N(aero, flat_wing(), flap).z(), -0.2370816, 1e-12);
  // Sinking at 1.05 m/s = half the tip speed: v = 3 (s - 0.35), antisymmetric about mid-span,
  // no force at all in still air.
  EXPECT_NEAR(paper_drag_world_N(aero, flat_wing(), Vec3(0, 0, -1.05), flap).z(), 0.0, 1e-12);
  // Sinking at 0.7 m/s: v = 3 s - 0.7 changes sign at s = 0.7/3, and
  // mean(v|v|) = [(3L - 0.7)^3 - 0.7^3] / (9 L) = (2.744 - 0.343) / 6.3 = 0.381111 m^2/s^2.
  EXPECT_NEAR(paper_drag_world_N(aero, flat_wing(), Vec3(0, 0, -0.7), flap).z(),
              -kHalfRhoCdA * 2.401 / 6.3, 1e-12);
  // A wing falling flat at 2 m/s, not turning: the whole plate at 2 m/s, F = 0.16128 * 4 up.
  EXPECT_NEAR(paper_drag_world_N(aero, flat_wing(), Vec3(0, 0, -2.0), Vec3::Zero()).z(),
              kHalfRhoCdA * 4.0, 1e-12);
  // In-plane motion meets no normal drag.
  EXPECT_EQ(paper_drag_world_N(aero, flat_wing(), Vec3(3.0, -2.0, 0), Vec3(0, 0, 4.0)),
            Vec3::Zero());
}

TEST(PaperDrag, NoRelativeMotionNoForceAndFeatheringNoForce) {
  AeroSpec aero;
  EXPECT_EQ(paper_drag_N(aero, flat_wing(), Vec3::Zero()), Vec3::Zero());
  // Pure feathering about the span axis: the leading and trailing halves cancel.
  EXPECT_EQ(paper_drag_N(aero, flat_wing(), Vec3(0, 4.0, 0)), Vec3::Zero());
  // Sweeping in the wing's own plane moves nothing normal to it.
  EXPECT_EQ(paper_drag_N(aero, flat_wing(), Vec3(0, 0, 4.0)), Vec3::Zero());
}

TEST(BladeElement, FlatPlateMovingNormalToItself) {
  AeroSpec aero;
  aero.model = AeroModel::blade_element;
  aero.strips = 5;
  // Whole wing moving down at 2 m/s: every strip sees v_n = -2, total
  // F = 0.5 * 1.2 * 1.28 * 0.21 * 4 = 0.64512 N upwards, applied at the strip centres.
  Vec3 total = Vec3::Zero();
  double moment_y = 0;  // about the root, along x: force times spanwise position
  int calls = 0;
  blade_element_forces(aero, flat_wing(), Vec3(0, 0, -2.0), Vec3::Zero(),
                       [&](const Vec3& p, const Vec3& f) {
                         total += f;
                         moment_y += p.y() * f.z();
                         ++calls;
                       });
  EXPECT_EQ(calls, 5);
  EXPECT_NEAR(total.z(), 0.64512, 1e-12);
  EXPECT_NEAR(total.head<2>().norm(), 0.0, 1e-15);
  EXPECT_NEAR(moment_y, 0.64512 * 0.35, 1e-12);  // uniform load: centre of pressure mid-span
  // At rest in still air: nothing.
  Vec3 none = Vec3::Zero();
  blade_element_forces(aero, flat_wing(), Vec3::Zero(), Vec3::Zero(),
                       [&](const Vec3&, const Vec3& f) { none += f; });
  EXPECT_EQ(none, Vec3::Zero());
}

TEST(BladeElement, RoboflyCoefficientsAtNinetyDegrees) {
  AeroSpec aero;
  aero.robofly = true;
  const double area = 0.1;
  // alpha = 90 deg: C_D = 1.92 - 1.55 cos(173.78 deg) = 3.461, C_L ~ 0 lift direction
  // undefined so none; v = 3 m/s down: F = 0.5 * 1.2 * 0.1 * 9 * 3.46090 upwards.
  const Vec3 f = strip_force_N(aero, flat_wing(), area, Vec3(0, 0, -3.0));
  const double cd = 1.92 - 1.55 * std::cos((2.04 * 90 - 9.82) * M_PI / 180);
  EXPECT_NEAR(cd, 3.46090, 1e-4);
  EXPECT_NEAR(f.z(), 0.5 * 1.2 * 0.1 * 9 * cd, 1e-9);
  EXPECT_NEAR(f.x(), 0.0, 1e-12);
}

TEST(BladeElement, RoboflyLiftAtFortyFiveDegreesIsPerpendicularToTheFlow) {
  AeroSpec aero;
  aero.robofly = true;
  // Moving forward and down at 45 deg: alpha = 45, C_L = 0.225 + 1.58 sin(88.65 deg),
  // C_D = 1.92 - 1.55 cos(81.98 deg); drag against the velocity, lift perpendicular, upwards.
  const Vec3 v(1.0, 0, -1.0);
  const Vec3 f = strip_force_N(aero, flat_wing(), 1.0, v);
  const double q = 0.5 * 1.2 * 2.0;
  const double cl = 0.225 + 1.58 * std::sin((2.13 * 45 - 7.2) * M_PI / 180);
  const double cd = 1.92 - 1.55 * std::cos((2.04 * 45 - 9.82) * M_PI / 180);
  const Vec3 drag_dir = -v.normalized();
  EXPECT_NEAR(f.dot(drag_dir), q * cd, 1e-9);
  const Vec3 lift = f - f.dot(drag_dir) * drag_dir;
  EXPECT_NEAR(lift.norm(), q * cl, 1e-9);
  EXPECT_GT(lift.z(), 0.0);
}

}  // namespace
}  // namespace orni::sim
