# The host side of the rig: the simulated rig (firmware core + simulated plant, served on a link).
add_library(orni_rig sim_rig.cpp session.cpp)
target_include_directories(orni_rig PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(orni_rig PUBLIC orni_drivers orni_firmware orni_sim orni_protocols
  PRIVATE orni_warnings)
