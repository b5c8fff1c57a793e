#include "sim/ornithopter.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>

#include <Eigen/Eigenvalues>

namespace orni::sim {
namespace {

Vec3 vec(const dReal* p) { return {p[0], p[1], p[2]}; }
Vec3 rel_point(dBodyID b, const Vec3& local) {
  dVector3 out;
  dBodyGetRelPointPos(b, local.x(), local.y(), local.z(), out);
  return vec(out);
}
Vec3 point_vel(dBodyID b, const Vec3& world) {
  dVector3 out;
  dBodyGetPointVel(b, world.x(), world.y(), world.z(), out);
  return vec(out);
}
std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.4g", v);
  return b;
}

bool finite(const dReal* p, int n) {
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(p[i])) return false;
  }
  return true;
}

// The commanded rate of an actuator at `position` in its range +-half_range, limited like a
// servo's end of travel: it slows down before the end no faster than `decel` allows (the
// stopping distance v^2 / 2 decel stays within the travel left), moves at most to the end in a
// step of dt_s, and comes back at once from beyond it. It then holds its end of travel with
// its own force limit: an ODE stop would take any force (16x the rating, measured) and do work
// that nobody pays for.
double within_travel(double rate, double position, double half_range, double dt_s,
                     double decel) {
  if (position >= half_range) {
    return std::min(rate, dt_s > 0 ? (half_range - position) / dt_s : 0.0);
  }
  if (position <= -half_range) {
    return std::max(rate, dt_s > 0 ? (-half_range - position) / dt_s : 0.0);
  }
  double hi = std::sqrt(2 * decel * (half_range - position));
  double lo = -std::sqrt(2 * decel * (position + half_range));
  if (dt_s > 0) {
    hi = std::min(hi, (half_range - position) / dt_s);
    lo = std::max(lo, (-half_range - position) / dt_s);
  }
  return std::clamp(rate, lo, hi);
}

// How hard an actuator may brake towards its end of travel: half of its rating over its
// inertia on the wing alone, the other half left for the air and the other actuators.
double braking_decel(double max_force, const Vec3& alone, const Mat3& root_inertia) {
  const double inertia = alone.dot(root_inertia * alone);
  return inertia > 0 ? 0.5 * max_force / inertia : 0.0;
}

// Parameter of AMotor axis k (ODE numbers the axes' parameter groups 0, 1, 2).
int axis_param(int param, int k) { return param + k * dParamGroup; }

Mat3 rotation(dBodyID b) {
  const dReal* R = dBodyGetRotation(b);
  Mat3 m;
  m << R[0], R[1], R[2], R[4], R[5], R[6], R[8], R[9], R[10];
  return m;
}

}  // namespace

std::string_view to_string(Outcome o) {
  switch (o) {
    case Outcome::completed: return "completed";
    case Outcome::too_fast: return "too-fast";
    case Outcome::body_spin: return "body-spin";
    case Outcome::joint_separated: return "joint-separated";
    case Outcome::gimbal_lock: return "gimbal-lock";
    case Outcome::non_finite: return "non-finite";
    case Outcome::ode_error: return "ode-error";
    case Outcome::table_refused: return "table-refused";
  }
  return "?";
}

