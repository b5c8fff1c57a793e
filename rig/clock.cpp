#include "rig/clock.hpp"

#include <thread>

namespace orni::rig {

namespace {
class WallClock final : public Clock {
 public:
  time_point now() const override { return std::chrono::steady_clock::now(); }
  void sleep_until(time_point t) override { std::this_thread::sleep_until(t); }
  bool stepped() const override { return false; }
};
}  // namespace

Clock& wall_clock() {
  static WallClock c;
  return c;
}

}  // namespace orni::rig
