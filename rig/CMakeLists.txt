# The host side of the rig: the host session, the simulated rig (firmware core + simulated plant,
# served on a link) and the rig side of pty links.
find_package(Threads REQUIRED)
find_package(tomlplusplus REQUIRED)

add_library(orni_rig sim_rig.cpp session.cpp pty_endpoint.cpp limits.cpp trial_table.cpp
  trial.cpp rig_evaluator.cpp)
target_include_directories(orni_rig PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(orni_rig PUBLIC orni_drivers orni_firmware orni_sim orni_protocols
  orni_evolve nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE tomlplusplus::tomlplusplus orni_warnings)
