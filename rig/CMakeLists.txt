# The rig in two libraries:
#  * orni_rig, the host side, with no simulator in it: the clock, the host session, the limits
#    file, the trial table and protocol, the rig evaluator, calibration, the rig commands and
#    bring-up, the rig side of pty links, the candump session log, the MCU image booted in QEMU
#    and the frame bridge that serves it. It links neither orni_sim nor ODE (checked below).
#  * orni_rig_sim, the simulated rig: the firmware core against the simulated stand plant
#    (SimRig) and fast mode (FastStand), on orni_sim.
find_package(Threads REQUIRED)
find_package(tomlplusplus REQUIRED)

add_library(orni_rig clock.cpp session.cpp pty_endpoint.cpp limits.cpp trial_table.cpp trial.cpp
  trial_record.cpp
  live.cpp rig_evaluator.cpp qemu_board.cpp link_bridge.cpp candump_log.cpp calibrate.cpp
  calibrate_servos.cpp calibrate_loadcell.cpp rig_status.cpp rig_commands.cpp bringup.cpp)
target_include_directories(orni_rig PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(orni_rig PUBLIC orni_drivers orni_firmware orni_protocols orni_evolve
  nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE tomlplusplus::tomlplusplus orni_warnings)
# The MCU image QemuBoard boots by default (ORNI_MCU_IMAGE overrides it at run time): the one
# the orni_mcu_image target builds (firmware/CMakeLists.txt).
set_source_files_properties(qemu_board.cpp PROPERTIES
  COMPILE_DEFINITIONS "ORNI_MCU_IMAGE_DEFAULT=\"${ORNI_MCU_IMAGE}\"")

add_library(orni_rig_sim sim_rig.cpp fast_stand.cpp stand_prediction.cpp)
target_link_libraries(orni_rig_sim PUBLIC orni_rig orni_sim PRIVATE orni_warnings)

# Every target `target` links, directly or through others (private dependencies of static
# libraries included: CMake lists them as $<LINK_ONLY:...>), into `out`.
function(orni_link_closure target out)
  set(seen "")
  set(queue ${target})
  while(queue)
    list(POP_FRONT queue t)
    string(REGEX REPLACE "^\\$<LINK_ONLY:(.*)>$" "\\1" t "${t}")
    if(t IN_LIST seen)
      continue()
    endif()
    list(APPEND seen ${t})
    if(TARGET ${t})
      get_target_property(direct ${t} LINK_LIBRARIES)
      get_target_property(iface ${t} INTERFACE_LINK_LIBRARIES)
      foreach(dep IN LISTS direct iface)
        if(dep)
          list(APPEND queue ${dep})
        endif()
      endforeach()
    endif()
  endwhile()
  set(${out} ${seen} PARENT_SCOPE)
endfunction()

# The host library builds and links without the simulator: configuring fails if anything in its
# link closure is orni_sim, orni_rig_sim or ODE. (tests/rig's test_rig_host links the whole of
# orni_rig, every object, without them: an object that needs the simulator fails that link.)
orni_link_closure(orni_rig orni_rig_closure)
foreach(dep IN LISTS orni_rig_closure)
  if(dep MATCHES "^(orni_sim|orni_rig_sim)$" OR dep MATCHES "PkgConfig::ODE|(^|/)libode[.]")
    message(FATAL_ERROR "orni_rig (the host rig library) must not link the simulator, but its "
                        "link closure holds ${dep}")
  endif()
endforeach()
