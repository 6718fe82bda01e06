// rkhs/testing/corridor.hpp — the smallest episodic environment with a known answer: a 1-D
// corridor of N cells, the agent starting in cell 0, actions 0 = left (a wall at cell 0 keeps it
// there) and 1 = right, reward -1 on every step, the episode terminating on reaching cell N - 1.
// Deterministic (Reset's seed is accepted and ignored), no time limit. The optimal policy always
// moves right; its return is -(N - 1), the largest any policy can get.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <memory>
#include <string>

#include "rkhs/rl/environment.hpp"

namespace rkhs::testing {

class Corridor final : public rl::Environment {
 public:
  struct Options {
    /// Number of cells N >= 2 (cell N - 1 is the terminal goal). Default 5.
    int num_cells = 5;
    bool IsValid(std::string* why) const;
  };

  Corridor() : Corridor(Options{}) {}
  /// Throws rkhs::Error if options are invalid.
  explicit Corridor(Options options);

  /// name "corridor", backend "analytic", obs = state = (cell) in [0, N - 1], 2 actions.
  const rl::EnvSpec& spec() const override { return spec_; }
  /// Starts in cell 0 (the seed does not matter: there is nothing random).
  Eigen::VectorXd Reset(std::uint64_t seed) override;
  Eigen::VectorXd Reset() override;
  /// Moves one cell (left stops at the wall), reward -1, terminated on reaching cell N - 1.
  rl::StepOutcome StepInto(int action, Eigen::Ref<Eigen::VectorXd> obs) override;
  Eigen::VectorXd state() const override;
  /// Accepts one integer cell in [0, N - 2] (the goal cell would be a finished episode).
  void SetState(const Eigen::Ref<const Eigen::VectorXd>& state) override;
  Eigen::VectorXd Observation() const override { return state(); }
  std::unique_ptr<rl::Environment> Clone() const override;

  /// The return of the optimal policy from cell 0: -(N - 1).
  double optimal_return() const { return -(options_.num_cells - 1.0); }
  int cell() const { return cell_; }

 private:
  Options options_;
  rl::EnvSpec spec_;
  int cell_ = 0;
  bool ready_ = false;
  bool terminated_ = false;
};

}  // namespace rkhs::testing
