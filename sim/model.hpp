// The constant description of one ornithopter and one flight: the "model" half of the
// model/data split. Nothing here changes while a world is stepped. Units are in the names;
// frames: world z up; body frame x forward, y left, z up.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>

#include "evolve/servo_table.hpp"

namespace orni::sim {

// How the wings are driven.
//  direct:        each wing on a ball joint, its three rotation axes velocity-controlled (2.1.2).
//  cable:         three linear actuators per wing (2.1.3), each a massless strut between two
//                 ball joints, expressed as one constraint row on the wing's rotation (fast).
//  cable_literal: the same actuators built literally, two strut bodies and a slider each
//                 (29 bodies); kept as the reference the fast model is checked against.
enum class Actuation { direct, cable, cable_literal };

// How the air acts on the wings.
//  paper:         flat-plate drag on the whole wing, 1/2 rho Cd A mean(v_perp^2), applied at
//                 the wing centre along the wing normal (paper 2.1.1).
//  blade_element: the wing cut into spanwise strips, each with its own velocity; flat-plate
//                 normal drag, or the robofly lift/drag fits.
enum class AeroModel { paper, blade_element };

// Which velocity the air sees (both models).
//  world: the wing's velocity in the world frame, the air at rest: the machine's own climb,
//         fall and spin meet the air (the default; "Air is still", BRIEF).
//  body:  the wing's velocity relative to the body, the paper's words read literally; the
//         body's motion meets no air, so a climbing machine gains energy from nowhere. Kept
//         to compare against.
enum class AeroFrame { world, body };

// How the pattern reaches the actuators.
//  velocity:     the paper's: each actuator's velocity is the pattern's command (2.1.2, 2.1.3);
//                kept for the reproduction.
//  servo_table:  the stand's: the genome's servo table (evolve::build_servo_table, the very bytes
//                the rig is sent) played as the rig's firmware plays it, through a hobby servo
//                per channel (time constant, top speed, end stops). What evolves is what the stand
//                will play (sim/servo_drive.hpp).
enum class Drive { velocity, servo_table };

std::string_view to_string(Actuation a);
std::string_view to_string(AeroModel a);
std::string_view to_string(AeroFrame a);
// Throw std::invalid_argument naming the bad value.
Actuation actuation_from_string(std::string_view s);
AeroModel aero_model_from_string(std::string_view s);
AeroFrame aero_frame_from_string(std::string_view s);
std::string_view to_string(Drive d);
Drive drive_from_string(std::string_view s);

struct BodySpec {
  double length_m = 0.30;  // along x
  double width_m = 0.10;   // along y; wing roots sit on the sides
  double height_m = 0.05;  // along z
  double mass_kg = 0.030;
};

struct WingSpec {
  double span_m = 0.70;  // root to tip, along +-y at rest
  double chord_m = 0.30;  // along x, centred on the root
  double thickness_m = 0.004;  // inertia only; aerodynamically a flat plate
  double mass_kg = 0.005;
  double root_x_m = 0.15;  // |x| of the front and back wing roots in the body frame
};

struct DirectSpec {
  double max_torque_Nm = 1.0;  // per rotation axis (paper: "maximum force rating of 1")
  double angle_limit_rad = 1.5359;  // 88 deg: "just under 90 degrees", on all three axes
};

// An actuator in a wing's mirrored root frame (s outward along the span, c along the chord away
// from the body's middle, h up), metres from the wing root. `wing` is on the wing, `base` is
// fixed to the body.
struct ActuatorGeometry {
  std::array<double, 3> wing_sch_m;
  std::array<double, 3> base_sch_m;
};

struct CableSpec {
  double max_force_N = 6.0;  // per actuator
  double range_m = 0.06;     // total travel, centred on the rest length
  // Paper 2.1.3. Actuator 0 on the wing's centre line close to the root, its strut parallel to
  // the wing (0 deg), running along the chord to a point on the body's side over its middle: it
  // sweeps. Actuators 1 and 2 symmetric off the centre line, at the chord's edges, slightly
  // further out, their struts at a slight angle with the wing (20 deg) to one point above the
  // body: together they flap, against each other they pitch. The smallest angle and the
  // attachment nearest the root (most range of motion) for which the whole 6 cm stroke is well
  // conditioned: one attitude per set of lengths, the rows' condition number at most 3.6
  // (tests/sim/test_cable_geometry.cpp; docs/simulation.md, "Cable actuation").
  std::array<ActuatorGeometry, 3> actuators{{
      {{0.15, 0.00, 0.0}, {-0.02, -0.15, 0.0}},
      {{0.17, 0.15, 0.0}, {-0.02, 0.00, 0.088}},
      {{0.17, -0.15, 0.0}, {-0.02, 0.00, 0.088}},
  }};
  double strut_mass_kg = 0.0005;  // cable_literal only: each of the two strut halves
};

struct AeroSpec {
  AeroModel model = AeroModel::paper;
  AeroFrame frame = AeroFrame::world;
  double air_density_kg_m3 = 1.2;
  double drag_coefficient = 1.28;  // flat plate normal to the flow
  int strips = 8;                  // blade_element only
  bool robofly = false;            // blade_element only: Dickinson's C_L/C_D fits
};

// One hobby servo moving one actuator channel: its horn follows the pulse with time constant tau_s
// at no more than max_speed_us_per_s, never past its end stops, and, having inertia (motor and
// gear train), changes its speed by no more than max_accel_us_per_s2 (it brakes in time to stop
// at the goal: sim/servo_drive.hpp, servo_rate_us); the pulse maps to the channel as the table's
// channel map says (rest pulse at channel position 0). The defaults are the simulated rig's
// servos (rig/sim_rig.hpp, ServoSim), so that the simulator and the simulated rig are the same
// plant: 6000 us/s (0.1 s per 60 deg) reached from rest in 20 ms.
struct ServoSpec {
  double max_speed_us_per_s = 6000;
  double tau_s = 0.004;
  double max_accel_us_per_s2 = 300000;
  double stop_lo_us = 1100;
  double stop_hi_us = 1900;
};

// drive=servo_table: what the table is built with and how it is played.
struct DriveSpec {
  Drive mode = Drive::velocity;
  // The rig's limits (a calibration's limits file: `orni evolve --limits`). The defaults are the
  // default simulated rig's stops (1100..1900 us) less 25 us, and 80 % of its servos' top speed.
  evolve::ServoLimitSet limits{{{1125, 1875, 1500, 4800},
                                {1125, 1875, 1500, 4800},
                                {1125, 1875, 1500, 4800}}};
  evolve::TablePolicy policy = evolve::TablePolicy::refuse;
  // 0: the default for the actuation (evolve::default_channel_map): direct 0.1 deg per us,
  // cable 60 um per us, the simulated rig's servo scaling.
  double us_per_unit = 0;
  int tick_us = 1000;  // the firmware's control tick, us
  ServoSpec servo;
};

struct ModelSpec {
  Actuation actuation = Actuation::direct;
  BodySpec body;
  WingSpec wing;
  DirectSpec direct;
  CableSpec cable;
  AeroSpec aero;
  DriveSpec drive;
  double gravity_mps2 = 9.81;

