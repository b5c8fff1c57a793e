// Aerodynamic forces on a flat rectangular wing. Pure functions of the wing's pose and motion,
// free of ODE so they can be checked against hand-computed values.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "sim/model.hpp"

namespace orni::sim {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

// A wing at one instant, world frame. The wing occupies root + s*span_dir + c*chord_dir for
// s in [0, span_m], c in [-chord_m/2, chord_m/2].
struct WingPose {
  Vec3 root;
  Vec3 span_dir;   // unit, root to tip
  Vec3 chord_dir;  // unit
  Vec3 normal;     // unit, span_dir x chord_dir or its opposite; the sign does not matter
  double span_m;
  double chord_m;
  Vec3 centre() const { return root + 0.5 * span_m * span_dir; }
};

// Paper 2.1.1: |F| = 1/2 rho Cd A mean(v_perp^2), v_perp the normal velocity of the wing, the
// force at the wing centre along the normal, against the motion.
// For a wing turning about its root at omega_rel (wing minus body angular velocity),
// v_perp(s, c) = a s + b c with a = omega.(span x n), b = omega.(chord x n): linear over the
// wing, so its averages are exact closed forms (see mean_signed_square).
// The sign: we take the force as -1/2 rho Cd A mean(v_perp |v_perp|) n, the area integral of
// the local quadratic drag. Where the whole wing moves to one side (flapping) this is exactly
// the paper's mean(v_perp^2) against the motion; where parts move the other way (feathering
// about the span) they count against it, so pure feathering gives no force. Taking the sign
// from the centre's velocity alone instead jumps at zero and let round-off decide the force.
// mean of v|v| over the normalised wing, v = p*sigma + q*gamma, sigma in [0,1], gamma in
// [-1,1]; p = a L (tip speed from flapping), q = b C/2 (edge speed from feathering). Equals
// sign(p) (mean(v^2) - |q|^3/(12|p|)) for |p| >= |q| and p (6 q^2 + p^2)/(12|q|) otherwise,
// with mean(v^2) = (p^2 + q^2)/3. Continuous, and free of cancellation in both branches.
double mean_signed_square(double p, double q);

// The same mean with an offset: v = d + p*sigma + q*gamma, d the normal velocity of the root
// (the whole wing translating through still air). v|v| over gamma is a piecewise cubic in
// u = d + p*sigma (breaks at u = +-|q|), so it is integrated over sigma exactly by 2-point
// Gauss-Legendre on each piece: no differences of large terms, exact for every d, p, q.
// Its sign is the sign of mean(v) = d + p/2 (v is symmetric about its mean over the wing and
// v|v| is odd and increasing), which is why still-air drag never does positive work.
double mean_signed_square(double d, double p, double q);

// The body-relative reading (aero.frame=body, the paper's words taken literally): the wing
// turning about its root at omega_rel (wing minus body angular velocity), no translation.
Vec3 paper_drag_N(const AeroSpec& aero, const WingPose& wing, const Vec3& omega_rel_radps);

// Still air (aero.frame=world, the default): the same formula with the wing's own world-frame
// motion, v_perp(s, c) = (v_root + omega x (s span + c chord)) . n, v_root the world velocity
// of the wing's root point and omega the wing's world angular velocity. The body's motion
// (its climb, fall or spin) then meets the air like the wing's flapping does.
Vec3 paper_drag_world_N(const AeroSpec& aero, const WingPose& wing, const Vec3& root_vel_mps,
                        const Vec3& omega_radps);

// Blade element: `strips` equal spanwise strips, each with the velocity of its centre relative
// to still air (from the wing's centre velocity and angular velocity); the spanwise component
// is ignored. Flat plate: F = -1/2 rho Cd A_k v_n |v_n| n. Robofly (Dickinson et al. 1999):
// alpha = atan2(|v_n|, |v_c|) in degrees, C_L = 0.225 + 1.58 sin(2.13 alpha - 7.2),
// C_D = 1.92 - 1.55 cos(2.04 alpha - 9.82), drag against the in-plane velocity, lift normal to
// it towards the side the plate's normal velocity points away from.
// `apply(point, force)` is called once per strip.
template <class Apply>
void blade_element_forces(const AeroSpec& aero, const WingPose& wing, const Vec3& centre_vel_mps,
                          const Vec3& omega_radps, Apply&& apply);

// Force on one strip given its velocity relative to air; exposed for tests.
Vec3 strip_force_N(const AeroSpec& aero, const WingPose& wing, double strip_area_m2,
                   const Vec3& strip_vel_mps);

template <class Apply>
void blade_element_forces(const AeroSpec& aero, const WingPose& wing, const Vec3& centre_vel_mps,
                          const Vec3& omega_radps, Apply&& apply) {
  const int n = aero.strips;
  const double ds = wing.span_m / n;
  const double area = ds * wing.chord_m;
  const Vec3 centre = wing.centre();
  for (int k = 0; k < n; ++k) {
    const Vec3 p = wing.root + ((k + 0.5) * ds) * wing.span_dir;
    const Vec3 v = centre_vel_mps + omega_radps.cross(p - centre);
    apply(p, strip_force_N(aero, wing, area, v));
  }
}

}  // namespace orni::sim
