# The rig firmware core: freestanding (no heap, no exceptions, no RTTI), host-testable behind a
# HAL of function pointers. The same sources cross-compile for the rig's Cortex-M4F.
if(TARGET orni_protocols)
  add_library(orni_firmware STATIC core.cpp)
  target_include_directories(orni_firmware PUBLIC ${PROJECT_SOURCE_DIR})
  target_compile_options(orni_firmware PRIVATE -fno-exceptions -fno-rtti)
  target_link_libraries(orni_firmware PUBLIC orni_protocols PRIVATE orni_warnings)

  # The cross-compiled build for the rig's MCU is scripts/check_arm.sh (run by scripts/test.sh).
endif()
