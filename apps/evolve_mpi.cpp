// `mpirun -np N orni evolve --mpi ...`: rank 0 runs the GA and the journal, ranks 1..N-1
// evaluate with the simulator (each with --threads threads). See docs/cluster.md.
#include <unistd.h>

#include <csignal>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>

#include "apps/commands.hpp"
#include "apps/evolve_run.hpp"
#include "apps/live_console.hpp"
#include "apps/repertoire_run.hpp"
#include "apps/run_files.hpp"
#include "cluster/mpi_evaluator.hpp"
#include "sim/sim_evaluator.hpp"

namespace orni::app {
namespace {

// What a worker evaluates: the simulator, from the config exactly as the journal stores it.
std::unique_ptr<evolve::Evaluator> make_simulator(const cluster::ConfigPairs& config, int threads) {
  return std::make_unique<sim::SimEvaluator>(preset_from_config(config), threads);
}

// With OpenMPI's default settings mpirun ends every rank with SIGTERM (then SIGKILL a second
// later) as soon as any rank dies. Rank 0 then says, in one line, where the run stands; the
// journal is consistent at any instant, so leaving at once is safe.
char g_sigterm_line[4096];
std::size_t g_sigterm_len = 0;
extern "C" void on_sigterm(int) {
  if (write(STDERR_FILENO, g_sigterm_line, g_sigterm_len) < 0) {
  }
  _exit(143);
}
void arm_sigterm(const std::string& journal) {
  const std::string line =
      "orni: terminated by SIGTERM (mpirun sends it to every rank when an MPI process dies or "
      "the job is cancelled); the journal is consistent: continue with orni evolve --resume " +
      journal + "\n";
  g_sigterm_len = std::min(line.size(), sizeof g_sigterm_line);
  std::memcpy(g_sigterm_line, line.data(), g_sigterm_len);
  std::signal(SIGTERM, on_sigterm);
}

void print_stats(const cluster::MpiEvaluator& ev) {
  const cluster::MpiStats& s = ev.stats();
  if (s.batches == 0 || s.evaluating_s <= 0) return;
  std::fprintf(stderr,
               "orni: MPI: %ld batches to %d workers (busy %.0f %% of the time, %.3f ms from "
               "sending a batch to its results); rank 0 %.3f ms a batch on messages, %.3f ms on "
               "the journal (%ld commits)\n",
               s.batches, ev.workers(), 100 * s.worker_busy_s / (s.evaluating_s * ev.workers()),
               1e3 * s.worker_busy_s / static_cast<double>(s.batches),
               1e3 * s.handling_s / static_cast<double>(s.batches),
               1e3 * s.reporting_s / static_cast<double>(s.batches), s.reports);
}

// Rank 0: everything a threaded run does, with the workers as evaluator. Returns the exit
// status after printing any error in one line. On success the workers have been told to stop;
// on failure they have not (the caller ends the job with MPI_Abort).
int run_rank0(cluster::MpiSession& mpi, const EvolveArgs& a) {
  std::optional<PreparedRun> run;
  std::unique_ptr<LiveConsole> live;
  std::unique_ptr<cluster::MpiEvaluator> ev;
  auto fail = [&](int code, const std::string& line, bool stopped) {
    if (stopped && run && run->journal) run->journal->set_meta("status", "stopped");
    std::string hint;
    if (code != 2 && run && run->journal) {
      hint =
          "; the journal is consistent: continue with orni evolve --resume " + run->journal->path();
    }
    std::fprintf(stderr, "orni: %s%s\n", line.c_str(), hint.c_str());
    if (ev) ev->abandon();
    return code;
  };
  try {
    live = start_console(a.console, "orni evolve --mpi");  // rank 0 serves it
    run.emplace(prepare_run(a));
    run->console = live.get();
    arm_sigterm(run->journal->path());
    const cluster::ConfigPairs config = run->journal->config();
    ev = std::make_unique<cluster::MpiEvaluator>(mpi, config, make_simulator(config, 1),
                                                 a.mpi_timeout_s);
    const int code = drive_run(*run, *ev, a.batch > 0 ? a.batch : 2 * ev->max_worker_threads());
    if (code != 0) ev->abandon();  // stopped by Ctrl-C: the job ends with MPI_Abort
    print_stats(*ev);
    return code;
  } catch (const cluster::WorkerLost& e) {
    return fail(1, e.what(), true);
  } catch (const cluster::WorkerFailed& e) {
    return fail(1, e.what(), true);
  } catch (const UsageError& e) {
    return fail(2, e.what(), false);
  } catch (const std::exception& e) {
    return fail(1, e.what(), false);
  }
}

// `mpirun -np N orni repertoire build --mpi`: rank 0 runs MAP-Elites and the journal, the
// workers the simulator from the journal's config, as for `orni evolve --mpi`.
int run_repertoire_rank0(cluster::MpiSession& mpi, const RepertoireArgs& a) {
  std::optional<PreparedRepertoire> run;
  std::unique_ptr<cluster::MpiEvaluator> ev;
  auto fail = [&](int code, const std::string& line) {
    if (code != 2 && run && run->journal) run->journal->set_meta("status", "stopped");
    const std::string hint = code != 2 && run && run->journal
                                 ? "; the journal is consistent: continue with orni repertoire "
                                   "build --out " + run->dir + " --resume"
                                 : "";
    std::fprintf(stderr, "orni: %s%s\n", line.c_str(), hint.c_str());
    if (ev) ev->abandon();
    return code;
  };
  try {
    run.emplace(prepare_repertoire(a));
    arm_sigterm(run->journal->path());
    const cluster::ConfigPairs config = run->journal->config();
    ev = std::make_unique<cluster::MpiEvaluator>(mpi, config, make_simulator(config, 1),
                                                 a.mpi_timeout_s);
    const int batch = std::min(run->settings.batch_size, 2 * ev->max_worker_threads());
    const int code = drive_repertoire(*run, *ev, batch);
    if (code != 0) ev->abandon();
    print_stats(*ev);
    return code;
  } catch (const cluster::WorkerLost& e) {
    return fail(1, e.what());
  } catch (const cluster::WorkerFailed& e) {
    return fail(1, e.what());
  } catch (const UsageError& e) {
    return fail(2, e.what());
  } catch (const std::exception& e) {
    return fail(1, e.what());
  }
}

}  // namespace

int run_evolve_mpi(const EvolveArgs& a) {
  cluster::MpiSession mpi;
  if (mpi.size() < 2) {
    throw UsageError(
        "--mpi needs 2 or more MPI processes (mpirun -np N orni evolve --mpi ..., "
        "N >= 2: rank 0 runs the GA, the others evaluate); without --mpi the run "
        "uses threads");
  }
  if (mpi.rank() != 0) return cluster::run_worker(mpi, make_simulator, a.threads, a.mpi_timeout_s);
  const int code = run_rank0(mpi, a);
  // A failing rank 0 ends the job with MPI_Abort: mpirun then fails too whatever its settings,
  // and a worker that is gone cannot make MPI_Finalize wait for it. The workers were not told to
  // stop, so none is inside MPI_Finalize when the abort comes (see MpiEvaluator::abandon).
  if (code != 0) {
    std::fflush(stdout);
    mpi.abort(code);
  }
  return 0;
}

int run_repertoire_build_mpi(const RepertoireArgs& a) {
  cluster::MpiSession mpi;
  if (mpi.size() < 2) {
    throw UsageError("--mpi needs 2 or more MPI processes (mpirun -np N orni repertoire build "
                     "--mpi ..., N >= 2: rank 0 runs MAP-Elites, the others evaluate)");
  }
  if (mpi.rank() != 0) return cluster::run_worker(mpi, make_simulator, a.threads, a.mpi_timeout_s);
  const int code = run_repertoire_rank0(mpi, a);
  if (code != 0) {
    std::fflush(stdout);
    mpi.abort(code);
  }
  return 0;
}

}  // namespace orni::app
