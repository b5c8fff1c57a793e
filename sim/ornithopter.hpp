// One ornithopter built into an ODE world: the "data" of one evaluation. Built once, stepped
// without allocation. Used free-flying (evaluate.hpp) and clamped to a load cell (stand.hpp).
//
// Wings, by index: 0 front-left, 1 front-right, 2 back-left, 3 back-right. Wing i has mirror
// signs sx (+1 front, -1 back) and sy (+1 left, -1 right); every joint axis and attachment point
// of wing i is the front-left one reflected by them, so one set of three channel commands moves
// the four wings as exact mirror images (paper 2.1.2).
#pragma once

#include <ode/ode.h>

#include <array>
#include <optional>
#include <string>

#include "evolve/pattern.hpp"
#include "sim/aero.hpp"
#include "sim/model.hpp"
#include "sim/ode.hpp"

namespace orni::sim {

using evolve::ChannelValues;
inline constexpr int kWings = 4;

// Why a flight stopped early (paper 2.2.2: the model "explodes").
// gimbal_lock: a direct wing's sweep was pushed past its end of travel towards 90 deg, where its
// flap and pitch hinges align and the hinge rates are no longer the wing's motion.
// table_refused: drive=servo-table and the genome's servo table breaks the limits under the
// refuse policy: nothing was flown (the stand would not play it either).
enum class Outcome {
  completed,
  too_fast,
  body_spin,
  joint_separated,
  gimbal_lock,
  non_finite,
  ode_error,
  table_refused
};
std::string_view to_string(Outcome o);

// The energy books of a flight, joules, from its start (at rest) to the last step. The work of
// a force over a step is F . (v_before + v_after)/2 dt (and torque . mean omega): in ODE's
// semi-implicit step that is exactly the change of linear kinetic energy the force causes.
// kinetic = actuator + aero + gravity + joint + residual (the work-energy theorem); gravity's
// work is -potential to O(dt) (the position update uses the new velocity, so they differ by
// g dt/2 times the z momentum). See docs/simulation.md, "Energy ledger".
struct EnergyLedger {
  double actuator_J = 0;   // net work of the actuators on wings and body (drive and end stops)
  double actuator_positive_J = 0;  // the steps where they drove: what a servo would spend
  double aero_J = 0;       // aerodynamic forces; <= 0 over a flight in still air
  double gravity_J = 0;    // gravity
  double joint_J = 0;      // constraint forces of the passive ball joints: zero for an ideal
                           // joint, small from ODE's drift correction
  double kinetic_J = 0;    // now (translation and rotation of every body)
  double potential_J = 0;  // now, m g (z - z_start) summed over the bodies
  // kinetic - (actuator + aero + gravity + joint): what the books do not explain.
  double residual_J() const {
    return kinetic_J - (actuator_J + aero_J + gravity_J + joint_J);
  }
};

// What one step did, gathered after the step.
struct StepState {
  Vec3 body_pos_m;
  Vec3 body_vel_mps;
  Vec3 body_omega_radps;
  Vec3 aero_force_N;           // sum over the wings, world frame
  ChannelValues command;       // velocity command per channel, channel unit (rad/s or m/s)
  ChannelValues actuator_pos;  // wing 0: joint angles (rad) or extension from rest (m)
  ChannelValues actuator_rate;  // wing 0, per second
  double power_W = 0;          // mechanical power of all actuators (negative when braking)
  EnergyLedger energy;         // the books so far (after_step keeps them)
};

class Ornithopter {
 public:
  // Builds the bodies and joints at rest with the body centre at `position_m`. With
  // `clamp_to_stand` the body is held by a fixed joint whose reaction is the load-cell reading.
  Ornithopter(World& world, const ModelSpec& spec, const Vec3& position_m, bool clamp_to_stand);
  ~Ornithopter() = default;
  Ornithopter(const Ornithopter&) = delete;  // joint feedback lives at fixed addresses
  Ornithopter& operator=(const Ornithopter&) = delete;

  // Before a world step of dt_s: set the actuators to the channel velocities (the same for all
  // four wings) and add the aerodynamic forces of the current motion. Returns the total aero
  // force. An actuator's end of travel is its own: within its force rating it moves at most to
  // the end in this step and pushes back from beyond it (no ODE stop, whose force is
  // unlimited). dt_s = 0: it stops only once a step has started at or beyond the end.
  Vec3 apply(const ChannelValues& command, double dt_s);
  Vec3 apply(const ChannelValues& command) { return apply(command, 0.0); }

  // Before a world step of dt_s, after apply(): throws OdeError, from this frame and before ODE
  // is called, when the forces and torques on some body would change its velocity by more than
  // kMaxStepVelocityChange (m/s, or rad/s) in the step, or are not finite. Such a step
  // overflows ODE's integrator (its quaternion normalisation asserts), and an exception thrown
  // from ODE's handlers through its frames leaves the step's memory held by the world's
  // threading object; refusing the step first ends the flight as ode_error with nothing lost.
  void ensure_integrable(double dt_s) const;
  static constexpr double kMaxStepVelocityChange = 1e8;

  // After a world step (dt_s: the step just taken): the energy books of the step, from the
  // velocities apply() saw, the joint feedback and the forces it added. Once per step.
  void after_step(double dt_s);
  // After a world step: the state, and the first explosion check that fails (or completed).
  void observe(StepState& out) const;
  const EnergyLedger& energy() const { return ledger_; }
  // Each actuator's force over the last step, from the joint feedback, in its unit: hinge torque
  // (N m, direct) or strut force (N, cable; positive pushes the strut longer). Never above
  // the rating: the end of travel is the actuator's own.
  ChannelValues actuator_force(int wing) const;
  // Speed of the whole model's centre of mass (every body, struts included).
  double centre_of_mass_speed_mps() const;
  // Direct model: the |sweep| beyond which a flight ends in gimbal lock, halfway from the end of
  // travel to 90 deg (89 deg for the paper's 88), and at most 89.4 deg.
  double gimbal_lock_rad() const;
  Outcome check(const FlightSpec& flight, std::string& detail) const;

