# Genomes, wing-beat patterns (and later the GA and its journal).
add_library(orni_evolve genome.cpp pattern.cpp)
target_include_directories(orni_evolve PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(orni_evolve PRIVATE orni_warnings)
