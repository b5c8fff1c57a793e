# The wire protocol: freestanding (no heap, no exceptions, no RTTI), for the host and the MCU.
add_library(orni_protocols STATIC codec.cpp crc.cpp framing.cpp names.cpp contract.cpp)
target_include_directories(orni_protocols PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_options(orni_protocols PRIVATE -fno-exceptions -fno-rtti)
target_link_libraries(orni_protocols PRIVATE orni_warnings)
