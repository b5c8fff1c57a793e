# cmake -DIN=page.html -DOUT=page.cpp -P embed_page.cmake: the page as a C++ string constant.
file(READ ${IN} page)
string(FIND "${page}" ")ORNIPAGE\"" clash)
if(NOT clash EQUAL -1)
  message(FATAL_ERROR "${IN} contains the raw string's delimiter")
endif()
file(WRITE ${OUT} "// Generated from console/page.html by console/embed_page.cmake: do not edit.\n"
  "#include \"console/page.hpp\"\n\nnamespace orni::console {\n\n"
  "const std::string_view kPageHtml = R\"ORNIPAGE(${page})ORNIPAGE\";\n\n}  // namespace orni::console\n")
