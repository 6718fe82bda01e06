// WorldComm of a build without MPI (RKHS_WITH_MPI=OFF): always one rank.
#include <string>

#include "rkhs/base/comm.hpp"

namespace rkhs::base {

bool HasMpi() { return false; }

const Comm& WorldComm() {
  static const SerialComm serial;
  if (LaunchedSize() > 1)
    throw Error("started by mpirun with " + std::to_string(LaunchedSize()) +
                " ranks, but this rkhs was built without MPI (RKHS_WITH_MPI=OFF; install "
                "libopenmpi-dev and rebuild)");
  return serial;
}

}  // namespace rkhs::base
