# Benchmarks of the simulator (Google Benchmark). See docs/performance.md.
add_executable(bench_sim bench_sim.cpp)
target_link_libraries(bench_sim PRIVATE orni_sim benchmark::benchmark orni_warnings)
