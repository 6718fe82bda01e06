// Bit-exact draws of rkhs/base/random.hpp.
#include "rkhs/base/random.hpp"

#include <limits>

#include "rkhs/base/error.hpp"

namespace rkhs::base {

int UniformInt(std::mt19937_64& rng, int n) {
  if (n < 1) throw Error(FieldValue("n", n) + ": must be >= 1");
  const std::uint64_t range = static_cast<std::uint64_t>(n);
  // Largest multiple of n representable: draws at or above it are rejected (no modulo bias).
  const std::uint64_t limit =
      std::numeric_limits<std::uint64_t>::max() - std::numeric_limits<std::uint64_t>::max() % range;
  std::uint64_t x = rng();
  while (x >= limit) x = rng();
  return static_cast<int>(x % range);
}

int SampleIndex(const Eigen::Ref<const Eigen::VectorXd>& probs, std::mt19937_64& rng) {
  const double u = Uniform01(rng);
  double cumulative = 0.0;
  const Eigen::Index n = probs.size();
  for (Eigen::Index i = 0; i < n; ++i) {
    cumulative += probs(i);
    if (u < cumulative) return static_cast<int>(i);
  }
  // u fell in the round-off gap above the last cumulative sum: the last positive entry.
  for (Eigen::Index i = n - 1; i >= 0; --i) {
    if (probs(i) > 0.0) return static_cast<int>(i);
  }
  throw Error("probabilities: no positive entry to sample");
}

}  // namespace rkhs::base
