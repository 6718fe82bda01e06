// rkhs/tabular/termination.hpp — how an iterative tabular solver ended: one termination type
// read by the soft value solves (rkhs/tabular/soft_values.hpp) and by the inverse-RL reports
// built on them (rkhs::irl: the Newton solve of the dual, reward-update runs). Ceres'
// TerminationType: whether the result is usable, and why.
#pragma once

#include "rkhs/base/enum_names.hpp"

namespace rkhs::tabular {

enum class Termination {
  /// The stopping rule was met: the result is usable to the stated tolerance.
  kConverged,
  /// The iteration cap was used up before the stopping rule was met.
  kMaxIterations,
  /// An update diverged: a non-finite dual value, or |theta| beyond 1e12.
  kDiverged,
  /// The arithmetic broke down (a failed factorization, non-finite values, no descent).
  kNumericalFailure,
};

constexpr auto EnumNamesOf(Termination) {
  return base::EnumTable<Termination, 4>{"termination",
                                         {{{Termination::kConverged, "converged"},
                                           {Termination::kMaxIterations, "max-iterations"},
                                           {Termination::kDiverged, "diverged"},
                                           {Termination::kNumericalFailure, "numerical-failure"}}}};
}

}  // namespace rkhs::tabular
