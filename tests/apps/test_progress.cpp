// Progress output: a rewritten line on a terminal, plain lines elsewhere.
#include <gtest/gtest.h>

#include <cstdio>
#include <string>

#include "apps/progress.hpp"

namespace orni::app {
namespace {

std::string contents(std::FILE* f) {
  std::rewind(f);
  std::string s;
  for (int c; (c = std::fgetc(f)) != EOF;) s.push_back(static_cast<char>(c));
  return s;
}

evolve::Progress batch(int g) {
  evolve::Progress p;
  p.generation = g;
  p.generations = 3;
  p.done = 10 * (g + 1);
  p.rate_per_s = 12.5;
  p.eta_s = 125;
  return p;
}
evolve::Progress finished(int g, double best) {
  evolve::Progress p = batch(g);
  p.generation_finished = true;
  p.summary.generation = g;
  p.summary.best = best;
  p.summary.mean = best / 2;
  return p;
}

TEST(FormatDuration, Units) {
  EXPECT_EQ(format_duration(42.4), "42s");
  EXPECT_EQ(format_duration(187), "3m07s");
  EXPECT_EQ(format_duration(3720), "1h02m");
  EXPECT_EQ(format_duration(-1), "?");
}

TEST(ProgressPrinter, PlainLinesOnePerGenerationWhenNotATerminal) {
  std::FILE* f = std::tmpfile();
  ProgressPrinter pp(f, false);
  for (int g = 0; g < 3; ++g) {
    pp(batch(g));
    pp(batch(g));
    pp(finished(g, 1.5 * (g + 1)));
  }
  pp.finish();
  const std::string out = contents(f);
  std::fclose(f);
  EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 3) << out;
  EXPECT_EQ(out.find('\r'), std::string::npos);
  EXPECT_NE(out.find("generation 3/3: best 4.5"), std::string::npos) << out;
  EXPECT_NE(out.find("12.5 eval/s"), std::string::npos) << out;
  EXPECT_NE(out.find("eta 2m05s"), std::string::npos) << out;
}

TEST(ProgressPrinter, OneRewrittenLineOnATerminal) {
  std::FILE* f = std::tmpfile();
  ProgressPrinter pp(f, true);
  pp(batch(0));
  pp(finished(0, 2.0));
  pp(batch(1));
  const std::string mid = contents(f);
  EXPECT_EQ(std::count(mid.begin(), mid.end(), '\n'), 0) << mid;
  EXPECT_EQ(std::count(mid.begin(), mid.end(), '\r'), 3);
  EXPECT_NE(mid.find("last: best 2.000"), std::string::npos) << mid;
  EXPECT_NE(mid.find("ETA 2m05s"), std::string::npos);
  std::fseek(f, 0, SEEK_END);
  pp(finished(1, 3.0));
  pp(finished(2, 4.0));  // the last generation ends the line
  const std::string out = contents(f);
  std::fclose(f);
  EXPECT_EQ(out.back(), '\n');
  EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 1);
}

}  // namespace
}  // namespace orni::app
