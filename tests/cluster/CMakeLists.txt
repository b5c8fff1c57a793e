# cluster/: the wire format (plain unit tests) and the MPI evaluator on real MPI processes
# (mpirun -np 3: rank 0 runs the tests, ranks 1 and 2 are workers). Label `mpi`.
add_executable(test_cluster test_wire.cpp)
target_link_libraries(test_cluster PRIVATE orni_cluster orni_warnings GTest::gtest_main)
gtest_discover_tests(test_cluster)

set(ORNI_MPIRUN ${MPIEXEC_EXECUTABLE} --allow-run-as-root --oversubscribe -q
  ${MPIEXEC_NUMPROC_FLAG} 3)
add_executable(test_cluster_mpi test_mpi_evaluator.cpp)
target_link_libraries(test_cluster_mpi PRIVATE orni_cluster orni_warnings GTest::gtest)
add_test(NAME cluster_mpi COMMAND ${ORNI_MPIRUN} $<TARGET_FILE:test_cluster_mpi>)
# Worker 2 leaves with _exit(1) at its second batch; mpirun must let rank 0 see it.
add_test(NAME cluster_mpi_worker_exit COMMAND ${ORNI_MPIRUN} $<TARGET_FILE:test_cluster_mpi>)
# Real time (worker time-outs, evaluators that sleep): see tests/CMakeLists.txt.
set_tests_properties(cluster_mpi PROPERTIES LABELS "mpi;realtime" TIMEOUT 300
  RESOURCE_LOCK realtime)
set_tests_properties(cluster_mpi_worker_exit PROPERTIES LABELS "mpi;realtime" TIMEOUT 300
  RESOURCE_LOCK realtime ENVIRONMENT "ORNI_TEST_MPI_WORKER_EXIT=2:1;OMPI_MCA_orte_abort_on_non_zero_status=0")
