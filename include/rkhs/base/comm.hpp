// rkhs/base/comm.hpp — the collective operations a distributed fit needs, behind one small
// interface (docs/design.md §9): a serial implementation (one rank), an in-process group of
// ranks on threads (for tests of the distributed code without MPI), and, when the toolkit is
// built with RKHS_WITH_MPI, MPI's world communicator (src/base/comm_mpi.cpp, the only file that
// includes <mpi.h>).
//
// Every member except rank() and size() is a collective: every rank of the group calls it, in
// the same order, with matching arguments. A rank that fails between two collectives must not
// skip the next one, or the others wait forever: the code between collectives runs inside
// Collectively(), which turns a failure on any rank into the same rkhs::Error on every rank.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "rkhs/base/error.hpp"

namespace rkhs::base {

class Comm {
 public:
  virtual ~Comm() = default;
  /// This process's rank in [0, size()).
  virtual int rank() const = 0;
  /// The number of ranks >= 1.
  virtual int size() const = 0;

  /// data[i] = the sum over ranks of data[i], in place; every rank gets the same values.
  virtual void AllreduceSum(double* data, std::size_t count) const = 0;
  /// data[i] = the largest over ranks of data[i], in place.
  virtual void AllreduceMax(std::int64_t* data, std::size_t count) const = 0;
  /// Copies `bytes` bytes at `data` of rank `root` to `data` of every rank.
  virtual void Broadcast(void* data, std::size_t bytes, int root) const = 0;
  /// Every rank's `bytes` bytes at `local`, concatenated in rank order into `all` (on every rank);
  /// sizes[r] = the bytes rank r gave.
  virtual void AllgatherBytes(const void* local, std::size_t bytes, std::vector<char>& all,
                              std::vector<std::size_t>& sizes) const = 0;
  /// As AllgatherBytes, but only rank `root` receives (`all` and `sizes` untouched elsewhere).
  virtual void GatherBytes(const void* local, std::size_t bytes, std::vector<char>& all,
                           std::vector<std::size_t>& sizes, int root) const = 0;
  /// Ends every rank at once with exit status `code` (the last resort of a failure that cannot
  /// be agreed on; serial: std::exit).
  [[noreturn]] virtual void Abort(int code) const = 0;

  // ---- typed forms of the collectives above ----
  /// The value of every rank, in rank order.
  std::vector<std::int64_t> Allgather(std::int64_t value) const;
  /// Every rank's vector, concatenated in rank order; counts[r] = rank r's size (if given).
  template <typename T>
  std::vector<T> Allgatherv(const std::vector<T>& local,
                            std::vector<std::size_t>* counts = nullptr) const {
    std::vector<char> all;
    std::vector<std::size_t> sizes;
    AllgatherBytes(local.data(), local.size() * sizeof(T), all, sizes);
    return Unpack<T>(all, sizes, counts);
  }
  /// As Allgatherv, only on rank `root` (empty elsewhere).
  template <typename T>
  std::vector<T> Gatherv(const std::vector<T>& local, int root) const {
    std::vector<char> all;
    std::vector<std::size_t> sizes;
    GatherBytes(local.data(), local.size() * sizeof(T), all, sizes, root);
    return rank() == root ? Unpack<T>(all, sizes, nullptr) : std::vector<T>{};
  }
  /// `text` of rank `root` on every rank.
  std::string BroadcastString(const std::string& text, int root) const;

 private:
  template <typename T>
  static std::vector<T> Unpack(const std::vector<char>& all, const std::vector<std::size_t>& sizes,
                               std::vector<std::size_t>* counts) {
    std::vector<T> out(all.size() / sizeof(T));
    if (!all.empty())
      std::copy(all.data(), all.data() + all.size(), reinterpret_cast<char*>(out.data()));
    if (counts) {
      counts->clear();
      for (const std::size_t s : sizes) counts->push_back(s / sizeof(T));
    }
    return out;
  }
};

/// One rank: every collective is the identity (the toolkit's behaviour without mpirun).
class SerialComm final : public Comm {
 public:
  int rank() const override { return 0; }
  int size() const override { return 1; }
  void AllreduceSum(double*, std::size_t) const override {}
  void AllreduceMax(std::int64_t*, std::size_t) const override {}
  void Broadcast(void*, std::size_t, int) const override {}
  void AllgatherBytes(const void* local, std::size_t bytes, std::vector<char>& all,
                      std::vector<std::size_t>& sizes) const override;
  void GatherBytes(const void* local, std::size_t bytes, std::vector<char>& all,
                   std::vector<std::size_t>& sizes, int root) const override;
  [[noreturn]] void Abort(int code) const override;
};

/// R ranks in one process, one thread each (std::barrier between the steps of every
/// collective): the distributed code run and tested without MPI. Sums add the ranks'
/// contributions in rank order, so every rank gets the same values.
class InProcessGroup {
 public:
  explicit InProcessGroup(int size);
  ~InProcessGroup();
  InProcessGroup(const InProcessGroup&) = delete;
  InProcessGroup& operator=(const InProcessGroup&) = delete;
  int size() const;
  /// Runs body(comm of rank r) on R threads, r = 0..R-1, and waits for all. An exception that
  /// escapes a body is rethrown here (the lowest rank's) once every thread has ended; a body
  /// that throws between collectives while the others wait in one deadlocks, as with MPI: use
  /// Collectively().
  void Run(const std::function<void(const Comm&)>& body);
  /// The slots and the barrier the ranks' collectives share (src/base/comm.cpp).
  struct Shared;

 private:
  std::unique_ptr<Shared> shared_;
};

/// What Collectively() throws on every rank when the work failed on some: the message of the
/// lowest failing rank, prefixed "rank R: " when there is more than one rank.
class CollectiveError : public Error {
 public:
  CollectiveError(int failed_rank, const std::string& message);
  /// The lowest rank on which the work failed.
  int failed_rank() const { return failed_rank_; }

 private:
  int failed_rank_;
};

/// Runs `work` (local work only: no collective inside) on every rank, then agrees on its
/// outcome with one collective: if it threw on any rank (rkhs::Error, or any std::exception,
/// whose message is then prefixed "internal error: "), every rank throws the same
/// CollectiveError. With one rank the error is rethrown unchanged (an rkhs::Error keeps its
/// message).
void Collectively(const Comm& comm, const std::function<void()>& work);

/// The ranks of this process's launch: mpirun / mpiexec (OpenMPI's OMPI_COMM_WORLD_SIZE and
/// _RANK, or PMIx's / PMI's) sets them; 1 and 0 otherwise. Read from the environment, without
/// initializing MPI.
int LaunchedSize();
int LaunchedRank();

/// True when the toolkit was built with MPI (RKHS_WITH_MPI).
bool HasMpi();

/// The world communicator of this launch: MPI_COMM_WORLD (MPI initialized on the first call,
/// finalized at exit) when built with MPI and started by mpirun with more than one rank; a
/// SerialComm otherwise. Throws rkhs::Error when started with more than one rank by a build
/// without MPI (each rank would otherwise run the whole job alone).
const Comm& WorldComm();

}  // namespace rkhs::base
