#include "evolve/genome.hpp"

#include <charconv>
#include <cmath>
#include <cstddef>
#include <string>

#include "evolve/text.hpp"

namespace orni::evolve {
namespace {

std::string format_gene(double value) { return shortest_text(value); }

}  // namespace

bool valid_gene_limit(double limit) {
  return limit >= kGeneMax;  // false for NaN; true for kNoGeneLimit
}

std::string validate(const Genome& genome, std::size_t expected, double limit) {
  const std::size_t n = genome.genes.size();
  if (n != expected) {
    return "genome has " + std::to_string(n) + (n == 1 ? " gene" : " genes") + ", pattern needs " +
           std::to_string(expected);
  }
  for (std::size_t i = 0; i < n; ++i) {
    const double g = genome.genes[i];
    if (!std::isfinite(g)) return "gene " + std::to_string(i) + " is not finite";
    if (g < -limit || g > limit) {
      return "gene " + std::to_string(i) + " is " + format_gene(g) + ", outside [" +
             format_gene(-limit) + ", " + format_gene(limit) + "]";
    }
  }
  return "";
}

}  // namespace orni::evolve
