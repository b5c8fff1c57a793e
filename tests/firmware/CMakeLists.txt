# Firmware core tests: a recording fake HAL, time stepped by the test; RapidCheck properties.
if(TARGET orni_firmware)
  find_package(rapidcheck CONFIG REQUIRED)  # Debian librapidcheck-dev (scripts/setup.sh)
  add_executable(test_firmware test_config.cpp test_control.cpp test_table.cpp test_player.cpp
    test_loadcell.cpp test_safety.cpp test_resume.cpp test_frame_ring.cpp test_properties.cpp test_persistence.cpp test_flash_store.cpp
    test_estop.cpp test_board.cpp test_faults.cpp)
  target_link_libraries(test_firmware PRIVATE orni_firmware orni_warnings GTest::gtest_main)
  target_compile_definitions(test_firmware PRIVATE ORNI_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  if(TARGET rapidcheck_gtest)
    target_link_libraries(test_firmware PRIVATE rapidcheck_gtest)
  else()
    target_link_libraries(test_firmware PRIVATE rapidcheck)
  endif()
  gtest_discover_tests(test_firmware)
endif()
