add_executable(test_evolve test_genome.cpp test_pattern.cpp)
target_link_libraries(test_evolve PRIVATE orni_evolve orni_warnings GTest::gtest_main)
include(GoogleTest)
gtest_discover_tests(test_evolve)
