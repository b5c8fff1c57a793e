// Replacing a file whole or not at all: write a temporary beside it, fsync it, rename it over
// the old one, fsync the directory. A crash leaves either the old file or the new one.
#pragma once

#include <string>

namespace orni::evolve {

// Throws std::runtime_error naming the path on any failure; the old file is then untouched.
void write_file_atomically(const std::string& path, const std::string& text);

}  // namespace orni::evolve
