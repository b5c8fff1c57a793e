# Evaluation on MPI worker processes (OpenMPI): the wire format, the MPI link, the rank-0
# evaluator and the worker loop. Uses evolve/ and MPI only; apps/ hands it the simulator.
add_library(orni_cluster wire.cpp mpi.cpp mpi_evaluator.cpp)
target_include_directories(orni_cluster PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(orni_cluster PUBLIC orni_evolve MPI::MPI_CXX PRIVATE orni_warnings)
