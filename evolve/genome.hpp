// A genome: genes in [-1, 1], scaled to physical values only by a decoder (paper 2.2.2).
#pragma once

#include <string>
#include <vector>

namespace orni::evolve {

inline constexpr double kGeneMin = -1.0;
inline constexpr double kGeneMax = 1.0;

struct Genome {
  std::vector<double> genes;  // each in [kGeneMin, kGeneMax]
};

// Empty string when every gene is finite and inside [-1, 1] and there are `expected` of them;
// otherwise a one-line reason naming the first offending gene.
std::string validate(const Genome& genome, std::size_t expected);

}  // namespace orni::evolve
