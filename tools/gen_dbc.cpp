// gen_dbc: prints the rig protocol's DBC (default), the message tables of docs/protocol.md
// (--markdown) or its enumeration tables (--enums), all generated from protocols/catalogue.def
// and protocols/enums.def through the codec's tables.
// The committed protocols/rig.dbc and docs/protocol.md are checked against this output by the
// CTest test dbc_matches_catalogue; rewrite them with the regen_dbc target.
#include <cstdio>
#include <string>
#include <string_view>

#include "tools/dbc.hpp"

int main(int argc, char** argv) {
  enum class What { dbc, markdown, enums } what = What::dbc;
  for (int i = 1; i < argc; ++i) {
    const std::string_view arg = argv[i];
    if (arg == "--markdown") {
      what = What::markdown;
    } else if (arg == "--enums") {
      what = What::enums;
    } else if (arg == "--help" || arg == "-h") {
      std::printf("usage: gen_dbc [--markdown | --enums]\n"
                  "  prints protocols/rig.dbc (or, with --markdown, the generated message block\n"
                  "  of docs/protocol.md; with --enums, its enumeration block) for the catalogue\n"
                  "  protocols/catalogue.def and protocols/enums.def\n");
      return 0;
    } else {
      std::fprintf(stderr, "gen_dbc: unknown argument '%s' (try --help)\n", argv[i]);
      return 2;
    }
  }
  if (const std::string problem = orni::tools::dbc_problem(); !problem.empty()) {
    std::fprintf(stderr, "gen_dbc: catalogue cannot be written as DBC: %s\n", problem.c_str());
    return 1;
  }
  const std::string text = what == What::markdown ? orni::tools::markdown_text()
                           : what == What::enums  ? orni::tools::markdown_enums_text()
                                                  : orni::tools::dbc_text();
  if (std::fwrite(text.data(), 1, text.size(), stdout) != text.size() || std::fflush(stdout) != 0) {
    std::fprintf(stderr, "gen_dbc: cannot write the output\n");
    return 1;
  }
  return 0;
}
