// The DBC generated from the catalogue, and the committed protocols/rig.dbc, read back by a small
// independent parser and compared with the codec's tables. (That the committed file is byte for
// byte what gen_dbc prints is the CTest test dbc_matches_catalogue.)
#include <gtest/gtest.h>

#include <cstdint>
#include <fstream>
#include <map>
#include <utility>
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

// A VAL_ line: the named values of one signal.
struct ValueTable {
  unsigned id = 0;
  std::string signal;
  std::vector<std::pair<long long, std::string>> values;
};

struct Dbc {
  std::vector<std::string> nodes;
  std::vector<Message> messages;
  std::vector<ValueTable> value_tables;
  std::vector<std::string> errors;  // lines the parser did not understand
};

Dbc parse(const std::string& text) {
  static const std::regex bo(R"re(^BO_ (\d+) (\w+): (\d+) (\w+)$)re");
  static const std::regex sg(
      R"re(^ SG_ (\w+) : (\d+)\|(\d+)@1([+-]) \(([^)]*)\) \[(-?\d+)\|(-?\d+)\] "([^"]*)" (\w+)$)re");
  static const std::regex cm_bo(R"re(^CM_ BO_ (\d+) "([^"]*)";$)re");
  static const std::regex cm_sg(R"re(^CM_ SG_ (\d+) (\w+) "([^"]*)";$)re");
  static const std::regex bu(R"re(^BU_:((?: \w+)*)$)re");
  static const std::regex val(R"re(^VAL_ (\d+) (\w+)((?: -?\d+ "[^"]*")*) ;$)re");
  static const std::regex val_item(R"re( (-?\d+) "([^"]*)")re");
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
    } else if (std::regex_match(line, mt, val)) {
      ValueTable t;
      t.id = static_cast<unsigned>(std::stoul(mt[1]));
      t.signal = mt[2];
      const std::string items = mt[3];
      for (std::sregex_iterator it(items.begin(), items.end(), val_item), end; it != end; ++it)
        t.values.emplace_back(std::stoll((*it)[1]), (*it)[2]);
      d.value_tables.push_back(t);
    } else if (line.rfind("CM_ \"", 0) == 0 || line.rfind("CM_ BU_ ", 0) == 0) {
      continue;  // file and node comments
    } else {
      d.errors.push_back(line);
    }
  }
  return d;
}

// What a strict DBC loader (cantools' strict mode, say) refuses, one line each: a VAL_ that names
// no message or no signal of it, a value outside its signal's range, a value or name twice in a
// table, two tables for one signal; messages with the same id or name, a signal twice in a
// message, signals whose bits overlap or lie past the message's length.
std::vector<std::string> strict_problems(const Dbc& d) {
  std::vector<std::string> p;
  std::map<unsigned, const Message*> by_id;
  std::map<std::string, int> names;
  for (const Message& m : d.messages) {
    if (!by_id.emplace(m.id, &m).second) p.push_back("message id " + std::to_string(m.id) + " twice");
    if (names[m.name]++ > 0) p.push_back("message name " + m.name + " twice");
    std::vector<int> owner(64, -1);
    std::map<std::string, int> signal_names;
    for (std::size_t i = 0; i < m.signals.size(); ++i) {
      const Signal& s = m.signals[i];
      if (signal_names[s.name]++ > 0) p.push_back(m.name + "." + s.name + " twice");
      for (int b = s.start; b < s.start + s.bits; ++b) {
        if (b >= 8 * m.dlc) {
          p.push_back(m.name + "." + s.name + " past the message's " + std::to_string(m.dlc) + " bytes");
          break;
        }
        if (owner[b] >= 0) {
          p.push_back(m.name + "." + s.name + " overlaps " + m.name + "." + m.signals[owner[b]].name);
          break;
        }
        owner[b] = static_cast<int>(i);
      }
    }
  }
  std::map<std::pair<unsigned, std::string>, int> tables;
  for (const ValueTable& t : d.value_tables) {
    const std::string where = "VAL_ " + std::to_string(t.id) + " " + t.signal;
    if (tables[{t.id, t.signal}]++ > 0) p.push_back(where + ": a second table for the signal");
    const auto m = by_id.find(t.id);
    if (m == by_id.end()) {
      p.push_back(where + ": no such message");
      continue;
    }
    const Signal* s = nullptr;
    for (const Signal& c : m->second->signals)
      if (c.name == t.signal) s = &c;
    if (s == nullptr) {
      p.push_back(where + ": no such signal in " + m->second->name);
      continue;
    }
    std::map<long long, int> values;
    std::map<std::string, int> texts;
    for (const auto& [v, text] : t.values) {
      if (v < s->min || v > s->max) p.push_back(where + ": " + std::to_string(v) + " outside the signal's range");
      if (values[v]++ > 0) p.push_back(where + ": value " + std::to_string(v) + " twice");
      if (texts[text]++ > 0) p.push_back(where + ": name \"" + text + "\" twice");
    }
  }
  return p;
}

// The VAL_ tables the catalogue gives (enums.def's signal values), in its order.
std::vector<ValueTable> catalogue_value_tables() {
  std::vector<ValueTable> r;
  std::size_t n = 0;
  const MessageInfo* cat = proto::all_messages(n);
  for (const tools::SignalValues& sv : tools::signal_values()) {
    ValueTable t;
    for (std::size_t i = 0; i < n; ++i)
      if (std::string(cat[i].name) == sv.message) t.id = cat[i].id;
    t.signal = sv.field;
    for (const tools::EnumValue& v : sv.type->values) t.values.emplace_back(v.value, v.text);
    r.push_back(t);
  }
  return r;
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
  const std::vector<ValueTable> want = catalogue_value_tables();
  ASSERT_EQ(d.value_tables.size(), want.size());
  for (std::size_t i = 0; i < want.size(); ++i) {
    SCOPED_TRACE("VAL_ " + want[i].signal);
    EXPECT_EQ(d.value_tables[i].id, want[i].id);
    EXPECT_EQ(d.value_tables[i].signal, want[i].signal);
    EXPECT_EQ(d.value_tables[i].values, want[i].values);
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

// proto::to_string of a raw value of the enumeration named `type` (a flag: its bit number).
std::string text_of(const std::string& type, long long v) {
  using namespace proto;
  const auto u8 = [](long long x) { return static_cast<std::uint8_t>(x); };
  if (type == "State") return to_string(static_cast<State>(u8(v)));
  if (type == "ControlOp") return to_string(static_cast<ControlOp>(u8(v)));
  if (type == "FaultCode") return to_string(static_cast<FaultCode>(u8(v)));
  if (type == "Reject") return to_string(static_cast<Reject>(u8(v)));
  if (type == "ConfigKey") return to_string(static_cast<ConfigKey>(u8(v)));
  if (type == "EventCode") return to_string(static_cast<EventCode>(u8(v)));
  if (type == "Phase") return to_string(static_cast<Phase>(u8(v)));
  if (type == "ClockSource") return to_string(static_cast<ClockSource>(u8(v)));
  if (type == "ClockVerdict") return to_string(static_cast<ClockVerdict>(u8(v)));
  if (type == "StatusFlag") return to_string(static_cast<StatusFlag>(u8(1LL << v)));
  return "no to_string for " + type;
}

TEST(Enums, ToStringIsTheCatalogueName) {
  ASSERT_EQ(tools::enums().size(), 10u);
  for (const tools::EnumInfo& e : tools::enums())
    for (const tools::EnumValue& v : e.values)
      EXPECT_EQ(text_of(e.type, v.value), v.text) << e.type << "::" << v.name;
  // Journals hold these names: they are the enumerators', Reject's in kebab-case.
  EXPECT_STREQ(proto::to_string(proto::FaultCode::over_force), "over_force");
  EXPECT_STREQ(proto::to_string(proto::State::running), "running");
  EXPECT_STREQ(proto::to_string(proto::Reject::out_of_range), "out-of-range");
  EXPECT_STREQ(proto::to_string(proto::ControlOp::clear_fault), "clear_fault");
  // What `orni rig status` prints of the board's clock (tests/rig/test_diagnostics.cpp too).
  EXPECT_STREQ(proto::to_string(proto::ClockSource::hse_pll), "PLL from HSE");
  EXPECT_STREQ(proto::to_string(proto::ClockVerdict::mismatch), "MISMATCH (fault clock_mismatch)");
  // Not an enumerator: the enum's fallback.
  EXPECT_STREQ(proto::to_string(static_cast<proto::FaultCode>(9)), "unknown");
  EXPECT_STREQ(proto::to_string(static_cast<proto::StatusFlag>(3)), "unknown");
  EXPECT_STREQ(proto::to_string(static_cast<proto::Reject>(20)), "invalid");
  EXPECT_EQ(proto::flag(proto::StatusFlag::estop_held), 128);
  EXPECT_EQ(proto::flag(proto::StatusFlag::limits_valid), 1);
}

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

TEST(Dbc, CommittedFileLoadsStrictly) {
  const Dbc d = parse(read_file(std::string(ORNI_SOURCE_DIR) + "/protocols/rig.dbc"));
  EXPECT_TRUE(d.errors.empty()) << d.errors.front();
  EXPECT_EQ(strict_problems(d), std::vector<std::string>{});
  // The names CAN tools show for state and fault code.
  bool state = false, fault_code = false;
  for (const ValueTable& t : d.value_tables) {
    if (t.id == 0x110 && t.signal == "state") {
      state = true;
      EXPECT_EQ(t.values, (std::vector<std::pair<long long, std::string>>{
                              {0, "idle"}, {1, "armed"}, {2, "running"}, {3, "fault"}}));
    }
    if (t.id == 0x110 && t.signal == "fault_code") {
      fault_code = true;
      ASSERT_EQ(t.values.size(), 9u);
      EXPECT_EQ(t.values[4], (std::pair<long long, std::string>{4, "over_force"}));
    }
  }
  EXPECT_TRUE(state);
  EXPECT_TRUE(fault_code);
}

TEST(Dbc, StrictCheckRefusesEachBreak) {
  // One message of two signals; each case adds one flaw and must be refused for it alone.
  const std::string base =
      "BU_: Host Rig\nBO_ 272 status: 2 Rig\n SG_ state : 0|8@1+ (1,0) [0|3] \"\" Host\n"
      " SG_ code : 8|8@1+ (1,0) [0|255] \"\" Host\n";
  ASSERT_EQ(strict_problems(parse(base + "VAL_ 272 state 0 \"idle\" 3 \"fault\" ;\n")),
            std::vector<std::string>{});
  const std::pair<std::string, std::string> cases[] = {
      {"VAL_ 273 state 0 \"idle\" ;\n", "VAL_ 273 state: no such message"},
      {"VAL_ 272 mode 0 \"idle\" ;\n", "VAL_ 272 mode: no such signal in status"},
      {"VAL_ 272 state 0 \"idle\" 4 \"beyond\" ;\n", "VAL_ 272 state: 4 outside the signal's range"},
      {"VAL_ 272 state 0 \"idle\" 0 \"again\" ;\n", "VAL_ 272 state: value 0 twice"},
      {"VAL_ 272 state 0 \"idle\" 1 \"idle\" ;\n", "VAL_ 272 state: name \"idle\" twice"},
      {"VAL_ 272 state 0 \"idle\" ;\nVAL_ 272 state 1 \"armed\" ;\n",
       "VAL_ 272 state: a second table for the signal"},
  };
  for (const auto& [extra, why] : cases) {
    const Dbc d = parse(base + extra);
    EXPECT_TRUE(d.errors.empty()) << extra;
    EXPECT_EQ(strict_problems(d), std::vector<std::string>{why}) << extra;
  }
  const Dbc overlap = parse("BO_ 16 estop: 2 Host\n SG_ a : 0|9@1+ (1,0) [0|511] \"\" Rig\n"
                            " SG_ b : 8|8@1+ (1,0) [0|255] \"\" Rig\n");
  EXPECT_EQ(strict_problems(overlap), std::vector<std::string>{"estop.b overlaps estop.a"});
  const Dbc past = parse("BO_ 16 estop: 1 Host\n SG_ a : 4|8@1+ (1,0) [0|255] \"\" Rig\n");
  EXPECT_EQ(strict_problems(past), std::vector<std::string>{"estop.a past the message's 1 bytes"});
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

TEST(Markdown, EnumerationTables) {
  const std::string md = tools::markdown_enums_text();
  EXPECT_EQ(md.rfind(std::string(tools::kEnumsBegin), 0), 0u);
  EXPECT_NE(md.find(std::string(tools::kEnumsEnd) + "\n"), std::string::npos);
  EXPECT_TRUE(has_line(md, "| 3 | `fault` | a fault is latched; only a `control` `clear_fault` leaves it |"));
  EXPECT_TRUE(has_line(md, "| 0 | `none` | |"));
  EXPECT_TRUE(has_line(md, "| 12 | `force_limit_mN` | axis | over-force trip when \\|force\\| exceeds it |"));
  EXPECT_TRUE(has_line(md, "| 7 | `estop_held` | the e-stop holds the rig: demanded, or released less "
                           "than the debounce time ago (20 ms of steps, `fw::kEstopDebounceUs`; from "
                           "start-up too); arm and clear are refused (`faulted`) |"));
  for (const tools::EnumInfo& e : tools::enums())
    EXPECT_TRUE(has_line(md, std::string("### ") + e.title + " (" + e.used_in + ")")) << e.type;
}

TEST(Markdown, CommittedDocHoldsTheGeneratedBlock) {
  const std::string path = std::string(ORNI_SOURCE_DIR) + "/docs/protocol.md";
  const std::string doc = read_file(path);
  EXPECT_NE(doc.find(tools::markdown_text()), std::string::npos)
      << path << " does not hold gen_dbc --markdown's output; regenerate with the regen_dbc target";
  EXPECT_NE(doc.find(tools::markdown_enums_text()), std::string::npos)
      << path << " does not hold gen_dbc --enums' output; regenerate with the regen_dbc target";
}

}  // namespace
}  // namespace orni
