// Simulator benchmarks (docs/performance.md).
//
//  BM_Evaluate/<model>   one full sim::evaluate of a 1 s flight (500 steps at 2 ms): world and
//                        ornithopter construction, pattern, actuators, aero, world step,
//                        observation, explosion checks, metrics.
//  BM_BareStep/<model>   the same bodies and joints, actuators configured once with the
//                        pattern's command at t = 0, then only World::step, 500 steps per run
//                        (construction outside the timing). What ODE alone costs.
//  BM_Paired/<model>     one Evaluate and one BareStep run alternated, each timed by the thread
//                        CPU clock; their ratio is robust to a machine whose speed drifts.
//  BM_StepWork/<model>   our per-step work alone (pattern, actuators, aero, observe, checks) on
//                        a frozen state, no world step.
//  BM_Build/<model>      World + Ornithopter construction and destruction (part of Evaluate).
//  BM_FramePaired/<preset>  the preset's flight under still air (aero.frame=world, the default)
//                        and under the body-relative drag (aero.frame=body) alternated, each
//                        timed by the thread CPU clock: the whole flight per step (the two
//                        readings fly a little differently, so this includes the dynamics).
//  BM_StepWorkFrame/<preset>  our per-step work (as BM_StepWork) under each reading, alternated
//                        in blocks of 64 calls on two frozen states: the drag's own cost.
//  BM_DrivePaired/<preset>  the preset's flight with its actuators velocity-driven (the paper's)
//                        and driven as position servos following the genome's servo table
//                        (drive=servo-table), alternated, each timed by the thread CPU clock:
//                        the whole flight per step (issue 14: at most 10 % more).
//  BM_Aero/...           the aerodynamic force of one wing (paper: body-relative; paper_world:
//                        still air, with a root velocity).
//  BM_PatternVelocity/.. one velocity command of a decoded pattern.
//
// bench/overhead.py turns the medians of these into the per-model overhead table.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <ctime>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "evolve/pattern.hpp"
#include "sim/aero.hpp"
#include "sim/evaluate.hpp"
#include "sim/ode.hpp"
#include "sim/ornithopter.hpp"
#include "sim/presets.hpp"

