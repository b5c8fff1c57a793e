#include "evolve/genome.hpp"

#include <gtest/gtest.h>

#include <limits>

namespace orni::evolve {
namespace {

TEST(Validate, AcceptsGenesInsideAndOnTheBounds) {
  EXPECT_EQ(validate(Genome{{-1.0, 0.0, 1.0, 0.25, -0.999}}, 5), "");
  EXPECT_EQ(validate(Genome{}, 0), "");
}

TEST(Validate, RejectsWrongCount) {
  EXPECT_EQ(validate(Genome{{0, 0, 0, 0, 0}}, 7), "genome has 5 genes, pattern needs 7");
  EXPECT_EQ(validate(Genome{{0}}, 31), "genome has 1 gene, pattern needs 31");
  EXPECT_EQ(validate(Genome{}, 7), "genome has 0 genes, pattern needs 7");
}

TEST(Validate, RejectsGeneJustOutsideRange) {
  EXPECT_EQ(validate(Genome{{0, 0, 0, 1.0000001}}, 4), "gene 3 is 1.0000001, outside [-1, 1]");
  EXPECT_EQ(validate(Genome{{-1.5, 0}}, 2), "gene 0 is -1.5, outside [-1, 1]");
}

TEST(Validate, RejectsNonFinite) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_EQ(validate(Genome{{0, 0, nan}}, 3), "gene 2 is not finite");
  EXPECT_EQ(validate(Genome{{inf, 0, 0}}, 3), "gene 0 is not finite");
  EXPECT_EQ(validate(Genome{{0, -inf, 0}}, 3), "gene 1 is not finite");
}

TEST(Validate, NamesTheFirstOffendingGene) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(validate(Genome{{0, 2.0, nan}}, 3), "gene 1 is 2, outside [-1, 1]");
}

}  // namespace
}  // namespace orni::evolve
