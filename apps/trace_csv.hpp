// A step sink that records a flight as CSV, one row per step.
#pragma once

#include <string>

#include "sim/evaluate.hpp"

namespace orni::app {

class TraceCsv : public sim::StepSink {
 public:
  TraceCsv();
  void on_step(double t_s, const sim::StepState& s, const sim::Ornithopter& orn) override;
  const std::string& text() const { return text_; }
  static const char* header();

 private:
  std::string text_;
};

}  // namespace orni::app