Ornithopter::Ornithopter(World& world, const ModelSpec& spec, const Vec3& position_m,
                         bool clamp_to_stand)
    : spec_(spec) {
  const dWorldID w = world.id();
  const BodySpec& b = spec_.body;
  const WingSpec& wg = spec_.wing;

  body_ = dBodyCreate(w);
  dMass m;
  dMassSetBoxTotal(&m, b.mass_kg, b.length_m, b.width_m, b.height_m);
  dBodySetMass(body_, &m);
  dBodySetPosition(body_, position_m.x(), position_m.y(), position_m.z());

  for (int i = 0; i < kWings; ++i) {
    sx_[i] = i < 2 ? 1.0 : -1.0;
    sy_[i] = i % 2 == 0 ? 1.0 : -1.0;
    root_body_[i] = {sx_[i] * wg.root_x_m, sy_[i] * b.width_m / 2, 0.0};
    const Vec3 root = position_m + root_body_[i];
    const Vec3 centre = root + Vec3(0, sy_[i] * wg.span_m / 2, 0);
    wings_[i] = dBodyCreate(w);
    // Wing frame: x along the chord, y along the span, z normal to the plate.
    dMassSetBoxTotal(&m, wg.mass_kg, wg.chord_m, wg.span_m, wg.thickness_m);
    dBodySetMass(wings_[i], &m);
    dBodySetPosition(wings_[i], centre.x(), centre.y(), centre.z());

    ball_[i] = dJointCreateBall(w, nullptr);
    dJointAttach(ball_[i], body_, wings_[i]);
    dJointSetBallAnchor(ball_[i], root.x(), root.y(), root.z());
    dJointSetFeedback(ball_[i], &ball_fb_[i]);
  }

  switch (spec_.actuation) {
    case Actuation::direct: build_direct(w); break;
    case Actuation::cable: build_cable(w); break;
    case Actuation::cable_literal: build_cable_literal(w); break;
  }

  if (clamp_to_stand) {
    stand_ = dJointCreateFixed(w, nullptr);
    dJointAttach(stand_, body_, nullptr);
    dJointSetFixed(stand_);
    dJointSetFeedback(stand_, &stand_fb_);
  }

  list_bodies();
  for (int i = 0; i < kWings; ++i) {
    add_books(ball_[i], &ball_fb_[i], false);
    if (spec_.actuation == Actuation::cable_literal) {
      for (int k = 0; k < 3; ++k) add_books(sliders_[i][k], &slider_fb_[i][k], true);
      for (int k = 0; k < 6; ++k) add_books(strut_balls_[i][k], &strut_ball_fb_[i][k], false);
    } else {
      add_books(motor_[i], &motor_fb_[i], true);
    }
  }
  if (stand_) add_books(stand_, &stand_fb_, false);
}

void Ornithopter::list_bodies() {
  auto add = [&](dBodyID b) {
    const int k = bodies_++;
    body_list_[k] = b;
    dMass m;
    dBodyGetMass(b, &m);
    mass_kg_[k] = m.mass;
    inertia_body_[k] << m.I[0], m.I[1], m.I[2], m.I[4], m.I[5], m.I[6], m.I[8], m.I[9], m.I[10];
    min_inertia_[k] = Eigen::SelfAdjointEigenSolver<Mat3>(inertia_body_[k]).eigenvalues()[0];
    z_start_[k] = dBodyGetPosition(b)[2];
    total_mass_kg_ += m.mass;
  };
  add(body_);
  for (int i = 0; i < kWings; ++i) {
    wing_index_[i] = bodies_;
    add(wings_[i]);
  }
  // A wing about its root: its principal inertias about the centre plus m (L/2)^2 on the two
  // axes across the span (the box's axes are principal, the root on the span axis).
  const int w0 = wing_index_[0];
  const double shift = mass_kg_[w0] * 0.25 * spec_.wing.span_m * spec_.wing.span_m;
  root_inertia_max_ = std::max({inertia_body_[w0](0, 0) + shift, inertia_body_[w0](1, 1),
                                inertia_body_[w0](2, 2) + shift});
  if (spec_.actuation == Actuation::cable_literal) {
    for (const auto& wing_struts : struts_) {
      for (dBodyID b : wing_struts) add(b);
    }
  }
}

void Ornithopter::ensure_integrable(double dt_s) const {
  // |dv| = dt |F| / m exactly; |dw| <= dt |T| / I_min. The joints' forces are not counted:
  // they only redistribute what the bodies carry, and the limit is eight orders of magnitude
  // above any speed a flight survives (flight.max_speed_mps).
  for (int k = 0; k < bodies_; ++k) {
    const dBodyID b = body_list_[k];
    const double dv = dt_s * vec(dBodyGetForce(b)).norm() / mass_kg_[k];
    const double dw = dt_s * vec(dBodyGetTorque(b)).norm() / min_inertia_[k];
    if (dv <= kMaxStepVelocityChange && dw <= kMaxStepVelocityChange) continue;  // NaN fails
    throw OdeError("step not taken: the forces on body " + std::to_string(k) +
                   " would change its velocity by " + num(dv) + " m/s and its spin by " +
                   num(dw) + " rad/s in one step, beyond what ODE integrates (" +
                   num(kMaxStepVelocityChange) + ")");
  }
}

