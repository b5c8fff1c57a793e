#include "apps/progress.hpp"

#include <unistd.h>

#include <cmath>

namespace orni::app {

std::string format_duration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "?";
  const long s = std::lround(seconds);
  char b[32];
  if (s >= 3600) std::snprintf(b, sizeof b, "%ldh%02ldm", s / 3600, (s % 3600) / 60);
  else if (s >= 60) std::snprintf(b, sizeof b, "%ldm%02lds", s / 60, s % 60);
  else std::snprintf(b, sizeof b, "%lds", s);
  return b;
}

ProgressPrinter::ProgressPrinter(std::FILE* out) : ProgressPrinter(out, isatty(fileno(out)) == 1) {}
ProgressPrinter::ProgressPrinter(std::FILE* out, bool terminal) : out_(out), terminal_(terminal) {}

void ProgressPrinter::operator()(const evolve::Progress& p) {
  const evolve::GenerationSummary& s = p.summary;
  if (terminal_) {
    char line[256];
    if (p.generation_finished) {
      std::snprintf(line, sizeof line,
                    "gen %d/%d  best %.3f  mean %.3f  failed %d  %.1f eval/s  ETA %s",
                    p.generation + 1, p.generations, s.best, s.mean, s.failed, p.rate_per_s,
                    format_duration(p.eta_s).c_str());
    } else if (have_summary_) {
      std::snprintf(line, sizeof line,
                    "gen %d/%d  evaluating (last: best %.3f  mean %.3f)  %.1f eval/s  ETA %s",
                    p.generation + 1, p.generations, last_.best, last_.mean, p.rate_per_s,
                    format_duration(p.eta_s).c_str());
    } else {
      std::snprintf(line, sizeof line, "gen %d/%d  evaluating...  %.1f eval/s  ETA %s",
                    p.generation + 1, p.generations, p.rate_per_s,
                    format_duration(p.eta_s).c_str());
    }
    if (p.generation_finished) {
      last_ = s;
      have_summary_ = true;
    }
    std::fprintf(out_, "\r\033[K%s", line);
    line_open_ = true;
    if (p.generation_finished && p.generation + 1 == p.generations) finish();
  } else if (p.generation_finished) {
    std::fprintf(out_,
                 "generation %d/%d: best %.6g mean %.6g median %.6g worst %.6g failed %d "
                 "evaluated %d; %.1f eval/s, elapsed %s, eta %s\n",
                 p.generation + 1, p.generations, s.best, s.mean, s.median, s.worst, s.failed,
                 s.evaluated, p.rate_per_s, format_duration(p.elapsed_s).c_str(),
                 format_duration(p.eta_s).c_str());
  }
  std::fflush(out_);
}

void ProgressPrinter::finish() {
  if (line_open_) std::fputc('\n', out_);
  line_open_ = false;
  std::fflush(out_);
}

}  // namespace orni::app
