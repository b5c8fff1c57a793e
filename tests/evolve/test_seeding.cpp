// Seeding from an earlier run's journal: the best ok genomes of its last complete generation.
#include <gtest/gtest.h>
#include <stdlib.h>

#include <filesystem>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "evolve/journal.hpp"
#include "evolve/seeding.hpp"

namespace orni::evolve {
namespace {

namespace fs = std::filesystem;

class SeedingTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "orni_seeding_XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  std::string file(const std::string& name) const { return (dir_ / name).string(); }
  fs::path dir_;
};

Individual individual(std::int64_t id, int generation, double gene) {
  Individual ind;
  ind.id = id;
  ind.generation = generation;
  ind.slot = static_cast<int>(id % 10);
  ind.genome.genes = {gene, 0.5, 0.25};
  return ind;
}

Result result(double fitness, bool ok) {
  Result r;
  r.fitness = fitness;
  r.ok = ok;
  r.outcome = ok ? "completed" : "exploded";
  return r;
}

TEST_F(SeedingTest, TheBestOkGenomesOfTheLastCompleteGenerationBestFirst) {
  Journal j = Journal::create(file("run.db"), {{"preset", "direct-sine"}}, 1);
  j.add_generation(std::vector<Individual>{individual(0, 0, 0.0), individual(1, 0, 0.1),
                                           individual(2, 0, 0.2), individual(3, 0, 0.3)});
  const std::vector<std::pair<std::int64_t, Result>> g0 = {
      {0, result(1, true)}, {1, result(5, true)}, {2, result(9, false)}, {3, result(3, true)}};
  j.record_results(g0, 0);
  j.complete_generation(0);
  // Generation 1 is not complete: its better genome is not a seed.
  j.add_generation(std::vector<Individual>{individual(10, 1, 1.0)});
  const std::vector<std::pair<std::int64_t, Result>> g1 = {{10, result(100, true)}};
  j.record_results(g1, 0);

  const auto two = best_of_last_generation(j, 2, PatternKind::sine);
  ASSERT_EQ(two.size(), 2u);
  EXPECT_EQ(two[0].genes[0], 0.1);  // fitness 5
  EXPECT_EQ(two[1].genes[0], 0.3);  // fitness 3; the failed 9 is skipped
  EXPECT_EQ(best_of_last_generation(j, 10, PatternKind::sine).size(), 3u);
}

TEST_F(SeedingTest, AJournalWithoutACompleteGenerationIsRefusedNamingIt) {
  Journal j = Journal::create(file("run.db"), {{"preset", "direct-sine"}}, 1);
  j.add_generation(std::vector<Individual>{individual(0, 0, 0.0)});
  try {
    best_of_last_generation(j, 1, PatternKind::sine);
    FAIL() << "did not throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()), file("run.db") + " has no complete generation");
  }
}

}  // namespace
}  // namespace orni::evolve
