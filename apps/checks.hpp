// What every `orni` input goes through before anything is opened or written: numbers (finite,
// in a documented range; whole numbers in decimal, never wrapped), input files (regular files,
// looked at without opening them, so a FIFO cannot block), output files and directories (their
// place exists and is of the right kind), and a candump interface name. Each problem is one line
// naming the option; main.cpp turns the number checks into CLI11 validators, so no numeric option
// is parsed without them.
#pragma once

#include <cstdint>
#include <string>

namespace orni::app {

// "" when `text` is a finite decimal number in [lo, hi], else why not, e.g. "'nan' is not a
// finite number", "1e9 is outside 0.01..100". Accepts what std::from_chars accepts for doubles
// (no hex floats, no inf or nan).
std::string number_problem(const std::string& text, double lo, double hi);
// "" when `text` is a whole number in decimal (an optional '-' then digits) in [lo, hi], else
// why not, e.g. "'-1' is outside 0..18446744073709551615", "'1.5' is not a whole number".
std::string whole_problem(const std::string& text, std::int64_t lo, std::uint64_t hi);

// A whole number whole_problem accepted, as plain decimal without leading zeros ("010" -> "10",
// "-0" -> "0"): CLI11 reads a leading 0 as octal and 0x as hex.
std::string canonical_whole(const std::string& text);

// The same, throwing UsageError("WHAT: problem"); checked_whole for counts (lo >= 0, at most
// INT64_MAX).
double checked_number(const std::string& what, const std::string& text, double lo, double hi);
std::uint64_t checked_whole(const std::string& what, const std::string& text, std::uint64_t lo,
                            std::uint64_t hi);

// An input file: it exists and is a regular file (stat, so neither a FIFO nor a device is ever
// opened). UsageError "WHAT PATH: ..." otherwise.
void require_input_file(const std::string& what, const std::string& path);
// An output file: its directory exists, and the path is absent or a regular file (a directory,
// FIFO, socket or device there is refused: writing it would fail late, block, or replace it).
void require_output_file(const std::string& what, const std::string& path);
// An output directory: absent (it will be created, with its parents) or a directory; where it
// is absent, its nearest existing ancestor must be a directory.
void require_output_dir(const std::string& what, const std::string& path);

// A candump interface name: 1..15 characters of [A-Za-z0-9_.-], not all digits (python-can
// reads an all-digit channel as a number); UsageError otherwise.
void require_log_iface(const std::string& what, const std::string& name);

}  // namespace orni::app
