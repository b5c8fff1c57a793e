#include "evolve/genome.hpp"

#include <gtest/gtest.h>

#include <limits>

namespace orni::evolve {
namespace {

constexpr double kUnit = 1.0;  // the cable models' gene limit

TEST(Validate, AcceptsGenesInsideAndOnTheBounds) {
  EXPECT_EQ(validate(Genome{{-1.0, 0.0, 1.0, 0.25, -0.999}}, 5, kUnit), "");
  EXPECT_EQ(validate(Genome{}, 0, kUnit), "");
  EXPECT_EQ(validate(Genome{{-3.0, 0.0, 3.0}}, 3, 3.0), "");
}

TEST(Validate, RejectsWrongCount) {
  EXPECT_EQ(validate(Genome{{0, 0, 0, 0, 0}}, 7), "genome has 5 genes, pattern needs 7");
  EXPECT_EQ(validate(Genome{{0}}, 31), "genome has 1 gene, pattern needs 31");
  EXPECT_EQ(validate(Genome{}, 7), "genome has 0 genes, pattern needs 7");
}

TEST(Validate, RejectsGeneJustOutsideTheLimit) {
  EXPECT_EQ(validate(Genome{{0, 0, 0, 1.0000001}}, 4, kUnit),
            "gene 3 is 1.0000001, outside [-1, 1]");
  EXPECT_EQ(validate(Genome{{-1.5, 0}}, 2, kUnit), "gene 0 is -1.5, outside [-1, 1]");
  EXPECT_EQ(validate(Genome{{0, 2.5}}, 2, 2.0), "gene 1 is 2.5, outside [-2, 2]");
}

// The direct model's genes are not limited (paper 2.2.2): any finite gene, which is also what
// the default checks (count and finiteness, which every model requires).
TEST(Validate, NoLimitAcceptsAnyFiniteGene) {
  const double big = std::numeric_limits<double>::max();
  const Genome g{{-1.5, 2.0, 3.7, -1e6, big, -big, 0.0}};
  EXPECT_EQ(validate(g, 7, kNoGeneLimit), "");
  EXPECT_EQ(validate(g, 7), "");
  EXPECT_EQ(validate(g, 7, kUnit), "gene 0 is -1.5, outside [-1, 1]");
}

TEST(Validate, RejectsNonFiniteWhateverTheLimit) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  for (double limit : {kUnit, kNoGeneLimit}) {
    EXPECT_EQ(validate(Genome{{0, 0, nan}}, 3, limit), "gene 2 is not finite");
    EXPECT_EQ(validate(Genome{{inf, 0, 0}}, 3, limit), "gene 0 is not finite");
    EXPECT_EQ(validate(Genome{{0, -inf, 0}}, 3, limit), "gene 1 is not finite");
  }
}

TEST(Validate, NamesTheFirstOffendingGene) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(validate(Genome{{0, 2.0, nan}}, 3, kUnit), "gene 1 is 2, outside [-1, 1]");
  EXPECT_EQ(validate(Genome{{0, 2.0, nan}}, 3), "gene 2 is not finite");
}

TEST(GeneLimit, AtLeastOneOrNone) {
  EXPECT_TRUE(valid_gene_limit(1.0));
  EXPECT_TRUE(valid_gene_limit(2.5));
  EXPECT_TRUE(valid_gene_limit(kNoGeneLimit));
  EXPECT_FALSE(valid_gene_limit(0.999));
  EXPECT_FALSE(valid_gene_limit(0.0));
  EXPECT_FALSE(valid_gene_limit(-kNoGeneLimit));
  EXPECT_FALSE(valid_gene_limit(std::numeric_limits<double>::quiet_NaN()));
}

}  // namespace
}  // namespace orni::evolve
