#include "evolve/optimizer.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <dlib/global_optimization/global_function_search.h>
#include <exception>
#include <limits>
#include <map>
#include <optional>
#include <nlopt.hpp>
#include <pagmo/algorithms/cmaes.hpp>
#include <pagmo/population.hpp>
#include <pagmo/problem.hpp>
#include <stdexcept>

#include "evolve/gp.hpp"
#include "evolve/rng.hpp"

namespace orni::evolve {

std::string_view to_string(OptimizerKind k) {
  switch (k) {
    case OptimizerKind::ga: return "ga";
    case OptimizerKind::cmaes: return "cmaes";
    case OptimizerKind::bobyqa: return "bobyqa";
    case OptimizerKind::dlib: return "dlib";
    case OptimizerKind::ite: return "ite";
    case OptimizerKind::ite_bobyqa: return "ite-bobyqa";
  }
  return "?";
}

OptimizerKind optimizer_from_string(std::string_view s) {
  if (s == "ga") return OptimizerKind::ga;
  if (s == "cmaes") return OptimizerKind::cmaes;
  if (s == "bobyqa") return OptimizerKind::bobyqa;
  if (s == "dlib") return OptimizerKind::dlib;
  if (s == "ite") return OptimizerKind::ite;
  if (s == "ite-bobyqa") return OptimizerKind::ite_bobyqa;
  throw std::invalid_argument("optimizer '" + std::string(s) +
                              "' is not ga, cmaes, bobyqa, dlib, ite or ite-bobyqa");
}

Genome in_unit_box(PatternKind kind, const Genome& genome) {
  Genome out = genome;
  for (std::size_t i = 0; i < out.genes.size(); ++i) {
    const bool phase = kind == PatternKind::sine && i < 2 * kChannels && i % 2 == 1;
    out.genes[i] = phase ? wrap_gene(out.genes[i]) : reflect_gene(out.genes[i]);
  }
  return out;
}

void validate(const OptimizerSettings& s) {
  if (s.budget < 1) throw std::invalid_argument("the budget must be at least 1 evaluation");
  if (!(s.gene_limit > 0) || !(s.step > 0) || s.step > 2 * s.gene_limit) {
    throw std::invalid_argument("the step must be in (0, 2 x gene limit]");
  }
  if (s.kind == OptimizerKind::cmaes && s.population < 5) {
    throw std::invalid_argument("cmaes needs a population of at least 5");
  }
  if (s.remeasure_every < 0) throw std::invalid_argument("remeasure_every must be >= 0");
  if (!(s.bobyqa_end > 0 && s.bobyqa_end < 1)) {
    throw std::invalid_argument("bobyqa_end must be in (0, 1)");
  }
  const bool ite = s.kind == OptimizerKind::ite || s.kind == OptimizerKind::ite_bobyqa;
  if (ite && s.repertoire == nullptr) throw std::invalid_argument("ite needs a repertoire");
  if (ite && (!(s.ite_length_scale > 0) || !(s.ite_noise > 0) || !(s.ite_kappa >= 0) ||
              !(s.ite_alpha > 0 && s.ite_alpha <= 1) || !(s.refine_step > 0) ||
              s.refine_step > 2 * s.gene_limit)) {
    throw std::invalid_argument("ite needs a length scale and noise > 0, kappa >= 0, alpha in "
                                "(0, 1] and a refine step in (0, 2 x gene limit]");
  }
}

std::string repertoire_mismatch(const Repertoire& r, PatternKind kind, std::size_t genes) {
  if (r.elites.empty()) return "the repertoire has no elites";
  if (r.pattern != kind) {
    return "the repertoire holds " + std::string(to_string(r.pattern)) + " patterns, the run " +
           std::string(to_string(kind)) + " ones";
  }
  for (std::size_t i = 0; i < r.elites.size(); ++i) {
    const Elite& e = r.elites[i];
    if (e.genome.genes.size() != genes) {
      return "the repertoire's elite " + std::to_string(i) + " has " +
             std::to_string(e.genome.genes.size()) + " genes, the run's genomes " +
             std::to_string(genes);
    }
    if (e.descriptor.size() != r.spec.names.size()) {
      return "the repertoire's elite " + std::to_string(i) + " has " +
             std::to_string(e.descriptor.size()) + " descriptors, its grid " +
             std::to_string(r.spec.names.size());
    }
  }
  return "";
}

namespace {

// Thrown through the optimiser when the budget is spent or a stop was asked for.
struct Spent {};

// The optimiser's one way to the world: each measurement journaled before it is answered, and
// answered from the journal when it is already there (a replayed resume).
class Oracle {
 public:
  Oracle(Journal& j, Evaluator& e, const OptimizerSettings& s,
         const std::function<void(const Progress&)>& report, const std::atomic<bool>& stop)
      : journal_(j), eval_(e), s_(s), report_(report), stop_(stop) {}

