// The DBC generated from the catalogue, and the committed protocols/rig.dbc, read back by a small
// independent parser and compared with the codec's tables. (That the committed file is byte for
// byte what gen_dbc prints is the CTest test dbc_matches_catalogue.)
#include <gtest/gtest.h>

#include <cstdint>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "protocols/codec.hpp"
#include "tools/dbc.hpp"

namespace orni {
namespace {

using proto::FieldInfo;
using proto::MessageInfo;

struct Signal {
  std::string name;
  int start = 0, bits = 0;
  bool is_signed = false;
  std::string factor_offset;
  long long min = 0, max = 0;
  std::string unit, receiver, comment;
};

struct Message {
  unsigned id = 0;
  std::string name;
  int dlc = 0;
  std::string sender, comment;
  std::vector<Signal> signals;
};

struct Dbc {
  std::vector<std::string> nodes;
  std::vector<Message> messages;
  std::vector<std::string> errors;  // lines the parser did not understand
};

Dbc parse(const std::string& text) {
  static const std::regex bo(R"re(^BO_ (\d+) (\w+): (\d+) (\w+)$)re");
  static const std::regex sg(
      R"re(^ SG_ (\w+) : (\d+)\|(\d+)@1([+-]) \(([^)]*)\) \[(-?\d+)\|(-?\d+)\] "([^"]*)" (\w+)$)re");
  static const std::regex cm_bo(R"re(^CM_ BO_ (\d+) "([^"]*)";$)re");
  static const std::regex cm_sg(R"re(^CM_ SG_ (\d+) (\w+) "([^"]*)";$)re");
  static const std::regex bu(R"re(^BU_:((?: \w+)*)$)re");
  Dbc d;
  std::map<unsigned, std::size_t> by_id;
  std::istringstream in(text);
  std::string line;
  std::smatch mt;
  bool in_ns = false;
  while (std::getline(in, line)) {
    if (in_ns && !line.empty() && line[0] == '\t') continue;
    in_ns = false;
    if (line.empty() || line == "VERSION \"\"" || line == "BS_:") continue;
    if (line == "NS_ :") {
      in_ns = true;
    } else if (std::regex_match(line, mt, bu)) {
      std::istringstream names(mt[1].str());
      for (std::string n; names >> n;) d.nodes.push_back(n);
    } else if (std::regex_match(line, mt, bo)) {
      Message m;
      m.id = static_cast<unsigned>(std::stoul(mt[1]));
      m.name = mt[2];
      m.dlc = std::stoi(mt[3]);
      m.sender = mt[4];
      by_id[m.id] = d.messages.size();
      d.messages.push_back(m);
    } else if (std::regex_match(line, mt, sg)) {
      if (d.messages.empty()) {
        d.errors.push_back(line);
        continue;
      }
      Signal s;
      s.name = mt[1];
      s.start = std::stoi(mt[2]);
      s.bits = std::stoi(mt[3]);
      s.is_signed = mt[4] == "-";
      s.factor_offset = mt[5];
      s.min = std::stoll(mt[6]);
      s.max = std::stoll(mt[7]);
      s.unit = mt[8];
      s.receiver = mt[9];
      d.messages.back().signals.push_back(s);
    } else if (std::regex_match(line, mt, cm_bo)) {
      const auto it = by_id.find(static_cast<unsigned>(std::stoul(mt[1])));
      if (it == by_id.end()) {
        d.errors.push_back(line);
      } else {
        d.messages[it->second].comment = mt[2];
      }
    } else if (std::regex_match(line, mt, cm_sg)) {
      const auto it = by_id.find(static_cast<unsigned>(std::stoul(mt[1])));
      bool found = false;
      if (it != by_id.end())
        for (Signal& s : d.messages[it->second].signals)
          if (s.name == mt[2].str()) {
            s.comment = mt[3];
            found = true;
          }
      if (!found) d.errors.push_back(line);
    } else if (line.rfind("CM_ \"", 0) == 0 || line.rfind("CM_ BU_ ", 0) == 0) {
      continue;  // file and node comments
    } else {
      d.errors.push_back(line);
    }
  }
  return d;
}

void expect_matches_catalogue(const Dbc& d) {
  EXPECT_TRUE(d.errors.empty()) << "first unparsed line: " << (d.errors.empty() ? "" : d.errors[0]);
  EXPECT_EQ(d.nodes, (std::vector<std::string>{"Host", "Rig"}));
  std::size_t n = 0;
  const MessageInfo* cat = proto::all_messages(n);
  ASSERT_EQ(d.messages.size(), n);
  for (std::size_t i = 0; i < n; ++i) {
    const MessageInfo& c = cat[i];
    const Message& m = d.messages[i];
    SCOPED_TRACE(c.name);
    EXPECT_EQ(m.id, c.id);
    EXPECT_EQ(m.name, c.name);
    EXPECT_EQ(m.dlc, c.dlc);
    EXPECT_EQ(m.sender, c.from_host ? "Host" : "Rig");
    EXPECT_EQ(m.comment, c.comment);
    ASSERT_EQ(m.signals.size(), c.field_count);
    for (std::size_t j = 0; j < c.field_count; ++j) {
      const FieldInfo& f = c.fields[j];
      const Signal& s = m.signals[j];
      EXPECT_EQ(s.name, f.name);
      EXPECT_EQ(s.start, f.start_bit) << f.name;
      EXPECT_EQ(s.bits, f.bits) << f.name;
      EXPECT_EQ(s.is_signed, f.is_signed) << f.name;
      EXPECT_EQ(s.factor_offset, "1,0") << f.name;
      EXPECT_EQ(s.min, f.min) << f.name;
      EXPECT_EQ(s.max, f.max) << f.name;
      EXPECT_EQ(s.unit, tools::unit_of(f.name)) << f.name;
      EXPECT_EQ(s.receiver, c.from_host ? "Rig" : "Host") << f.name;
      EXPECT_EQ(s.comment, f.comment) << f.name;
    }
  }
}

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

bool has_line(const std::string& text, const std::string& line) {
  std::istringstream in(text);
  for (std::string l; std::getline(in, l);)
    if (l == line) return true;
  return false;
}

TEST(Dbc, CatalogueIsWritable) { EXPECT_EQ(tools::dbc_problem(), ""); }

TEST(Dbc, UnitsFromNameSuffixes) {
  EXPECT_EQ(tools::unit_of("force_z_mN"), "mN");
  EXPECT_EQ(tools::unit_of("pulse0_us"), "us");
  EXPECT_EQ(tools::unit_of("t_us"), "us");
  EXPECT_EQ(tools::unit_of("host_time_ms"), "ms");
  EXPECT_EQ(tools::unit_of("speed_us_per_s"), "us/s");
  EXPECT_EQ(tools::unit_of("rate_hz"), "Hz");
  EXPECT_EQ(tools::unit_of("crc32"), "");
  EXPECT_EQ(tools::unit_of("status"), "");   // ends in "us" but not "_us"
  EXPECT_EQ(tools::unit_of("_us"), "");      // a suffix alone is no name
  EXPECT_EQ(tools::unit_of("force_mn"), "");  // case matters
  EXPECT_EQ(tools::unit_of("per_s"), "");
}

TEST(Dbc, GeneratedTextHasHandWrittenLines) {
  const std::string t = tools::dbc_text();
  EXPECT_EQ(t.rfind("VERSION \"\"\n", 0), 0u);
  EXPECT_TRUE(has_line(t, "NS_ :"));
  EXPECT_TRUE(has_line(t, "\tCM_"));
  EXPECT_TRUE(has_line(t, "BS_:"));
  EXPECT_TRUE(has_line(t, "BU_: Host Rig"));
  EXPECT_TRUE(has_line(t, "BO_ 16 estop: 1 Host"));
  EXPECT_TRUE(has_line(t, " SG_ reason : 0|8@1+ (1,0) [0|255] \"\" Rig"));
  EXPECT_TRUE(has_line(t, "BO_ 256 heartbeat: 8 Host"));
  EXPECT_TRUE(has_line(t, " SG_ host_time_ms : 16|32@1+ (1,0) [0|4294967295] \"ms\" Rig"));
  EXPECT_TRUE(has_line(t, "BO_ 1024 loadcell: 8 Rig"));
  EXPECT_TRUE(has_line(t, " SG_ force_x_mN : 16|16@1- (1,0) [-32767|32767] \"mN\" Host"));
  EXPECT_TRUE(has_line(t, " SG_ speed_us_per_s : 24|16@1+ (1,0) [1|65535] \"us/s\" Rig"));
  EXPECT_TRUE(has_line(t, " SG_ value : 24|32@1- (1,0) [-2147483648|2147483647] \"\" Host"));
  EXPECT_TRUE(has_line(t, "CM_ BO_ 336 \"Move one channel to a position at a speed (calibration), "
                          "armed only\";"));
  EXPECT_TRUE(has_line(t, "CM_ SG_ 1040 t_us \"rig clock when it was taken (wraps)\";"));
  EXPECT_TRUE(has_line(t, "BO_ 560 diagnostics_get: 1 Host"));
  EXPECT_TRUE(has_line(t, " SG_ step_cycles_max : 8|24@1+ (1,0) [0|16777215] \"\" Host"));
  EXPECT_TRUE(has_line(t, " SG_ clock_hz : 24|32@1+ (1,0) [0|4294967295] \"Hz\" Host"));
  EXPECT_TRUE(has_line(t, " SG_ can_overruns : 48|16@1+ (1,0) [0|65535] \"\" Host"));
  EXPECT_EQ(t.back(), '\n');
}

TEST(Dbc, GeneratedTextMatchesCatalogue) { expect_matches_catalogue(parse(tools::dbc_text())); }

TEST(Dbc, CommittedFileMatchesCatalogue) {
  const std::string path = std::string(ORNI_SOURCE_DIR) + "/protocols/rig.dbc";
  const std::string text = read_file(path);
  ASSERT_FALSE(text.empty()) << path << " is missing; regenerate with the regen_dbc target";
  SCOPED_TRACE(path + " (regenerate with the regen_dbc target)");
  expect_matches_catalogue(parse(text));
}

TEST(Dbc, ParserRejectsWhatItDoesNotKnow) {
  // The parser above is the oracle; make sure it does not wave through a broken line.
  const Dbc d = parse("BU_: Host Rig\nBO_ 16 estop: 1 Host\n SG_ reason : 0|8@1+ (1,0) [0|255] Rig\n");
  EXPECT_EQ(d.errors.size(), 1u);
  const Dbc e = parse("BO_ 16 estop: 1 Host\n SG_ reason : 0|8@0+ (1,0) [0|255] \"\" Rig\n");
  EXPECT_EQ(e.errors.size(), 1u);  // big-endian (@0) is not what we write
}

TEST(Markdown, TableRowsAndSections) {
  const std::string md = tools::markdown_text();
  EXPECT_EQ(md.rfind(std::string(tools::kMarkdownBegin), 0), 0u);
  EXPECT_NE(md.find(std::string(tools::kMarkdownEnd) + "\n"), std::string::npos);
  EXPECT_TRUE(has_line(md, "| 0x100 | [`heartbeat`](#heartbeat) | 8 | host → rig | Host heartbeat; "
                           "the rig parks and latches a fault when they stop |"));
  EXPECT_TRUE(has_line(md, "| `force_x_mN` | 16 | 16 | i16 | -32767 .. 32767 | mN | force along x |"));
  std::size_t n = 0;
  const MessageInfo* cat = proto::all_messages(n);
  for (std::size_t i = 0; i < n; ++i)
    EXPECT_TRUE(has_line(md, std::string("### ") + cat[i].name)) << cat[i].name;
}

TEST(Markdown, CommittedDocHoldsTheGeneratedBlock) {
  const std::string path = std::string(ORNI_SOURCE_DIR) + "/docs/protocol.md";
  const std::string doc = read_file(path);
  EXPECT_NE(doc.find(tools::markdown_text()), std::string::npos)
      << path << " does not hold gen_dbc --markdown's output; regenerate with the regen_dbc target";
}

}  // namespace
}  // namespace orni
