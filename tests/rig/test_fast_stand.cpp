// Fast mode (rig/fast_stand.hpp): the rig evaluator against an in-process simulated stand on a
// stepped clock, through the same session, trials and journal as over a pty. A run killed at a
// trial resumes to the same final journal (every trial on a rig of its own, its noise from the
// seed, the individual and the attempt); the `sim:` spec's bad input is named.
#include <gtest/gtest.h>

#include <filesystem>
#include <thread>

#include <unistd.h>
#include <nlohmann/json.hpp>

#include "evolve/ga.hpp"
#include "evolve/rng.hpp"
#include "evolve/run.hpp"
#include "rig/fast_stand.hpp"
#include "rig/pty_endpoint.hpp"
#include "rig/rig_evaluator.hpp"

namespace orni::rig {
namespace {

namespace fs = std::filesystem;

struct Killed {};

// Dies (throws Killed) at its nth evaluate call: before the trial or after it was journaled.
class Killer : public evolve::Evaluator {
 public:
  Killer(evolve::Evaluator& inner, int at, bool after) : inner_(inner), at_(at), after_(after) {}
  ~Killer() override { deactivate(); }
  bool deterministic() const override { return false; }
  std::size_t gene_count() const override { return inner_.gene_count(); }
  std::string describe() const override { return "killer"; }

 protected:
  void do_activate() override { inner_.activate(); }
  void do_deactivate() override { inner_.deactivate(); }
  std::vector<evolve::Result> do_evaluate(std::span<const evolve::Candidate> b) override {
    if (++calls_ == at_ && !after_) throw Killed{};
    auto r = inner_.evaluate(b);
    if (calls_ == at_) throw Killed{};
    return r;
  }

