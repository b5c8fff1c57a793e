# The simulated rig and the host session over the in-process loopback; the rig side of pty links
# against the host's real drivers (and python-can's slcan client).
add_executable(test_rig test_sim_rig.cpp test_session.cpp test_pty_endpoint.cpp
  test_socketcan_rig.cpp test_trial.cpp
  test_rig_evaluator.cpp test_link_bridge.cpp test_calibrate.cpp test_servo_drive.cpp
  test_sim_to_stand.cpp
  test_diagnostics.cpp test_bringup.cpp test_rig_commands.cpp test_fast_stand.cpp)
target_link_libraries(test_rig PRIVATE orni_rig_sim orni_warnings GTest::gtest_main)
target_compile_definitions(test_rig PRIVATE
  ORNI_PYTHON_CAN_PEER="${CMAKE_CURRENT_SOURCE_DIR}/python_can_peer.py")
# Lockstep, except the pty endpoint and the link bridge (real ptys, real threads): real time,
# see tests/CMakeLists.txt.
set(ORNI_RIG_REALTIME "PtyEndpoint*:Framings/PtyEndpointBoth*:LinkBridge*:FastStandTest.FastVsPty*")
gtest_discover_tests(test_rig TEST_FILTER "-${ORNI_RIG_REALTIME}")
gtest_discover_tests(test_rig TEST_FILTER "${ORNI_RIG_REALTIME}"
  PROPERTIES RESOURCE_LOCK realtime LABELS realtime)

# The host rig library alone, every object of it linked (whole archive) without the simulator:
# the link fails if any host file needs orni_sim or ODE. Runs the tests that need no rig.
add_executable(test_rig_host test_limits.cpp test_trial_table.cpp)
target_link_libraries(test_rig_host PRIVATE "$<LINK_LIBRARY:WHOLE_ARCHIVE,orni_rig>" orni_warnings
  GTest::gtest_main)
gtest_discover_tests(test_rig_host)

# Protocol conformance, one suite for two targets: the simulated rig on a pty and the real MCU
# image booted in QEMU (rig::QemuBoard). The image is the orni_mcu_image target's when the ARM
# toolchain is there (built first); ORNI_MCU_IMAGE overrides it. Without it the QEMU cases skip,
# unless ORNI_REQUIRE_QEMU=1 (scripts/test.sh), which fails them.
add_executable(test_conformance test_conformance.cpp)
target_link_libraries(test_conformance PRIVATE orni_rig_sim orni_warnings GTest::gtest_main)
if(TARGET orni_mcu_image)
  add_dependencies(test_conformance orni_mcu_image)
endif()
gtest_discover_tests(test_conformance PROPERTIES TIMEOUT 120 RESOURCE_LOCK realtime
  LABELS realtime)

# python-can's slcan client against `orni rig-sim --link slcan-pty`, every frame through canmatrix
# and rig.dbc; then the session's candump log through python-can's reader (Debian's python3).
add_test(NAME python_can_slcan_interop
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/python_can_interop.py
          --orni $<TARGET_FILE:orni> --dbc ${PROJECT_SOURCE_DIR}/protocols/rig.dbc
          --workdir ${CMAKE_CURRENT_BINARY_DIR}/python_can_interop)
set_tests_properties(python_can_slcan_interop PROPERTIES TIMEOUT 120 RESOURCE_LOCK realtime
  LABELS realtime)

# The simulated rig and a session over SocketCAN, in the vcan VM (see tests/drivers).
add_test(NAME rig_socketcan_in_vm
  COMMAND ${PROJECT_SOURCE_DIR}/scripts/vcan_vm.sh run -- $<TARGET_FILE:test_rig>
          --gtest_filter=SocketCanRig.*)
set_tests_properties(rig_socketcan_in_vm PROPERTIES TIMEOUT 300 LABELS "vm;realtime"
  RESOURCE_LOCK realtime)

# orni evolve --backend rig against orni rig-sim over a pty, both as processes: a run completes,
# the rig killed and restarted mid-trial, a stuck load cell and an over-force trip.
add_test(NAME rig_evolve_end_to_end
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/rig_evolve_e2e.py
          --orni $<TARGET_FILE:orni> --workdir ${CMAKE_CURRENT_BINARY_DIR}/rig_evolve_e2e)
set_tests_properties(rig_evolve_end_to_end PROPERTIES TIMEOUT 600 RESOURCE_LOCK realtime
  LABELS realtime)
