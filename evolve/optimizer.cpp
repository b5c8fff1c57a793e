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

#include "evolve/rng.hpp"

namespace orni::evolve {

std::string_view to_string(OptimizerKind k) {
  switch (k) {
    case OptimizerKind::ga: return "ga";
    case OptimizerKind::cmaes: return "cmaes";
    case OptimizerKind::bobyqa: return "bobyqa";
    case OptimizerKind::dlib: return "dlib";
  }
  return "?";
}

OptimizerKind optimizer_from_string(std::string_view s) {
  if (s == "ga") return OptimizerKind::ga;
  if (s == "cmaes") return OptimizerKind::cmaes;
  if (s == "bobyqa") return OptimizerKind::bobyqa;
  if (s == "dlib") return OptimizerKind::dlib;
  throw std::invalid_argument("optimizer '" + std::string(s) + "' is not ga, cmaes, bobyqa or dlib");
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
    const std::int64_t ids[] = {ind.id};
    eval_.about_to_evaluate(ids);
    std::vector<Result> out = eval_.evaluate(std::span<const Genome>(&ind.genome, 1));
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

// BOBYQA: a quadratic model in a trust region, from the first start genome (or the origin);
// restarted from the best point it found with half the radius when it converges early.
void run_bobyqa(Oracle& o, const OptimizerSettings& s) {
  const std::size_t n = o.genes();
  std::vector<double> x =
      s.start.empty() ? std::vector<double>(n, 0.0) : clipped(s.start[0].genes, s.gene_limit);
  std::exception_ptr pending;
  struct Ctx {
    Oracle* o;
    std::exception_ptr* pending;
  } ctx{&o, &pending};
  double step = s.step;
  for (;;) {
    nlopt::opt opt(nlopt::LN_BOBYQA, static_cast<unsigned>(n));
    opt.set_lower_bounds(-s.gene_limit);
    opt.set_upper_bounds(s.gene_limit);
    opt.set_initial_step(step);
    opt.set_xtol_abs(1e-9);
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
    step = std::max(step / 2, 1e-3);
  }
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
  Oracle oracle(journal, evaluator, settings, report, stop);
  try {
    if (settings.kind == OptimizerKind::cmaes) run_cmaes(oracle, settings);
    if (settings.kind == OptimizerKind::bobyqa) run_bobyqa(oracle, settings);
    if (settings.kind == OptimizerKind::dlib) run_dlib(oracle, settings);
  } catch (const Spent&) {
  }
  return oracle.used() >= settings.budget ? RunStatus::finished : RunStatus::stopped;
}

}  // namespace orni::evolve
