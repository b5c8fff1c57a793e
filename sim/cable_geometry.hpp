// The cable mechanism's geometry, free of ODE: strut lengths and rows as functions of a wing's
// attitude relative to the body, and a survey of the whole stroke (is there one wing attitude
// per set of strut lengths, and is the map well conditioned). Wing 0's root frame in body axes:
// x = c (along the chord, forward), y = s (out along the span), z = h (up), origin at the
// wing root; every other wing is its mirror image, so what holds for wing 0 holds for all.
#pragma once

#include <array>

#include "sim/aero.hpp"
#include "sim/model.hpp"

namespace orni::sim {

// (s, c, h) of CableSpec to wing 0's (x, y, z) = (c, s, h).
Vec3 wing0_xyz(const std::array<double, 3>& sch);

// Strut lengths with wing 0 turned by R (relative to the body, body axes) about its root.
Vec3 strut_lengths_m(const CableSpec& cable, const Mat3& R);
// Rows n_k = (R a_k) x u_k, u_k the unit strut direction: a length's rate is n_k . omega_rel,
// so the rows are the Jacobian from the wing's relative angular velocity to the length rates.
Mat3 strut_rows(const CableSpec& cable, const Mat3& R);
// The attitude whose strut lengths are `lengths_m`, by Newton from R (updated in place). False
// when it does not converge or the rows become singular on the way.
bool solve_attitude(const CableSpec& cable, const Vec3& lengths_m, Mat3& R);

// Every strut within its travel (+-range/2 about its rest length), sampled on a grid^3 of
// length sets: each reached from rest by continuation along the straight path in length
// space, checking the rows' conditioning at every step; then, from the attitudes reached,
// Newton towards other targets, to find any second attitude with the same lengths that
// continuation back to the rest lengths connects to the rest attitude (so the mechanism could
// get there within its stroke).
struct StrokeSurvey {
  int targets = 0;
  int unreachable = 0;         // length sets no attitude reachable from rest has
  int shared = 0;              // second reachable attitudes found for a length set
  double min_singular_m = 0;   // smallest singular value of the rows on every path
  double max_condition = 0;    // largest condition number of the rows on every path
  double tip_elevation_min_deg = 0, tip_elevation_max_deg = 0;  // wing tip above the root
  double tip_sweep_min_deg = 0, tip_sweep_max_deg = 0;          // tip forward of the span line
  double pitch_min_deg = 0, pitch_max_deg = 0;                  // chord's leading edge up
};
StrokeSurvey survey_stroke(const CableSpec& cable, int grid = 9, int path_steps = 40);

// The angle each strut makes with the wing's plane at rest, degrees.
std::array<double, 3> strut_angles_with_wing_deg(const CableSpec& cable);

}  // namespace orni::sim
