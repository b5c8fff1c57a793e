// `orni evolve --mpi` in a build without MPI (cmake -DORNI_MPI=OFF).
#include "apps/commands.hpp"

namespace orni::app {

int run_evolve_mpi(const EvolveArgs&) {
  throw UsageError(
      "this orni was built without MPI (-DORNI_MPI=OFF); install libopenmpi-dev "
      "and rebuild, or drop --mpi to run with threads");
}

int run_repertoire_build_mpi(const RepertoireArgs&) {
  throw UsageError(
      "this orni was built without MPI (-DORNI_MPI=OFF); install libopenmpi-dev "
      "and rebuild, or drop --mpi to run with threads");
}

}  // namespace orni::app
