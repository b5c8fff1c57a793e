// ODE lifetime: library init once per process, per-thread data, one world with its own
// threading object. A step that would overflow is refused before ODE is called
// (Ornithopter::ensure_integrable throws OdeError from our own frame); as a last resort an ODE
// error or failed internal assert also becomes an OdeError, thrown through ODE's frames, so one
// blown-up individual never takes the process down (but that world's step memory is leaked).
#pragma once

#include <ode/ode.h>

#include <stdexcept>
#include <string>

namespace orni::sim {

struct OdeError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Initialises ODE and installs the error handlers on first call; safe from any thread. Also
// allocates ODE's per-thread data for the calling thread (once per thread).
void ensure_ode_ready();

// One dWorld with a private single-threaded threading implementation: worlds in different
// threads then share nothing, which is what makes dWorldStep reproducible across threads.
class World {
 public:
  explicit World(double gravity_mps2);
  ~World();
  World(const World&) = delete;
  World& operator=(const World&) = delete;

  dWorldID id() const { return world_; }
  // One dWorldStep; throws OdeError if ODE reports an error.
  void step(double dt_s);

 private:
  dWorldID world_ = nullptr;
  dThreadingImplementationID threading_ = nullptr;
  bool poisoned_ = false;  // an ODE error interrupted a step
};

}  // namespace orni::sim
