# Test suites mirror the source tree: one executable per layer.
#
# Time. The rig's host code reads time only through rig::Clock: its tests (session, trial,
# calibration, evaluator, simulated rig) run the simulated rig in lockstep with the host on one
# thread, and the firmware's are stepped with literal microseconds, so load cannot change them.
# What must stay real-time, and is serialised under RESOURCE_LOCK realtime (LABELS realtime) so
# that a busy core cannot starve one of them of its deadlines:
#   - pty and socket links: test_drivers (serial, SLCAN, TCP, Unix, loopback timeouts), the
#     pty endpoint and link bridge cases of test_rig;
#   - the conformance suite (test_conformance): the simulated rig on a pty at 1x, and the MCU
#     image booted in QEMU;
#   - process tests: test_cli (orni rig-sim on a pty), test_cli_evolve (SIGKILL and Ctrl-C
#     mid-run), test_cli_mpi and cluster_mpi* (mpirun, worker time-outs);
#   - the e2e scripts (python_can_slcan_interop, rig_evolve_end_to_end) and the VM runs
#     (socketcan_in_vm, rig_socketcan_in_vm, vcan_vm_harness: guests under TCG).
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
add_subdirectory(console)
add_subdirectory(apps)

# scripts/vcan_vm.sh's choice of accelerator (override, probe, cache, hung guests); boots tiny
# guests under TCG, so it needs the cached VM kernel as the VM tests do.
add_test(NAME vcan_vm_harness COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/scripts/test_vcan_vm.sh)
set_tests_properties(vcan_vm_harness PROPERTIES TIMEOUT 180 LABELS "vm;realtime"
  RESOURCE_LOCK realtime)

# The compile-time board rules (firmware/mcu/boards/board_table.hpp) refuse deliberately broken
# boards, each with the message of the rule it breaks (host compiler; the rules are constexpr).
add_test(NAME board_rules_refuse_bad_boards
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/scripts/test_board_rules.sh ${CMAKE_CXX_COMPILER}
          ${PROJECT_SOURCE_DIR})

# Every board's MCU image (scripts/build_mcu.sh BOARD into <build>/mcu-boards/BOARD), for the
# flashing dry-runs: each board's tools and exact commands, and a wrong image refused.
find_program(ORNI_ARM_CXX arm-none-eabi-g++)
if(ORNI_ARM_CXX)
  execute_process(COMMAND ${PROJECT_SOURCE_DIR}/scripts/build_mcu.sh --list
    OUTPUT_VARIABLE orni_boards OUTPUT_STRIP_TRAILING_WHITESPACE COMMAND_ERROR_IS_FATAL ANY)
  string(REPLACE "\n" ";" orni_boards "${orni_boards}")
  file(GLOB orni_board_image_sources CONFIGURE_DEPENDS
    ${PROJECT_SOURCE_DIR}/protocols/*.cpp ${PROJECT_SOURCE_DIR}/protocols/*.hpp
    ${PROJECT_SOURCE_DIR}/protocols/*.def ${PROJECT_SOURCE_DIR}/firmware/*.cpp
    ${PROJECT_SOURCE_DIR}/firmware/*.hpp ${PROJECT_SOURCE_DIR}/firmware/mcu/*.cpp
    ${PROJECT_SOURCE_DIR}/firmware/mcu/*.hpp ${PROJECT_SOURCE_DIR}/firmware/mcu/*.ld
    ${PROJECT_SOURCE_DIR}/firmware/mcu/boards/*.hpp)
  set(orni_board_images)
  foreach(board IN LISTS orni_boards)
    set(dir ${CMAKE_BINARY_DIR}/mcu-boards/${board})
    add_custom_command(
      OUTPUT ${dir}/orni_rig.elf ${dir}/orni_rig.bin
      COMMAND ${CMAKE_COMMAND} -E env ARM_BUILD_DIR=${dir} ARM_CXX=${ORNI_ARM_CXX}
              ${PROJECT_SOURCE_DIR}/scripts/build_mcu.sh ${board}
      DEPENDS ${orni_board_image_sources} ${PROJECT_SOURCE_DIR}/scripts/build_mcu.sh
      COMMENT "MCU image for board ${board}"
      VERBATIM)
    list(APPEND orni_board_images ${dir}/orni_rig.elf)
  endforeach()
  add_custom_target(orni_mcu_boards ALL DEPENDS ${orni_board_images})
  # Every board's image boots in QEMU on its table's USART and reports its clock check as the
  # emulator allows (firmware/mcu/qemu_smoke.py); skipped without QEMU unless ORNI_REQUIRE_QEMU=1.
  add_test(NAME mcu_boards_boot_in_qemu
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/scripts/test_mcu_boards_qemu.sh
            ${CMAKE_BINARY_DIR}/mcu-boards ${PROJECT_SOURCE_DIR})
  set_tests_properties(mcu_boards_boot_in_qemu PROPERTIES TIMEOUT 120 SKIP_RETURN_CODE 77)
  add_test(NAME flash_dry_runs_every_board
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/scripts/test_flash_mcu.sh
            ${CMAKE_BINARY_DIR}/mcu-boards ${PROJECT_SOURCE_DIR})
endif()

# docs/figures/wiring-BOARD.svg match the board tables (tools/wiring_svg; regen_wiring rewrites).
add_test(NAME wiring_svg_matches_boards
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/scripts/test_wiring_svg.sh $<TARGET_FILE:wiring_svg>
          ${PROJECT_SOURCE_DIR})

# The clock check's HSE measurement (firmware/mcu/clock_measure.hpp) against a model of TIM11.
add_executable(test_clock_measure scripts/test_clock_measure.cpp)
target_include_directories(test_clock_measure PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(test_clock_measure PRIVATE orni_warnings GTest::gtest_main)
gtest_discover_tests(test_clock_measure)