  double total_mass_kg() const { return body.mass_kg + 4.0 * wing.mass_kg; }
};

// How an evaluation is scored.
//  free_flight: the paper's: the height gained in a free flight (2.2.2).
//  stand:       the stand's: the genome's table played on the simulated stand as a rig trial
//               plays it (ramp in, settle, measured whole cycles, ramp out) and scored as the
//               trial scores it (rig/trial.hpp): the mean vertical force over the measured
//               cycles with the rest reading removed, N. Needs drive=servo-table.
enum class Score { free_flight, stand };
std::string_view to_string(Score s);
Score score_from_string(std::string_view s);

// score=stand: the trial, as rig::TrialSpec has it, and the stand plant as the simulated rig
// steps it (rig/sim_rig.hpp: plant_dt_s, stand_height_m), so that a prediction for the simulated
// rig is made on the same plant.
struct StandScoreSpec {
  int ramp_in_cycles = 1;
  int settle_cycles = 1;
  int measure_cycles = 3;
  int ramp_out_cycles = 1;
  int baseline_ticks = 100;     // at rest before the run: the rest reading
  double dt_s = 0.0005;         // plant step
  double height_m = 1.0;        // where the stand holds the body
  double lateral_penalty = 0;   // fitness -= this x mean |(x, y)| force, N
  // The stand's over-force trip on each axis, from the tare at rest (the rig's force limit;
  // rig::default_trial_base: 20 N): a table whose predicted peak stand force anywhere in the
  // run goes past it would trip the stand, and is refused (table_refused) as the rig refuses it
  // before any trial.
  double force_limit_N = 20.0;
};

// How one flight is run and when it is declared exploded (paper 2.2.2).
struct FlightSpec {
  Score score = Score::free_flight;
  StandScoreSpec stand;  // score=stand
  double duration_s = 10.0;
  double dt_s = 0.002;
  double start_height_m = 10.0;   // no ground: fitness is the height gained
  double max_speed_mps = 100.0;   // the whole model's centre of mass ("the model as a whole")
  double max_body_spin_radps = 20.0;  // the main body only; wings legitimately spin faster
  double max_joint_gap_m = 0.02;  // a ball joint visibly separated
};

}  // namespace orni::sim
