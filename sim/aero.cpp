#include "sim/aero.hpp"

#include <cmath>
#include <numbers>

namespace orni::sim {

double mean_signed_square(double p, double q) {
  const double ap = std::abs(p), aq = std::abs(q);
  if (ap >= aq) {
    if (ap == 0.0) return 0.0;
    return std::copysign((p * p + q * q) / 3.0 - aq * aq * aq / (12.0 * ap), p);
  }
  return p * (6.0 * q * q + p * p) / (12.0 * aq);
}

Vec3 paper_drag_N(const AeroSpec& aero, const WingPose& wing, const Vec3& omega_rel_radps) {
  const double a = omega_rel_radps.dot(wing.span_dir.cross(wing.normal));
  const double b = omega_rel_radps.dot(wing.chord_dir.cross(wing.normal));
  const double L = wing.span_m, C = wing.chord_m;
  const double v2 = mean_signed_square(a * L, b * C / 2.0);
  return (-0.5 * aero.air_density_kg_m3 * aero.drag_coefficient * L * C * v2) * wing.normal;
}

Vec3 strip_force_N(const AeroSpec& aero, const WingPose& wing, double strip_area_m2,
                   const Vec3& strip_vel_mps) {
  const double half_rho_a = 0.5 * aero.air_density_kg_m3 * strip_area_m2;
  const double vn = strip_vel_mps.dot(wing.normal);
  if (!aero.robofly) return (-half_rho_a * aero.drag_coefficient * vn * std::abs(vn)) * wing.normal;

  const double vc = strip_vel_mps.dot(wing.chord_dir);
  const double speed2 = vn * vn + vc * vc;
  if (speed2 == 0.0) return Vec3::Zero();
  constexpr double kDeg = std::numbers::pi / 180.0;
  const double alpha_deg = std::atan2(std::abs(vn), std::abs(vc)) / kDeg;
  const double cl = 0.225 + 1.58 * std::sin((2.13 * alpha_deg - 7.2) * kDeg);
  const double cd = 1.92 - 1.55 * std::cos((2.04 * alpha_deg - 9.82) * kDeg);
  const double speed = std::sqrt(speed2);
  const Vec3 drag_dir = -(vc * wing.chord_dir + vn * wing.normal) / speed;
  // Lift is perpendicular to the in-plane velocity, on the side opposite the normal motion.
  Vec3 lift_dir = Vec3::Zero();
  if (vn != 0.0) {
    const Vec3 away = (vn > 0.0 ? -1.0 : 1.0) * wing.normal;
    const Vec3 perp = away - away.dot(drag_dir) * drag_dir;
    const double norm = perp.norm();
    if (norm > 1e-12) lift_dir = perp / norm;  // zero at alpha = 90 deg, where C_L ~ 0.1
  }
  return half_rho_a * speed2 * (cd * drag_dir + cl * lift_dir);
}

}  // namespace orni::sim