int Ornithopter::body_index(dBodyID b) const {
  for (int k = 0; k < bodies_; ++k) {
    if (body_list_[k] == b) return k;
  }
  return -1;  // the world
}

void Ornithopter::add_books(dJointID j, const dJointFeedback* fb, bool actuator) {
  book_joint_[book_joints_++] = {j, fb, body_index(dJointGetBody(j, 0)),
                                 body_index(dJointGetBody(j, 1)), actuator};
}

void Ornithopter::add_motor(dWorldID w, int i) {
  // Three user-mode rows on the wing's rotation relative to the body (wing first, so a row
  // constrains (omega_wing - omega_body) . axis); apply() points and drives them every step.
  dJointID j = dJointCreateAMotor(w, nullptr);
  dJointAttach(j, wings_[i], body_);
  dJointSetAMotorMode(j, dAMotorUser);
  dJointSetAMotorNumAxes(j, 3);
  dJointSetFeedback(j, &motor_fb_[i]);
  motor_[i] = j;
}

void Ornithopter::build_direct(dWorldID w) {
  // The wing's gimbal frame g at rest has columns: flap axis (body-fixed, sy x), sweep axis
  // (the middle one, g2 x g0 = -sx sy z), pitch axis (wing-fixed, along the span line, sx y).
  // Mirrored per wing, and a proper rotation; gimbal() uses it implicitly.
  for (int i = 0; i < kWings; ++i) add_motor(w, i);
}

void Ornithopter::build_cable(dWorldID w) {
  const double half_span = spec_.wing.span_m / 2;
  for (int i = 0; i < kWings; ++i) {
    const Vec3 root_wing(0, -sy_[i] * half_span, 0);
    for (int k = 0; k < 3; ++k) {
      const auto& a = spec_.cable.actuators[k].wing_sch_m;
      const auto& c = spec_.cable.actuators[k].base_sch_m;
      // (s, c, h) -> (x, y, z): s along the outward span, c along the outward chord.
      att_wing_[i][k] = root_wing + Vec3(sx_[i] * a[1], sy_[i] * a[0], a[2]);
      att_body_[i][k] = root_body_[i] + Vec3(sx_[i] * c[1], sy_[i] * c[0], c[2]);
      if (i == 0) {
        rest_length_m_[k] = (rel_point(wings_[0], att_wing_[0][k]) -
                             rel_point(body_, att_body_[0][k])).norm();
      }
    }
    if (spec_.actuation != Actuation::cable_literal) add_motor(w, i);
  }
}

void Ornithopter::build_cable_literal(dWorldID w) {
  build_cable(w);  // attachment points only
  const CableSpec& cs = spec_.cable;
  for (int i = 0; i < kWings; ++i) {
    for (int k = 0; k < 3; ++k) {
      const Vec3 a = rel_point(wings_[i], att_wing_[i][k]);
      const Vec3 base = rel_point(body_, att_body_[i][k]);
      dMass m;
      dMassSetSphereTotal(&m, cs.strut_mass_kg, 0.005);
      dBodyID end_wing = dBodyCreate(w), end_base = dBodyCreate(w);
      dBodySetMass(end_wing, &m);
      dBodySetMass(end_base, &m);
      dBodySetPosition(end_wing, a.x(), a.y(), a.z());
      dBodySetPosition(end_base, base.x(), base.y(), base.z());
      struts_[i][2 * k] = end_wing;
      struts_[i][2 * k + 1] = end_base;

      dJointID to_wing = dJointCreateBall(w, nullptr);
      dJointAttach(to_wing, wings_[i], end_wing);
      dJointSetBallAnchor(to_wing, a.x(), a.y(), a.z());
      dJointSetFeedback(to_wing, &strut_ball_fb_[i][2 * k]);
      dJointID to_base = dJointCreateBall(w, nullptr);
      dJointAttach(to_base, body_, end_base);
      dJointSetBallAnchor(to_base, base.x(), base.y(), base.z());
      dJointSetFeedback(to_base, &strut_ball_fb_[i][2 * k + 1]);
      strut_balls_[i][2 * k] = to_wing;
      strut_balls_[i][2 * k + 1] = to_base;

      // Positive slider position = the strut lengthens.
      const Vec3 axis = (a - base).normalized();
      dJointID s = dJointCreateSlider(w, nullptr);
      dJointAttach(s, end_wing, end_base);
      dJointSetSliderAxis(s, axis.x(), axis.y(), axis.z());
      dJointSetSliderParam(s, dParamFMax, cs.max_force_N);  // no ODE stops: see apply()
      dJointSetFeedback(s, &slider_fb_[i][k]);
      sliders_[i][k] = s;
    }
  }
}

