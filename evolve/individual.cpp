#include "evolve/individual.hpp"

#include <cmath>
#include <stdexcept>
#include <string>
#include <string_view>

namespace orni::evolve {

std::string_view to_string(Origin o) {
  switch (o) {
    case Origin::random:
      return "random";
    case Origin::survivor:
      return "survivor";
    case Origin::crossover:
      return "crossover";
    case Origin::copy:
      return "copy";
    case Origin::seeded:
      return "seeded";
    case Origin::proposed:
      return "proposed";
    case Origin::remeasured:
      return "remeasured";
  }
  throw std::invalid_argument("unknown origin value " + std::to_string(static_cast<int>(o)));
}

Origin origin_from_string(std::string_view s) {
  if (s == "random") return Origin::random;
  if (s == "survivor") return Origin::survivor;
  if (s == "crossover") return Origin::crossover;
  if (s == "copy") return Origin::copy;
  if (s == "seeded") return Origin::seeded;
  if (s == "proposed") return Origin::proposed;
  if (s == "remeasured") return Origin::remeasured;
  throw std::invalid_argument("unknown origin '" + std::string(s) +
                              "' (expected random, survivor, crossover, copy, seeded, proposed "
                              "or remeasured)");
}

// Key, from most to least significant: evaluated and ok; among ok ones a number before a NaN
// fitness (an evaluator bug, but it must not break the strict weak order std::sort needs);
// higher fitness; lower slot. Failed and unevaluated individuals compare by slot only.
bool ranks_before(const Individual& a, const Individual& b) {
  const bool a_ok = a.result.has_value() && a.result->ok;
  const bool b_ok = b.result.has_value() && b.result->ok;
  if (a_ok != b_ok) return a_ok;
  if (a_ok) {
    const double fa = a.result->fitness;
    const double fb = b.result->fitness;
    const bool a_num = !std::isnan(fa);
    const bool b_num = !std::isnan(fb);
    if (a_num != b_num) return a_num;
    if (a_num && fa != fb) return fa > fb;
  }
  return a.slot < b.slot;
}

}  // namespace orni::evolve
