# libFuzzer targets for the wire protocol's decoders. A standalone project, built with clang:
#   cmake -S tests/fuzz -B build-fuzz -G Ninja -DCMAKE_CXX_COMPILER=clang++
#   cmake --build build-fuzz
# or simply scripts/fuzz.sh, which also runs them. libFuzzer ships with Debian's clang in
# libclang-rt-14-dev (a dependency of clang-14).
cmake_minimum_required(VERSION 3.25)
project(orni_fuzz CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "orni_fuzz needs clang (libFuzzer): configure with "
                      "-DCMAKE_CXX_COMPILER=clang++ (got ${CMAKE_CXX_COMPILER_ID})")
endif()

get_filename_component(ORNI_ROOT "${CMAKE_CURRENT_SOURCE_DIR}/../.." ABSOLUTE)

# Sanitizers abort on the first finding so that libFuzzer records it as a crash.
set(ORNI_SANITIZE address,undefined)
set(_san -fsanitize=${ORNI_SANITIZE} -fno-sanitize-recover=all -fno-omit-frame-pointer)

include(CheckCXXSourceCompiles)
set(CMAKE_REQUIRED_FLAGS "-fsanitize=fuzzer,${ORNI_SANITIZE}")
set(CMAKE_REQUIRED_LINK_OPTIONS "-fsanitize=fuzzer,${ORNI_SANITIZE}")
check_cxx_source_compiles([[
  #include <cstddef>
  #include <cstdint>
  extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t*, std::size_t) { return 0; }
]] ORNI_HAVE_LIBFUZZER)
unset(CMAKE_REQUIRED_FLAGS)
unset(CMAKE_REQUIRED_LINK_OPTIONS)
if(NOT ORNI_HAVE_LIBFUZZER)
  message(FATAL_ERROR "clang cannot link -fsanitize=fuzzer: install libclang_rt.fuzzer "
                      "(Debian package libclang-rt-14-dev for clang 14)")
endif()

set(_warn -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion)

# The protocol code under test, built as in production (no exceptions, no RTTI) but with
# coverage instrumentation for libFuzzer and the sanitizers.
function(orni_fuzz_library name)
  add_library(${name} STATIC ${ARGN})
  target_include_directories(${name} PUBLIC ${ORNI_ROOT})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer-no-link ${_san} -fno-exceptions
                                         -fno-rtti ${_warn})
endfunction()

function(orni_fuzz_target name)
  add_executable(${name} ${name}.cpp)
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer ${_san} ${_warn})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer,${ORNI_SANITIZE})
  target_link_libraries(${name} PRIVATE ${ARGN})
  set_property(GLOBAL APPEND PROPERTY ORNI_FUZZ_TARGETS ${name})
endfunction()

# Every source of the freestanding layers, so a file split off one of them cannot leave the
# fuzzers unlinked (the MCU port's own files, firmware/mcu/, are not part of the core).
file(GLOB ORNI_PROTOCOL_SOURCES CONFIGURE_DEPENDS ${ORNI_ROOT}/protocols/*.cpp)
file(GLOB ORNI_FIRMWARE_SOURCES CONFIGURE_DEPENDS ${ORNI_ROOT}/firmware/*.cpp)

orni_fuzz_library(orni_fuzz_framing ${ORNI_ROOT}/protocols/crc.cpp
                                    ${ORNI_ROOT}/protocols/framing.cpp)
orni_fuzz_target(fuzz_packet_decoder orni_fuzz_framing)

# The codec is written separately; its target appears once protocols/codec.cpp does.
option(ORNI_FUZZ_STRICT_PADDING
       "fuzz_codec: an accepted frame must re-encode to the very same bytes, bits no field covers included (the codec refuses set reserved bits)"
       ON)
if(EXISTS ${ORNI_ROOT}/protocols/codec.cpp)
  orni_fuzz_library(orni_fuzz_codec ${ORNI_PROTOCOL_SOURCES})
  orni_fuzz_target(fuzz_codec orni_fuzz_codec)
  if(ORNI_FUZZ_STRICT_PADDING)
    target_compile_definitions(fuzz_codec PRIVATE ORNI_FUZZ_STRICT_PADDING=1)
  endif()
else()
  message(STATUS "protocols/codec.cpp not there yet: no fuzz_codec")
endif()

# The firmware core under sequences of frames and ticks, its safety invariants checked on every
# pulse (built freestanding-style: no exceptions, no RTTI).
if(EXISTS ${ORNI_ROOT}/firmware/core.cpp)
  orni_fuzz_library(orni_fuzz_core ${ORNI_FIRMWARE_SOURCES} ${ORNI_PROTOCOL_SOURCES})
  orni_fuzz_target(fuzz_core_sequence orni_fuzz_core)
endif()

# Seed corpora, generated from the code rather than committed: golden-like packets and one
# frame per catalogue message. Not instrumented; run by scripts/fuzz.sh before fuzzing.
add_executable(fuzz_seeds fuzz_seeds.cpp ${ORNI_PROTOCOL_SOURCES})
target_include_directories(fuzz_seeds PRIVATE ${ORNI_ROOT})
target_compile_options(fuzz_seeds PRIVATE ${_warn})
if(TARGET fuzz_codec)
  target_compile_definitions(fuzz_seeds PRIVATE ORNI_FUZZ_HAVE_CODEC=1)
endif()

# The list scripts/fuzz.sh runs.
get_property(_targets GLOBAL PROPERTY ORNI_FUZZ_TARGETS)
string(REPLACE ";" "\n" _lines "${_targets}")
file(WRITE ${CMAKE_BINARY_DIR}/fuzz_targets.txt "${_lines}\n")
