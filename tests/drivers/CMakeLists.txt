# Host links: spec parsing, loopback, the SLCAN codec, serial and SLCAN over a pty, TCP and Unix
# sockets, SocketCAN.
add_executable(test_drivers test_spec.cpp test_loopback.cpp test_slcan_codec.cpp
  test_serial_pty.cpp test_slcan_pty.cpp test_socket.cpp test_socketcan.cpp)
target_link_libraries(test_drivers PRIVATE orni_drivers orni_protocols orni_warnings
  GTest::gtest_main)
# Real time (real links, real timeouts): see tests/CMakeLists.txt.
gtest_discover_tests(test_drivers PROPERTIES RESOURCE_LOCK realtime LABELS realtime)

# This kernel has no CAN, so the SocketCAN tests above skip; here they run again in a QEMU VM
# with Debian's kernel and a vcan0 (scripts/vcan_vm.sh), where ORNI_REQUIRE_VCAN=1 makes a
# missing vcan0 a failure. Without the cached kernel this fails, saying to run
# `scripts/vcan_vm.sh fetch` (scripts/test.sh does).
add_test(NAME socketcan_in_vm
  COMMAND ${PROJECT_SOURCE_DIR}/scripts/vcan_vm.sh run -- $<TARGET_FILE:test_drivers>
          --gtest_filter=SocketCan.*)
set_tests_properties(socketcan_in_vm PROPERTIES TIMEOUT 300 LABELS "vm;realtime"
  RESOURCE_LOCK realtime)
