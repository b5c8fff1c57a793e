# Host links: spec parsing, loopback, the SLCAN codec, serial and SLCAN over a pty, SocketCAN.
add_executable(test_drivers test_spec.cpp test_loopback.cpp test_slcan_codec.cpp
  test_serial_pty.cpp test_slcan_pty.cpp test_socketcan.cpp)
target_link_libraries(test_drivers PRIVATE orni_drivers orni_protocols orni_warnings
  GTest::gtest_main)
gtest_discover_tests(test_drivers)