  std::size_t genes() const { return eval_.gene_count(); }
  // The best genome by the mean of its measurements, if any measurement was ok.
  std::optional<Genome> incumbent() const {
    if (best_ == nullptr) return std::nullopt;
    return Genome{best_->first};
  }
  int used() const { return k_; }
  bool spent() const { return k_ >= s_.budget || stop_.load(); }

  // The value the optimiser maximises for `g`: its measured fitness, a failure below the worst.
  double measure(const Genome& g) {
    const Result r = evaluate(g, Origin::proposed);
    if (s_.remeasure_every > 0 && k_ % s_.remeasure_every == 0 && best_ != nullptr &&
        !spent()) {
      const Genome inc{best_->first};
      evaluate(inc, Origin::remeasured);
    }
    if (!r.ok || !std::isfinite(r.fitness)) return worst_ - 1.0;
    return r.fitness;
  }

 private:
  using Stats = std::pair<double, int>;  // sum, count

  Result evaluate(const Genome& g, Origin origin) {
    if (spent()) throw Spent{};
    const int gen = k_;
    Result r;
    if (gen <= journal_.last_generation()) {
      const std::vector<Individual> held = journal_.generation(gen);
      if (held.size() != 1 || held[0].genome.genes != g.genes || held[0].origin != origin) {
        throw JournalError(journal_.path() + ": evaluation " + std::to_string(gen) +
                           " is not the one the " + std::string(to_string(s_.kind)) +
                           " optimiser replays (another optimiser, seed or start)");
      }
      r = held[0].result ? *held[0].result : run_one(held[0]);
      if (!journal_.generation_complete(gen)) journal_.complete_generation(gen);
    } else {
      Individual ind;
      ind.id = journal_.next_id();
      ind.generation = gen;
      ind.slot = 0;
      ind.genome = g;
      ind.origin = origin;
      journal_.add_generation(std::span<const Individual>(&ind, 1));
      r = run_one(ind);
      journal_.complete_generation(gen);
    }
    ++k_;
    note(g, r);
    if (report_) report_(progress());
    return r;
  }

  Result run_one(const Individual& ind) {
    const auto t0 = std::chrono::steady_clock::now();
    const Candidate c{ind.id, ind.genome};
    eval_.activate();
    std::vector<Result> out = eval_.evaluate(std::span<const Candidate>(&c, 1));
    if (out.size() != 1) throw std::runtime_error("the evaluator returned no result");
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const std::pair<std::int64_t, Result> rec{ind.id, out[0]};
    journal_.record_results(std::span<const std::pair<std::int64_t, Result>>(&rec, 1), wall);
    ++done_here_;
    return out[0];
  }

