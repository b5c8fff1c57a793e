#include "evolve/map_elites.hpp"

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <numbers>
#include <stdexcept>

#include "evolve/optimizer.hpp"
#include "evolve/rng.hpp"

namespace orni::evolve {

namespace {

std::string text(double v) {
  char b[32];
  const auto r = std::to_chars(b, b + sizeof b, v);
  return std::string(b, r.ptr);
}

template <class T>
std::string join(const std::vector<T>& v) {
  std::string s;
  for (const T& x : v) {
    if (!s.empty()) s += ',';
    if constexpr (std::is_same_v<T, std::string>) s += x;
    else if constexpr (std::is_same_v<T, double>) s += text(x);
    else s += std::to_string(x);
  }
  return s;
}

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  std::size_t at = 0;
  for (;;) {
    const std::size_t comma = s.find(',', at);
    out.push_back(s.substr(at, comma - at));
    if (comma == std::string::npos) return out;
    at = comma + 1;
  }
}

template <class T>
T parse(const std::string& key, const std::string& s) {
  T v{};
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  if (r.ec != std::errc() || r.ptr != s.data() + s.size()) {
    throw std::invalid_argument("the journal's " + key + " holds '" + s + "', not a number");
  }
  return v;
}

// A standard normal deviate from two uniforms (Box-Muller, the cosine branch): ours, so that
// the same seed gives the same numbers with any standard library.
double normal(Rng& rng) {
  const double u1 = 1.0 - rng.uniform();  // (0, 1]
  const double u2 = rng.uniform();
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

std::int64_t batch_count(const MapElitesSettings& s) {
  return (s.budget + s.batch_size - 1) / s.batch_size;
}

std::size_t batch_length(const MapElitesSettings& s, std::int64_t batch) {
  return static_cast<std::size_t>(std::min<std::int64_t>(s.batch_size, s.budget - batch * s.batch_size));
}

}  // namespace

void validate(const MapElitesSettings& s) {
  Repertoire probe;
  probe.spec = s.spec;
  probe.pattern = s.pattern;
  if (const std::string why = validate(probe); !why.empty()) {
    throw std::invalid_argument("MAP-Elites: " + why);
  }
  if (s.budget < 1 || s.budget > 1000000000) {
    throw std::invalid_argument("MAP-Elites: the budget must be 1 .. 1e9 evaluations");
  }
  if (s.batch_size < 1 || s.batch_size > 100000) {
    throw std::invalid_argument("MAP-Elites: the batch size must be 1 .. 100000");
  }
  if (s.initial_batches < 1) throw std::invalid_argument("MAP-Elites: initial batches must be >= 1");
  if (!(s.sigma_iso >= 0 && s.sigma_iso <= 2) || !(s.sigma_line >= 0 && s.sigma_line <= 2)) {
    throw std::invalid_argument("MAP-Elites: sigma_iso and sigma_line must be in [0, 2]");
  }
}

std::vector<std::pair<std::string, std::string>> map_elites_meta(const MapElitesSettings& s) {
  return {{"map_elites.pattern", std::string(to_string(s.pattern))},
          {"map_elites.budget", std::to_string(s.budget)},
          {"map_elites.batch_size", std::to_string(s.batch_size)},
          {"map_elites.initial_batches", std::to_string(s.initial_batches)},
          {"map_elites.sigma_iso", text(s.sigma_iso)},
          {"map_elites.sigma_line", text(s.sigma_line)},
          {"map_elites.names", join(s.spec.names)},
          {"map_elites.bins", join(s.spec.bins)},
          {"map_elites.lo", join(s.spec.lo)},
          {"map_elites.hi", join(s.spec.hi)}};
}

MapElitesSettings map_elites_from_meta(const Journal& journal) {
  auto get = [&](const std::string& key) {
    const auto v = journal.meta(key);
    if (!v) throw std::invalid_argument(journal.path() + " has no " + key + ": not a repertoire run");
    return *v;
  };
  MapElitesSettings s;
  s.seed = journal.seed();
  try {
    s.pattern = pattern_kind_from_string(get("map_elites.pattern"));
  } catch (const std::invalid_argument&) {
    throw std::invalid_argument("the journal's map_elites.pattern is not sine or bezier");
  }
  s.budget = parse<std::int64_t>("map_elites.budget", get("map_elites.budget"));
  s.batch_size = parse<int>("map_elites.batch_size", get("map_elites.batch_size"));
  s.initial_batches = parse<int>("map_elites.initial_batches", get("map_elites.initial_batches"));
  s.sigma_iso = parse<double>("map_elites.sigma_iso", get("map_elites.sigma_iso"));
  s.sigma_line = parse<double>("map_elites.sigma_line", get("map_elites.sigma_line"));
  s.spec.names = split(get("map_elites.names"));
  for (const auto& b : split(get("map_elites.bins"))) s.spec.bins.push_back(parse<int>("map_elites.bins", b));
  for (const auto& v : split(get("map_elites.lo"))) s.spec.lo.push_back(parse<double>("map_elites.lo", v));
  for (const auto& v : split(get("map_elites.hi"))) s.spec.hi.push_back(parse<double>("map_elites.hi", v));
  validate(s);
  return s;
}

Archive::Archive(RepertoireSpec spec) : spec_(std::move(spec)), cells_(cell_count(spec_)) {}

bool Archive::offer(const Genome& genome, const std::vector<double>& descriptor, double fitness) {
  if (descriptor.size() != spec_.bins.size()) {
    throw std::invalid_argument("a descriptor of " + std::to_string(descriptor.size()) +
                                " values for a grid of " + std::to_string(spec_.bins.size()));
  }
  Elite e;
  e.descriptor = descriptor;
  for (std::size_t i = 0; i < descriptor.size(); ++i) {
    if (!(descriptor[i] >= 0.0 && descriptor[i] <= 1.0)) {
      throw std::invalid_argument("descriptor " + spec_.names[i] + " = " + text(descriptor[i]) +
                                  " is outside [0, 1]");
    }
    e.cell.push_back(bin_of(descriptor[i], spec_.bins[i]));
  }
  const std::size_t at = cell_index(spec_, e.cell);
  std::optional<Elite>& slot = cells_[at];
  if (slot && !(fitness > slot->fitness)) return false;
  if (!slot) {
    order_.insert(std::lower_bound(order_.begin(), order_.end(), at), at);
    ++filled_;
  }
  e.genome = genome;
  e.fitness = fitness;
  slot = std::move(e);
  return true;
}

std::vector<Elite> Archive::elites() const {
  std::vector<Elite> out;
  out.reserve(filled_);
  for (const std::size_t at : order_) out.push_back(*cells_[at]);
  return out;
}

std::vector<Genome> plan_batch(const MapElitesSettings& s, std::size_t genes,
                               const Archive& archive, std::int64_t batch) {
  Rng rng(s.seed, static_cast<std::uint64_t>(batch));
  const std::size_t n = batch_length(s, batch);
  const bool random = batch < s.initial_batches || archive.filled() == 0;
  std::vector<Genome> out(n);
  for (Genome& child : out) {
    child.genes.resize(genes);
    if (random) {
      for (double& g : child.genes) g = rng.uniform(kGeneMin, kGeneMax);
      continue;
    }
    const Elite& x = archive.elite(static_cast<std::size_t>(rng.below(archive.filled())));
    const Elite& y = archive.elite(static_cast<std::size_t>(rng.below(archive.filled())));
    const double line = s.sigma_line * normal(rng);
    for (std::size_t k = 0; k < genes; ++k) {
      child.genes[k] = x.genome.genes[k] + s.sigma_iso * normal(rng) +
                       line * (y.genome.genes[k] - x.genome.genes[k]);
    }
    child = in_unit_box(s.pattern, child);
  }
  return out;
}

namespace {

// Offers a complete batch's ok results to the archive, in slot order.
void absorb(Archive& archive, const std::vector<Individual>& batch, const DescriptorFn& describe) {
  for (const Individual& ind : batch) {
    if (!ind.result || !ind.result->ok) continue;
    const auto d = describe(ind.genome);
    if (d) archive.offer(ind.genome, *d, ind.result->fitness);
  }
}

// The journal's batch `b` must be the one this run plans from the archive so far: the same
// seed, settings and evaluator (another run's journal is refused, not extended).
void check_planned(const std::vector<Individual>& stored, const std::vector<Genome>& planned,
                   std::int64_t b, const Journal& journal) {
  if (stored.size() != planned.size()) {
    throw JournalError(journal.path() + ": batch " + std::to_string(b) + " has " +
                       std::to_string(stored.size()) + " genomes, this run plans " +
                       std::to_string(planned.size()));
  }
  for (std::size_t i = 0; i < stored.size(); ++i) {
    if (stored[i].genome.genes != planned[i].genes) {
      throw JournalError(journal.path() + ": batch " + std::to_string(b) + " slot " +
                         std::to_string(i) + " is not the genome this run plans (another seed, "
                         "settings or descriptors)");
    }
  }
}

struct Clock {
  std::chrono::steady_clock::time_point started = std::chrono::steady_clock::now();
  double elapsed() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  }
};

// Evaluates the batch's pending individuals, journaling each report as it comes. False when
// stopped before all were in.
bool evaluate_pending(Journal& journal, Evaluator& evaluator, const std::vector<Individual>& batch,
                      std::size_t eval_batch, const std::atomic<bool>& stop,
                      const std::function<void(std::int64_t done_now)>& on_results) {
  std::vector<const Individual*> pending;
  for (const auto& ind : batch) {
    if (!ind.result) pending.push_back(&ind);
  }
  if (pending.empty()) return true;
  std::vector<Candidate> candidates;
  for (const Individual* ind : pending) candidates.push_back({ind->id, ind->genome});
  evaluator.activate();
  std::vector<bool> reported((pending.size() + eval_batch - 1) / eval_batch, false);
  std::size_t got = 0;
  auto mark = std::chrono::steady_clock::now();
  evaluator.evaluate_batches(candidates, eval_batch, [&](std::size_t first, std::vector<Result>&& results) {
    const std::size_t end = first + results.size();
    if (first % eval_batch != 0 || results.empty() || end > pending.size() ||
        (end % eval_batch != 0 && end != pending.size())) {
      throw std::runtime_error("evaluator reported " + std::to_string(results.size()) +
                               " results from genome " + std::to_string(first) + ", not whole batches");
    }
    for (std::size_t b = first / eval_batch; b * eval_batch < end; ++b) {
      if (reported[b]) throw std::runtime_error("evaluator reported batch " + std::to_string(b) + " twice");
      reported[b] = true;
    }
    std::vector<std::pair<std::int64_t, Result>> rows;
    for (std::size_t i = first; i < end; ++i) rows.emplace_back(pending[i]->id, std::move(results[i - first]));
    const auto now = std::chrono::steady_clock::now();
    journal.record_results(rows, std::chrono::duration<double>(now - mark).count());
    mark = now;
    got += rows.size();
    on_results(static_cast<std::int64_t>(rows.size()));
    return !(stop.load() && got < pending.size());
  });
  if (got < pending.size() && !stop.load()) {
    throw std::runtime_error("evaluator returned " + std::to_string(got) + " results for " +
                             std::to_string(pending.size()) + " genomes");
  }
  return got == pending.size();
}

// Plans batch `b` into the journal: its genomes, in slot order, origin random or proposed.
void add_batch(Journal& journal, const std::vector<Genome>& planned, std::int64_t b, bool random) {
  std::vector<Individual> plan(planned.size());
  const std::int64_t id0 = journal.next_id();
  for (std::size_t i = 0; i < plan.size(); ++i) {
    plan[i].id = id0 + static_cast<std::int64_t>(i);
    plan[i].generation = static_cast<int>(b);
    plan[i].slot = static_cast<int>(i);
    plan[i].genome = planned[i];
    plan[i].origin = random ? Origin::random : Origin::proposed;
  }
  journal.add_generation(plan);
}

// The best elite's fitness; 0 for an empty archive.
double best_fitness(const Archive& archive) {
  double best = 0;
  for (std::size_t i = 0; i < archive.filled(); ++i) {
    best = i == 0 ? archive.elite(i).fitness : std::max(best, archive.elite(i).fitness);
  }
  return best;
}

}  // namespace

