// The reality-gap benchmark's figure (bench/stand_gap.py): best-so-far over the ground truth
// against trials, the median over seeds (a line per optimiser) and their range (the lowest and
// highest seed, thin lines in the optimiser's colour, lighter), one panel per gap level, each a
// figure of its own: STEM-GAP.svg and .png, drawn by apps/figures (cairo).
//
//   stand_gap_plot CSV STEM BUDGET
//
// CSV: gap,optimizer,seed,trial,fraction (trial from 1; a seed's rows in trial order).
#include <algorithm>
#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "apps/figures.hpp"

namespace {

using Runs = std::map<int, std::vector<double>>;  // seed -> fraction at trial 1, 2, ...

struct Panel {
  std::vector<std::string> order;  // optimisers as they first appear
  std::map<std::string, Runs> runs;
};

std::vector<std::pair<std::string, Panel>> read_csv(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + " cannot be opened");
  std::string line;
  std::getline(in, line);
  if (line != "gap,optimizer,seed,trial,fraction") throw std::runtime_error(path + ": not a stand_gap CSV");
  std::vector<std::pair<std::string, Panel>> panels;
  for (int n = 2; std::getline(in, line); ++n) {
    std::stringstream ss(line);
    std::string gap, opt, seed, trial, frac;
    if (!std::getline(ss, gap, ',') || !std::getline(ss, opt, ',') || !std::getline(ss, seed, ',') ||
        !std::getline(ss, trial, ',') || !std::getline(ss, frac)) {
      throw std::runtime_error(path + ": line " + std::to_string(n) + " is not five fields");
    }
    auto it = std::find_if(panels.begin(), panels.end(), [&](const auto& p) { return p.first == gap; });
    if (it == panels.end()) it = panels.insert(panels.end(), {gap, Panel{}});
    Panel& p = it->second;
    if (!p.runs.count(opt)) p.order.push_back(opt);
    std::vector<double>& r = p.runs[opt][std::stoi(seed)];
    if (static_cast<std::size_t>(std::stoi(trial)) != r.size() + 1) {
      throw std::runtime_error(path + ": line " + std::to_string(n) + ": trials out of order");
    }
    r.push_back(std::stod(frac));
  }
  return panels;
}

orni::app::Rgb lighter(orni::app::Rgb c) {
  return {0.45 * c.r + 0.55, 0.45 * c.g + 0.55, 0.45 * c.b + 0.55};
}

void plot(const std::string& gap, const Panel& p, const std::string& stem, int budget) {
  orni::app::Figure fig;
  fig.title = "gap " + gap + ": best-so-far, median and range over seeds";
  fig.x_label = "trials on the stand";
  fig.y_label = "best-so-far / ground truth";
  fig.x_range = orni::app::Range{0, static_cast<double>(budget)};
  fig.x_whole = true;
  std::vector<orni::app::Series> ranges, medians;
  int colour = 0;
  for (const std::string& opt : p.order) {
    const Runs& runs = p.runs.at(opt);
    orni::app::Series med, lo, hi;
    med.label = opt + " (" + std::to_string(runs.size()) + " seeds)";
    med.colour = orni::app::palette_colour(colour);
    lo.colour = hi.colour = lighter(*med.colour);
    for (int i = 0; i < budget; ++i) {
      std::vector<double> v;
      for (const auto& [seed, r] : runs) {
        if (static_cast<std::size_t>(i) < r.size()) v.push_back(r[static_cast<std::size_t>(i)]);
      }
      if (v.empty()) break;
      std::sort(v.begin(), v.end());
      const std::size_t m = v.size();
      const double median = m % 2 ? v[m / 2] : 0.5 * (v[m / 2 - 1] + v[m / 2]);
      for (auto* s : {&med, &lo, &hi}) s->x.push_back(i + 1);
      med.y.push_back(median);
      lo.y.push_back(v.front());
      hi.y.push_back(v.back());
    }
    ranges.push_back(lo);
    ranges.push_back(hi);
    medians.push_back(med);
    ++colour;
  }
  orni::app::Series goal;  // the 90 %
  goal.label = "90 % of the ground truth";
  goal.colour = orni::app::Rgb{0.5, 0.5, 0.5};
  goal.x = {0, static_cast<double>(budget)};
  goal.y = {0.9, 0.9};
  fig.series = ranges;
  fig.series.insert(fig.series.end(), medians.begin(), medians.end());
  fig.series.push_back(goal);
  orni::app::write_figure(fig, stem + "-" + gap);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: stand_gap_plot CSV STEM BUDGET\n");
    return 2;
  }
  try {
    const int budget = std::stoi(argv[3]);
    if (budget < 1) throw std::runtime_error("BUDGET must be at least 1");
    for (const auto& [gap, panel] : read_csv(argv[1])) {
      plot(gap, panel, argv[2], budget);
      std::printf("%s-%s.png\n", argv[2], gap.c_str());
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "stand_gap_plot: %s\n", e.what());
    return 1;
  }
  return 0;
}
