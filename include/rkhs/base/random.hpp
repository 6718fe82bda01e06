// rkhs/base/random.hpp — the toolkit's random streams (DESIGN.md section 9: one seed fixes every
// stream). Every generator is a std::mt19937_64 seeded through SplitMix64, and every draw below is
// defined bit for bit (no std::*_distribution, whose results differ between standard libraries),
// so that a seed gives the same numbers on every platform and for every thread count.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <random>

namespace rkhs::base {

/// SplitMix64 finaliser (Steele, Lea & Flood 2014): a bijective 64-bit mix. Used to turn
/// small consecutive seeds into well-separated generator seeds.
inline std::uint64_t SplitMix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ULL;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31);
}

/// The generator every environment owns: std::mt19937_64 seeded with SplitMix64(seed).
/// `stream` selects an independent stream for the same seed (e.g. the policy's stream in the
/// rollout helper) via SplitMix64(seed ^ SplitMix64(stream)).
inline std::mt19937_64 MakeGenerator(std::uint64_t seed, std::uint64_t stream = 0) {
  return std::mt19937_64(SplitMix64(stream == 0 ? seed : seed ^ SplitMix64(stream)));
}

/// Uniform double in [0, 1) from the top 53 bits of one draw. Unlike
/// std::uniform_real_distribution its result is the same with every standard library.
inline double Uniform01(std::mt19937_64& rng) {
  return static_cast<double>(rng() >> 11) * 0x1.0p-53;
}

/// Uniform double in [low, high).
inline double UniformReal(std::mt19937_64& rng, double low, double high) {
  return low + (high - low) * Uniform01(rng);
}

/// Uniform integer in [0, n) for n >= 1, by rejection (the same on every platform, unlike
/// std::uniform_int_distribution).
int UniformInt(std::mt19937_64& rng, int n);

/// Samples an index from `probs` (non-negative, summing to 1) by inversion with one uniform.
int SampleIndex(const Eigen::Ref<const Eigen::VectorXd>& probs, std::mt19937_64& rng);

/// Seed of stream `stream`, index `index` of `seed`: SplitMix64(SplitMix64(seed ^
/// SplitMix64(stream)) + index). The trainers derive every generator and episode seed from their
/// one seed with it (a different `stream` constant per use).
inline std::uint64_t StreamSeed(std::uint64_t seed, std::uint64_t stream, std::uint64_t index) {
  return SplitMix64(SplitMix64(seed ^ SplitMix64(stream)) + index);
}

}  // namespace rkhs::base
