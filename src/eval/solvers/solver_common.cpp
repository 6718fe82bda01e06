#include "solvers/solver_common.hpp"

#include <cmath>
#include <sstream>

namespace rkhs::eval::internal {

std::string Sci(double v) {
  std::ostringstream os;
  os.precision(3);
  os << v;
  return os.str();
}

void JudgeDirectSolve(const Eigen::VectorXd& x, double max_condition, SolveReport& rep) {
  const bool finite = x.allFinite() && std::isfinite(rep.relative_residual);
  if (!finite) {
    rep.SetTermination(Termination::kNumericalFailure);
    rep.message =
        "singular system: the solve produced non-finite coefficients (condition "
        "estimate " +
        Sci(rep.condition_estimate) + "); increase lambda";
  } else if (!(rep.condition_estimate <= max_condition)) {
    rep.SetTermination(Termination::kRefusedIllConditioned);
    rep.message = "ill-conditioned system: condition estimate " + Sci(rep.condition_estimate) +
                  " > max_condition " + Sci(max_condition) + "; increase lambda";
  } else {
    rep.SetTermination(Termination::kConverged);
    rep.message = "solved: condition estimate " + Sci(rep.condition_estimate) +
                  ", relative residual " + Sci(rep.relative_residual);
  }
}

bool HandleZeroRightHandSide(const Eigen::Ref<const Eigen::VectorXd>& b, Eigen::VectorXd& x,
                             IterativeOutcome& out) {
  if (b.norm() > 0.0) return false;
  x.setZero(b.size());
  out.converged = true;
  out.termination = Termination::kConverged;
  out.relative_residual = 0.0;
  out.message = "zero right-hand side: x = 0";
  return true;
}

}  // namespace rkhs::eval::internal
