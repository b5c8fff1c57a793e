// MPI for Orni: the process's MPI session and a non-blocking message link over MPI_COMM_WORLD.
//
// Only the main thread of a process calls MPI (MPI_THREAD_FUNNELED); evaluation threads never
// do. Errors are returned, not fatal (MPI_ERRORS_RETURN), and become MpiError. Nothing here ever
// blocks without a deadline: sends are MPI_Isend (the bytes kept until MPI is done with them),
// receives are probed (MPI_Improbe) and only then received, so a dead peer shows up as silence
// that the caller times out on, never as a call that hangs.
#pragma once

#include <mpi.h>

#include <chrono>
#include <list>
#include <optional>
#include <stdexcept>
#include <string>

#include "cluster/wire.hpp"

namespace orni::cluster {

struct MpiError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// MPI_Init_thread on construction, MPI_Finalize on destruction (unless abort() was called).
// One per process, and MPI cannot be initialised again after it.
class MpiSession {
 public:
  MpiSession();
  ~MpiSession();
  MpiSession(const MpiSession&) = delete;
  MpiSession& operator=(const MpiSession&) = delete;

  int rank() const { return rank_; }
  int size() const { return size_; }
  std::string host() const;  // MPI_Get_processor_name

  // MPI_Abort(MPI_COMM_WORLD, code): ends every process of the job. The one way to make mpirun
  // exit with a failure whatever its settings: with orte_abort_on_non_zero_status=0 a rank's own
  // non-zero exit status is not passed on. Never returns.
  [[noreturn]] void abort(int code);

 private:
  int rank_ = 0;
  int size_ = 1;
};

struct Message {
  int source = -1;
  int tag = -1;
  Bytes bytes;
};

// Messages to and from the other ranks of MPI_COMM_WORLD, without ever blocking.
class Link {
 public:
  Link() = default;
  Link(const Link&) = delete;
  Link& operator=(const Link&) = delete;
  ~Link();  // cancels nothing: the session ends the sends still pending

  // Starts sending; the bytes are kept until MPI has them.
  void send(int dest, int tag, Bytes bytes = {});
  // The next message that has arrived, if any (and lets pending sends progress).
  std::optional<Message> poll();
  // Sends not yet complete.
  std::size_t pending() const { return sends_.size(); }
  // Progresses sends until none is pending or `timeout` passes; true when all completed.
  bool flush(std::chrono::duration<double> timeout);

 private:
  void progress_sends();
  struct Send {
    MPI_Request request = MPI_REQUEST_NULL;
    Bytes bytes;
  };
  std::list<Send> sends_;  // a list: the bytes never move while MPI holds them
};

// How long a waiting process sleeps between polls: short beside a batch (tens of milliseconds
// to seconds), long enough that waiting takes almost no CPU from the evaluating ranks. Rank 0
// waits all the time, so it polls less often: on this VM a wake-up costs about 20 µs of CPU,
// and 0.2 ms polls cost rank 0 8 % of a core, 1 ms polls 2 %, for at most 1 ms more latency a
// batch. A worker waits only between its batches.
inline constexpr std::chrono::microseconds kPollInterval{200};
inline constexpr std::chrono::microseconds kRank0PollInterval{1000};

}  // namespace orni::cluster