  void note(const Genome& g, const Result& r) {
    if (!r.ok || !std::isfinite(r.fitness)) return;
    worst_ = std::min(worst_, r.fitness);
    Stats& st = stats_[g.genes];
    st.first += r.fitness;
    st.second += 1;
    // The incumbent: the best mean over its measurements; the one held stays unless strictly
    // beaten (a re-measured incumbent may fall below another, so every mean is looked at).
    auto mean = [](const auto& kv) { return kv.second.first / kv.second.second; };
    if (best_ == nullptr) best_ = &*stats_.find(g.genes);
    for (const auto& kv : stats_) {
      if (mean(kv) > mean(*best_)) best_ = &kv;
    }
  }

  Progress progress() const {
    Progress p;
    p.generation = k_ - 1;
    p.generations = s_.budget;
    p.done = done_here_;
    p.remaining = s_.budget - k_;
    p.elapsed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count();
    p.rate_per_s = p.elapsed_s > 0 ? static_cast<double>(done_here_) / p.elapsed_s : 0.0;
    p.eta_s = p.rate_per_s > 0 ? static_cast<double>(p.remaining) / p.rate_per_s : 0.0;
    p.generation_finished = true;
    p.summary.generation = k_ - 1;
    p.summary.evaluated = 1;
    p.summary.best = best_ ? best_->second.first / best_->second.second : 0.0;
    p.summary.mean = p.summary.median = p.summary.worst = p.summary.best;
    return p;
  }

