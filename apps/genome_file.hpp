// Genome files: JSON with a "genes" array (and optionally "pattern" and "preset" to check
// against). best.json files of `orni evolve` have the same shape.
#pragma once

#include "evolve/atomic_file.hpp"

#include <string>

#include "evolve/genome.hpp"
#include "evolve/pattern.hpp"

namespace orni::app {

// Reads and checks a genome for `pattern`; throws std::runtime_error with a one-line message
// naming the file and what is wrong.
evolve::Genome load_genome(const std::string& path, evolve::PatternKind pattern);

// Writes `text` to `path` through a temporary file and a rename, so an existing file is
// either left whole or replaced whole. Throws std::runtime_error on failure.
using evolve::write_file_atomically;  // evolve/atomic_file.hpp

}  // namespace orni::app
