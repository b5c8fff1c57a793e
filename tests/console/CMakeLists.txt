# The live console against Beast clients on real sockets (127.0.0.1, free ports), and the
# operator's Stop through a lockstep trial. The sockets are real but no assertion depends on
# their timing: every wait is for a message or a close.
find_package(Boost 1.74 REQUIRED)
add_executable(test_console test_console.cpp)
target_link_libraries(test_console PRIVATE orni_console orni_rig_sim Boost::headers
  nlohmann_json::nlohmann_json orni_warnings GTest::gtest_main)
gtest_discover_tests(test_console)

# In a real browser (Debian's chromium headless, python3-selenium, chromium-driver; see
# scripts/setup.sh): the token, the live force trace, a flood of malformed frames, Stop; against
# `orni rig-sim` on a pty, in real time. Chromium is heavy on two cores: one test, alone
# (RESOURCE_LOCK realtime and chromium), its waits on conditions.
add_test(NAME console_in_browser
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/browser_console.py
          --orni $<TARGET_FILE:orni> --workdir ${CMAKE_CURRENT_BINARY_DIR}/browser_console)
set_tests_properties(console_in_browser PROPERTIES TIMEOUT 300 RESOURCE_LOCK "realtime;chromium"
  LABELS "realtime;browser")
