add_executable(test_cli test_cli.cpp test_progress.cpp)
target_link_libraries(test_cli PRIVATE orni_app_support nlohmann_json::nlohmann_json orni_warnings
  GTest::gtest_main)
target_compile_definitions(test_cli PRIVATE ORNI_BINARY="$<TARGET_FILE:orni>")
add_dependencies(test_cli orni)
if(TARGET orni_mcu_image)
  add_dependencies(test_cli orni_mcu_image)  # orni rig-sim --firmware qemu boots it
endif()
# Real time: many of these run orni rig-sim as a process on a pty at 4x real time and wait for it
# (with deadlines, never a sleep that decides an outcome); serialised with the other real-time
# suites so a busy core cannot starve a rig-sim of its ticks.
gtest_discover_tests(test_cli PROPERTIES RESOURCE_LOCK realtime LABELS realtime)

add_executable(test_cli_evolve test_cli_evolve.cpp)
target_link_libraries(test_cli_evolve PRIVATE orni_evolve nlohmann_json::nlohmann_json orni_warnings
  GTest::gtest_main)
target_compile_definitions(test_cli_evolve PRIVATE ORNI_BINARY="$<TARGET_FILE:orni>")
target_include_directories(test_cli_evolve PRIVATE ${PROJECT_SOURCE_DIR})
add_dependencies(test_cli_evolve orni)
# Real time: SIGKILL and Ctrl-C at moments of the wall clock (see tests/CMakeLists.txt).
gtest_discover_tests(test_cli_evolve PROPERTIES TIMEOUT 300 RESOURCE_LOCK realtime
  LABELS realtime)

add_executable(test_figures test_figures.cpp test_reality_gap.cpp test_trial_export.cpp)
target_link_libraries(test_figures PRIVATE orni_app_support orni_warnings GTest::gtest_main)
target_compile_definitions(test_figures PRIVATE ORNI_TEST_DATA="${CMAKE_CURRENT_SOURCE_DIR}/data")
gtest_discover_tests(test_figures)

# `orni evolve --mpi` under mpirun -np 3, against the threaded run. Label `mpi`.
if(ORNI_MPI)
  add_executable(test_cli_mpi test_cli_mpi.cpp)
  target_link_libraries(test_cli_mpi PRIVATE SQLite::SQLite3 nlohmann_json::nlohmann_json
    orni_warnings GTest::gtest_main)
  target_compile_definitions(test_cli_mpi PRIVATE ORNI_BINARY="$<TARGET_FILE:orni>"
    ORNI_MPIEXEC="${MPIEXEC_EXECUTABLE}")
  target_include_directories(test_cli_mpi PRIVATE ${PROJECT_SOURCE_DIR})
  add_dependencies(test_cli_mpi orni)
  gtest_discover_tests(test_cli_mpi PROPERTIES LABELS "mpi;realtime" TIMEOUT 300
    RESOURCE_LOCK realtime)
endif()

add_executable(test_cli_repertoire test_cli_repertoire.cpp)
target_link_libraries(test_cli_repertoire PRIVATE nlohmann_json::nlohmann_json orni_warnings
  GTest::gtest_main)
target_compile_definitions(test_cli_repertoire PRIVATE ORNI_BINARY="$<TARGET_FILE:orni>")
target_include_directories(test_cli_repertoire PRIVATE ${PROJECT_SOURCE_DIR})
add_dependencies(test_cli_repertoire orni)
# Real time: SIGKILL and Ctrl-C at moments of the wall clock (see tests/CMakeLists.txt).
gtest_discover_tests(test_cli_repertoire PROPERTIES TIMEOUT 300 RESOURCE_LOCK realtime
  LABELS realtime)