Ornithopter::GimbalState Ornithopter::gimbal(int i) const { return gimbal(i, rotation(body_)); }

Ornithopter::GimbalState Ornithopter::gimbal(int i, const Mat3& Rb) const {
  // Relative rotation in the wing's gimbal frame, R = g^T Rb^T Rw g = Rx(flap) Ry(sweep)
  // Rz(pitch): the flap hinge on the body, the sweep hinge between, the pitch hinge on the wing.
  // The sweep angle is the middle one, so the decomposition is singular only at sweep = +-90
  // deg, beyond its limit. g is a signed permutation (column a is s[a] times the unit vector
  // p[a]), so R(a, b) = s[a] s[b] Rb.col(p[a]) . Rw.col(p[b]): five dot products, no products
  // of whole matrices on the hot path.
  const Mat3 Rw = rotation(wings_[i]);
  const double sx = sx_[i], sy = sy_[i];
  constexpr int p[3] = {0, 2, 1};
  const double sg[3] = {sy, -sx * sy, sx};
  auto R = [&](int a, int b) { return sg[a] * sg[b] * Rb.col(p[a]).dot(Rw.col(p[b])); };
  GimbalState s;
  s.angle[0] = std::atan2(-R(1, 2), R(2, 2));
  s.angle[1] = std::asin(std::clamp(R(0, 2), -1.0, 1.0));
  s.angle[2] = std::atan2(-R(0, 1), R(0, 0));
  // Hinge axes in the world and their dual basis: omega_rel = sum rate_k e_k, so
  // rate_k = d_k . omega_rel, and hinge torques Q_k reach the wing as sum Q_k d_k (massless
  // gimbal rings). One AMotor row along each d_k is then exactly one servo-driven hinge.
  const Vec3 e0 = sy * Rb.col(0);
  const Vec3 e2 = sx * Rw.col(1);
  const Vec3 e1 = e2.cross(e0).normalized();
  s.hinge = {e0, e1, e2};
  const double det = e0.dot(e1.cross(e2));
  s.dual[0] = e1.cross(e2) / det;
  s.dual[1] = e2.cross(e0) / det;
  s.dual[2] = e0.cross(e1) / det;
  return s;
}

void Ornithopter::set_row(int wing, int k, const Vec3& row, const Vec3& alone,
                          std::optional<Mat3>& root_inertia, double rate, double max_force,
                          double position, double half_range, double dt_s) {
  // ODE normalises AMotor axes, so a row `row` constraining row.omega_rel = rate becomes the
  // unit row with rate/|row|; a generalised force Q along it is Q|row| in its units.
  const dJointID j = motor_[wing];
  rows_[wing][k] = row;
  const double scale = row.norm();
  if (!(scale > 1e-12)) {  // degenerate (a strut through the wing root): leave it free
    dJointSetAMotorParam(j, axis_param(dParamFMax, k), 0.0);
    return;
  }
  const Vec3 axis = row / scale;
  // The braking limit binds only near an end of travel. With the largest inertia the wing can
  // present, the decel is a floor: where even the floor lets the command through, the exact
  // decel would too, and J_root is not needed.
  const double floor_inertia = root_inertia_max_ * alone.squaredNorm();
  double decel = floor_inertia > 0 ? 0.5 * max_force / floor_inertia : 0.0;
  const double travel_left = rate >= 0 ? half_range - position : position + half_range;
  if (rate * rate > 2 * decel * travel_left) {
    if (!root_inertia) root_inertia = this->root_inertia(wing);
    decel = braking_decel(max_force, alone, *root_inertia);
  }
  dJointSetAMotorAxis(j, k, 0, axis.x(), axis.y(), axis.z());
  dJointSetAMotorParam(j, axis_param(dParamVel, k),
                       within_travel(rate, position, half_range, dt_s, decel) / scale);
  dJointSetAMotorParam(j, axis_param(dParamFMax, k), max_force * scale);
}

