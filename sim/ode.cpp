#include "sim/ode.hpp"

#include <cstdarg>
#include <cstdio>
#include <mutex>

namespace orni::sim {
namespace {

[[noreturn]] void throw_ode(int errnum, const char* msg, va_list ap) {
  char text[512];
  std::vsnprintf(text, sizeof text, msg, ap);
  throw OdeError("ODE error " + std::to_string(errnum) + ": " + text);
}

// ODE calls these from inside its own frames and aborts if they return. ODE is C++ built with
// unwind tables, so the exception reaches our evaluator, but the interrupted step's memory
// stays held by the world's threading object (~66 KB leaked, see ~World). So this is the last
// resort: a step that would overflow is refused before ODE sees it
// (Ornithopter::ensure_integrable), and no test reaches these handlers.
void on_error(int errnum, const char* msg, va_list ap) { throw_ode(errnum, msg, ap); }
void on_debug(int errnum, const char* msg, va_list ap) { throw_ode(errnum, msg, ap); }
void on_message(int, const char*, va_list) {}  // warnings: the explosion checks decide

}  // namespace

void ensure_ode_ready() {
  static std::once_flag once;
  std::call_once(once, [] {
    dSetErrorHandler(on_error);
    dSetDebugHandler(on_debug);
    dSetMessageHandler(on_message);
    if (!dInitODE2(0)) throw OdeError("dInitODE2 failed");
  });
  thread_local bool thread_ready = false;
  if (!thread_ready) {
    if (!dAllocateODEDataForThread(dAllocateMaskAll)) {
      throw OdeError("dAllocateODEDataForThread failed");
    }
    thread_ready = true;
  }
}

World::World(double gravity_mps2) {
  ensure_ode_ready();
  world_ = dWorldCreate();
  dWorldSetGravity(world_, 0, 0, -gravity_mps2);
  threading_ = dThreadingAllocateSelfThreadedImplementation();
  dWorldSetStepThreadingImplementation(world_, dThreadingImplementationGetFunctions(threading_),
                                       threading_);
}

World::~World() {
  // After an error inside a step ODE's threading object may still hold the step's jobs and
  // assert when freed; then it is leaked (a few hundred bytes, once per such individual)
  // rather than let the assert end the process.
  try {
    dWorldSetStepThreadingImplementation(world_, nullptr, nullptr);
    dWorldDestroy(world_);
  } catch (const OdeError&) {
    poisoned_ = true;
  }
  if (poisoned_) return;
  try {
    dThreadingFreeImplementation(threading_);
  } catch (const OdeError&) {
  }
}

void World::step(double dt_s) {
  try {
    if (!dWorldStep(world_, dt_s)) throw OdeError("dWorldStep ran out of memory");
  } catch (const OdeError&) {
    poisoned_ = true;
    throw;
  }
}

}  // namespace orni::sim
