#include "evolve/run.hpp"

#include <chrono>
#include <cmath>
#include <stdexcept>
#include <string>

namespace orni::evolve {

RunStatus run_evolution(Journal& journal, Evaluator& evaluator, const RunSettings& settings,
                        const std::function<void(const Progress&)>& report,
                        const std::atomic<bool>& stop) {
  validate(settings.ga);
  if (settings.generations < 1) throw std::invalid_argument("generations must be >= 1");
  if (settings.batch_size < 1) throw std::invalid_argument("batch size must be >= 1");
  using clock = std::chrono::steady_clock;
  const auto started = clock::now();
  const int n = settings.ga.population;
  // New individuals per later generation: the offspring, plus the survivors when re-evaluated.
  const std::int64_t per_generation =
      settings.ga.reevaluate_survivors
          ? n
          : static_cast<std::int64_t>(std::lround(settings.ga.replaced_fraction * n));

  Progress p;
  p.generations = settings.generations;
  auto elapsed = [&] { return std::chrono::duration<double>(clock::now() - started).count(); };

  int g = journal.last_generation();
  if (g < 0) {
    std::vector<Individual> first =
        initial_population(settings.ga, evaluator.gene_count(), settings.seed, journal.next_id());
    // Seeded (re-evolving from an earlier run): the given genomes take the first slots.
    for (std::size_t i = 0; i < settings.initial_genomes.size() && i < first.size(); ++i) {
      if (settings.initial_genomes[i].genes.size() != evaluator.gene_count()) {
        throw std::invalid_argument("seed genome " + std::to_string(i) + " has " +
                                    std::to_string(settings.initial_genomes[i].genes.size()) +
                                    " genes, the evaluator needs " +
                                    std::to_string(evaluator.gene_count()));
      }
      first[i].genome = settings.initial_genomes[i];
      first[i].origin = Origin::seeded;
    }
    journal.add_generation(first);
    g = 0;
  }
  for (;;) {
    std::vector<Individual> pop = journal.generation(g);
    if (static_cast<int>(pop.size()) != n) {
      throw std::runtime_error("journal generation " + std::to_string(g) + " has " +
                               std::to_string(pop.size()) + " individuals, the run needs " +
                               std::to_string(n));
    }
    std::vector<const Individual*> pending;
    for (const auto& ind : pop) {
      if (!ind.result) pending.push_back(&ind);
    }
    p.generation = g;
    std::vector<Candidate> batch_of;
    batch_of.reserve(pending.size());
    for (const Individual* ind : pending) batch_of.push_back({ind->id, ind->genome});
    // Each report is journaled as it comes; an evaluator working on several batches at once may
    // report them out of order, so which ones arrived is tracked, and each counts once.
    const std::size_t batch = static_cast<std::size_t>(settings.batch_size);
    std::vector<bool> reported((pending.size() + batch - 1) / batch, false);
    std::size_t reported_genomes = 0;
    bool stopping = false;
    auto mark = clock::now();
    const BatchesDone journal_them = [&](std::size_t first, std::vector<Result>&& results) {
      const std::size_t end = first + results.size();
      if (first % batch != 0 || results.empty() || end > pending.size() ||
          (end % batch != 0 && end != pending.size())) {
        throw std::runtime_error("evaluator reported " + std::to_string(results.size()) +
                                 " results from genome " + std::to_string(first) + " of " +
                                 std::to_string(pending.size()) + ", not whole batches");
      }
      for (std::size_t b = first / batch; b * batch < end; ++b) {
        if (reported[b]) {
          throw std::runtime_error("evaluator reported batch " + std::to_string(b) + " twice");
        }
        reported[b] = true;
      }
      std::vector<std::pair<std::int64_t, Result>> rows;
      rows.reserve(results.size());
      for (std::size_t i = first; i < end; ++i) {
        rows.emplace_back(pending[i]->id, std::move(results[i - first]));
      }
      journal.record_results(rows, std::chrono::duration<double>(clock::now() - mark).count());
      mark = clock::now();
      reported_genomes += rows.size();
      p.done += static_cast<std::int64_t>(rows.size());
      p.elapsed_s = elapsed();
      p.rate_per_s = p.elapsed_s > 0 ? static_cast<double>(p.done) / p.elapsed_s : 0;
      p.remaining = static_cast<std::int64_t>(pending.size() - reported_genomes) +
                    per_generation * (settings.generations - 1 - g);
      p.eta_s = p.rate_per_s > 0 ? static_cast<double>(p.remaining) / p.rate_per_s : 0;
      p.generation_finished = false;
      if (report) report(p);
      if (stop.load() && reported_genomes < pending.size()) stopping = true;
      return !stopping;
    };
    // Nothing to evaluate (a generation all evaluated before a kill): the evaluator is not
    // activated for it, so a resumed run with nothing left never reaches the rig.
    if (!pending.empty()) {
      evaluator.activate();
      evaluator.evaluate_batches(batch_of, batch, journal_them);
    }
    if (reported_genomes < pending.size()) {
      if (stopping) return RunStatus::stopped;
      throw std::runtime_error("evaluator returned " + std::to_string(reported_genomes) +
                               " results for " + std::to_string(pending.size()) + " genomes");
    }
    if (!journal.generation_complete(g)) journal.complete_generation(g);
    p.generation_finished = true;
    p.summary = journal.summaries().back();
    p.elapsed_s = elapsed();
    if (report) report(p);
    if (g + 1 >= settings.generations) return RunStatus::finished;
    if (stop.load()) return RunStatus::stopped;
    journal.add_generation(next_generation(settings.ga, journal.generation(g), settings.seed,
                                           journal.next_id()));
    ++g;
  }
}

}  // namespace orni::evolve
