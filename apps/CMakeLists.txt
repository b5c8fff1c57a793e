add_library(orni_app_support checks.cpp genome_file.cpp trace_csv.cpp progress.cpp run_files.cpp cmd_evolve.cpp cmd_rig_sim.cpp cmd_calibrate.cpp cmd_rig.cpp figures.cpp)
target_include_directories(orni_app_support PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(orni_app_support PUBLIC orni_sim orni_rig nlohmann_json::nlohmann_json PkgConfig::CAIRO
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
