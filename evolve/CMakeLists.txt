# Genomes, wing-beat patterns, the GA, the evaluator interface, the run journal and the driver.
add_library(orni_evolve genome.cpp pattern.cpp servo_table.cpp individual.cpp ga.cpp journal.cpp run.cpp
  atomic_file.cpp)
target_include_directories(orni_evolve PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(orni_evolve PUBLIC SQLite::SQLite3 PRIVATE nlohmann_json::nlohmann_json orni_warnings)
