#include "apps/trace_csv.hpp"

#include <cstdio>

namespace orni::app {

const char* TraceCsv::header() {
  return "t_s,body_x_m,body_y_m,body_z_m,body_vz_mps,body_spin_radps,aero_fz_N,"
         "cmd0,cmd1,cmd2,pos0,pos1,pos2,rate0,rate1,rate2,power_W,tip0_x_m,tip0_y_m,tip0_z_m,"
         "actuator_work_J,aero_work_J,gravity_work_J,joint_work_J,kinetic_J,potential_J,"
         "energy_residual_J\n";
}

TraceCsv::TraceCsv() : text_(header()) {}

void TraceCsv::on_step(double t_s, const sim::StepState& s, const sim::Ornithopter& orn) {
  const sim::WingPose w = orn.wing_pose(0);
  const sim::Vec3 tip = w.root + w.span_m * w.span_dir;
  char row[768];
  const int n = std::snprintf(
      row, sizeof row,
      "%.6f,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,"
      "%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g\n",
      t_s, s.body_pos_m.x(), s.body_pos_m.y(), s.body_pos_m.z(), s.body_vel_mps.z(),
      s.body_omega_radps.norm(), s.aero_force_N.z(), s.command[0], s.command[1], s.command[2],
      s.actuator_pos[0], s.actuator_pos[1], s.actuator_pos[2], s.actuator_rate[0],
      s.actuator_rate[1], s.actuator_rate[2], s.power_W, tip.x(), tip.y(), tip.z(),
      s.energy.actuator_J, s.energy.aero_J, s.energy.gravity_J, s.energy.joint_J,
      s.energy.kinetic_J, s.energy.potential_J, s.energy.residual_J());
  text_.append(row, static_cast<std::size_t>(n));
}

}  // namespace orni::app
