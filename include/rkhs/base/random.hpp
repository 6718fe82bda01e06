// rkhs/base/random.hpp — the toolkit's random streams (docs/design.md §10: one seed fixes every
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

/// The independent streams of one seed. One table for the whole toolkit, so that no two uses
/// of a seed draw from the same stream.
enum class Stream : std::uint64_t {
  kEpisodes = 1,          ///< training episode j is reset with StreamSeed(seed, kEpisodes, j)
  kPolicySampling = 2,    ///< the rollout's action draws
  kDictionaryChoice = 3,  ///< RKHS-PPO's dictionary states
  kEvalEpisodes = 4,      ///< evaluation episode j is reset with StreamSeed(seed, kEvalEpisodes, j)
  kEvalPolicy = 5,        ///< evaluation episode j's action draws
  kKrrSeed = 6,           ///< fixed-point KRR's own randomness (Nystrom landmarks)
  kNetworkInit = 7,       ///< PPO-clip's network initialization
  kMinibatches = 8,       ///< PPO-clip's minibatch shuffles
  kVectorEnvs = 9,        ///< collector e of a vectorized rollout is seeded StreamSeed(seed, 9, e)
  kReferenceSample = 10,  ///< a sample-complexity run's training transitions (rkhs::reference)
  kReferenceTest = 11,    ///< a sample-complexity run's fresh test draws (the L2 error)
  kSearchSamples = 12,    ///< REPS/MORE: iteration k's parameter samples (StreamSeed(seed, 12, k))
  kOfflineData = 13,      ///< implicit trust-region VI: the behaviour policy's offline data set
  kDiscriminator = 14,    ///< IRL discriminator: landmarks (index 0), held-out split (index 1)
  kExpertDemos = 15,      ///< `rkhs irl demos`: the demonstration episodes and action draws
  kChainMirrorDescent = 16,  ///< chain-mirror-descent: iteration k's fresh samples (index k)
  kQDiagnostic = 17,         ///< RKHS-PPO's Monte-Carlo Q check: iteration k's episode and rollouts
  kMotoActions = 18,         ///< MOTO: training episode j's action noise (StreamSeed(seed, 18, j))
};

/// Seed of stream `stream`, index `index` of `seed`: SplitMix64(SplitMix64(seed ^
/// SplitMix64(stream)) + index). Every generator and episode seed of a run derives from the
/// run's one seed this way.
inline std::uint64_t StreamSeed(std::uint64_t seed, Stream stream, std::uint64_t index) {
  return SplitMix64(SplitMix64(seed ^ SplitMix64(static_cast<std::uint64_t>(stream))) + index);
}

}  // namespace rkhs::base
