// IRL cases with a soft-optimal expert.
#include "rkhs/irl/expert.hpp"

#include <memory>
#include <utility>

namespace rkhs::irl {

tabular::TabularMdp WithSoftOptimalExpert(tabular::TabularMdp mdp) {
  return WithSoftOptimalExpert(std::move(mdp), DualOptions::Exact(1e-13));
}

tabular::TabularMdp WithSoftOptimalExpert(tabular::TabularMdp mdp, const DualOptions& o) {
  mdp.Validate();
  mdp.expert_occupancy.resize(0, 0);
  // Large MDPs: UMFPACK for the occupancy and for policy iteration's evaluations, on one analysis.
  std::unique_ptr<tabular::OccupancySolver> solver;
  if (UsesSparseOccupancy(mdp, o)) solver = std::make_unique<tabular::OccupancySolver>(mdp);
  const DualEvaluation e = EvaluateDual(mdp, mdp.theta, o, nullptr, solver.get());
  // Renormalize: the occupancy sums to 1 to round-off; Validate asks 1e-9.
  mdp.expert_occupancy = e.occupancy / e.occupancy.sum();
  mdp.theta.setZero();
  mdp.Validate();
  return mdp;
}

}  // namespace rkhs::irl
