add_executable(test_sim test_aero.cpp test_cable_geometry.cpp test_flight.cpp test_models.cpp test_presets.cpp
  test_sim_evaluator.cpp test_servo_drive.cpp test_repertoire.cpp)
target_link_libraries(test_sim PRIVATE orni_sim orni_warnings GTest::gtest_main)
gtest_discover_tests(test_sim DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
