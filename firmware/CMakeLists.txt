# The rig firmware core: freestanding (no heap, no exceptions, no RTTI), host-testable behind a
# HAL of function pointers. The same sources cross-compile for the rig's Cortex-M4F.
if(TARGET orni_protocols)
  add_library(orni_firmware STATIC core.cpp core_config.cpp core_upload.cpp core_player.cpp
    core_loadcell.cpp core_safety.cpp)
  target_include_directories(orni_firmware PUBLIC ${PROJECT_SOURCE_DIR})
  target_compile_options(orni_firmware PRIVATE -fno-exceptions -fno-rtti)
  target_link_libraries(orni_firmware PUBLIC orni_protocols PRIVATE orni_warnings)

  # The cross-compiled build for the rig's MCU is scripts/check_arm.sh (run by scripts/test.sh).
endif()

# The MCU image itself (scripts/build_mcu.sh into <build>/mcu), rebuilt when a source of it
# changes: what rig::QemuBoard boots in QEMU for the conformance tests and
# `orni rig-sim --firmware qemu`. Without the ARM toolchain there is no such target and the
# default image is build-arm/emulated/orni_rig.elf (from scripts/check_arm.sh); ORNI_MCU_IMAGE (the
# environment variable) overrides either at run time.
find_program(ORNI_ARM_CXX arm-none-eabi-g++)
if(ORNI_ARM_CXX)
  set(ORNI_MCU_BUILD_DIR ${CMAKE_BINARY_DIR}/mcu)
  set(ORNI_MCU_IMAGE ${ORNI_MCU_BUILD_DIR}/orni_rig.elf CACHE INTERNAL "the MCU image")
  file(GLOB orni_mcu_sources CONFIGURE_DEPENDS
    ${PROJECT_SOURCE_DIR}/protocols/*.cpp ${PROJECT_SOURCE_DIR}/protocols/*.hpp
    ${PROJECT_SOURCE_DIR}/protocols/*.def ${PROJECT_SOURCE_DIR}/firmware/*.cpp
    ${PROJECT_SOURCE_DIR}/firmware/*.hpp ${PROJECT_SOURCE_DIR}/firmware/mcu/*.cpp
    ${PROJECT_SOURCE_DIR}/firmware/mcu/*.hpp ${PROJECT_SOURCE_DIR}/firmware/mcu/*.ld
    ${PROJECT_SOURCE_DIR}/firmware/mcu/boards/*.hpp)
  add_custom_command(
    OUTPUT ${ORNI_MCU_IMAGE}
    COMMAND ${CMAKE_COMMAND} -E env ARM_BUILD_DIR=${ORNI_MCU_BUILD_DIR} ARM_CXX=${ORNI_ARM_CXX}
            ${PROJECT_SOURCE_DIR}/scripts/build_mcu.sh
    DEPENDS ${orni_mcu_sources} ${PROJECT_SOURCE_DIR}/scripts/build_mcu.sh
    COMMENT "MCU image for the STM32F405 (scripts/build_mcu.sh)"
    VERBATIM)
  add_custom_target(orni_mcu_image ALL DEPENDS ${ORNI_MCU_IMAGE})
else()
  set(ORNI_MCU_IMAGE ${PROJECT_SOURCE_DIR}/build-arm/emulated/orni_rig.elf CACHE INTERNAL "the MCU image")
endif()
