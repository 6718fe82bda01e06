// The serial and in-process communicators, the agreement on failures, and the launch's ranks
// (WorldComm is src/base/comm_mpi.cpp with RKHS_WITH_MPI, else src/base/comm_serial.cpp).
#include "rkhs/base/comm.hpp"

#include <barrier>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <thread>

namespace rkhs::base {

// ---- typed forms ----

std::vector<std::int64_t> Comm::Allgather(std::int64_t value) const {
  return Allgatherv(std::vector<std::int64_t>{value});
}

std::string Comm::BroadcastString(const std::string& text, int root) const {
  std::int64_t length = rank() == root ? static_cast<std::int64_t>(text.size()) : 0;
  Broadcast(&length, sizeof length, root);
  std::string out = rank() == root ? text : std::string(static_cast<std::size_t>(length), '\0');
  if (length > 0) Broadcast(out.data(), out.size(), root);
  return out;
}

// ---- serial ----

void SerialComm::AllgatherBytes(const void* local, std::size_t bytes, std::vector<char>& all,
                                std::vector<std::size_t>& sizes) const {
  const char* p = static_cast<const char*>(local);
  all.assign(p, p + bytes);
  sizes.assign(1, bytes);
}

void SerialComm::GatherBytes(const void* local, std::size_t bytes, std::vector<char>& all,
                             std::vector<std::size_t>& sizes, int) const {
  AllgatherBytes(local, bytes, all, sizes);
}

void SerialComm::Abort(int code) const { std::exit(code); }

// ---- in-process group ----
//
// Every collective: each rank publishes a pointer to its contribution, a barrier, each rank
// reads all contributions (in rank order), a barrier (no rank overwrites its slot before every
// rank has read it).

struct InProcessGroup::Shared {
  explicit Shared(int r) : size(r), slot(r), bytes(r), barrier(r) {}
  int size;
  std::vector<const void*> slot;
  std::vector<std::size_t> bytes;
  std::barrier<> barrier;
};

namespace {

class ThreadComm final : public Comm {
 public:
  ThreadComm(int rank, InProcessGroup* group, void* shared)
      : rank_(rank), group_(group), shared_(shared) {}
  int rank() const override { return rank_; }
  int size() const override { return group_->size(); }

  template <typename F>
  void Exchange(const void* mine, std::size_t bytes, F&& read) const;

  void AllreduceSum(double* data, std::size_t count) const override {
    std::vector<double> sum(count, 0.0);
    Exchange(data, count * sizeof(double), [&](const std::vector<const void*>& slot,
                                               const std::vector<std::size_t>&) {
      for (std::size_t r = 0; r < slot.size(); ++r) {
        const double* x = static_cast<const double*>(slot[r]);
        if (r == 0) {
          std::copy(x, x + count, sum.data());
        } else {
          for (std::size_t i = 0; i < count; ++i) sum[i] += x[i];
        }
      }
    });
    std::copy(sum.begin(), sum.end(), data);
  }
  void AllreduceMax(std::int64_t* data, std::size_t count) const override {
    std::vector<std::int64_t> top(data, data + count);
    Exchange(data, count * sizeof(std::int64_t),
             [&](const std::vector<const void*>& slot, const std::vector<std::size_t>&) {
               for (const void* s : slot) {
                 const std::int64_t* x = static_cast<const std::int64_t*>(s);
                 for (std::size_t i = 0; i < count; ++i) top[i] = std::max(top[i], x[i]);
               }
             });
    std::copy(top.begin(), top.end(), data);
  }
  void Broadcast(void* data, std::size_t bytes, int root) const override {
    std::vector<char> copy(bytes);
    Exchange(data, bytes, [&](const std::vector<const void*>& slot, const std::vector<std::size_t>&) {
      if (bytes > 0) std::memcpy(copy.data(), slot[static_cast<std::size_t>(root)], bytes);
    });
    if (bytes > 0) std::memcpy(data, copy.data(), bytes);
  }
  void AllgatherBytes(const void* local, std::size_t bytes, std::vector<char>& all,
                      std::vector<std::size_t>& sizes) const override {
    Exchange(local, bytes, [&](const std::vector<const void*>& slot,
                               const std::vector<std::size_t>& given) {
      all.clear();
      sizes = given;
      for (std::size_t r = 0; r < slot.size(); ++r) {
        const char* p = static_cast<const char*>(slot[r]);
        all.insert(all.end(), p, p + given[r]);
      }
    });
  }
  void GatherBytes(const void* local, std::size_t bytes, std::vector<char>& all,
                   std::vector<std::size_t>& sizes, int root) const override {
    std::vector<char> a;
    std::vector<std::size_t> s;
    AllgatherBytes(local, bytes, a, s);
    if (rank_ == root) all.swap(a), sizes.swap(s);
  }
  [[noreturn]] void Abort(int code) const override { std::exit(code); }