 private:
  evolve::Evaluator& inner_;
  int at_, calls_ = 0;
  bool after_;
};

RigEvaluatorConfig fast_config(FastStand& stand) {
  RigEvaluatorConfig c;
  c.link_spec = "sim:";
  c.open_trial_link = [&stand](std::uint64_t key) { return stand.open(key); };
  c.pattern = evolve::PatternKind::sine;
  c.ranges.amplitude_max = 3;
  c.ranges.freq_min_hz = 4;
  c.ranges.freq_max_hz = 5;
  c.map = default_channel_map(true);
  c.limits.rig_id = 1;
  c.limits.tick_us = 1000;
  c.limits.calibrated_utc = "2026-12-18T00:00:00Z";
  for (auto& ch : c.limits.channel) ch.limits = {1150, 1850, 1500, 4800};
  c.limits_path = "test-limits.toml";
  c.base = default_trial_base();
  c.session.clock = &stand.clock();
  c.sleep_cooldown = false;
  return c;
}

evolve::RunSettings run_settings() {
  evolve::RunSettings rs;
  rs.ga.population = 4;
  rs.generations = 2;
  rs.seed = 3;
  rs.batch_size = 1;
  return rs;
}

// Everything a journal holds of a run but the trials' wall-clock start times.
struct Snapshot {
  std::vector<std::tuple<std::int64_t, std::vector<double>, std::string, bool, double>> individuals;
  std::vector<std::tuple<std::int64_t, int, TrialOutcome, std::string, double, std::string,
                         std::string, std::string>> trials;
  bool operator==(const Snapshot&) const = default;
};

Snapshot snapshot(const evolve::Journal& j) {
  Snapshot s;
  for (int g = 0; g <= j.last_generation(); ++g) {
    for (const evolve::Individual& i : j.generation(g)) {
      s.individuals.emplace_back(i.id, i.genome.genes, std::string(evolve::to_string(i.origin)),
                                 i.result && i.result->ok, i.result ? i.result->fitness : 0.0);
    }
  }
  for (const TrialRecord& t : rig::trials(j)) {
    s.trials.emplace_back(t.individual, t.attempt, t.outcome, t.reason, t.duration_s,
                          t.summary_json, t.table, t.samples);
  }
  return s;
}

const char* kSpec = "sim:preset=direct-sine,gap=mild,seed=3";

class FastStandTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("orni_fast_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()) +
            "_" + std::to_string(::getpid()));  // another worktree's run of the same test: its own
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
  std::atomic<bool> no_stop_{false};
};

TEST_F(FastStandTest, ARunKilledAtARandomTrialResumesToTheSameJournal) {
  const std::string whole = (dir_ / "whole.db").string();
  {
    FastStand stand(kSpec);
    evolve::Journal j = evolve::Journal::create(whole, {}, 3);
    RigEvaluator ev(fast_config(stand), &j);
    ASSERT_EQ(evolve::run_evolution(j, ev, run_settings(), {}, no_stop_), evolve::RunStatus::finished);
  }
  const Snapshot want = snapshot(evolve::Journal::open_read_only(whole));
  ASSERT_EQ(want.individuals.size(), 8u);  // 4, then 2 offspring and 2 survivors (inherited)
  ASSERT_EQ(want.trials.size(), 4u + 2u);
  for (const auto& t : want.trials) ASSERT_EQ(std::get<2>(t), TrialOutcome::scored) << std::get<3>(t);
  // The kill: at a trial drawn from a fixed seed (1..6), once before its trial, once after it
  // was journaled (its result not yet recorded).
  evolve::Rng pick(15, 0);
  for (const bool after : {false, true}) {
    const int at = 1 + static_cast<int>(pick.below(6));
    const std::string path = (dir_ / ("killed" + std::to_string(after) + ".db")).string();
    {
      FastStand stand(kSpec);
      evolve::Journal j = evolve::Journal::create(path, {}, 3);
      RigEvaluator ev(fast_config(stand), &j);
      Killer k(ev, at, after);
      EXPECT_THROW(evolve::run_evolution(j, k, run_settings(), {}, no_stop_), Killed);
    }
    {
      FastStand stand(kSpec);  // a new process: a new stand, nothing carried over
      evolve::Journal j = evolve::Journal::open(path);
      RigEvaluator ev(fast_config(stand), &j);
      ASSERT_EQ(evolve::run_evolution(j, ev, run_settings(), {}, no_stop_),
                evolve::RunStatus::finished);
    }
    EXPECT_TRUE(snapshot(evolve::Journal::open_read_only(path)) == want)
        << "killed at evaluation " << at << (after ? " after" : " before") << " its trial";
  }
}

TEST_F(FastStandTest, EachTrialOnItsOwnRigSeededByItsKey) {
  // The same genome measured twice (repeats 2): two rigs, two noise draws, two different
  // measurements; the same run again measures the very same two.
  auto measure = [&](const std::string& name) {
    FastStand stand(kSpec);
    evolve::Journal j = evolve::Journal::create((dir_ / name).string(), {}, 1);
    evolve::GaConfig ga;
    ga.population = 4;
    j.add_generation(evolve::initial_population(ga, 7, 1, 0));
    RigEvaluatorConfig c = fast_config(stand);
    c.repeats = 2;
    RigEvaluator ev(c, &j);
    const evolve::Genome g{{-0.5, 0.2, -0.8, -0.3, -1, 0, 0.0}};
    const evolve::Candidate cand{0, g};
    ev.activate();
    EXPECT_TRUE(ev.evaluate(std::span<const evolve::Candidate>(&cand, 1))[0].ok);
    std::vector<double> f;
    for (const auto& t : rig::trials(j, 0)) f.push_back(nlohmann::json::parse(t.summary_json)["fitness_N"]);
    return f;
  };
  const std::vector<double> a = measure("a.db"), b = measure("b.db");
  ASSERT_EQ(a.size(), 2u);
  EXPECT_NE(a[0], a[1]);
  EXPECT_EQ(a, b);
}

// ---- Fast mode against the pty (real time) --------------------------------------------------

// One trial of the fast run (f) against the same trial over the pty (p): equal but for the pty's
// timing (docs/rig.md, "Fast mode"). `first`: the run's first trial.
void expect_same_trial(const TrialRecord& f, const TrialRecord& p, bool first) {
  ASSERT_EQ(f.outcome, TrialOutcome::scored) << f.reason;
  EXPECT_EQ(f.individual, p.individual);
  EXPECT_EQ(f.attempt, p.attempt);
  EXPECT_EQ(p.outcome, f.outcome);
  EXPECT_EQ(p.reason, f.reason);
  EXPECT_EQ(p.table, f.table);
  nlohmann::json fs = nlohmann::json::parse(f.summary_json), ps = nlohmann::json::parse(p.summary_json);
  std::int64_t settle = -1;  // the first sample of the settle cycle (phase event 1)
  std::int64_t last_event = -1;  // the rig's last event (the player done): after it, the host
                                 // disarms when its clock says, on the pty when the pty says
  for (const auto& e : fs["events"]) {
    if (e["code"] == 2 && e["arg"] == 1) settle = e["sample_index"].get<std::int64_t>();
    last_event = std::max(last_event, e["sample_index"].get<std::int64_t>());
  }
  // The pty's timing: how many samples at rest the capture caught before the run started
  // (the sample indices shift by it), the rig's clock at the start (the events' times shift),
  // and so the duty (over every captured sample) and the cool-down (duty x host seconds).
  const std::int64_t shift = ps["measured_samples_from"].get<std::int64_t>() -
                             fs["measured_samples_from"].get<std::int64_t>();
  EXPECT_EQ(ps["measured_samples_to"].get<std::int64_t>() - fs["measured_samples_to"].get<std::int64_t>(), shift);
  ASSERT_EQ(fs["events"].size(), ps["events"].size());
  // The first event is the rig armed, when the host's command came; from the start of the run
  // (the second) on, every event is the rig's own doing, at the same ticks.
  const std::int64_t dt = ps["events"][1]["t_ms"].get<std::int64_t>() - fs["events"][1]["t_ms"].get<std::int64_t>();
  for (std::size_t e = 0; e < fs["events"].size(); ++e) {
    nlohmann::json fe = fs["events"][e], pe = ps["events"][e];
    if (e >= 1) {
      EXPECT_EQ(pe["t_ms"].get<std::int64_t>() - fe["t_ms"].get<std::int64_t>(), dt) << "event " << e;
    }
    if (fe["sample_index"].get<std::int64_t>() >= 0) {
      EXPECT_EQ(pe["sample_index"].get<std::int64_t>() - fe["sample_index"].get<std::int64_t>(), shift);
    }
    for (auto* j : {&fe, &pe}) j->erase("t_ms"), j->erase("sample_index");
    EXPECT_EQ(fe, pe) << "event " << e;
  }
  for (const char* k : {"measured_samples_from", "measured_samples_to", "events", "duty", "cooldown_s"}) {
    fs.erase(k);
    ps.erase(k);
  }
  EXPECT_EQ(fs, ps);  // fitness, forces, cycle means, spread, samples measured, faults: exactly
  // The samples aligned by the shift: forces and commanded pulses exactly (index and seq are
  // the capture's and the rig's counters), every one on the first trial (both rigs fresh from
  // boot), from the settle cycle on after it: the pty's one rig may still carry the previous
  // trial's swing, dying out within the ramp-in cycle (a fast rig starts each trial at rest).
  // The measured positions ride on every 10th seq, the rig's counter: where both carry one, it
  // is the same.
  ASSERT_GT(settle, 0);
  const std::int64_t from = first ? 0 : settle;
  const std::vector<RigSample> fx = decode_samples(f.samples), px = decode_samples(p.samples);
  std::size_t compared = 0;
  for (std::size_t k = 0; k < fx.size(); ++k) {
    const std::int64_t q = static_cast<std::int64_t>(k) + shift;
    if (q < 0 || q >= static_cast<std::int64_t>(px.size())) continue;
    ++compared;
    if (static_cast<std::int64_t>(k) < from || static_cast<std::int64_t>(k) > last_event) continue;
    const RigSample &a = fx[k], &b = px[static_cast<std::size_t>(q)];
    ASSERT_TRUE(a.force_mN == b.force_mN) << "sample " << k;
    ASSERT_TRUE(a.commanded_us == b.commanded_us) << "sample " << k;
    if (a.measured_us != std::array<std::uint16_t, 3>{} && b.measured_us != std::array<std::uint16_t, 3>{}) {
      ASSERT_TRUE(a.measured_us == b.measured_us) << "sample " << k;
    }
  }
  EXPECT_GE(compared + 1, fx.size());  // every one but at most the first (caught before the pty's)
}

// The same short run (a GA of 4, then 2 offspring) on the same stand, once in fast mode and once
// on a SimRig served over a real pty in real time (what `orni rig-sim` serves), the load cell
// noise-free. What may differ is the pty's timing, listed in docs/rig.md ("Fast mode").
TEST_F(FastStandTest, FastVsPtyGiveTheSameJournal) {
  const std::string spec = std::string(kSpec) + ",loadcell.noise_counts=0,loadcell.drift_counts=0";
  auto tune = [](RigEvaluatorConfig& c) {
    // A noise-free cell repeats itself wherever the force is flat (at rest, at a stroke's end):
    // the stuck-cell checks are for a live cell, and off here.
    c.trial.baseline_samples = 10;  // under 20: no check at rest
    c.trial.stuck_samples = 1 << 30;
  };
  const std::string fast_db = (dir_ / "fast.db").string(), pty_db = (dir_ / "pty.db").string();
  {
    FastStand stand(spec);
    evolve::Journal j = evolve::Journal::create(fast_db, {}, 3);
    RigEvaluatorConfig c = fast_config(stand);
    tune(c);
    RigEvaluator ev(c, &j);
    ASSERT_EQ(evolve::run_evolution(j, ev, run_settings(), {}, no_stop_), evolve::RunStatus::finished);
  }
  {
    auto ep = PtyEndpoint::open(PtyFraming::cobs);
    SimRig rig(parse_fast_stand_spec(spec), *ep);
    std::thread served([&] { rig.run(1.0); });
    FastStand unused(spec);
    RigEvaluatorConfig c = fast_config(unused);
    tune(c);
    c.open_trial_link = nullptr;
    const std::string host = ep->host_spec();
    c.open_link = [host] { return drivers::open_link(host); };
    c.sleep_cooldown = true;  // one rig for the run: it rests between trials, as on a stand
    c.session.clock = nullptr;
    c.limits.rig_id = rig.config().identity.rig_id;
    evolve::Journal j = evolve::Journal::create(pty_db, {}, 3);
    std::string failed;  // the rig's thread is joined before any failure leaves the scope
    try {
      RigEvaluator ev(c, &j);
      if (evolve::run_evolution(j, ev, run_settings(), {}, no_stop_) != evolve::RunStatus::finished) {
        failed = "the pty run did not finish";
      }
    } catch (const std::exception& e) {
      failed = e.what();
    }
    rig.request_stop();
    served.join();
    ASSERT_EQ(failed, "");
  }
  const evolve::Journal fj = evolve::Journal::open_read_only(fast_db);
  const evolve::Journal pj = evolve::Journal::open_read_only(pty_db);
  // The individuals: genomes, origins and fitnesses, exactly.
  const Snapshot fast = snapshot(fj), pty = snapshot(pj);
  ASSERT_EQ(fast.individuals.size(), 8u);
  EXPECT_TRUE(fast.individuals == pty.individuals);
  const std::vector<TrialRecord> ft = rig::trials(fj), pt = rig::trials(pj);
  ASSERT_EQ(ft.size(), 6u);
  ASSERT_EQ(pt.size(), ft.size());
  for (std::size_t i = 0; i < ft.size(); ++i) {
    SCOPED_TRACE("trial " + std::to_string(i));
    expect_same_trial(ft[i], pt[i], i == 0);
  }
}

TEST(FastStandSpec, SettingsAndBadOnesAreNamed) {
  const SimRigConfig c = parse_fast_stand_spec("sim:preset=cable-bezier,gap=severe,seed=9,loadcell.noise_counts=0");
  EXPECT_EQ(c.preset, "cable-bezier");
  EXPECT_EQ(c.gap.drag_scale, 1.40);
  EXPECT_EQ(c.seed, 9u);
  EXPECT_EQ(c.loadcell.noise_counts, 0.0);
  EXPECT_TRUE(is_fast_stand_spec("sim:"));
  EXPECT_FALSE(is_fast_stand_spec("serial:/dev/ttyACM0@115200"));
  auto msg = [](const std::string& spec) {
    try {
      parse_fast_stand_spec(spec);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(msg("sim:gap=huge"), "sim: link: gap level 'huge' is not none, mild or severe");
  EXPECT_EQ(msg("sim:nonsense"), "sim: link: 'nonsense' is not key=value");
  EXPECT_EQ(msg("sim:servo0.tau_s=abc"), "sim: link: servo0.tau_s: 'abc' is not a number");
  EXPECT_NE(msg("sim:preset=paper-plane").find("sim: link: preset: "), std::string::npos);
}

}  // namespace
}  // namespace orni::rig
