# Host links to the rig (serial, TCP and Unix sockets, SLCAN, SocketCAN, loopback): protocols and
# Boost.Asio only.
find_package(Boost 1.74 REQUIRED)  # header-only Asio (Debian libboost-dev, scripts/setup.sh)
find_package(Threads REQUIRED)

# The SLCAN line codec is freestanding-friendly and usable without Boost.
add_library(orni_slcan STATIC slcan_codec.cpp)
target_include_directories(orni_slcan PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(orni_slcan PUBLIC orni_protocols PRIVATE orni_warnings)
target_compile_options(orni_slcan PRIVATE -fno-exceptions -fno-rtti)

add_library(orni_drivers STATIC link.cpp loopback.cpp serial_port.cpp socket_stream.cpp
  serial_link.cpp slcan_link.cpp socketcan_link.cpp)
target_include_directories(orni_drivers PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(orni_drivers PUBLIC orni_protocols orni_slcan Threads::Threads
  PRIVATE Boost::headers orni_warnings)
