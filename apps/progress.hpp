// Progress of a long run: on a terminal one line rewritten in place with rate and ETA; elsewhere
// (CI, a log file) one plain line per generation.
#pragma once

#include <cstdio>
#include <string>

#include "evolve/run.hpp"

namespace orni::app {

std::string format_duration(double seconds);  // "1h02m", "3m07s", "42s"

class ProgressPrinter {
 public:
  explicit ProgressPrinter(std::FILE* out);  // detects a terminal with isatty
  ProgressPrinter(std::FILE* out, bool terminal);
  void operator()(const evolve::Progress& p);
  void finish();  // ends the in-place line, if any

 private:
  std::FILE* out_;
  bool terminal_;
  bool line_open_ = false;
  bool have_summary_ = false;
  evolve::GenerationSummary last_;
};

}  // namespace orni::app