  Journal& journal_;
  Evaluator& eval_;
  const OptimizerSettings& s_;
  const std::function<void(const Progress&)>& report_;
  const std::atomic<bool>& stop_;
  int k_ = 0;
  std::int64_t done_here_ = 0;
  std::chrono::steady_clock::time_point started_ = std::chrono::steady_clock::now();
  double worst_ = 0;  // the lowest ok fitness seen (0 before any): failures rank below it
  std::map<std::vector<double>, Stats> stats_;
  const std::pair<const std::vector<double>, Stats>* best_ = nullptr;
};

std::vector<double> clipped(std::vector<double> x, double lim) {
  for (double& v : x) v = std::clamp(v, -lim, lim);
  return x;
}

// pagmo's user-defined problem: minimise minus the measured fitness, in the gene box.
struct StandProblem {
  Oracle* oracle = nullptr;
  double lim = 1;
  pagmo::vector_double fitness(const pagmo::vector_double& x) const {
    return {-oracle->measure(Genome{x})};
  }
  std::pair<pagmo::vector_double, pagmo::vector_double> get_bounds() const {
    const std::size_t n = oracle->genes();
    return {pagmo::vector_double(n, -lim), pagmo::vector_double(n, lim)};
  }
};

// CMA-ES: the first population is the start genomes (best first), filled up to lambda with
// Gaussian draws (sigma0) around the first; pagmo's cmaes starts its mean at the population's
// best and adapts from there. When it stops before the budget (converged, or a flat population
// of failures), it restarts from the population it left; when that asks for nothing more, from
// a new population drawn around the incumbent (restart r draws from the seed's stream r).
void run_cmaes(Oracle& o, const OptimizerSettings& s) {
  pagmo::problem prob{StandProblem{&o, s.gene_limit}};
  const std::size_t n = o.genes();
  auto draw_population = [&](const std::vector<double>& centre, std::size_t from, std::uint64_t r) {
    pagmo::population pop{prob, 0u, static_cast<unsigned>(s.seed)};
    Rng rng(s.seed, 0xC3A5 + r);
    for (int i = 0; i < s.population; ++i) {
      std::vector<double> x;
      if (static_cast<std::size_t>(i) < from) {
        x = clipped(s.start[static_cast<std::size_t>(i)].genes, s.gene_limit);
      } else {
        x = centre;
        for (double& v : x) {
          // Box-Muller from two uniforms: the same draw on every platform.
          const double u1 = 1.0 - rng.uniform(), u2 = rng.uniform();
          v += s.step * std::sqrt(-2 * std::log(u1)) * std::cos(2 * M_PI * u2);
        }
        x = clipped(x, s.gene_limit);
      }
      pop.push_back(x);
    }
    return pop;
  };
  const std::vector<double> origin =
      s.start.empty() ? std::vector<double>(n, 0.0) : clipped(s.start[0].genes, s.gene_limit);
  pagmo::population pop = draw_population(origin, s.start.size(), 0);
  const pagmo::cmaes algo(100000, -1, -1, -1, -1, s.step, 1e-12, 1e-12, false, true,
                          static_cast<unsigned>(s.seed));
  for (std::uint64_t restart = 1;; ) {
    const int before = o.used();
    pop = algo.evolve(pop);
    if (o.used() == before) {
      const auto inc = o.incumbent();
      pop = draw_population(inc ? inc->genes : origin, 0, restart++);
    }
  }
}

// BOBYQA: a quadratic model in a trust region, from `x` with the initial radius `step`, in the
// genes' box. Converged (the radius down to step x bobyqa_end) before the budget, it starts again
// from the incumbent with the same radius.
void run_bobyqa_from(Oracle& o, const OptimizerSettings& s, std::vector<double> x, double step) {
  const std::size_t n = o.genes();
  std::exception_ptr pending;
  struct Ctx {
    Oracle* o;
    std::exception_ptr* pending;
  } ctx{&o, &pending};
  for (;;) {
    nlopt::opt opt(nlopt::LN_BOBYQA, static_cast<unsigned>(n));
    opt.set_lower_bounds(-s.gene_limit);
    opt.set_upper_bounds(s.gene_limit);
    opt.set_initial_step(step);
    opt.set_xtol_abs(step * s.bobyqa_end);
    opt.set_max_objective(
        [](unsigned, const double* xs, double*, void* data) -> double {
          auto* c = static_cast<Ctx*>(data);
          try {
            return c->o->measure(Genome{std::vector<double>(xs, xs + c->o->genes())});
          } catch (...) {
            *c->pending = std::current_exception();
            throw nlopt::forced_stop();
          }
        },
        &ctx);
    const int before = o.used();
    double f = 0;
    try {
      opt.optimize(x, f);
    } catch (const nlopt::forced_stop&) {
    } catch (const nlopt::roundoff_limited&) {
    }
    if (pending) std::rethrow_exception(pending);
    if (o.used() == before) return;
    if (const auto inc = o.incumbent()) x = inc->genes;
  }
}

// BOBYQA from the first start genome (or the origin).
void run_bobyqa(Oracle& o, const OptimizerSettings& s) {
  const std::size_t n = o.genes();
  run_bobyqa_from(o, s,
                  s.start.empty() ? std::vector<double>(n, 0.0) : clipped(s.start[0].genes, s.gene_limit),
                  s.step);
}

// Intelligent Trial and Error (Cully et al. 2015, M-BOA): a Gaussian process over the
// repertoire's descriptor space models the stand's fitness minus the simulator's (each elite's
// prior mean is its simulated fitness); each trial the elite of the highest upper confidence
// bound, mean + kappa sd, is measured (folded into the box: the same pattern) and the process
// told the measurement. Ties go to the elite first in the map, so the run is deterministic.
// With `hand_over`, returns once ITE has adapted (the best measured >= alpha x the highest UCB);
// otherwise it chooses by UCB until the budget ends it.
void run_ite(Oracle& o, const OptimizerSettings& s, bool hand_over) {
  const Repertoire& r = *s.repertoire;
  Gp gp(static_cast<int>(r.spec.names.size()), GpKernel{s.ite_length_scale, 1.0, s.ite_noise});
  std::vector<Genome> genomes;
  for (const Elite& e : r.elites) genomes.push_back(in_unit_box(r.pattern, e.genome));
  double best = -std::numeric_limits<double>::infinity();
  for (;;) {
    std::size_t pick = 0;
    double top = -std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < r.elites.size(); ++i) {
      const Gp::Posterior p = gp.predict(r.elites[i].descriptor);
      const double ucb = r.elites[i].fitness + p.mean + s.ite_kappa * std::sqrt(p.variance);
      if (ucb > top) {
        top = ucb;
        pick = i;
      }
    }
    if (hand_over && gp.size() > 0 && best >= s.ite_alpha * top) return;
    const double y = o.measure(genomes[pick]);
    best = std::max(best, y);
    gp.add(r.elites[pick].descriptor, y - r.elites[pick].fitness);
  }
}

// ITE until it has adapted, then BOBYQA from the incumbent (an elite, the best measured) with
// the smaller radius refine_step: the map's elites are points, the stand's optimum need not be
// one.
void run_ite_bobyqa(Oracle& o, const OptimizerSettings& s) {
  run_ite(o, s, true);
  const auto inc = o.incumbent();
  run_bobyqa_from(o, s, inc ? inc->genes : in_unit_box(s.pattern, s.repertoire->elites[0].genome).genes,
                  s.refine_step);
}

// dlib's global search (the method of find_max_global, MaxLIPO+TR: a Lipschitz upper bound of
// the function over the whole box, alternated with a quadratic trust-region model around the
// best point), asked one point at a time: the first start genome (or the origin) measured first
// and given to it as a known evaluation, then every point it asks for. Its random choices come
// from its own generator, seeded with the run's seed.
void run_dlib(Oracle& o, const OptimizerSettings& s) {
  const std::size_t n = o.genes();
  const long dims = static_cast<long>(n);
  dlib::matrix<double, 0, 1> lo(dims), hi(dims), x0(dims);
  const std::vector<double> start =
      s.start.empty() ? std::vector<double>(n, 0.0) : clipped(s.start[0].genes, s.gene_limit);
  for (long i = 0; i < dims; ++i) {
    lo(i) = -s.gene_limit;
    hi(i) = s.gene_limit;
    x0(i) = start[static_cast<std::size_t>(i)];
  }
  const double y0 = o.measure(Genome{start});
  dlib::global_function_search search({dlib::function_spec(lo, hi)},
                                      {{dlib::function_evaluation(x0, y0)}});
  search.set_seed(static_cast<time_t>(s.seed));
  for (;;) {
    dlib::function_evaluation_request next = search.get_next_x();
    const dlib::matrix<double, 0, 1>& x = next.x();
    next.set(o.measure(Genome{std::vector<double>(x.begin(), x.end())}));
  }
}

}  // namespace

