add_library(orni_sim model.cpp ode.cpp aero.cpp cable_geometry.cpp ornithopter.cpp evaluate.cpp stand.cpp servo_drive.cpp presets.cpp
  sim_evaluator.cpp repertoire.cpp)
target_include_directories(orni_sim PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(orni_sim PUBLIC orni_evolve PkgConfig::ODE Eigen3::Eigen PRIVATE orni_warnings)
