# Test suites mirror the source tree: one executable per layer.
include(GoogleTest)
add_subdirectory(protocols)
add_subdirectory(firmware)
add_subdirectory(drivers)
add_subdirectory(evolve)
add_subdirectory(sim)
add_subdirectory(rig)
add_subdirectory(apps)
