# The live console (docs/console.md): HTTP and WebSocket with Boost.Beast (header-only, Debian's
# libboost-dev), the only place Beast is used; above rig/ and evolve/, below apps/.
find_package(Boost 1.74 REQUIRED)
find_package(Threads REQUIRED)

# The page, embedded in the binary: console/page.html as a string (nothing fetched at run time).
set(orni_page_cpp ${CMAKE_CURRENT_BINARY_DIR}/page.cpp)
add_custom_command(OUTPUT ${orni_page_cpp}
  COMMAND ${CMAKE_COMMAND} -DIN=${CMAKE_CURRENT_SOURCE_DIR}/page.html -DOUT=${orni_page_cpp}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_page.cmake
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/page.html ${CMAKE_CURRENT_SOURCE_DIR}/embed_page.cmake
  COMMENT "Embedding the console page"
  VERBATIM)

add_library(orni_console STATIC hub.cpp server.cpp ${orni_page_cpp})
target_include_directories(orni_console PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(orni_console PUBLIC orni_rig orni_evolve Threads::Threads
  PRIVATE Boost::headers nlohmann_json::nlohmann_json orni_warnings)
