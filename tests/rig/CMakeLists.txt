# The simulated rig against the firmware's own protocol, over the in-process loopback.
add_executable(test_rig test_sim_rig.cpp)
target_link_libraries(test_rig PRIVATE orni_rig orni_warnings GTest::gtest_main)
gtest_discover_tests(test_rig)