RunStatus run_map_elites(Journal& journal, Evaluator& evaluator, const MapElitesSettings& s,
                         const DescriptorFn& describe, int eval_batch,
                         const std::function<void(const MapElitesProgress&)>& report,
                         const std::atomic<bool>& stop, Repertoire* out) {
  validate(s);
  if (eval_batch < 1) throw std::invalid_argument("the evaluator's batch must be >= 1");
  if (gene_count(s.pattern) != evaluator.gene_count()) {
    throw std::invalid_argument("MAP-Elites over " + std::string(to_string(s.pattern)) +
                                " genomes, the evaluator takes " + std::to_string(evaluator.gene_count()) + " genes");
  }
  const std::size_t genes = evaluator.gene_count();
  const std::int64_t batches = batch_count(s);
  Archive archive(s.spec);
  const Clock clock;
  MapElitesProgress p;
  p.run.generations = static_cast<int>(batches);
  auto finish = [&](RunStatus status) {
    if (out != nullptr) {
      out->pattern = s.pattern;
      out->spec = s.spec;
      out->elites = archive.elites();
      out->evaluations = journal.evaluations();
    }
    return status;
  };
  const int last = journal.last_generation();
  if (last >= batches) {
    throw JournalError(journal.path() + " holds " + std::to_string(last + 1) + " batches, the budget " +
                       std::to_string(batches));
  }
  for (std::int64_t b = 0; b < batches; ++b) {
    const std::vector<Genome> planned = plan_batch(s, genes, archive, b);
    if (b > last) {
      add_batch(journal, planned, b, b < s.initial_batches || archive.filled() == 0);
    }
    std::vector<Individual> batch = journal.generation(static_cast<int>(b));
    check_planned(batch, planned, b, journal);
    if (!journal.generation_complete(static_cast<int>(b))) {
      p.run.generation = static_cast<int>(b);
      const std::int64_t pending = std::count_if(batch.begin(), batch.end(),
                                                 [](const Individual& i) { return !i.result; });
      std::int64_t done_here = 0;
      const bool whole = evaluate_pending(journal, evaluator, batch, static_cast<std::size_t>(eval_batch),
                                          stop, [&](std::int64_t n) {
        done_here += n;
        p.run.done += n;
        p.run.elapsed_s = clock.elapsed();
        p.run.rate_per_s = p.run.elapsed_s > 0 ? static_cast<double>(p.run.done) / p.run.elapsed_s : 0;
        p.run.remaining = (pending - done_here) + (s.budget - std::min(s.budget, (b + 1) * s.batch_size));
        p.run.eta_s = p.run.rate_per_s > 0 ? static_cast<double>(p.run.remaining) / p.run.rate_per_s : 0;
        p.run.generation_finished = false;
        if (report) report(p);
      });
      if (!whole) return finish(RunStatus::stopped);
      journal.complete_generation(static_cast<int>(b));
      batch = journal.generation(static_cast<int>(b));
      absorb(archive, batch, describe);
      p.run.generation_finished = true;
      p.run.summary = journal.summaries().back();
      p.run.elapsed_s = clock.elapsed();
      p.filled = archive.filled();
      p.best = best_fitness(archive);
      if (report) report(p);
      if (stop.load() && b + 1 < batches) return finish(RunStatus::stopped);
    } else {
      absorb(archive, batch, describe);
    }
  }
  return finish(RunStatus::finished);
}