namespace {

using orni::evolve::Genome;
using orni::evolve::Pattern;
using orni::evolve::PatternKind;
using orni::sim::Actuation;
using orni::sim::AeroFrame;
using orni::sim::AeroModel;
using orni::sim::FlightSpec;
using orni::sim::ModelSpec;
using orni::sim::Outcome;
using orni::sim::Vec3;

constexpr double kDuration_s = 1.0;

struct Case {
  const char* name;
  const char* preset;
  Actuation actuation;
  AeroModel aero;
};

constexpr std::array<Case, 4> kCases{{
    {"direct", "direct-sine", Actuation::direct, AeroModel::paper},
    {"direct_blade_element", "direct-sine", Actuation::direct, AeroModel::blade_element},
    {"cable", "cable-sine", Actuation::cable, AeroModel::paper},
    {"cable_literal", "cable-sine", Actuation::cable_literal, AeroModel::paper},
}};

// The model, flight and pattern of one case, chosen once (outside any timing).
struct Setup {
  ModelSpec model;
  FlightSpec flight;
  std::optional<Pattern> pattern;
  std::string label;  // which pattern, and how the bare run ends
  std::string error;  // non-empty: the case cannot be benchmarked
  long steps = 0;
};

Setup make_setup(const Case& c) {
  Setup s;
  orni::sim::Preset p = orni::sim::preset(c.preset);
  s.model = p.model;
  s.model.actuation = c.actuation;
  s.model.aero.model = c.aero;
  s.model.aero.strips = 8;
  s.flight = p.flight;
  s.flight.duration_s = kDuration_s;
  s.steps = std::lround(s.flight.duration_s / s.flight.dt_s);

  // The preset's demonstration if it completes the 1 s flight, else the still pattern
  // (all amplitudes 0: the actuators hold the wings while the body falls).
  const Pattern demo = Pattern::decode(p.pattern, p.demo, p.ranges);
  const orni::sim::Evaluation ev = orni::sim::evaluate(s.model, s.flight, demo);
  if (ev.outcome == Outcome::completed) {
    s.pattern = demo;
    s.label = "demo";
  } else {
    const Genome still{{-1, 0, -1, 0, -1, 0, 0}};
    const Pattern st = Pattern::decode(PatternKind::sine, still, p.ranges);
    const orni::sim::Evaluation ev2 = orni::sim::evaluate(s.model, s.flight, st);
    if (ev2.outcome != Outcome::completed) {
      s.error = "demo and still patterns both explode: " + ev2.reason;
      return s;
    }
    s.pattern = st;
    s.label = "still (demo: " + std::string(orni::sim::to_string(ev.outcome)) + ")";
  }

  // The bare run once, to say how it ends (explosion checks are not part of its timing).
  orni::sim::World w(s.model.gravity_mps2);
  orni::sim::Ornithopter o(w, s.model, Vec3(0, 0, s.flight.start_height_m), false);
  o.apply(s.pattern->velocity(0.0));
  try {
    for (long i = 0; i < s.steps; ++i) w.step(s.flight.dt_s);
  } catch (const orni::sim::OdeError& e) {
    s.error = std::string("bare step: ") + e.what();
    return s;
  }
  std::string detail;
  const Outcome bare = o.check(s.flight, detail);
  if (bare == Outcome::non_finite) {
    s.error = "bare step: state not finite after 1 s";
    return s;
  }
  s.label += "; bare end: " + std::string(orni::sim::to_string(bare));
  return s;
}

const Setup& setup(std::size_t i) {
  static std::array<std::optional<Setup>, kCases.size()> cache;
  if (!cache[i]) cache[i] = make_setup(kCases[i]);
  return *cache[i];
}

void set_step_counters(benchmark::State& state, double steps) {
  state.counters["steps_per_s"] = benchmark::Counter(steps, benchmark::Counter::kIsRate);
  // kIsRate | kInvert: seconds per step (the console prints it with an SI prefix, e.g. 7.0us).
  state.counters["s_per_step"] =
      benchmark::Counter(steps, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

void BM_Evaluate(benchmark::State& state, std::size_t i) {
  const Setup& s = setup(i);
  if (!s.error.empty()) {
    state.SkipWithError(s.error.c_str());
    return;
  }
  long steps = 0;
  for (auto _ : state) {
    const orni::sim::Evaluation ev = orni::sim::evaluate(s.model, s.flight, *s.pattern);
    steps += ev.metrics.steps;
    benchmark::DoNotOptimize(ev.fitness);
  }
  set_step_counters(state, static_cast<double>(steps));
  state.SetLabel(s.label);
}

void BM_BareStep(benchmark::State& state, std::size_t i) {
  const Setup& s = setup(i);
  if (!s.error.empty()) {
    state.SkipWithError(s.error.c_str());
    return;
  }
  const double dt = s.flight.dt_s;
  const orni::evolve::ChannelValues cmd = s.pattern->velocity(0.0);
  long steps = 0;
  for (auto _ : state) {
    state.PauseTiming();
    auto w = std::make_unique<orni::sim::World>(s.model.gravity_mps2);
    auto o = std::make_unique<orni::sim::Ornithopter>(*w, s.model,
                                                      Vec3(0, 0, s.flight.start_height_m), false);
    o->apply(cmd);
    state.ResumeTiming();
    for (long k = 0; k < s.steps; ++k) w->step(dt);
    state.PauseTiming();
    steps += s.steps;
    o.reset();
    w.reset();
    state.ResumeTiming();
  }
  set_step_counters(state, static_cast<double>(steps));
  state.SetLabel(s.label);
}

double thread_cpu_s() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// Evaluate and bare step alternated one run each, timed by the thread's CPU clock: both see the
// same machine state, so their ratio holds on a shared machine whose speed drifts between
// (and during) benchmarks. Counters: us per step of each, and overhead % = eval / bare - 1.
void BM_Paired(benchmark::State& state, std::size_t i) {
  const Setup& s = setup(i);
  if (!s.error.empty()) {
    state.SkipWithError(s.error.c_str());
    return;
  }
  const double dt = s.flight.dt_s;
  const orni::evolve::ChannelValues cmd = s.pattern->velocity(0.0);
  double eval_s = 0, bare_s = 0;
  long eval_steps = 0, bare_steps = 0;
  for (auto _ : state) {
    double t0 = thread_cpu_s();
    const orni::sim::Evaluation ev = orni::sim::evaluate(s.model, s.flight, *s.pattern);
    eval_s += thread_cpu_s() - t0;
    eval_steps += ev.metrics.steps;
    benchmark::DoNotOptimize(ev.fitness);

    orni::sim::World w(s.model.gravity_mps2);
    orni::sim::Ornithopter o(w, s.model, Vec3(0, 0, s.flight.start_height_m), false);
    o.apply(cmd);
    t0 = thread_cpu_s();
    for (long k = 0; k < s.steps; ++k) w.step(dt);
    bare_s += thread_cpu_s() - t0;
    bare_steps += s.steps;
  }
  const double e = eval_s / static_cast<double>(eval_steps);
  const double b = bare_s / static_cast<double>(bare_steps);
  state.counters["eval_us_per_step"] = e * 1e6;
  state.counters["bare_us_per_step"] = b * 1e6;
  state.counters["overhead_pct"] = (e / b - 1) * 100;
  state.SetLabel(s.label);
}

// Our per-step work alone, without the world step: pattern command, actuators and aero
// (apply), observation and explosion checks, on a state frozen 0.2 s into the flight. apply()
// keeps adding to ODE's force accumulators, which no step consumes; harmless.
void BM_StepWork(benchmark::State& state, std::size_t i) {
  const Setup& s = setup(i);
  if (!s.error.empty()) {
    state.SkipWithError(s.error.c_str());
    return;
  }
  const double dt = s.flight.dt_s;
  orni::sim::World w(s.model.gravity_mps2);
  orni::sim::Ornithopter o(w, s.model, Vec3(0, 0, s.flight.start_height_m), false);
  orni::sim::StepState st;
  std::string reason;
  double t = 0;
  for (int k = 0; k < 100; ++k, t += dt) {
    o.apply(s.pattern->velocity(t));
    w.step(dt);
  }
  long steps = 0;
  for (auto _ : state) {
    st.command = s.pattern->velocity(t);
    st.aero_force_N = o.apply(st.command);
    o.observe(st);
    Outcome out = o.check(s.flight, reason);
    benchmark::DoNotOptimize(st);
    benchmark::DoNotOptimize(out);
    ++steps;
  }
  set_step_counters(state, static_cast<double>(steps));
}

// ---- still air against the body-relative drag, per step ----------------------------------

// One preset's flight in both readings with the same pattern: the demonstration, flown for
// 1 s or, if it ends early in either reading (the direct demo spins out under aero.frame=body
// at 0.73 s), for the longest whole tenth of a second that both complete; else the still
// pattern (the actuators hold the wings while the body falls) for 1 s.
struct FrameSetup {
  ModelSpec world, body;
  FlightSpec flight;
  std::optional<Pattern> pattern;
  std::string label, error;
};

bool completes_in_both(const FrameSetup& f, const Pattern& pat, double& shortest_s) {
  const orni::sim::Evaluation a = orni::sim::evaluate(f.world, f.flight, pat);
  const orni::sim::Evaluation b = orni::sim::evaluate(f.body, f.flight, pat);
  shortest_s = std::min(a.metrics.simulated_s, b.metrics.simulated_s);
  return a.outcome == Outcome::completed && b.outcome == Outcome::completed;
}

// The two models of a pair (`world` and `body` name the first and second) flown with one
// pattern, chosen as make_frame_setup says.
FrameSetup make_pair_setup(const orni::sim::Preset& p, const ModelSpec& first,
                           const ModelSpec& second) {
  FrameSetup f;
  f.world = first;
  f.body = second;
  f.flight = p.flight;
  f.flight.duration_s = kDuration_s;
  const Pattern demo = Pattern::decode(p.pattern, p.demo, p.ranges);
  double shortest_s = 0;
  if (completes_in_both(f, demo, shortest_s)) {
    f.pattern = demo;
    f.label = "demo, 1 s";
    return f;
  }
  const double cut_s = std::floor(10 * shortest_s) / 10;
  if (cut_s >= 0.2) {
    f.flight.duration_s = cut_s;
    if (completes_in_both(f, demo, shortest_s)) {
      f.pattern = demo;
      f.label = "demo, " + std::to_string(cut_s).substr(0, 3) + " s";
      return f;
    }
  }
  f.flight.duration_s = kDuration_s;
  Genome still;
  if (p.pattern == PatternKind::sine) {
    still = Genome{{-1, 0, -1, 0, -1, 0, 0}};
  } else {
    still = Genome{std::vector<double>(31, 0.0)};
  }
  const Pattern st = Pattern::decode(p.pattern, still, p.ranges);
  if (!completes_in_both(f, st, shortest_s)) {
    f.error = "neither the demo nor the still pattern completes in both readings";
    return f;
  }
  f.pattern = st;
  f.label = "still, 1 s";
  return f;
}

FrameSetup make_frame_setup(const char* preset_name) {
  const orni::sim::Preset p = orni::sim::preset(preset_name);
  ModelSpec world = p.model, body = p.model;
  world.aero.frame = AeroFrame::world;
  body.aero.frame = AeroFrame::body;
  return make_pair_setup(p, world, body);
}

// The paper's velocity-driven actuators against the same actuators driven as position servos
// following the genome's servo table (drive=servo-table, the default limits under the scale
// policy, so that every table is played): issue 14's budget is 10 % per simulated second.
FrameSetup make_drive_setup(const char* preset_name) {
  const orni::sim::Preset p = orni::sim::preset(preset_name);
  ModelSpec velocity = p.model, servo = p.model;
  velocity.drive.mode = orni::sim::Drive::velocity;
  servo.drive.mode = orni::sim::Drive::servo_table;
  servo.drive.policy = orni::evolve::TablePolicy::scale;
  return make_pair_setup(p, servo, velocity);
}

// Counters: us per step under each reading and world_over_body_pct = world / body - 1.
void run_paired(benchmark::State& state, const FrameSetup& f, const char* first,
                const char* second) {
  if (!f.error.empty()) {
    state.SkipWithError(f.error.c_str());
    return;
  }
  double world_s = 0, body_s = 0;
  long world_steps = 0, body_steps = 0;
  for (auto _ : state) {
    double t0 = thread_cpu_s();
    const orni::sim::Evaluation w = orni::sim::evaluate(f.world, f.flight, *f.pattern);
    world_s += thread_cpu_s() - t0;
    world_steps += w.metrics.steps;
    benchmark::DoNotOptimize(w.fitness);
    t0 = thread_cpu_s();
    const orni::sim::Evaluation b = orni::sim::evaluate(f.body, f.flight, *f.pattern);
    body_s += thread_cpu_s() - t0;
    body_steps += b.metrics.steps;
    benchmark::DoNotOptimize(b.fitness);
  }
  const double w = world_s / static_cast<double>(world_steps);
  const double b = body_s / static_cast<double>(body_steps);
  state.counters[std::string(first) + "_us_per_step"] = w * 1e6;
  state.counters[std::string(second) + "_us_per_step"] = b * 1e6;
  state.counters[std::string(first) + "_over_" + second + "_pct"] = (w / b - 1) * 100;
  state.SetLabel(f.label);
}

void BM_FramePaired(benchmark::State& state, const char* preset_name) {
  static std::map<std::string, FrameSetup> cache;
  auto it = cache.find(preset_name);
  if (it == cache.end()) it = cache.emplace(preset_name, make_frame_setup(preset_name)).first;
  run_paired(state, it->second, "world", "body");
}

// Counters: us per step (per simulated second / 500) of each drive and servo_over_velocity_pct.
void BM_DrivePaired(benchmark::State& state, const char* preset_name) {
  static std::map<std::string, FrameSetup> cache;
  auto it = cache.find(preset_name);
  if (it == cache.end()) it = cache.emplace(preset_name, make_drive_setup(preset_name)).first;
  run_paired(state, it->second, "servo", "velocity");
}

// Our per-step work (pattern, apply, observe, checks) under each reading, on two ornithopters
// frozen 0.2 s into their own flights of the same pattern, alternated in blocks of 64 calls
// timed by the thread CPU clock. Counters: us per step of each and their difference.
void BM_StepWorkFrame(benchmark::State& state, const char* preset_name) {
  const orni::sim::Preset p = orni::sim::preset(preset_name);
  const Pattern pat = Pattern::decode(p.pattern, p.demo, p.ranges);
  const double dt = p.flight.dt_s;
  struct Frozen {
    std::unique_ptr<orni::sim::World> w;
    std::unique_ptr<orni::sim::Ornithopter> o;
  };
  std::array<Frozen, 2> fz;
  for (int k = 0; k < 2; ++k) {
    ModelSpec m = p.model;
    m.aero.frame = k == 0 ? AeroFrame::world : AeroFrame::body;
    fz[k].w = std::make_unique<orni::sim::World>(m.gravity_mps2);
    fz[k].o = std::make_unique<orni::sim::Ornithopter>(*fz[k].w, m,
                                                       Vec3(0, 0, p.flight.start_height_m), false);
    for (int i = 0; i < 100; ++i) {
      fz[k].o->apply(pat.velocity(i * dt));
      fz[k].w->step(dt);
    }
  }
  const double t = 100 * dt;
  std::array<double, 2> cpu_s{0, 0};
  long blocks = 0;
  orni::sim::StepState st;
  std::string reason;
  for (auto _ : state) {
    for (int k = 0; k < 2; ++k) {
      const double t0 = thread_cpu_s();
      for (int i = 0; i < 64; ++i) {
        st.command = pat.velocity(t);
        st.aero_force_N = fz[k].o->apply(st.command);
        fz[k].o->observe(st);
        Outcome out = fz[k].o->check(p.flight, reason);
        benchmark::DoNotOptimize(st);
        benchmark::DoNotOptimize(out);
      }
      cpu_s[k] += thread_cpu_s() - t0;
    }
    ++blocks;
  }
  const double n = 64.0 * static_cast<double>(blocks);
  state.counters["world_us_per_step"] = 1e6 * cpu_s[0] / n;
  state.counters["body_us_per_step"] = 1e6 * cpu_s[1] / n;
  state.counters["world_minus_body_us"] = 1e6 * (cpu_s[0] - cpu_s[1]) / n;
}

void BM_Build(benchmark::State& state, std::size_t i) {
  const Setup& s = setup(i);
  if (!s.error.empty()) {
    state.SkipWithError(s.error.c_str());
    return;
  }
  for (auto _ : state) {
    orni::sim::World w(s.model.gravity_mps2);
    orni::sim::Ornithopter o(w, s.model, Vec3(0, 0, s.flight.start_height_m), false);
    benchmark::DoNotOptimize(o.body());
  }
}

// A wing 0.3 rad out of the horizontal and slightly pitched: no zero components.
orni::sim::WingPose bench_pose() {
  const orni::sim::Mat3 R =
      (Eigen::AngleAxisd(0.3, Vec3::UnitX()) * Eigen::AngleAxisd(0.2, Vec3::UnitY())).matrix();
  orni::sim::WingPose p;
  p.chord_dir = R.col(0);
  p.span_dir = R.col(1);
  p.normal = R.col(2);
  p.span_m = 0.70;
  p.chord_m = 0.30;
  p.root = Vec3(0.15, 0.05, 10.0);
  return p;
}

void BM_AeroPaper(benchmark::State& state) {
  const orni::sim::AeroSpec aero;
  orni::sim::WingPose pose = bench_pose();
  Vec3 omega(3.0, 1.0, -2.0);
  for (auto _ : state) {
    benchmark::DoNotOptimize(pose);
    benchmark::DoNotOptimize(omega);
    Vec3 f = orni::sim::paper_drag_N(aero, pose, omega);
    benchmark::DoNotOptimize(f);
  }
}

void BM_AeroPaperWorld(benchmark::State& state) {
  const orni::sim::AeroSpec aero;
  orni::sim::WingPose pose = bench_pose();
  Vec3 root_vel(0.2, -0.1, 1.0);
  Vec3 omega(3.0, 1.0, -2.0);
  for (auto _ : state) {
    benchmark::DoNotOptimize(pose);
    benchmark::DoNotOptimize(root_vel);
    benchmark::DoNotOptimize(omega);
    Vec3 f = orni::sim::paper_drag_world_N(aero, pose, root_vel, omega);
    benchmark::DoNotOptimize(f);
  }
}

void BM_AeroBladeElement(benchmark::State& state, bool robofly) {
  orni::sim::AeroSpec aero;
  aero.model = AeroModel::blade_element;
  aero.strips = 8;
  aero.robofly = robofly;
  orni::sim::WingPose pose = bench_pose();
  Vec3 vel(0.5, -0.2, 1.5);
  Vec3 omega(3.0, 1.0, -2.0);
  for (auto _ : state) {
    benchmark::DoNotOptimize(pose);
    benchmark::DoNotOptimize(vel);
    benchmark::DoNotOptimize(omega);
    Vec3 total = Vec3::Zero();
    orni::sim::blade_element_forces(aero, pose, vel, omega, [&](const Vec3& p, const Vec3& f) {
      benchmark::DoNotOptimize(p);
      total += f;
    });
    benchmark::DoNotOptimize(total);
  }
}

void BM_PatternVelocity(benchmark::State& state, const char* preset_name) {
  const orni::sim::Preset p = orni::sim::preset(preset_name);
  const Pattern pattern = Pattern::decode(p.pattern, p.demo, p.ranges);
  double t = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(t);
    orni::evolve::ChannelValues v = pattern.velocity(t);
    benchmark::DoNotOptimize(v);
    t += 0.002;
  }
}

}  // namespace

int main(int argc, char** argv) {
  for (std::size_t i = 0; i < kCases.size(); ++i) {
    const std::string n = kCases[i].name;
    benchmark::RegisterBenchmark(("BM_Evaluate/" + n).c_str(), BM_Evaluate, i)
        ->Unit(benchmark::kMillisecond);
    benchmark::RegisterBenchmark(("BM_BareStep/" + n).c_str(), BM_BareStep, i)
        ->Unit(benchmark::kMillisecond);
    benchmark::RegisterBenchmark(("BM_Paired/" + n).c_str(), BM_Paired, i)
        ->Unit(benchmark::kMillisecond);
    benchmark::RegisterBenchmark(("BM_StepWork/" + n).c_str(), BM_StepWork, i)
        ->Unit(benchmark::kMicrosecond);
    benchmark::RegisterBenchmark(("BM_Build/" + n).c_str(), BM_Build, i)
        ->Unit(benchmark::kMicrosecond);
  }
  for (const char* preset : {"direct-sine", "cable-sine", "cable-bezier"}) {
    benchmark::RegisterBenchmark((std::string("BM_FramePaired/") + preset).c_str(),
                                 BM_FramePaired, preset)
        ->Unit(benchmark::kMillisecond);
    benchmark::RegisterBenchmark((std::string("BM_StepWorkFrame/") + preset).c_str(),
                                 BM_StepWorkFrame, preset)
        ->Unit(benchmark::kMicrosecond);
    benchmark::RegisterBenchmark((std::string("BM_DrivePaired/") + preset).c_str(),
                                 BM_DrivePaired, preset)
        ->Unit(benchmark::kMillisecond);
  }
  benchmark::RegisterBenchmark("BM_Aero/paper", BM_AeroPaper);
  benchmark::RegisterBenchmark("BM_Aero/paper_world", BM_AeroPaperWorld);
  benchmark::RegisterBenchmark("BM_Aero/blade_element", BM_AeroBladeElement, false);
  benchmark::RegisterBenchmark("BM_Aero/blade_element_robofly", BM_AeroBladeElement, true);
  benchmark::RegisterBenchmark("BM_PatternVelocity/sine", BM_PatternVelocity, "direct-sine");
  benchmark::RegisterBenchmark("BM_PatternVelocity/bezier", BM_PatternVelocity, "cable-bezier");

  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