  // Force and torque the ornithopter exerts on the stand (world = stand frame), from the fixed
  // joint's feedback of the last step. Zero when not clamped.
  Vec3 stand_force_N() const;
  Vec3 stand_torque_Nm() const;

  WingPose wing_pose(int wing) const;
  dBodyID body() const { return body_; }
  dBodyID wing(int i) const { return wings_[i]; }
  int body_count() const;
  const ModelSpec& spec() const { return spec_; }

  // Actuator rest lengths (cable models), wing-independent by symmetry.
  const std::array<double, 3>& rest_length_m() const { return rest_length_m_; }

 private:
  void add_motor(dWorldID w, int wing);
  void build_direct(dWorldID w);
  void build_cable(dWorldID w);
  void build_cable_literal(dWorldID w);
  struct GimbalState {
    ChannelValues angle;        // flap, sweep, pitch (rad)
    std::array<Vec3, 3> dual;   // rate_k = dual[k] . omega_rel
    std::array<Vec3, 3> hinge;  // the hinge axes: omega_rel = sum rate_k hinge[k]
  };
  GimbalState gimbal(int wing) const;
  GimbalState gimbal(int wing, const Mat3& body_rotation) const;
  // One actuator of one wing as an AMotor row: `row` . omega_rel is its rate, and the wing turns
  // by `alone` per unit of that rate when it moves alone (the others held); so its inertia on
  // the wing alone is alone . J_root alone, which sets how hard it can brake before its end.
  // J_root is computed into `root_inertia` on first need (only near an end of travel).
  void set_row(int wing, int k, const Vec3& row, const Vec3& alone,
               std::optional<Mat3>& root_inertia, double rate, double max_force,
               double position, double half_range, double dt_s);
  // The wing's inertia about its root, world frame.
  Mat3 root_inertia(int wing) const;
  Vec3 add_aero(int i);
  void list_bodies();
  int body_index(dBodyID b) const;
  void add_books(dJointID j, const dJointFeedback* fb, bool actuator);
  double kinetic_J() const;
  double potential_J() const;

  ModelSpec spec_;
  dBodyID body_ = nullptr;
  std::array<dBodyID, kWings> wings_{};
  std::array<double, kWings> sx_{}, sy_{};
  std::array<Vec3, kWings> root_body_{};  // wing root in body frame
  std::array<dJointID, kWings> ball_{};   // wing root joints
  std::array<dJointID, kWings> motor_{};  // direct and cable: one AMotor per wing
  std::array<dJointFeedback, kWings> motor_fb_{};
  // The rows apply() set (direct: the dual hinge vectors d_k; cable: the strut rows n_k), so
  // that the feedback torque t = sum F_k row_k gives each actuator's own force F_k.
  std::array<std::array<Vec3, 3>, kWings> rows_{};
  // cable models: attachment points, in wing and body frames, per wing and actuator
  std::array<std::array<Vec3, 3>, kWings> att_wing_{}, att_body_{};
  std::array<double, 3> rest_length_m_{};
  // cable_literal: strut halves, their joints and the sliders' feedback
  std::array<std::array<dBodyID, 6>, kWings> struts_{};
  std::array<std::array<dJointID, 6>, kWings> strut_balls_{};
  std::array<std::array<dJointID, 3>, kWings> sliders_{};
  std::array<std::array<dJointFeedback, 3>, kWings> slider_fb_{};
  dJointID stand_ = nullptr;
  dJointFeedback stand_fb_{};
  std::array<dJointFeedback, kWings> ball_fb_{};
  std::array<std::array<dJointFeedback, 6>, kWings> strut_ball_fb_{};

  // The energy books. Every body (at most 1 + 4 wings + 24 strut halves) with its mass and
  // body-frame inertia; the velocities apply() saw; each joint that can do work, with the
  // indices of its two bodies (-1: the world); the aerodynamic force and torque (about the
  // wing's centre of mass) apply() added to each wing.
  static constexpr int kMaxBodies = 1 + kWings + kWings * 6;
  static constexpr int kMaxBookJoints = kWings * 3 + kWings * 7 + 1;  // + the stand
  struct BookJoint {
    dJointID joint;
    const dJointFeedback* fb;
    int b1, b2;
    bool actuator;
  };
  int bodies_ = 0;
  std::array<dBodyID, kMaxBodies> body_list_{};
  std::array<double, kMaxBodies> mass_kg_{};
  std::array<Mat3, kMaxBodies> inertia_body_{};
  std::array<double, kMaxBodies> min_inertia_{};  // smallest principal inertia (kg m^2)
  std::array<Vec3, kMaxBodies> v_before_{}, w_before_{};
  std::array<double, kMaxBodies> z_start_{};
  double total_mass_kg_ = 0;
  int book_joints_ = 0;
  std::array<BookJoint, kMaxBookJoints> book_joint_{};
  std::array<int, kWings> wing_index_{};
  double root_inertia_max_ = 0;  // largest principal inertia of a wing about its root
  std::array<Vec3, kWings> aero_force_{}, aero_torque_{};
  EnergyLedger ledger_;
  double step_power_W_ = 0;
};

}  // namespace orni::sim
