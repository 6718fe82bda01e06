// The report of a fixed-point KRR solve (rkhs/eval/solve_report.hpp).
#include "rkhs/eval/solve_report.hpp"

#include <sstream>

namespace rkhs::eval {

std::string SolveReport::BriefReport() const {
  std::ostringstream os;
  os.precision(3);
  os << solver << ": "
     << (converged ? std::string("converged")
                   : "NOT converged (" + std::string(base::EnumName(termination)) + ")")
     << ", " << iterations << " iterations, relative residual " << relative_residual << ", "
     << seconds << " s (assembly " << assembly_seconds << " s)";
  if (condition_estimate > 0.0) os << ", cond ~ " << condition_estimate;
  if (spectral_radius > 0.0) os << ", spectral radius ~ " << spectral_radius;
  if (predicted_iterations > 0.0) os << ", predicted steps ~ " << predicted_iterations;
  if (!preconditioner.empty() && preconditioner != "none")
    os << ", preconditioner " << preconditioner << " (" << landmarks << " landmarks, setup "
       << preconditioner_seconds << " s, " << preconditioner_applies << " applications)";
  if (!message.empty()) os << ": " << message;
  return os.str();
}

}  // namespace rkhs::eval
