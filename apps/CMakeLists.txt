# The version `orni --version` prints and every journal records: git describe of the tree at
# configure time ("unknown" outside a git checkout).
execute_process(COMMAND git describe --tags --always --dirty
  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} OUTPUT_VARIABLE ORNI_VERSION
  OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET RESULT_VARIABLE orni_git_rc)
if(NOT orni_git_rc EQUAL 0 OR ORNI_VERSION STREQUAL "")
  set(ORNI_VERSION "unknown")
endif()
configure_file(version.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/version.cpp @ONLY)

add_library(orni_app_support ${CMAKE_CURRENT_BINARY_DIR}/version.cpp checks.cpp live_console.cpp genome_file.cpp trace_csv.cpp progress.cpp run_files.cpp cmd_simulate.cpp cmd_evolve.cpp cmd_repertoire.cpp cmd_rig_sim.cpp cmd_calibrate.cpp cmd_rig.cpp figures.cpp trial_export.cpp)
target_include_directories(orni_app_support PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(orni_app_support PUBLIC orni_sim orni_rig_sim orni_console nlohmann_json::nlohmann_json PkgConfig::CAIRO
  PRIVATE orni_warnings)
# `orni evolve --mpi`: the MPI run, or a one-line refusal in a build without MPI.
if(ORNI_MPI)
  target_sources(orni_app_support PRIVATE evolve_mpi.cpp)
  target_link_libraries(orni_app_support PUBLIC orni_cluster)
else()
  target_sources(orni_app_support PRIVATE evolve_mpi_off.cpp)
endif()

add_executable(orni main.cpp)
target_link_libraries(orni PRIVATE orni_app_support CLI11::CLI11 orni_warnings)