 private:
  int rank_;
  InProcessGroup* group_;
  void* shared_;
};

template <typename F>
void ThreadComm::Exchange(const void* mine, std::size_t bytes, F&& read) const {
  auto& s = *static_cast<InProcessGroup::Shared*>(shared_);
  s.slot[static_cast<std::size_t>(rank_)] = mine;
  s.bytes[static_cast<std::size_t>(rank_)] = bytes;
  s.barrier.arrive_and_wait();
  read(s.slot, s.bytes);
  s.barrier.arrive_and_wait();
}

}  // namespace

InProcessGroup::InProcessGroup(int size) {
  if (size < 1) throw Error(FieldValue("ranks", size) + ": must be >= 1");
  shared_ = std::make_unique<Shared>(size);
}
InProcessGroup::~InProcessGroup() = default;
int InProcessGroup::size() const { return shared_->size; }

void InProcessGroup::Run(const std::function<void(const Comm&)>& body) {
  const int R = size();
  std::vector<std::exception_ptr> failure(static_cast<std::size_t>(R));
  std::vector<std::thread> threads;
  for (int r = 0; r < R; ++r)
    threads.emplace_back([&, r] {
      const ThreadComm comm(r, this, shared_.get());
      try {
        body(comm);
      } catch (...) {
        failure[static_cast<std::size_t>(r)] = std::current_exception();
      }
    });
  for (auto& t : threads) t.join();
  for (const auto& f : failure)
    if (f) std::rethrow_exception(f);
}

// ---- agreement on failure ----

CollectiveError::CollectiveError(int failed_rank, const std::string& message)
    : Error(message), failed_rank_(failed_rank) {}

void Collectively(const Comm& comm, const std::function<void()>& work) {
  std::exception_ptr failure;
  std::string message;
  try {
    work();
  } catch (const CollectiveError& e) {
    failure = std::current_exception();
    message = e.what();  // already prefixed by the rank that failed
  } catch (const Error& e) {
    failure = std::current_exception();
    message = "rank " + std::to_string(comm.rank()) + ": " + e.what();
  } catch (const std::exception& e) {
    failure = std::current_exception();
    message = "rank " + std::to_string(comm.rank()) + ": internal error: " + e.what();
  }
  if (comm.size() == 1) {
    if (failure) std::rethrow_exception(failure);
    return;
  }
  // The lowest failing rank: the largest of -rank over the failing ones (-size: none failed).
  const std::int64_t none = -static_cast<std::int64_t>(comm.size());
  std::int64_t flag = failure ? -static_cast<std::int64_t>(comm.rank()) : none;
  comm.AllreduceMax(&flag, 1);
  if (flag == none) return;
  const int failed = static_cast<int>(-flag);
  throw CollectiveError(failed, comm.BroadcastString(message, failed));
}

// ---- the launch ----

namespace {
int EnvInt(const char* const* names, int fallback) {
  for (const char* const* n = names; *n; ++n)
    if (const char* v = std::getenv(*n); v && *v) {
      char* end = nullptr;
      const long x = std::strtol(v, &end, 10);
      if (end && *end == '\0' && x >= 0 && x < (1L << 30)) return static_cast<int>(x);
    }
  return fallback;
}
}  // namespace

int LaunchedSize() {
  static const char* const names[] = {"OMPI_COMM_WORLD_SIZE", "PMIX_SIZE", "PMI_SIZE", nullptr};
  return std::max(1, EnvInt(names, 1));
}

int LaunchedRank() {
  static const char* const names[] = {"OMPI_COMM_WORLD_RANK", "PMIX_RANK", "PMI_RANK", nullptr};
  return EnvInt(names, 0);
}


}  // namespace rkhs::base
