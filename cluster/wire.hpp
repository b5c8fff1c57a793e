// The messages between rank 0 and the MPI workers, as bytes. Plain C++, no MPI: what travels is
// defined and tested here, MPI only carries it (as MPI_BYTE).
//
// Every integer is little-endian and every double travels as its raw 64 bits, so a result read
// on rank 0 is the very double the worker computed (NaN payloads, -0.0 and subnormals included),
// whatever the hosts. Strings are a 32-bit length and the bytes. A message is decoded whole or
// refused: WireError for a short, long or malformed buffer.
#pragma once

#include <cstdint>
#include <span>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "evolve/individual.hpp"

namespace orni::cluster {

using Bytes = std::vector<std::uint8_t>;
using ConfigPairs = std::vector<std::pair<std::string, std::string>>;

struct WireError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// MPI tags, one per message kind.
enum Tag : int {
  kTagConfig = 1,     // rank 0 -> worker, once: the run's config
  kTagStop = 2,       // rank 0 -> worker: finish and leave (empty)
  kTagBatch = 3,      // rank 0 -> worker: genomes to evaluate
  kTagPing = 4,       // rank 0 -> idle worker: rank 0 is alive (empty)
  kTagHello = 5,      // worker -> rank 0, once: ready, with what it evaluates
  kTagResults = 6,    // worker -> rank 0: one result per genome of a batch
  kTagHeartbeat = 7,  // worker -> rank 0, while evaluating: still alive
  kTagFailed = 8,     // worker -> rank 0: cannot go on (config refused, evaluator threw)
};
const char* tag_name(int tag);

// The run's config as the journal stores it (the preset, then every setting), and how long a
// silence means death.
struct ConfigMsg {
  ConfigPairs config;
  double timeout_s = 60;
};
struct HelloMsg {
  std::int32_t threads = 1;      // evaluation threads of this worker
  std::uint64_t gene_count = 0;  // what its evaluator expects
  bool deterministic = true;
  std::string describe;  // its evaluator's describe()
  std::string host;      // MPI_Get_processor_name
};
struct BatchMsg {
  std::uint64_t seq = 0;  // rank 0's batch number, echoed in the results
  std::vector<evolve::Genome> genomes;
};
struct ResultsMsg {
  std::uint64_t seq = 0;
  std::vector<evolve::Result> results;
};
struct HeartbeatMsg {
  std::uint64_t seq = 0;  // the batch being evaluated
};
struct FailedMsg {
  std::string what;  // one line
};

Bytes encode(const ConfigMsg& m);
Bytes encode(const HelloMsg& m);
Bytes encode(const BatchMsg& m);
Bytes encode(const ResultsMsg& m);
Bytes encode(const HeartbeatMsg& m);
Bytes encode(const FailedMsg& m);

ConfigMsg decode_config(std::span<const std::uint8_t> b);
HelloMsg decode_hello(std::span<const std::uint8_t> b);
BatchMsg decode_batch(std::span<const std::uint8_t> b);
ResultsMsg decode_results(std::span<const std::uint8_t> b);
HeartbeatMsg decode_heartbeat(std::span<const std::uint8_t> b);
FailedMsg decode_failed(std::span<const std::uint8_t> b);

}  // namespace orni::cluster
