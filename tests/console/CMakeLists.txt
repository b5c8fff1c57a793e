# The live console against Beast clients on real sockets (127.0.0.1, free ports), and the
# operator's Stop through a lockstep trial. The sockets are real but no assertion depends on
# their timing: every wait is for a message or a close.
find_package(Boost 1.74 REQUIRED)
add_executable(test_console test_console.cpp)
target_link_libraries(test_console PRIVATE orni_console Boost::headers nlohmann_json::nlohmann_json
  orni_warnings GTest::gtest_main)
gtest_discover_tests(test_console)