Mat3 Ornithopter::root_inertia(int i) const {
  const int b = wing_index_[i];
  const Mat3 R = rotation(wings_[i]);
  const Vec3 r = 0.5 * spec_.wing.span_m * sy_[i] * R.col(1);  // root to centre of mass
  return R * inertia_body_[b] * R.transpose() +
         mass_kg_[b] * (r.squaredNorm() * Mat3::Identity() - r * r.transpose());
}

WingPose Ornithopter::wing_pose(int i) const {
  const dReal* R = dBodyGetRotation(wings_[i]);
  WingPose p;
  p.chord_dir = {R[0], R[4], R[8]};
  p.span_dir = sy_[i] * Vec3(R[1], R[5], R[9]);
  p.normal = {R[2], R[6], R[10]};
  p.span_m = spec_.wing.span_m;
  p.chord_m = spec_.wing.chord_m;
  p.root = vec(dBodyGetPosition(wings_[i])) - 0.5 * p.span_m * p.span_dir;
  return p;
}

Vec3 Ornithopter::add_aero(int i) {
  const WingPose pose = wing_pose(i);
  dBodyID wing = wings_[i];
  const Vec3 com = vec(dBodyGetPosition(wing));
  const Vec3 v = vec(dBodyGetLinearVel(wing));
  const Vec3 w = vec(dBodyGetAngularVel(wing));
  const bool still_air = spec_.aero.frame == AeroFrame::world;
  Vec3 force = Vec3::Zero(), torque = Vec3::Zero();
  if (spec_.aero.model == AeroModel::paper) {
    const Vec3 f =
        still_air
            ? paper_drag_world_N(spec_.aero, pose, v + w.cross(pose.root - com), w)
            : paper_drag_N(spec_.aero, pose, w - vec(dBodyGetAngularVel(body_)));
    const Vec3 c = pose.centre();
    dBodyAddForceAtPos(wing, f.x(), f.y(), f.z(), c.x(), c.y(), c.z());
    force = f;
    torque = (c - com).cross(f);
  } else {
    // The wing's velocity field, in still air or relative to the body's (both rigid motions,
    // so the difference is one too: a velocity at the centre and an angular velocity).
    Vec3 centre_vel = v, omega = w;
    if (!still_air) {
      centre_vel -= point_vel(body_, pose.centre());
      omega -= vec(dBodyGetAngularVel(body_));
    }
    blade_element_forces(spec_.aero, pose, centre_vel, omega, [&](const Vec3& p, const Vec3& f) {
      dBodyAddForceAtPos(wing, f.x(), f.y(), f.z(), p.x(), p.y(), p.z());
      force += f;
      torque += (p - com).cross(f);
    });
  }
  aero_force_[i] = force;
  aero_torque_[i] = torque;
  return force;
}

