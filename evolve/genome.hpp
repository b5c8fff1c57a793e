// A genome: genes scaled to physical values only by a decoder (paper 2.2.2).
//
// The gene range depends on the model, as in the paper: "mutations ... between 0 and +-2 for
// the directly actuated models, and 0 and +-1 for the cable actuated models (for which the gene
// range was limited to +-1 and adjusted for appropriate range later)". So the cable models'
// genes are limited to [-1, 1] (gene limit 1, the default), the direct models' genes are not
// limited at all (kNoGeneLimit: any finite value). Generation 0 is uniform in [-1, 1] for every
// model, and the decoder maps any finite gene into its physical range (evolve/pattern.hpp).
#pragma once

#include <cstddef>
#include <limits>
#include <string>
#include <vector>

namespace orni::evolve {

// The unit gene range: generation 0's genes, and the whole range of a cable model's genes.
inline constexpr double kGeneMin = -1.0;
inline constexpr double kGeneMax = 1.0;

// A gene limit that limits nothing: any finite gene (the direct models').
inline constexpr double kNoGeneLimit = std::numeric_limits<double>::infinity();

struct Genome {
  std::vector<double> genes;  // each finite; within [-limit, limit] for the model's gene limit
};

// Empty string when there are `expected` genes, each finite and inside [-limit, limit];
// otherwise a one-line reason naming the first offending gene. The default limit checks the
// count and finiteness only, which every model requires; the decoder checks its model's limit.
std::string validate(const Genome& genome, std::size_t expected, double limit = kNoGeneLimit);

// Whether `limit` is a usable gene limit: >= 1 (generation 0 is uniform in [-1, 1]), or
// kNoGeneLimit. False for NaN.
bool valid_gene_limit(double limit);

}  // namespace orni::evolve
