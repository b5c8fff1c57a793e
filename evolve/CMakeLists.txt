# Genomes, wing-beat patterns, the GA, the evaluator interface and the run journal.
set(ORNI_EVOLVE_SOURCES genome.cpp pattern.cpp individual.cpp ga.cpp journal.cpp run.cpp)
# Sources still being written by a parallel task are picked up once they exist.
set(_present)
foreach(f IN LISTS ORNI_EVOLVE_SOURCES)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${f})
    list(APPEND _present ${f})
  endif()
endforeach()
add_library(orni_evolve ${_present})
target_include_directories(orni_evolve PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(orni_evolve PUBLIC SQLite::SQLite3 PRIVATE orni_warnings)
