# Benchmarks of the simulator (Google Benchmark). See docs/performance.md.
add_executable(bench_sim bench_sim.cpp)
target_link_libraries(bench_sim PRIVATE orni_sim benchmark::benchmark orni_warnings)

# The rig protocol: codec and framing throughput, CAN bus load.
add_executable(bench_protocol bench_protocol.cpp)
target_link_libraries(bench_protocol PRIVATE orni_protocols benchmark::benchmark orni_warnings)
target_link_libraries(bench_protocol PRIVATE benchmark::benchmark_main)

# The firmware core's real-time cost: step() worst cases on a non-recording HAL, table_end.
add_executable(bench_firmware bench_firmware.cpp)
target_link_libraries(bench_firmware PRIVATE orni_firmware benchmark::benchmark orni_warnings)
target_link_libraries(bench_firmware PRIVATE benchmark::benchmark_main)

# Host <-> simulated rig round trip over a pty (serial and SLCAN framings).
add_executable(bench_rig bench_rig.cpp)
target_link_libraries(bench_rig PRIVATE orni_rig_sim benchmark::benchmark orni_warnings)
target_link_libraries(bench_rig PRIVATE benchmark::benchmark_main)

# Host overhead per rig trial and the longest heartbeat gap under load.
add_executable(bench_trial bench_trial.cpp)
target_link_libraries(bench_trial PRIVATE orni_rig_sim benchmark::benchmark orni_warnings)
target_link_libraries(bench_trial PRIVATE benchmark::benchmark_main)
# How cost grows with simulated time, blade-element strips and population: tables, CSV and
# figures (drawn by apps/figures, cairo). See docs/performance.md, "Cost growth".
add_executable(cost_growth cost_growth.cpp)
target_link_libraries(cost_growth PRIVATE orni_app_support orni_warnings)

# The live console's cost to a trial (docs/performance.md, "The live console").
find_package(Boost 1.74 REQUIRED)
add_executable(bench_console bench_console.cpp)
target_link_libraries(bench_console PRIVATE orni_console orni_rig_sim Boost::headers benchmark::benchmark
  benchmark::benchmark_main orni_warnings)

# The reality-gap benchmark's figure (bench/stand_gap.py): best-so-far against trials per gap.
add_executable(stand_gap_plot stand_gap_plot.cpp)
target_link_libraries(stand_gap_plot PRIVATE orni_app_support orni_warnings)