Vec3 Ornithopter::apply(const ChannelValues& command, double dt_s) {
  for (int k = 0; k < bodies_; ++k) {
    v_before_[k] = vec(dBodyGetLinearVel(body_list_[k]));
    w_before_[k] = vec(dBodyGetAngularVel(body_list_[k]));
  }
  switch (spec_.actuation) {
    case Actuation::direct: {
      const DirectSpec& d = spec_.direct;
      const Mat3 Rb = rotation(body_);
      for (int i = 0; i < kWings; ++i) {
        const GimbalState gs = gimbal(i, Rb);
        std::optional<Mat3> J;
        for (int k = 0; k < 3; ++k) {
          set_row(i, k, gs.dual[k], gs.hinge[k], J, command[k], d.max_torque_Nm, gs.angle[k],
                  d.angle_limit_rad, dt_s);
        }
      }
      break;
    }
    case Actuation::cable: {
      // A massless strut between ball joints at a (wing) and b (body) pushes along u = (a-b)/|a-b|
      // only. Equal and opposite forces F u at a on both bodies act like the strut (the body's
      // point a moves along u like its point b), and their linear part is taken up by the root
      // ball joint at r, leaving a torque F n on the wing's relative rotation, n = (a-r) x u.
      // So each strut is one AMotor row about n, refreshed every step as the points move.
      const CableSpec& cs = spec_.cable;
      for (int i = 0; i < kWings; ++i) {
        const Vec3 r = rel_point(body_, root_body_[i]);
        std::array<Vec3, 3> n;
        std::array<double, 3> extension;
        for (int k = 0; k < 3; ++k) {
          const Vec3 a = rel_point(wings_[i], att_wing_[i][k]);
          const Vec3 d = a - rel_point(body_, att_body_[i][k]);
          const double length = d.norm();
          n[k] = (a - r).cross(d / length);
          extension[k] = length - rest_length_m_[k];
        }
        // Strut k moving alone (the other two held) turns the wing by the dual vector c_k,
        // n_j . c_k = delta_jk.
        const double det = n[0].dot(n[1].cross(n[2]));
        std::optional<Mat3> J;
        for (int k = 0; k < 3; ++k) {
          const Vec3 alone = std::abs(det) > 1e-300
                                 ? Vec3(n[(k + 1) % 3].cross(n[(k + 2) % 3]) / det)
                                 : Vec3::Zero();
          // The strut's length rate is n.omega_rel: one row along n, scaled by |n|.
          set_row(i, k, n[k], alone, J, command[k], cs.max_force_N, extension[k],
                  cs.range_m / 2, dt_s);
        }
      }
      break;
    }
    case Actuation::cable_literal: {
      const double half_range = spec_.cable.range_m / 2;
      for (int i = 0; i < kWings; ++i) {
        for (int k = 0; k < 3; ++k) {
          const dJointID s = sliders_[i][k];
          // The reference model stops within a step, without braking ahead.
          dJointSetSliderParam(s, dParamVel,
                               within_travel(command[k], dJointGetSliderPosition(s), half_range,
                                             dt_s, dInfinity));
        }
      }
      break;
    }
  }
  Vec3 total = Vec3::Zero();
  for (int i = 0; i < kWings; ++i) total += add_aero(i);
  return total;
}

void Ornithopter::after_step(double dt_s) {
  std::array<Vec3, kMaxBodies> v_mean, w_mean;
  double gravity_power = 0;
  for (int k = 0; k < bodies_; ++k) {
    v_mean[k] = 0.5 * (v_before_[k] + vec(dBodyGetLinearVel(body_list_[k])));
    w_mean[k] = 0.5 * (w_before_[k] + vec(dBodyGetAngularVel(body_list_[k])));
    gravity_power -= mass_kg_[k] * spec_.gravity_mps2 * v_mean[k].z();
  }
  double actuator_power = 0, joint_power = 0;
  for (int n = 0; n < book_joints_; ++n) {
    const BookJoint& j = book_joint_[n];
    double p = 0;
    if (j.b1 >= 0) p += vec(j.fb->f1).dot(v_mean[j.b1]) + vec(j.fb->t1).dot(w_mean[j.b1]);
    if (j.b2 >= 0) p += vec(j.fb->f2).dot(v_mean[j.b2]) + vec(j.fb->t2).dot(w_mean[j.b2]);
    (j.actuator ? actuator_power : joint_power) += p;
  }
  double aero_power = 0;
  for (int i = 0; i < kWings; ++i) {
    const int k = wing_index_[i];
    aero_power += aero_force_[i].dot(v_mean[k]) + aero_torque_[i].dot(w_mean[k]);
  }
  step_power_W_ = actuator_power;
  ledger_.actuator_J += actuator_power * dt_s;
  ledger_.actuator_positive_J += std::max(0.0, actuator_power) * dt_s;
  ledger_.joint_J += joint_power * dt_s;
  ledger_.aero_J += aero_power * dt_s;
  ledger_.gravity_J += gravity_power * dt_s;
  ledger_.kinetic_J = kinetic_J();
  ledger_.potential_J = potential_J();
}

