// One free flight (paper 2.2.2): start at rest at a set height, fly the pattern for the flight's
// duration, fitness = height gained. An individual that explodes stops at once with fitness 0.
#pragma once

#include <array>
#include <string>

#include "evolve/pattern.hpp"
#include "sim/model.hpp"
#include "sim/ornithopter.hpp"

namespace orni::sim {

struct Metrics {
  double max_lift_N = 0;           // largest total vertical aerodynamic force on the four wings
  double max_up_velocity_mps = 0;  // largest upward body velocity
  double flap_frequency_hz = 0;    // of the pattern (1 / period)
  // The actuators' own: wing 0's hinges (rad/s, rad/s^2, N m: direct) or struts (m/s, m/s^2,
  // N: cable), measured; in metric_pairs their names carry the unit.
  double peak_actuator_speed = 0;  // largest |actuator rate|
  double peak_actuator_accel = 0;  // largest |change of actuator rate| / dt
  double peak_actuator_force = 0;  // largest |actuator torque or force|, any wing; <= rating
  double mean_power_W = 0;         // time mean of the actuators' positive mechanical power
  double peak_power_W = 0;         // largest total actuator power
  double final_height_m = 0;       // above the start
  double simulated_s = 0;          // time flown before the end or the explosion
  long steps = 0;
  // The energy books of the flight (EnergyLedger, at its last step): kinetic = actuator + aero +
  // gravity + joint + residual, and gravity = -potential to O(dt).
  double actuator_work_J = 0;           // net, drive and end stops
  double actuator_positive_work_J = 0;  // the steps where the actuators drove
  double aero_work_J = 0;               // <= 0 in still air
  double gravity_work_J = 0;            // = -potential_J to O(dt)
  double joint_work_J = 0;              // the passive joints' drift correction
  double kinetic_J = 0;                 // at the end
  double potential_J = 0;               // at the end, above the start
  double energy_residual_J = 0;         // what the books do not explain
  Actuation actuation = Actuation::direct;  // which units the actuator metrics are in
  // drive=servo-table only (metric_pairs lists them then): what the table policy did.
  Drive drive = Drive::velocity;
  double table_scale = 1.0;       // scale policy: the factor applied (1: none)
  int table_clamped_samples = 0;  // clamp policy: samples changed
  // score=stand only (metric_pairs lists them then): the trial on the simulated stand, every
  // force with the rest reading removed, stand frame (z up).
  Score score = Score::free_flight;
  std::array<double, 3> stand_mean_force_N{};  // over the measured cycles
  std::array<double, 3> stand_peak_force_N{};  // signed, largest magnitude, measured cycles
  // The same over the whole run, ramps included: what the stand's over-force trip sees.
  std::array<double, 3> stand_run_peak_force_N{};
  double stand_spread_z_N = 0;   // standard deviation of the measured cycles' means
  int stand_cycles = 0;          // measured
};

struct Evaluation {
  double fitness = 0;
  Outcome outcome = Outcome::completed;
  std::string reason;  // empty when completed, else one line
  Metrics metrics;
};

// Receives every step of a flight (for traces and figures). Called after each world step.
class StepSink {
 public:
  virtual ~StepSink() = default;
  virtual void on_step(double t_s, const StepState& state, const Ornithopter& orn) = 0;
};

// Fitness given to an exploded individual (paper: "given zero fitness").
inline constexpr double kExplodedFitness = 0.0;

// An Evaluation with the model's and the pattern's own metrics set (actuation, drive, flap
// frequency), for evaluate and evaluate_on_stand alike.
Evaluation begin_evaluation(const ModelSpec& model, const evolve::Pattern& pattern);
// drive=servo-table: the genome's table into `table`, what its policy did into ev's metrics;
// false, with ev table_refused and fitness 0, when the policy refuses it.
bool drive_table_for(const ModelSpec& model, const evolve::Pattern& pattern, Evaluation& ev,
                     evolve::TableBuild& table);

// score=stand: the genome's table played on the simulated stand and scored as a rig trial
// (FlightSpec::stand); fitness is the mean vertical force, N. Needs drive=servo-table
// (std::invalid_argument otherwise). A table the limits refuse is not played (table_refused).
Evaluation evaluate_on_stand(const ModelSpec& model, const FlightSpec& flight,
                             const evolve::Pattern& pattern);

// Deterministic: the same inputs give bit-identical results in any thread. Never throws for a
// bad flight; throws std::invalid_argument for an invalid spec (non-positive dt or duration).
Evaluation evaluate(const ModelSpec& model, const FlightSpec& flight,
                    const evolve::Pattern& pattern, StepSink* sink = nullptr);

}  // namespace orni::sim
