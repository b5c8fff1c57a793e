#include "sim/aero.hpp"

#include <algorithm>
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

namespace {

// mean over gamma in [-1, 1] of (u + Q gamma)|u + Q gamma|, Q = |q| >= 0.
double across_chord(double u, double Q) {
  if (std::abs(u) >= Q) return std::copysign(u * u + Q * Q / 3.0, u);
  return u * (3.0 * Q * Q + u * u) / (3.0 * Q);
}

}  // namespace

double mean_signed_square(double d, double p, double q) {
  const double Q = std::abs(q);
  const double lo = std::min(d, d + p), hi = std::max(d, d + p);
  const double width = hi - lo;
  if (!(width > 0)) return across_chord(d, Q);
  // Pieces of [lo, hi] between the breaks at -Q and Q; on each, across_chord is a cubic and
  // 2-point Gauss-Legendre is exact. Weighted by the piece's share of the interval.
  double cut[4] = {lo, std::clamp(-Q, lo, hi), std::clamp(Q, lo, hi), hi};
  constexpr double kNode = 0.57735026918962576451;  // 1/sqrt(3)
  double sum = 0;
  for (int k = 0; k < 3; ++k) {
    const double half = 0.5 * (cut[k + 1] - cut[k]);
    if (!(half > 0)) continue;
    const double mid = cut[k] + half;
    sum += half * (across_chord(mid - kNode * half, Q) + across_chord(mid + kNode * half, Q));
  }
  return sum / width;
}

Vec3 paper_drag_world_N(const AeroSpec& aero, const WingPose& wing, const Vec3& root_vel_mps,
                        const Vec3& omega_radps) {
  const double a = omega_radps.dot(wing.span_dir.cross(wing.normal));
  const double b = omega_radps.dot(wing.chord_dir.cross(wing.normal));
  const double d = root_vel_mps.dot(wing.normal);
  const double L = wing.span_m, C = wing.chord_m;
  const double v2 = mean_signed_square(d, a * L, b * C / 2.0);
  return (-0.5 * aero.air_density_kg_m3 * aero.drag_coefficient * L * C * v2) * wing.normal;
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
