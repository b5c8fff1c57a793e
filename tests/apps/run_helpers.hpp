// Helpers shared by the tests that run `orni evolve` as a user would (test_cli_evolve,
// test_cli_mpi): reading a run's files, and the small real run they all start from.
#pragma once

#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace orni::test {

inline std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// These tests run `orni` as a separate process, so they cannot step its clock: they are the
// named real-time tests (RESOURCE_LOCK realtime in tests/apps/CMakeLists.txt). What they wait
// for is a condition another process brings about (a file, a line of its output); `eventually`
// polls it every 10 ms up to `limit` and returns whether it came. Only the deadline is time:
// no outcome depends on how long the condition took.
template <class Condition>
bool eventually(Condition done, std::chrono::milliseconds limit = std::chrono::seconds(10)) {
  const auto deadline = std::chrono::steady_clock::now() + limit;
  while (!done()) {
    if (std::chrono::steady_clock::now() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return true;
}

// generations.csv without its last column (wall time, the one thing allowed to differ).
inline std::string without_wall_time(const std::string& csv) {
  std::string out;
  std::istringstream in(csv);
  for (std::string line; std::getline(in, line);) out += line.substr(0, line.rfind(',')) + "\n";
  return out;
}

// Small and quick, but a real run: 10 individuals, 5 generations, 0.4 s flights.
inline const std::vector<std::string> kSmallRun = {
    "--preset", "direct-sine", "--population",         "10", "--generations", "5", "--seed",
    "3",        "--set",       "flight.duration_s=0.4"};

}  // namespace orni::test
