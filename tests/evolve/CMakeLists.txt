add_executable(test_evolve test_genome.cpp test_pattern.cpp test_rng.cpp test_ga.cpp
  test_journal.cpp test_run.cpp test_atomic_file.cpp test_journal_integrity.cpp test_servo_table.cpp
  test_optimizer.cpp test_repertoire.cpp test_map_elites.cpp test_ite.cpp test_seeding.cpp)
target_link_libraries(test_evolve PRIVATE orni_evolve nlohmann_json::nlohmann_json orni_warnings GTest::gtest_main)
gtest_discover_tests(test_evolve)