ChannelValues Ornithopter::actuator_force(int i) const {
  ChannelValues f{};
  if (spec_.actuation == Actuation::cable_literal) {
    for (int k = 0; k < 3; ++k) {
      // The slider pushes its wing-side half (body 1) along the axis to lengthen the strut.
      dVector3 axis;
      dJointGetSliderAxis(sliders_[i][k], axis);
      f[k] = vec(slider_fb_[i][k].f1).dot(vec(axis));
    }
    return f;
  }
  // The AMotor's torque on the wing (body 1) is sum F_k rows_k: solve for F by the inverse
  // whose rows are the cross products of the other two rows over the determinant (for the
  // direct model the rows are the dual basis of the hinge axes, so F_k = hinge_k . t).
  const auto& r = rows_[i];
  const Vec3 c0 = r[1].cross(r[2]), c1 = r[2].cross(r[0]), c2 = r[0].cross(r[1]);
  const double det = r[0].dot(c0);
  if (!(std::abs(det) > 1e-300)) return f;  // a degenerate row: no force along it either
  const Vec3 t = vec(motor_fb_[i].t1);
  f[0] = c0.dot(t) / det;
  f[1] = c1.dot(t) / det;
  f[2] = c2.dot(t) / det;
  return f;
}

double Ornithopter::kinetic_J() const {
  double e = 0;
  for (int k = 0; k < bodies_; ++k) {
    const dBodyID b = body_list_[k];
    const Vec3 v = vec(dBodyGetLinearVel(b));
    const Vec3 w_body = rotation(b).transpose() * vec(dBodyGetAngularVel(b));
    e += 0.5 * mass_kg_[k] * v.squaredNorm() + 0.5 * w_body.dot(inertia_body_[k] * w_body);
  }
  return e;
}

double Ornithopter::potential_J() const {
  double e = 0;
  for (int k = 0; k < bodies_; ++k) {
    e += mass_kg_[k] * spec_.gravity_mps2 * (dBodyGetPosition(body_list_[k])[2] - z_start_[k]);
  }
  return e;
}

double Ornithopter::gimbal_lock_rad() const {
  constexpr double kRight = std::numbers::pi / 2;
  return std::min(0.5 * (spec_.direct.angle_limit_rad + kRight), kRight - 0.01);
}

double Ornithopter::centre_of_mass_speed_mps() const {
  Vec3 momentum = Vec3::Zero();
  for (int k = 0; k < bodies_; ++k) {
    momentum += mass_kg_[k] * vec(dBodyGetLinearVel(body_list_[k]));
  }
  return momentum.norm() / total_mass_kg_;
}

void Ornithopter::observe(StepState& out) const {
  out.body_pos_m = vec(dBodyGetPosition(body_));
  out.body_vel_mps = vec(dBodyGetLinearVel(body_));
  out.body_omega_radps = vec(dBodyGetAngularVel(body_));
  switch (spec_.actuation) {
    case Actuation::direct: {
      const GimbalState gs = gimbal(0);
      const Vec3 omega_rel = vec(dBodyGetAngularVel(wings_[0])) - vec(dBodyGetAngularVel(body_));
      for (int k = 0; k < 3; ++k) {
        out.actuator_pos[k] = gs.angle[k];
        out.actuator_rate[k] = gs.dual[k].dot(omega_rel);
      }
      break;
    }
    case Actuation::cable:
      for (int k = 0; k < 3; ++k) {
        const Vec3 a = rel_point(wings_[0], att_wing_[0][k]);
        const Vec3 d = a - rel_point(body_, att_body_[0][k]);
        const double length = d.norm();
        out.actuator_pos[k] = length - rest_length_m_[k];
        out.actuator_rate[k] = (d / length).dot(point_vel(wings_[0], a) - point_vel(body_, a));
      }
      break;
    case Actuation::cable_literal:
      for (int k = 0; k < 3; ++k) {
        out.actuator_pos[k] = dJointGetSliderPosition(sliders_[0][k]);
        out.actuator_rate[k] = dJointGetSliderPositionRate(sliders_[0][k]);
      }
      break;
  }
  out.power_W = step_power_W_;
  out.energy = ledger_;
}