// ---- Behaviour ------------------------------------------------------------------------

Harmonic first_harmonic(std::span<const double> x) {
  const std::size_t n = x.size();
  if (n < 2) return {};
  double a = 0, b = 0;  // sum x cos, sum x sin
  for (std::size_t i = 0; i < n; ++i) {
    const double w = 2.0 * std::numbers::pi * static_cast<double>(i) / static_cast<double>(n);
    a += x[i] * std::cos(w);
    b += x[i] * std::sin(w);
  }
  a *= 2.0 / static_cast<double>(n);
  b *= 2.0 / static_cast<double>(n);
  // A sin(w + phi) = A sin(phi) cos(w) + A cos(phi) sin(w): a = A sin(phi), b = A cos(phi).
  return {std::hypot(a, b), std::atan2(a, b)};
}

namespace {

double wrap_pi(double a) {
  a = std::remainder(a, 2.0 * std::numbers::pi);  // [-pi, pi]
  return a <= -std::numbers::pi ? a + 2.0 * std::numbers::pi : a;
}

// Pattern channel c's displacement from rest in the table, µs, its sign undone.
std::vector<double> channel_us(const TableBuild& build, const ChannelMap& map,
                               const ServoLimitSet& limits, std::size_t c) {
  const auto servo = static_cast<std::size_t>(map.servo[c]);
  std::vector<double> v;
  v.reserve(build.table.size());
  for (const auto& row : build.table) {
    v.push_back(map.sign[c] * (static_cast<double>(row[servo]) - limits[servo].rest_pulse_us));
  }
  return v;
}

double excursion_us(const ServoLimits& l) {
  return std::max(l.max_pulse_us - l.rest_pulse_us, l.rest_pulse_us - l.min_pulse_us);
}

}  // namespace

