// The subcommands of `orni`, one function each. A UsageError becomes one line and exit 2.
#pragma once

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "drivers/link.hpp"
#include "rig/calibrate.hpp"
#include "rig/sim_rig.hpp"
#include "sim/presets.hpp"

namespace orni::rig {
class Session;
}

namespace orni::app {

struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// The longest `orni simulate --stand` trial, s (as flight.duration_s): ~10 s of computing on one
// core for the direct model at dt 2 ms.
inline constexpr double kMaxStandS = 3600;
// The longest `orni rig-sim --duration`, s of rig time (11.6 days; 0 runs until Ctrl-C).
inline constexpr double kMaxRigSimS = 1e6;

// A preset with `key=value` overrides applied; UsageError naming a bad name or override.
sim::Preset preset_with(const std::string& name, const std::vector<std::string>& overrides);

// `orni simulate` (free flight, or clamped to the stand with --stand) and `orni presets [show
// NAME]` (apps/cmd_simulate.cpp).
struct SimulateArgs {
  std::string preset = "direct-sine";
  std::string genome;  // empty: the preset's demonstration genome
  std::string trace;   // a CSV trace of every step
  std::vector<std::string> overrides;
  double stand_s = 0;  // > 0: on the test stand for this long
  bool json = false;
};
int run_simulate(const SimulateArgs& a);
// Every preset with its description (name empty), or every setting of one.
int run_presets(const std::string& name, const std::vector<std::string>& overrides);

struct EvolveArgs {
  std::string preset = "direct-sine";
  std::vector<std::string> overrides;
  int generations = 0;  // 0: the preset's
  int population = 0;   // 0: the preset's
  std::uint64_t seed = 1;
  int threads = 0;      // 0: all cores
  std::string out;      // default runs/<preset>-s<seed>
  std::string resume;   // a run.db to continue
  int batch = 0;        // 0: 8 per thread (threaded), 2 per worker thread (MPI)
  // --backend rig: each genome a trial on the load-cell stand (docs/rig.md).
  std::string backend = "sim";  // sim | rig
  std::string link;             // rig: drivers link spec
  std::string limits;           // rig: limits file of `orni calibrate servos`
  std::string seed_from;        // rig: start from the best of this (simulation) run.db
  std::string table_policy;     // rig: refuse | clamp | scale (default refuse)
  double time_scale = 0;        // rig: rig seconds per host second (a faster simulated rig)
  int repeats = 0;              // rig: scored trials per genome (default 1)
  int measure_cycles = 0;       // rig: measured flap cycles per trial (default 3)
  // --optimizer: ga (the paper's, default) | cmaes | bobyqa | dlib | ite | ite-bobyqa
  // (evolve/optimizer.hpp), for either backend; cmaes, bobyqa and dlib start from --seed-from's
  // best (or the origin), ite and ite-bobyqa from --repertoire.
  std::string optimizer = "ga";
  int budget = 0;               // non-GA: evaluations, re-measurements included (default 300)
  int remeasure_every = 0;      // non-GA: the incumbent measured again every N (0: never)
  std::string repertoire;       // ite, ite-bobyqa: the repertoire file (orni repertoire build)
  bool mpi = false;     // rank 0 runs the GA and the journal, the other MPI ranks evaluate
  double mpi_timeout_s = 60;  // a busy worker silent this long is dead
  std::string console;  // --console [HOST:]PORT: the live console (docs/console.md)
};
// What an option EvolveArgs holds as 0 ("not given": a resumed run keeps its journal's) means in
// a new run; the help shows these.
inline constexpr int kDefaultBudget = 300;
inline constexpr int kDefaultRepeats = 1;
inline constexpr int kDefaultMeasureCycles = 3;
inline constexpr const char* kDefaultRigTimeScale = "1";
int run_evolve(const EvolveArgs& a);  // with a.mpi: run_evolve_mpi
int run_evolve_mpi(const EvolveArgs& a);  // apps/evolve_mpi.cpp (or its stub without MPI)
// `orni repertoire build`'s defaults (docs/performance.md, "The repertoire in simulation").
inline constexpr std::int64_t kRepertoireBudget = 4000;
inline constexpr int kRepertoireBatch = 100;
inline constexpr int kRepertoireInitial = 500;
// `orni repertoire build` (apps/cmd_repertoire.cpp): MAP-Elites in simulation, the journal and
// repertoire.json in --out (docs/evolution.md, "Repertoire").
struct RepertoireArgs {
  std::string preset;                // new run: default direct-sine
  std::vector<std::string> overrides;
  std::string limits;                // the stand's limits file: drive.mode=servo-table under it
  std::string table_policy;          // with --limits
  std::int64_t budget = 0;           // 0: kRepertoireBudget
  std::uint64_t seed = 1;
  bool seed_given = false;
  std::string bins;                  // "8,8,8": flap_hz, stroke_us, phase_rad
  int batch = 0;                     // genomes per MAP-Elites batch (0: kRepertoireBatch)
  int initial = -1;                  // random genomes first (-1: kRepertoireInitial), whole batches
  std::string out;                   // required
  int threads = 0;                   // 0: all cores; with --mpi, per worker
  bool resume = false;
  bool mpi = false;
  double mpi_timeout_s = 60;
};
int run_repertoire_build(const RepertoireArgs& a);
int run_repertoire_build_mpi(const RepertoireArgs& a);  // apps/evolve_mpi.cpp (without MPI: evolve_mpi_off.cpp refuses --mpi)

struct ReportArgs {
  std::string journal;
  std::string out;         // default: beside the journal
  std::string trials_csv;  // every sample of every trial with its phase (a rig run)
  bool trial_figures = false;  // OUT/trials/trial-N.{svg,png}: each trial's force trace
};
int run_report(const ReportArgs& a);

struct RigSimArgs {
  std::string link = "pty";          // pty | slcan-pty | any link spec but loopback
  std::string pty_link;              // a symlink to the pty, stable across restarts
  std::string preset = "direct-sine";
  std::vector<std::string> preset_overrides;  // --set
  std::vector<std::string> rig_settings;      // --rig
  std::string gap = "none";                   // --gap: none | mild | severe
  std::uint64_t stops_seed = 0;      // 0: the configured stops; else random hidden stops
  double speed = 1.0;                // times real time
  double duration_s = 0;             // 0: until Ctrl-C
  std::string log;                   // candump session log; default rig-sim-DATE.log
  std::string log_iface = "orni0";
  // The log rotates at this size, keeping log_keep older files (PATH.1 ..): at most
  // log_max_mb x (log_keep + 1) MB on disk. 0: one file without bound.
  double log_max_mb = 64;
  int log_keep = 3;
  bool list = false;                 // print every --rig setting and exit
  std::string firmware = "core";     // core: fw::Core on the simulated stand; qemu: the MCU image
  std::string image;                 // --firmware qemu: the image; default QemuBoard's
  std::string flash;                 // the firmware's configuration storage as a file
  std::string console;               // --console [HOST:]PORT: the simulated rig's truth, live
};
int run_rig_sim(const RigSimArgs& a);
// The closing line of `orni rig-sim` (the simulated stand): frames each way, injected drops,
// the served link's decode errors and receive-queue overflows (frames the rig never saw),
// late ticks, log lines.
std::string rig_sim_summary(double t_s, const rig::SimRigStats& st, const drivers::LinkStats& ls,
                            std::uint64_t lines);

// `orni calibrate servos`, `orni calibrate loadcell`, `orni limits upload` (cmd_calibrate.cpp).
struct CalibrateServosArgs {
  std::string link;
  std::string out;
  std::string range;   // MIN:MAX; empty: the plan's
  std::string rest;    // US or A,B,C; empty: the plan's
  double speed_us_per_s = 0;  // for channels without feedback
  double time_scale = 1.0;
  bool dry_run = false;
  rig::CalibrationPlan plan;
  std::string console;  // --console [HOST:]PORT
};
int run_calibrate_servos(CalibrateServosArgs a);

struct CalibrateLoadcellArgs {
  std::string link;
  std::string limits;  // optional: commit with these limits, add [loadcell] to the file
  double time_scale = 1.0;
  rig::LoadcellPlan plan;
  std::string console;  // --console [HOST:]PORT
};
int run_calibrate_loadcell(const CalibrateLoadcellArgs& a);

struct LimitsUploadArgs {
  std::string link;
  std::string limits;
  double time_scale = 1.0;
};
int run_limits_upload(const LimitsUploadArgs& a);

// A session with the rig on `link`, connected; UsageError for a missing or malformed link
// (apps/cmd_calibrate.cpp).
std::unique_ptr<rig::Session> open_rig_session(const std::string& link, double time_scale);

struct RigStatusArgs {
  std::string link;
  double time_scale = 1.0;
};
// `orni rig status`: the rig's status and diagnostics (apps/cmd_rig.cpp).
int run_rig_status(const RigStatusArgs& a);

struct RigBringupArgs {
  std::string link;
  std::string limits;  // the rig's limits file: the bring-up's state and report go beside it
  double time_scale = 1.0;
  double mass_g = 200;  // the load-cell calibration's known mass
  double sample_timeout_ms = 250;  // no load-cell sample this long (rig time): the calibrations abort
};
// `orni rig bringup`: the guided first power-up (rig/bringup.hpp), answers from stdin.
int run_rig_bringup(const RigBringupArgs& a);

// `orni rig clear-fault`, `tare`, `estop` (rig/rig_commands.hpp): exit 0 when the rig did it,
// 1 when it refused (one line on stderr naming the fault and why).
struct RigCommandArgs {
  std::string link;
  double time_scale = 1.0;
  int tare_samples = 200;  // tare
  int estop_reason = 0;    // estop: the host's reason code, reported back in the fault
};
int run_rig_clear_fault(const RigCommandArgs& a);
int run_rig_tare(const RigCommandArgs& a);
int run_rig_estop(const RigCommandArgs& a);

// `orni rig play GENOME_OR_TABLE`: one measured trial outside evolution, journaled as a run of
// one individual (backend rig, kind play) in a new journal, so `orni report` reads it as any
// run. A table (FILE.csv) is one period of pulses, a row "us0,us1,us2" per sample, played as it
// is (its individual has no genes).
struct RigPlayArgs {
  std::string genome;   // a genome JSON file (a best.json too), or a table: FILE.csv
  int sample_tick_us = 0;  // a table's time between samples (0: the limits file's tick)
  std::string link;
  std::string limits;   // refused before anything moves when the table breaks them
  std::string journal;  // the play journal to create (never an existing file)
  std::string preset;   // default: the genome file's "preset", else direct-sine
  int cycles = 3;       // measured flap cycles
  double time_scale = 1.0;
};
int run_rig_play(const RigPlayArgs& a);
int run_replay(const std::string& best_json, const std::string& out);

}  // namespace orni::app