RunStatus run_optimizer(Journal& journal, Evaluator& evaluator, const OptimizerSettings& settings,
                        const std::function<void(const Progress&)>& report,
                        const std::atomic<bool>& stop) {
  validate(settings);
  if (settings.kind == OptimizerKind::ga) {
    throw std::invalid_argument("the GA runs through run_evolution");
  }
  for (const Genome& g : settings.start) {
    if (g.genes.size() != evaluator.gene_count()) {
      throw std::invalid_argument("a start genome has " + std::to_string(g.genes.size()) +
                                  " genes, the evaluator needs " +
                                  std::to_string(evaluator.gene_count()));
    }
  }
  const bool ite =
      settings.kind == OptimizerKind::ite || settings.kind == OptimizerKind::ite_bobyqa;
  if (ite) {
    const std::string why =
        repertoire_mismatch(*settings.repertoire, settings.pattern, evaluator.gene_count());
    if (!why.empty()) throw std::invalid_argument(why);
  }
  Oracle oracle(journal, evaluator, settings, report, stop);
  try {
    if (settings.kind == OptimizerKind::ite) run_ite(oracle, settings, false);
    if (settings.kind == OptimizerKind::ite_bobyqa) run_ite_bobyqa(oracle, settings);
    if (settings.kind == OptimizerKind::cmaes) run_cmaes(oracle, settings);
    if (settings.kind == OptimizerKind::bobyqa) run_bobyqa(oracle, settings);
    if (settings.kind == OptimizerKind::dlib) run_dlib(oracle, settings);
  } catch (const Spent&) {
  }
  return oracle.used() >= settings.budget ? RunStatus::finished : RunStatus::stopped;
}

}  // namespace orni::evolve
