// The fault table (firmware/faults.hpp) against docs/firmware.md's table of faults: the docs say
// what each fault does to the outputs, the core does what the table says (test_safety and
// test_estop break each one), so the two must name the same action for every code.
#include <gtest/gtest.h>

#include <fstream>
#include <map>
#include <regex>
#include <sstream>
#include <string>

#include "firmware/faults.hpp"

namespace orni::fw {
namespace {

const char* action_name(FaultAction a) {
  switch (a) {
    case FaultAction::none: return "none";
    case FaultAction::park: return "park";
    case FaultAction::cut: return "cut";
  }
  return "?";
}

TEST(FaultTable, OneRulePerCodeAsTheDocsSay) {
  std::ifstream in(std::string(ORNI_SOURCE_DIR) + "/docs/firmware.md");
  ASSERT_TRUE(in) << "docs/firmware.md";
  std::stringstream text;
  text << in.rdbuf();
  // "| `watchdog` | **park** | ..." rows of the table under "Faults and the outputs".
  static const std::regex row(R"re(^\| `(\w+)` \| \*\*(cut|park)\*\*)re");
  std::map<std::string, std::string> documented;
  for (std::string line; std::getline(text, line);) {
    std::smatch m;
    if (std::regex_search(line, m, row)) documented[m[1]] = m[2];
  }
  ASSERT_EQ(documented.size(), kFaultRuleCount - 1) << "a row per fault code but none";
  for (const FaultRule& r : kFaultRules) {
    if (r.code == proto::FaultCode::none) {
      EXPECT_EQ(r.action, FaultAction::none);
      continue;
    }
    const std::string name = proto::to_string(r.code);
    ASSERT_EQ(documented.count(name), 1u) << name << " has no row in docs/firmware.md";
    EXPECT_EQ(documented[name], action_name(r.action)) << name;
  }
  // Only a fault nothing can fix is never cleared; those cut.
  for (const FaultRule& r : kFaultRules) {
    if (r.clear == FaultClear::never) {
      EXPECT_EQ(r.action, FaultAction::cut) << proto::to_string(r.code);
    }
  }
  EXPECT_EQ(fault_rule(static_cast<proto::FaultCode>(200)).action, FaultAction::cut);
  EXPECT_EQ(fault_rule(static_cast<proto::FaultCode>(200)).clear, FaultClear::never);
}

}  // namespace
}  // namespace orni::fw
