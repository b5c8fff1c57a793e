#include "sim/cable_geometry.hpp"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

namespace orni::sim {
namespace {

constexpr double kDeg = 180.0 / std::numbers::pi;

Mat3 rotation_of(const Vec3& w) {
  const double angle = w.norm();
  if (!(angle > 0)) return Mat3::Identity();
  return Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
}

double angle_between(const Mat3& a, const Mat3& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle();
}

// Continuation from R along the straight path to `target` in `steps` steps; tracks the rows'
// conditioning into `survey`. False if any step fails.
bool continue_to(const CableSpec& cable, const Vec3& from, const Vec3& target, int steps,
                 Mat3& R, StrokeSurvey* survey) {
  for (int k = 1; k <= steps; ++k) {
    const double t = static_cast<double>(k) / steps;
    if (!solve_attitude(cable, from + t * (target - from), R)) return false;
    if (survey) {
      const Eigen::JacobiSVD<Mat3> svd(strut_rows(cable, R));
      const auto& sv = svd.singularValues();
      survey->min_singular_m = std::min(survey->min_singular_m, sv[2]);
      survey->max_condition = std::max(survey->max_condition, sv[0] / sv[2]);
    }
  }
  return true;
}

}  // namespace

Vec3 wing0_xyz(const std::array<double, 3>& sch) { return {sch[1], sch[0], sch[2]}; }

Vec3 strut_lengths_m(const CableSpec& cable, const Mat3& R) {
  Vec3 l;
  for (int k = 0; k < 3; ++k) {
    l[k] = (R * wing0_xyz(cable.actuators[k].wing_sch_m) -
            wing0_xyz(cable.actuators[k].base_sch_m))
               .norm();
  }
  return l;
}

Mat3 strut_rows(const CableSpec& cable, const Mat3& R) {
  Mat3 n;
  for (int k = 0; k < 3; ++k) {
    const Vec3 a = R * wing0_xyz(cable.actuators[k].wing_sch_m);
    const Vec3 u = (a - wing0_xyz(cable.actuators[k].base_sch_m)).normalized();
    n.row(k) = a.cross(u).transpose();
  }
  return n;
}

bool solve_attitude(const CableSpec& cable, const Vec3& lengths_m, Mat3& R) {
  for (int it = 0; it < 60; ++it) {
    const Vec3 r = strut_lengths_m(cable, R) - lengths_m;
    if (r.norm() < 1e-13) return true;
    const Mat3 n = strut_rows(cable, R);
    const Eigen::JacobiSVD<Mat3> svd(n, Eigen::ComputeFullU | Eigen::ComputeFullV);
    if (!(svd.singularValues()[2] > 1e-9)) return false;
    Vec3 dw = -svd.solve(r);
    const double step = dw.norm();
    if (step > 0.2) dw *= 0.2 / step;  // at most ~11 deg a step
    R = rotation_of(dw) * R;  // omega_rel in body axes: a left increment
  }
  return (strut_lengths_m(cable, R) - lengths_m).norm() < 1e-10;
}

StrokeSurvey survey_stroke(const CableSpec& cable, int grid, int path_steps) {
  StrokeSurvey s;
  s.min_singular_m = 1e300;
  s.tip_elevation_min_deg = s.tip_sweep_min_deg = s.pitch_min_deg = 1e300;
  s.tip_elevation_max_deg = s.tip_sweep_max_deg = s.pitch_max_deg = -1e300;
  const double half = cable.range_m / 2;
  const Vec3 rest = strut_lengths_m(cable, Mat3::Identity());
  std::vector<Vec3> reached_lengths;
  std::vector<Mat3> reached;
  for (int i = 0; i < grid; ++i) {
    for (int j = 0; j < grid; ++j) {
      for (int k = 0; k < grid; ++k) {
        const Vec3 d = Vec3(i, j, k) * (2 * half / (grid - 1)) - Vec3::Constant(half);
        ++s.targets;
        Mat3 R = Mat3::Identity();
        if (!continue_to(cable, rest, rest + d, path_steps, R, &s)) {
          ++s.unreachable;
          continue;
        }
        reached_lengths.push_back(rest + d);
        reached.push_back(R);
        const Vec3 tip = R.col(1), chord = R.col(0);
        const double elevation = std::asin(std::clamp(tip.z(), -1.0, 1.0)) * kDeg;
        const double sweep = std::atan2(tip.x(), tip.y()) * kDeg;
        const double pitch = std::asin(std::clamp(chord.z(), -1.0, 1.0)) * kDeg;
        s.tip_elevation_min_deg = std::min(s.tip_elevation_min_deg, elevation);
        s.tip_elevation_max_deg = std::max(s.tip_elevation_max_deg, elevation);
        s.tip_sweep_min_deg = std::min(s.tip_sweep_min_deg, sweep);
        s.tip_sweep_max_deg = std::max(s.tip_sweep_max_deg, sweep);
        s.pitch_min_deg = std::min(s.pitch_min_deg, pitch);
        s.pitch_max_deg = std::max(s.pitch_max_deg, pitch);
      }
    }
  }
  // Newton from far-apart reached attitudes towards each target: a different attitude with the
  // same lengths that connects back to rest within the stroke is a second configuration.
  for (std::size_t t = 0; t < reached.size(); t += 7) {
    for (std::size_t from = 0; from < reached.size(); from += 3) {
      Mat3 R = reached[from];
      if (!solve_attitude(cable, reached_lengths[t], R)) continue;
      if (angle_between(R, reached[t]) < 1e-5) continue;
      Mat3 back = R;
      if (continue_to(cable, reached_lengths[t], rest, path_steps, back, nullptr) &&
          angle_between(back, Mat3::Identity()) < 1e-4) {
        ++s.shared;
      }
    }
  }
  return s;
}

std::array<double, 3> strut_angles_with_wing_deg(const CableSpec& cable) {
  std::array<double, 3> a{};
  for (int k = 0; k < 3; ++k) {
    const Vec3 u = (wing0_xyz(cable.actuators[k].wing_sch_m) -
                    wing0_xyz(cable.actuators[k].base_sch_m))
                       .normalized();
    a[k] = std::asin(std::abs(u.z())) * kDeg;  // the wing's plane at rest is z = 0
  }
  return a;
}

}  // namespace orni::sim
