// The test-stand plant: the ornithopter's body clamped to the world through a simulated 3-axis
// load cell (ODE joint feedback of a fixed joint at the body centre). The simulated rig drives
// it; `orni simulate --stand` uses it to predict what the real stand would measure.
#pragma once

#include "evolve/pattern.hpp"
#include "sim/model.hpp"
#include "sim/ode.hpp"
#include "sim/ornithopter.hpp"

namespace orni::sim {

// Stand frame = the clamped body's frame at rest: x forward, y left, z up.
struct StandReading {
  double t_s = 0;
  Vec3 force_stand_N;    // force the ornithopter exerts on the stand (weight reads -m g on z)
  Vec3 torque_stand_Nm;  // about the body centre
  StepState state;
};

class StandPlant {
 public:
  StandPlant(const ModelSpec& model, double dt_s, double height_m = 1.0);

  // One step with these channel velocities (channel unit per second, the same for all wings).
  StandReading step(const ChannelValues& velocity);

  double time_s() const { return t_s_; }
  double dt_s() const { return dt_s_; }
  const StandReading& last() const { return last_; }
  const Ornithopter& ornithopter() const { return orn_; }

 private:
  World world_;
  Ornithopter orn_;
  double dt_s_;
  double t_s_ = 0;
  StandReading last_;
};

// A pattern played on the stand for `duration_s`; forces averaged over the last whole number of
// pattern periods after `settle_s`.
struct StandTrial {
  Vec3 mean_force_stand_N;  // weight included: add m g on z for the aerodynamic part
  Vec3 peak_force_stand_N;  // componentwise largest magnitude, with sign
  double averaged_s = 0;
  int cycles = 0;
  Outcome outcome = Outcome::completed;
  std::string reason;
};
// The model and flight of a rig trial on the simulated stand: the model driven through the servo
// table (drive=servo-table) under `limits`, the rig's tick and the table policy, scored on the
// stand (score=stand) with the trial protocol's cycles, and no force limit of its own (the
// caller compares the peak with the rig's). What `orni evolve --backend rig` predicts each
// genome's forces with before its trial, and `orni report` the reality gap with.
struct StandSetup {
  ModelSpec model;
  FlightSpec flight;
};
StandSetup stand_setup(ModelSpec model, FlightSpec flight, const evolve::ServoLimitSet& limits,
                       int tick_us, evolve::TablePolicy policy, int ramp_in_cycles,
                       int settle_cycles, int measure_cycles, int ramp_out_cycles);

StandTrial run_on_stand(const ModelSpec& model, const FlightSpec& flight,
                        const evolve::Pattern& pattern, double duration_s, double settle_s);

}  // namespace orni::sim