std::optional<Behaviour> table_behaviour(const TableBuild& build, const ChannelMap& map,
                                         const ServoLimitSet& limits, bool direct_actuation) {
  if (build.refused || build.table.size() < 2 || !(build.period_s > 0)) return std::nullopt;
  std::vector<double> flap, pitch;
  if (direct_actuation) {
    flap = channel_us(build, map, limits, 0);
    pitch = channel_us(build, map, limits, 2);
  } else {
    const std::vector<double> a = channel_us(build, map, limits, 1);
    const std::vector<double> b = channel_us(build, map, limits, 2);
    for (std::size_t i = 0; i < a.size(); ++i) {
      flap.push_back(0.5 * (a[i] + b[i]));
      pitch.push_back(0.5 * (a[i] - b[i]));
    }
  }
  const Harmonic f = first_harmonic(flap);
  const Harmonic q = first_harmonic(pitch);
  Behaviour out;
  out.flap_hz = 1.0 / build.period_s;
  out.stroke_us = f.amplitude;
  out.phase_rad = wrap_pi(q.phase_rad - f.phase_rad);
  return out;
}

RepertoireSpec behaviour_spec(PatternKind kind, const PatternRanges& ranges,
                              const ServoLimitSet& limits, const ChannelMap& map,
                              bool direct_actuation, std::vector<int> bins) {
  RepertoireSpec s;
  s.names = {"flap_hz", "stroke_us", "phase_rad"};
  s.bins = std::move(bins);
  if (kind == PatternKind::sine) {
    s.lo.push_back(ranges.freq_min_hz);
    s.hi.push_back(ranges.freq_max_hz);
  } else {
    s.lo.push_back(1.0 / ranges.period_max_s);
    s.hi.push_back(1.0 / ranges.period_min_s);
  }
  const auto servo = [&](std::size_t c) { return limits[static_cast<std::size_t>(map.servo[c])]; };
  s.lo.push_back(0.0);
  s.hi.push_back(direct_actuation ? excursion_us(servo(0))
                                  : 0.5 * (excursion_us(servo(1)) + excursion_us(servo(2))));
  s.lo.push_back(-std::numbers::pi);
  s.hi.push_back(std::numbers::pi);
  return s;
}

std::vector<double> normalise(const RepertoireSpec& spec, const Behaviour& b) {
  const double v[3] = {b.flap_hz, b.stroke_us, b.phase_rad};
  std::vector<double> out;
  for (std::size_t i = 0; i < 3 && i < spec.lo.size(); ++i) {
    out.push_back(std::clamp((v[i] - spec.lo[i]) / (spec.hi[i] - spec.lo[i]), 0.0, 1.0));
  }
  return out;
}

}  // namespace orni::evolve
