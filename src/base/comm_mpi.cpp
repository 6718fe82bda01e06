// MPI_COMM_WORLD behind base::Comm: compiled only with RKHS_WITH_MPI (CMake's FindMPI, MPI_CXX).
// The only file of the toolkit that includes <mpi.h>.
// mpi.h's macros (MPI_IN_PLACE, MPI_INT64_T, ...) are C casts, expanded in this file.
#pragma GCC diagnostic ignored "-Wold-style-cast"
// MPI's C API only: not its deprecated C++ bindings (OpenMPI's, MPICH's).
#define OMPI_SKIP_MPICXX 1
#define MPICH_SKIP_MPICXX 1
#include <mpi.h>

#include <algorithm>
#include <climits>
#include <cstdlib>
#include <memory>

#include "rkhs/base/comm.hpp"

namespace rkhs::base {
namespace {

// MPI counts are int: larger buffers go in pieces of at most this many elements.
constexpr std::size_t kPiece = std::size_t{1} << 30;

class MpiComm final : public Comm {
 public:
  MpiComm() {
    MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
    MPI_Comm_size(MPI_COMM_WORLD, &size_);
  }
  int rank() const override { return rank_; }
  int size() const override { return size_; }

  void AllreduceSum(double* data, std::size_t count) const override {
    for (std::size_t i = 0; i < count; i += kPiece)
      MPI_Allreduce(MPI_IN_PLACE, data + i, static_cast<int>(std::min(kPiece, count - i)),
                    MPI_DOUBLE, MPI_SUM, MPI_COMM_WORLD);
  }
  void AllreduceMax(std::int64_t* data, std::size_t count) const override {
    for (std::size_t i = 0; i < count; i += kPiece)
      MPI_Allreduce(MPI_IN_PLACE, data + i, static_cast<int>(std::min(kPiece, count - i)),
                    MPI_INT64_T, MPI_MAX, MPI_COMM_WORLD);
  }
  void Broadcast(void* data, std::size_t bytes, int root) const override {
    char* p = static_cast<char*>(data);
    for (std::size_t i = 0; i < bytes; i += kPiece)
      MPI_Bcast(p + i, static_cast<int>(std::min(kPiece, bytes - i)), MPI_BYTE, root,
                MPI_COMM_WORLD);
  }
  void AllgatherBytes(const void* local, std::size_t bytes, std::vector<char>& all,
                      std::vector<std::size_t>& sizes) const override {
    Gather(local, bytes, all, sizes, -1);
  }
  void GatherBytes(const void* local, std::size_t bytes, std::vector<char>& all,
                   std::vector<std::size_t>& sizes, int root) const override {
    Gather(local, bytes, all, sizes, root);
  }
  [[noreturn]] void Abort(int code) const override {
    MPI_Abort(MPI_COMM_WORLD, code);
    std::exit(code);
  }

 private:
  // Allgatherv (root < 0) or Gatherv to root, in rounds of at most kPiece bytes per rank.
  void Gather(const void* local, std::size_t bytes, std::vector<char>& all,
              std::vector<std::size_t>& sizes, int root) const {
    const std::int64_t mine = static_cast<std::int64_t>(bytes);
    std::vector<std::int64_t> given(static_cast<std::size_t>(size_));
    MPI_Allgather(&mine, 1, MPI_INT64_T, given.data(), 1, MPI_INT64_T, MPI_COMM_WORLD);
    const bool receive = root < 0 || root == rank_;
    std::vector<std::size_t> start(given.size() + 1, 0);
    for (std::size_t r = 0; r < given.size(); ++r)
      start[r + 1] = start[r] + static_cast<std::size_t>(given[r]);
    if (receive) {
      sizes.assign(given.begin(), given.end());
      all.assign(start.back(), 0);
    }
    const std::size_t widest = static_cast<std::size_t>(*std::max_element(given.begin(), given.end()));
    std::vector<int> counts(given.size()), displs(given.size());
    std::vector<char> piece;
    for (std::size_t off = 0; off == 0 || off < widest; off += kPiece) {
      std::size_t total = 0;
      for (std::size_t r = 0; r < given.size(); ++r) {
        const std::size_t have = static_cast<std::size_t>(given[r]);
        counts[r] = static_cast<int>(have > off ? std::min(kPiece, have - off) : 0);
        displs[r] = static_cast<int>(total);
        total += static_cast<std::size_t>(counts[r]);
      }
      piece.resize(receive ? std::max<std::size_t>(total, 1) : 1);
      const char* send = static_cast<const char*>(local) + std::min(off, bytes);
      const int send_count = counts[static_cast<std::size_t>(rank_)];
      if (root < 0)
        MPI_Allgatherv(send, send_count, MPI_BYTE, piece.data(), counts.data(), displs.data(),
                       MPI_BYTE, MPI_COMM_WORLD);
      else
        MPI_Gatherv(send, send_count, MPI_BYTE, piece.data(), counts.data(), displs.data(),
                    MPI_BYTE, root, MPI_COMM_WORLD);
      if (receive)
        for (std::size_t r = 0; r < given.size(); ++r)
          std::copy(piece.data() + displs[r], piece.data() + displs[r] + counts[r],
                    all.data() + start[r] + off);
      if (widest == 0) break;
    }
  }
  int rank_ = 0, size_ = 1;
};

void FinalizeMpi() {
  int finalized = 0;
  MPI_Finalized(&finalized);
  if (!finalized) MPI_Finalize();
}

}  // namespace

bool HasMpi() { return true; }

const Comm& WorldComm() {
  static const std::unique_ptr<Comm> world = []() -> std::unique_ptr<Comm> {
    if (LaunchedSize() <= 1) return std::make_unique<SerialComm>();
    int initialized = 0;
    MPI_Initialized(&initialized);
    if (!initialized) {
      // Threads are OpenMP's, inside a rank; MPI is called from the main thread only.
      int provided = 0;
      MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided);
      std::atexit(FinalizeMpi);
    }
    return std::make_unique<MpiComm>();
  }();
  return *world;
}

}  // namespace rkhs::base
