#include "evolve/repertoire.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <functional>
#include <limits>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

namespace orni::evolve {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

Repertoire sample() {
  Repertoire r;
  r.pattern = PatternKind::sine;
  r.spec.names = {"flap_hz", "stroke", "phase"};
  r.spec.bins = {4, 3, 2};
  r.spec.lo = {0.25, 0.0, -3.141592653589793};
  r.spec.hi = {4.0, 1000.0, 3.141592653589793};
  // Given out of order: the file is row-major whatever the order in memory.
  Elite b{{3, 2, 1}, {1.0, 0.7, 0.5}, Genome{{0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 1.0 / 3.0}}, 2.5};
  Elite a{{0, 1, 0}, {0.1, 1.0 / 3.0 + 1e-12, 0.0},
          Genome{{-1, 1, 0.123456789012345678, 1e-300, -0.0, 0.7, 2.75}}, -0.125};
  r.elites = {b, a};
  r.evaluations = 1234;
  r.source = "preset direct-sine, limits bench.json, table-policy scale, flight.score=stand";
  return r;
}

class RepertoireFile : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "orni_repertoire_XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
    path_ = (dir_ / "repertoire.json").string();
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  std::string slurp() const {
    std::ifstream in(path_, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  void write(const std::string& text) const {
    std::ofstream out(path_, std::ios::binary | std::ios::trunc);
    out << text;
  }
  // The saved sample, edited as JSON by `edit`.
  void write_edited(const std::function<void(json&)>& edit) {
    save_repertoire(path_, sample());
    json j = json::parse(slurp());
    edit(j);
    write(j.dump(1));
  }
  // The saved sample with `from` replaced by `to` in its text (which must occur exactly once):
  // for what JSON itself cannot hold.
  void write_text_edited(const std::string& from, const std::string& to) {
    save_repertoire(path_, sample());
    std::string text = slurp();
    const auto at = text.find(from);
    ASSERT_NE(at, std::string::npos) << from;
    ASSERT_EQ(text.find(from, at + 1), std::string::npos) << from << " occurs twice";
    text.replace(at, from.size(), to);
    write(text);
  }
  // The one-line error load() throws.
  std::string load_error() const {
    try {
      (void)load_repertoire(path_);
    } catch (const std::runtime_error& e) {
      return e.what();
    }
    return "(no error)";
  }
  void expect_error(const std::string& fragment) const {
    const std::string what = load_error();
    EXPECT_NE(what.find("repertoire " + path_ + ": "), std::string::npos) << what;
    EXPECT_NE(what.find(fragment), std::string::npos) << what;
    EXPECT_EQ(what.find('\n'), std::string::npos) << what;
  }
  fs::path dir_;
  std::string path_;
};

TEST_F(RepertoireFile, RoundTripsEveryFieldBitForBit) {
  const Repertoire r = sample();
  save_repertoire(path_, r);
  const Repertoire back = load_repertoire(path_);
  EXPECT_EQ(back.pattern, r.pattern);
  EXPECT_EQ(back.spec.names, r.spec.names);
  EXPECT_EQ(back.spec.bins, r.spec.bins);
  EXPECT_EQ(back.spec.lo, r.spec.lo);
  EXPECT_EQ(back.spec.hi, r.spec.hi);
  EXPECT_EQ(back.evaluations, 1234);
  EXPECT_EQ(back.source, r.source);
  ASSERT_EQ(back.elites.size(), 2u);
  // Row-major order: (0,1,0) before (3,2,1).
  const Elite& a = r.elites[1];
  const Elite& b = r.elites[0];
  for (const auto& [got, want] : {std::pair{back.elites[0], a}, std::pair{back.elites[1], b}}) {
    EXPECT_EQ(got.cell, want.cell);
    EXPECT_EQ(got.descriptor, want.descriptor);  // exact: shortest round-trip digits
    EXPECT_EQ(got.genome.genes, want.genome.genes);
    EXPECT_EQ(got.fitness, want.fitness);
  }
  EXPECT_TRUE(std::signbit(back.elites[0].genome.genes[4])) << "-0.0 kept its sign";
  // Saving what was loaded gives the same bytes.
  const std::string first = slurp();
  save_repertoire(path_, back);
  EXPECT_EQ(slurp(), first);
}

TEST_F(RepertoireFile, AnEmptyRepertoireRoundTrips) {
  Repertoire r = sample();
  r.elites.clear();
  save_repertoire(path_, r);
  EXPECT_TRUE(load_repertoire(path_).elites.empty());
}

TEST_F(RepertoireFile, CellHelpers) {
  const RepertoireSpec s = sample().spec;
  EXPECT_EQ(cell_count(s), 24u);
  EXPECT_EQ(cell_index(s, {0, 0, 0}), 0u);
  EXPECT_EQ(cell_index(s, {0, 0, 1}), 1u);
  EXPECT_EQ(cell_index(s, {0, 1, 0}), 2u);
  EXPECT_EQ(cell_index(s, {1, 0, 0}), 6u);
  EXPECT_EQ(cell_index(s, {3, 2, 1}), 23u);
  EXPECT_EQ(bin_of(0.0, 4), 0);
  EXPECT_EQ(bin_of(0.2499, 4), 0);
  EXPECT_EQ(bin_of(0.25, 4), 1);
  EXPECT_EQ(bin_of(0.99, 4), 3);
  EXPECT_EQ(bin_of(1.0, 4), 3);
  EXPECT_EQ(bin_of(-0.5, 4), 0);
  EXPECT_EQ(bin_of(1.5, 4), 3);
}

TEST_F(RepertoireFile, MissingFile) { expect_error("cannot be opened"); }

TEST_F(RepertoireFile, ADirectoryIsNotARegularFile) {
  fs::create_directory(path_);
  expect_error("is not a regular file");
}

TEST_F(RepertoireFile, NotJson) {
  write("{\"format\": \"orni-repertoire\", ");
  expect_error("is not valid JSON");
}

TEST_F(RepertoireFile, NotAnObject) {
  write("[1, 2]");
  expect_error("the file is not a JSON object");
}

TEST_F(RepertoireFile, WrongFormatOrVersion) {
  write_edited([](json& j) { j["format"] = "orni-genome"; });
  expect_error("\"format\" is not \"orni-repertoire\"");
  write_edited([](json& j) { j["version"] = 2; });
  expect_error("\"version\" is not 1");
}

TEST_F(RepertoireFile, MissingField) {
  write_edited([](json& j) { j.erase("elites"); });
  expect_error("the file has no \"elites\"");
  write_edited([](json& j) { j["elites"][1].erase("fitness"); });
  expect_error("elite 1 has no \"fitness\"");
  write_edited([](json& j) { j["spec"].erase("bins"); });
  expect_error("\"spec\" has no \"bins\"");
}

TEST_F(RepertoireFile, MistypedField) {
  write_edited([](json& j) { j["pattern"] = 7; });
  expect_error("\"pattern\" is not a string");
  write_edited([](json& j) { j["pattern"] = "zigzag"; });
  expect_error("\"pattern\" \"zigzag\" is not sine or bezier");
  write_edited([](json& j) { j["evaluations"] = "many"; });
  expect_error("\"evaluations\" is not a count");
  write_edited([](json& j) { j["evaluations"] = -1; });
  expect_error("\"evaluations\" is not a count");
  write_edited([](json& j) { j["elites"][1]["fitness"] = "high"; });
  expect_error("elite 1: fitness is not a number");
  write_edited([](json& j) { j["elites"][0]["fitness"] = true; });
  expect_error("elite 0: fitness is not a number");
  write_edited([](json& j) { j["elites"][0]["cell"][1] = 1.5; });
  expect_error("elite 0: cell holds something that is not an integer");
  write_edited([](json& j) { j["spec"]["names"][2] = 3; });
  expect_error("spec.names holds something that is not a string");
  write_edited([](json& j) { j["elites"] = json::object(); });
  expect_error("\"elites\" is not an array");
}

TEST_F(RepertoireFile, CellOutOfTheGrid) {
  write_edited([](json& j) { j["elites"][1]["cell"][0] = 4; });
  expect_error("elite 1: cell index 4 of flap_hz is outside the grid (0..3)");
  write_edited([](json& j) { j["elites"][0]["cell"][1] = -1; });
  expect_error("elite 0: cell index -1 of stroke is outside the grid (0..2)");
  write_edited([](json& j) { j["elites"][0]["cell"].erase(2); });
  expect_error("elite 0: has 2 cell indices, not 3");
}

TEST_F(RepertoireFile, CellGivenTwice) {
  Repertoire r = sample();
  r.elites.push_back(r.elites[0]);
  r.elites.back().fitness = 1.0;
  EXPECT_THROW(save_repertoire(path_, r), std::runtime_error) << "save() refuses it too";
  write_edited([](json& j) { j["elites"].push_back(j["elites"][1]); });
  expect_error("elite 2: cell (3,2,1) is given twice");
}

TEST_F(RepertoireFile, DescriptorOutsideTheUnitInterval) {
  write_edited([](json& j) { j["elites"][1]["descriptor"][1] = 1.25; });
  expect_error("elite 1: descriptor stroke = 1.25 is outside [0, 1]");
  write_edited([](json& j) { j["elites"][1]["descriptor"][1] = -0.5; });
  expect_error("elite 1: descriptor stroke = -0.5 is outside [0, 1]");
}

TEST_F(RepertoireFile, DescriptorNotInItsCell) {
  write_edited([](json& j) { j["elites"][1]["descriptor"][1] = 0.2; });
  expect_error("elite 1: descriptor stroke = 0.20000000000000001 is not in its cell's bin 2");
}

TEST_F(RepertoireFile, GenomeOfTheWrongGeneCount) {
  write_edited([](json& j) { j["elites"][0]["genome"].push_back(0.5); });
  expect_error("elite 0: genome: ");
  EXPECT_NE(load_error().find("8"), std::string::npos) << load_error();
  // A sine repertoire's 7 genes are not a Bezier genome's 31.
  write_edited([](json& j) { j["pattern"] = "bezier"; });
  expect_error("elite 0: genome: ");
  EXPECT_NE(load_error().find("31"), std::string::npos) << load_error();
}

TEST_F(RepertoireFile, NonFiniteNumbers) {
  // JSON has no NaN or infinity: a writer that had one wrote null, or an overflowing literal.
  write_edited([](json& j) { j["elites"][1]["fitness"] = nullptr; });
  expect_error("elite 1: fitness is not finite (null)");
  write_edited([](json& j) { j["elites"][0]["genome"][6] = nullptr; });
  expect_error("elite 0: genome holds a non-finite number (null)");
  write_edited([](json& j) { j["spec"]["hi"][1] = nullptr; });
  expect_error("spec.hi holds a non-finite number (null)");
  // An overflowing literal is refused by the parser.
  write_text_edited("\"fitness\": 2.5", "\"fitness\": 1e999");
  expect_error("holds a non-finite number (a literal too large for a double)");
}

TEST_F(RepertoireFile, BadSpec) {
  write_edited([](json& j) { j["spec"]["bins"][0] = 0; });
  expect_error("descriptor 0 (flap_hz) has 0 bins");
  write_edited([](json& j) { j["spec"]["hi"][1] = 0.0; });
  expect_error("descriptor 1 (stroke) has lo >= hi");
  write_edited([](json& j) { j["spec"]["names"][2] = "stroke"; });
  expect_error("descriptor 2 repeats the name \"stroke\"");
  write_edited([](json& j) { j["spec"]["bins"].erase(0); });
  expect_error("the spec's names, bins, lo and hi differ in length");
  write_edited([](json& j) {
    for (const char* k : {"names", "bins", "lo", "hi"}) j["spec"][k] = json::array();
    j["elites"] = json::array();
  });
  expect_error("the spec has no descriptors");
}

TEST_F(RepertoireFile, SaveRefusesABadRepertoireAndKeepsTheOldFile) {
  save_repertoire(path_, sample());
  const std::string before = slurp();
  Repertoire bad = sample();
  bad.elites[0].fitness = std::numeric_limits<double>::quiet_NaN();
  try {
    save_repertoire(path_, bad);
    ADD_FAILURE() << "saved a NaN fitness";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("not written: elite 0: fitness is not finite"),
              std::string::npos)
        << e.what();
  }
  EXPECT_EQ(slurp(), before);
  EXPECT_EQ(std::distance(fs::directory_iterator(dir_), fs::directory_iterator()), 1)
      << "a temporary was left behind";
}

}  // namespace
}  // namespace orni::evolve
