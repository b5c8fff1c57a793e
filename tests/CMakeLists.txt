# Test suites mirror the source tree: one executable per layer.
include(GoogleTest)
add_subdirectory(protocols)
add_subdirectory(firmware)
add_subdirectory(drivers)
add_subdirectory(evolve)
add_subdirectory(sim)
if(ORNI_MPI)
  add_subdirectory(cluster)
endif()
add_subdirectory(rig)
add_subdirectory(apps)

# scripts/vcan_vm.sh's choice of accelerator (override, probe, cache, hung guests); boots tiny
# guests under TCG, so it needs the cached VM kernel as the VM tests do.
add_test(NAME vcan_vm_harness COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/scripts/test_vcan_vm.sh)
set_tests_properties(vcan_vm_harness PROPERTIES TIMEOUT 180 LABELS vm)

# The compile-time board rules (firmware/mcu/boards/board_table.hpp) refuse deliberately broken
# boards, each with the message of the rule it breaks (host compiler; the rules are constexpr).
add_test(NAME board_rules_refuse_bad_boards
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/scripts/test_board_rules.sh ${CMAKE_CXX_COMPILER}
          ${PROJECT_SOURCE_DIR})
