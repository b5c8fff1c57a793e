# Host tools generated from the protocol catalogue.
#   gen_dbc            prints protocols/rig.dbc (or, with --markdown, docs/protocol.md's tables)
#   target regen_dbc   rewrites protocols/rig.dbc and the generated block of docs/protocol.md
# The CTest test dbc_matches_catalogue (tests/protocols) fails when the committed files drift.
add_library(orni_dbc STATIC dbc.cpp)
target_include_directories(orni_dbc PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(orni_dbc PUBLIC orni_protocols PRIVATE orni_warnings)

add_executable(gen_dbc gen_dbc.cpp)
target_link_libraries(gen_dbc PRIVATE orni_dbc orni_warnings)

add_custom_target(regen_dbc
  COMMAND ${CMAKE_COMMAND} -DGEN_DBC=$<TARGET_FILE:gen_dbc>
          -DDBC=${PROJECT_SOURCE_DIR}/protocols/rig.dbc -DDOC=${PROJECT_SOURCE_DIR}/docs/protocol.md
          -DMODE=write -P ${CMAKE_CURRENT_SOURCE_DIR}/generated.cmake
  DEPENDS gen_dbc
  COMMENT "Regenerating protocols/rig.dbc and docs/protocol.md's tables from protocols/catalogue.def"
  VERBATIM)

# Wiring diagrams drawn from the board tables (firmware/mcu/boards/):
#   wiring_svg            prints the SVG of one board (--list names them)
#   target regen_wiring   rewrites docs/figures/wiring-BOARD.svg for every board
# The CTest test wiring_svg_matches_boards fails when a committed figure drifts from its table.
add_executable(wiring_svg wiring_svg/wiring_svg.cpp)
target_include_directories(wiring_svg PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(wiring_svg PRIVATE orni_warnings)
add_custom_target(regen_wiring
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/wiring_svg/regen.sh $<TARGET_FILE:wiring_svg>
          ${PROJECT_SOURCE_DIR}
  DEPENDS wiring_svg
  COMMENT "Rewriting docs/figures/wiring-*.svg from firmware/mcu/boards/"
  VERBATIM)
