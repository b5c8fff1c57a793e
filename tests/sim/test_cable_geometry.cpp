// The cable mechanism's geometry: one wing attitude per set of strut lengths across the whole
// stroke, well conditioned, the paper's "slight angles", and every point settable.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "sim/cable_geometry.hpp"
#include "sim/presets.hpp"
#include "sim/stand.hpp"

namespace orni::sim {
namespace {

TEST(CableGeometry, TheDefaultFollowsThePapersPlacement) {
  const CableSpec c = preset("cable-sine").model.cable;
  // Centre actuator on the wing's centre line, closest to the root, parallel to the wing; the
  // other two symmetric off the line, slightly further out, at a slight angle (paper 2.1.3).
  const auto& a = c.actuators;
  EXPECT_EQ(a[0].wing_sch_m[1], 0.0);
  EXPECT_LT(a[0].wing_sch_m[0], a[1].wing_sch_m[0]);
  EXPECT_LE(a[1].wing_sch_m[0] - a[0].wing_sch_m[0], 0.03);
  EXPECT_EQ(a[1].wing_sch_m[1], -a[2].wing_sch_m[1]);
  EXPECT_EQ(a[1].wing_sch_m[0], a[2].wing_sch_m[0]);
  const auto angles = strut_angles_with_wing_deg(c);
  EXPECT_NEAR(angles[0], 0.0, 1e-9);
  EXPECT_NEAR(angles[1], 20.0, 0.1);
  EXPECT_NEAR(angles[2], 20.0, 0.1);
  // The other ends above the body (its top is at h = 0.025) or on it.
  for (const auto& act : a) EXPECT_GE(act.base_sch_m[2], 0.0);
  EXPECT_GT(a[1].base_sch_m[2], 0.025);
  // The two cable presets share the mechanism ("the mechanical layout and sizes were the same").
  const CableSpec b = preset("cable-bezier").model.cable;
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(b.actuators[k].wing_sch_m, a[k].wing_sch_m);
    EXPECT_EQ(b.actuators[k].base_sch_m, a[k].base_sch_m);
  }
}

TEST(CableGeometry, TheDefaultHasOneAttitudePerSetOfLengthsAcrossTheWholeStroke) {
  // Every strut anywhere in its +-3 cm, on a 9^3 grid: each length set reached from rest (so
  // the whole stroke is a set of attitudes the mechanism can take), the rows (the Jacobian
  // from the wing's rotation to the length rates) never near singular on the way, and no
  // second attitude, reachable within the stroke, with the same lengths. Measured: condition
  // number at most 3.6, smallest singular value 2.7 cm.
  const StrokeSurvey s = survey_stroke(preset("cable-sine").model.cable);
  EXPECT_EQ(s.targets, 729);
  EXPECT_EQ(s.unreachable, 0);
  EXPECT_EQ(s.shared, 0);
  EXPECT_LT(s.max_condition, 5.0);
  EXPECT_GT(s.min_singular_m, 0.02);
  RecordProperty("max_condition", std::to_string(s.max_condition));
  // What the stroke moves: flap (tip elevation), sweep and pitch ranges, degrees.
  EXPECT_NEAR(s.tip_elevation_min_deg, -37.9, 0.5);
  EXPECT_NEAR(s.tip_elevation_max_deg, 27.4, 0.5);
  EXPECT_GT(s.pitch_max_deg, 35.0);
  EXPECT_LT(s.pitch_min_deg, -35.0);
}

TEST(CableGeometry, TheFormerGeometryWasIllConditionedInsideItsStroke) {
  // The former default (struts at 40.5 deg to the wing): many length sets inside the stroke
  // lie beyond a singular attitude, and near it the condition number passes 100.
  CableSpec c = preset("cable-sine").model.cable;
  c.actuators = {{{{0.05, 0.00, 0.0}, {0.00, 0.12, 0.02}},
                  {{0.08, 0.06, 0.0}, {-0.03, 0.10, 0.10}},
                  {{0.08, -0.06, 0.0}, {-0.03, -0.10, 0.10}}}};
  EXPECT_NEAR(strut_angles_with_wing_deg(c)[1], 40.5, 0.1);
  const StrokeSurvey s = survey_stroke(c);
  EXPECT_GT(s.unreachable, 50);
  EXPECT_GT(s.max_condition, 100.0);
}

TEST(CableGeometry, TheSurveyIsTheMechanismTheSimulatorBuilds) {
  // Same geometry, same frames: rest lengths agree, and actuators 1 and 2 driven to their short
  // end on the stand lift wing 0's tip to the attitude solve_attitude gives for those lengths.
  Preset p = preset("cable-bezier");
  p.model.gravity_mps2 = 0;
  const CableSpec& c = p.model.cable;
  StandPlant stand(p.model, p.flight.dt_s);
  const Vec3 rest = strut_lengths_m(c, Mat3::Identity());
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(stand.ornithopter().rest_length_m()[k], rest[k], 1e-12) << k;
  }
  for (int k = 0; k < 300; ++k) stand.step({0, -0.5, -0.5});
  const StandReading& r = stand.last();
  EXPECT_NEAR(r.state.actuator_pos[1], -0.03, 5e-4);
  EXPECT_NEAR(r.state.actuator_pos[2], -0.03, 5e-4);
  Mat3 R = Mat3::Identity();
  const Vec3 lengths = rest + Vec3(r.state.actuator_pos[0], r.state.actuator_pos[1],
                                   r.state.actuator_pos[2]);
  ASSERT_TRUE(solve_attitude(c, lengths, R));
  const WingPose w = stand.ornithopter().wing_pose(0);
  const double simulated = std::asin(w.span_dir.z());  // the stand holds the body level
  const double predicted = std::asin(R.col(1).z());
  EXPECT_NEAR(simulated, predicted, 1e-3);
  EXPECT_NEAR(predicted * 180 / std::numbers::pi, 27.4, 0.5);
}

TEST(CableGeometry, EveryAttachmentPointIsASetting) {
  Preset p = preset("cable-sine");
  int keys = 0;
  for (const auto& [k, v] : settings(p)) {
    if (k.rfind("cable.actuator", 0) != 0) continue;
    ++keys;
    EXPECT_NE(setting_doc(k).find("default"), std::string_view::npos) << k;  // with its why
    EXPECT_EQ(setting_domain(k), ">= -1, <= 1") << k;
  }
  EXPECT_EQ(keys, 18);
  apply_override(p, "cable.actuator1.base_h_m=0.1");
  apply_override(p, "cable.actuator2.wing_c_m=-0.12");
  apply_override(p, "cable.actuator0.wing_s_m=0.1");
  EXPECT_DOUBLE_EQ(p.model.cable.actuators[1].base_sch_m[2], 0.1);
  EXPECT_DOUBLE_EQ(p.model.cable.actuators[2].wing_sch_m[1], -0.12);
  EXPECT_DOUBLE_EQ(p.model.cable.actuators[0].wing_sch_m[0], 0.1);
  EXPECT_THROW(apply_override(p, "cable.actuator3.wing_s_m=0.1"), std::invalid_argument);
  EXPECT_THROW(apply_override(p, "cable.actuator0.wing_s_m=2"), std::invalid_argument);
}

}  // namespace
}  // namespace orni::sim