int Ornithopter::body_count() const {
  return 1 + kWings + (spec_.actuation == Actuation::cable_literal ? kWings * 6 : 0);
}

Outcome Ornithopter::check(const FlightSpec& flight, std::string& detail) const {
  // Every body's state must be finite; the speed limit is the model's as a whole (paper 2.2.2:
  // "the model as a whole moves faster than 100m/s"), its centre of mass: a wing tip flapping
  // fast is not an explosion, nor is one wing's tip overtaking a body falling at 98 m/s.
  for (int k = 0; k < bodies_; ++k) {
    const dBodyID b = body_list_[k];
    if (!finite(dBodyGetPosition(b), 3) || !finite(dBodyGetLinearVel(b), 3) ||
        !finite(dBodyGetAngularVel(b), 3) || !finite(dBodyGetQuaternion(b), 4)) {
      detail = "a body's state is not finite";
      return Outcome::non_finite;
    }
  }
  const double speed = centre_of_mass_speed_mps();
  if (speed > flight.max_speed_mps) {
    detail = "the centre of mass moved at " + num(speed) + " m/s, faster than " +
             num(flight.max_speed_mps) + " m/s";
    return Outcome::too_fast;
  }
  auto gap = [](dJointID j) {
    dVector3 p1, p2;
    dJointGetBallAnchor(j, p1);
    dJointGetBallAnchor2(j, p2);
    return (vec(p1) - vec(p2)).norm();
  };
  const double spin = vec(dBodyGetAngularVel(body_)).norm();
  if (spin > flight.max_body_spin_radps) {
    detail = "body spun at " + num(spin) + " rad/s";
    return Outcome::body_spin;
  }
  if (spec_.actuation == Actuation::direct) {
    // The sweep as gimbal() takes it, asin(R(0, 2)) with R(0, 2) = sy sx Rb.col(0) . Rw.col(1),
    // compared through its sine: no decomposition and no asin unless it locked.
    const dReal* Rb = dBodyGetRotation(body_);
    const double limit = std::sin(gimbal_lock_rad());
    for (int i = 0; i < kWings; ++i) {
      const dReal* Rw = dBodyGetRotation(wings_[i]);
      const double s = sy_[i] * sx_[i] * (Rb[0] * Rw[1] + Rb[4] * Rw[5] + Rb[8] * Rw[9]);
      if (std::abs(s) > limit) {
        const double sweep = std::asin(std::clamp(s, -1.0, 1.0));
        detail = "wing " + std::to_string(i) + "'s sweep was pushed to " +
                 num(sweep * 180 / std::numbers::pi) +
                 " deg, past its end of travel: its flap and pitch hinges align (gimbal lock)";
        return Outcome::gimbal_lock;
      }
    }
  }
  double worst = 0;
  for (int i = 0; i < kWings; ++i) {
    worst = std::max(worst, gap(ball_[i]));
    if (spec_.actuation == Actuation::cable_literal) {
      for (dJointID j : strut_balls_[i]) worst = std::max(worst, gap(j));
    }
  }
  if (worst > flight.max_joint_gap_m) {
    detail = "a ball joint separated by " + num(worst) + " m";
    return Outcome::joint_separated;
  }
  return Outcome::completed;
}

Vec3 Ornithopter::stand_force_N() const {
  return stand_ ? Vec3(-vec(stand_fb_.f1)) : Vec3::Zero();
}
Vec3 Ornithopter::stand_torque_Nm() const {
  return stand_ ? Vec3(-vec(stand_fb_.t1)) : Vec3::Zero();
}

}  // namespace orni::sim
