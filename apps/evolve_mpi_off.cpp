// `orni evolve --mpi` and `orni repertoire build --mpi` in a build without MPI
// (cmake -DORNI_MPI=OFF): refused in one line.
#include "apps/commands.hpp"

namespace orni::app {
namespace {

[[noreturn]] void built_without_mpi() {
  throw UsageError(
      "this orni was built without MPI (-DORNI_MPI=OFF); install libopenmpi-dev "
      "and rebuild, or drop --mpi to run with threads");
}

}  // namespace

int run_evolve_mpi(const EvolveArgs&) { built_without_mpi(); }

int run_repertoire_build_mpi(const RepertoireArgs&) { built_without_mpi(); }

}  // namespace orni::app
