add_executable(test_protocols test_codec.cpp test_dbc.cpp test_crc.cpp test_framing.cpp
  test_sequences.cpp)
target_link_libraries(test_protocols PRIVATE orni_protocols orni_dbc orni_warnings
  GTest::gtest_main)
target_compile_definitions(test_protocols PRIVATE ORNI_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(test_protocols)

# DBC and docs generated from the catalogue (tools/), and the canmatrix cross-check.
add_executable(sample_frames sample_frames.cpp)
target_link_libraries(sample_frames PRIVATE orni_dbc orni_warnings)
add_dependencies(test_protocols gen_dbc sample_frames)
add_test(NAME dbc_matches_catalogue
  COMMAND ${CMAKE_COMMAND} -DGEN_DBC=$<TARGET_FILE:gen_dbc>
          -DDBC=${PROJECT_SOURCE_DIR}/protocols/rig.dbc -DDOC=${PROJECT_SOURCE_DIR}/docs/protocol.md
          -DMODE=check -DOUT_DIR=${CMAKE_CURRENT_BINARY_DIR}
          "-DHINT=cmake --build ${CMAKE_BINARY_DIR} --target regen_dbc"
          -P ${PROJECT_SOURCE_DIR}/tools/generated.cmake)
add_test(NAME canmatrix_decodes_sample_frames
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/canmatrix_check.py
          --dbc ${PROJECT_SOURCE_DIR}/protocols/rig.dbc
          --helper $<TARGET_FILE:sample_frames>
          --samples ${CMAKE_CURRENT_BINARY_DIR}/sample_frames.txt)
