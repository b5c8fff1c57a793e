# Genomes, wing-beat patterns, the GA, the evaluator interface, the run journal and the driver.
add_library(orni_evolve genome.cpp pattern.cpp servo_table.cpp individual.cpp ga.cpp sqlite.cpp
  journal.cpp run.cpp atomic_file.cpp optimizer.cpp repertoire.cpp map_elites.cpp gp.cpp
  evaluator.cpp seeding.cpp)
target_include_directories(orni_evolve PUBLIC ${PROJECT_SOURCE_DIR})
# CMA-ES from pagmo2 (libpagmo-dev), BOBYQA from NLopt (libnlopt-cxx-dev), the global search of
# find_max_global from dlib (libdlib-dev): evolve/optimizer.cpp. Eigen (libeigen3-dev): the
# Gaussian process of ITE (evolve/gp.cpp).
find_package(Pagmo REQUIRED)
find_package(NLopt REQUIRED)
find_package(dlib REQUIRED)
target_link_libraries(orni_evolve PUBLIC SQLite::SQLite3 Eigen3::Eigen PRIVATE nlohmann_json::nlohmann_json Pagmo::pagmo
  ${NLOPT_LIBRARIES} dlib::dlib orni_warnings)
