# Benchmarks of the simulator (Google Benchmark). See docs/performance.md.
add_executable(bench_sim bench_sim.cpp)
target_link_libraries(bench_sim PRIVATE orni_sim benchmark::benchmark orni_warnings)

# The rig protocol and the firmware core (uses the firmware tests' fake HAL).
add_executable(bench_protocol bench_protocol.cpp)
target_link_libraries(bench_protocol PRIVATE orni_firmware benchmark::benchmark orni_warnings)
target_link_libraries(bench_protocol PRIVATE benchmark::benchmark_main)
