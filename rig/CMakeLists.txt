# The host side of the rig: the host session, the simulated rig (firmware core + simulated plant,
# served on a link), the rig side of pty links, and the MCU image booted in QEMU.
find_package(Threads REQUIRED)
find_package(tomlplusplus REQUIRED)

add_library(orni_rig clock.cpp sim_rig.cpp fast_stand.cpp session.cpp pty_endpoint.cpp limits.cpp
  trial_table.cpp trial.cpp live.cpp rig_evaluator.cpp qemu_board.cpp link_bridge.cpp calibrate.cpp
  rig_status.cpp rig_commands.cpp bringup.cpp)
target_include_directories(orni_rig PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(orni_rig PUBLIC orni_drivers orni_firmware orni_sim orni_protocols
  orni_evolve nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE tomlplusplus::tomlplusplus orni_warnings)
# The MCU image QemuBoard boots by default (ORNI_MCU_IMAGE overrides it at run time): the one
# the orni_mcu_image target builds (firmware/CMakeLists.txt).
set_source_files_properties(qemu_board.cpp PROPERTIES
  COMPILE_DEFINITIONS "ORNI_MCU_IMAGE_DEFAULT=\"${ORNI_MCU_IMAGE}\"")
