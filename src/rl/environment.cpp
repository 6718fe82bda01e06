// The environment interface's shared pieces: argument checks and the allocating Step.
#include "rkhs/rl/environment.hpp"

#include <charconv>
#include <cmath>
#include <sstream>

#include "rkhs/base/error.hpp"
#include "rkhs/base/state_archive.hpp"

namespace rkhs::rl {

StepResult Environment::Step(int action) { return StepAllocating(*this, action); }

void Environment::TransferState(base::StateArchive&) {
  throw Error("environment '" + spec().name + "' (" + spec().backend +
              "): its state cannot be saved or restored");
}

Eigen::VectorXd Environment::ResetInRange(std::optional<std::uint64_t>, double, double) {
  throw Error("environment '" + spec().name +
              "': reset options 'low' / 'high' do not apply (no uniform initial-state draw)");
}

namespace {
// The shortest text that reads back as the value (0.2, not 0.20000000000000001): the numbers
// the caller wrote.
std::string Shortest(double x) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, x);
  return std::string(buf, r.ptr);
}
}  // namespace

void CheckResetRange(double low, double high) {
  const std::string low_is = "options['low'] = " + Shortest(low);
  const std::string high_is = "options['high'] = " + Shortest(high);
  if (!std::isfinite(low)) throw Error(low_is + ": must be finite");
  if (!std::isfinite(high)) throw Error(high_is + ": must be finite");
  if (low > high) throw Error(low_is + " > " + high_is + ": low must be <= high");
}

void CheckAction(int action, int num_actions) {
  if (action < 0 || action >= num_actions) {
    std::ostringstream os;
    os << "action = " << action << ": must be in [0, " << num_actions << ")";
    throw Error(os.str());
  }
}

void CheckState(const Eigen::Ref<const Eigen::VectorXd>& state, int dim, const char* field) {
  if (state.size() != dim) {
    std::ostringstream os;
    os << field << " has " << state.size() << " entries: must have " << dim;
    throw Error(os.str());
  }
  for (Eigen::Index i = 0; i < state.size(); ++i) {
    if (!std::isfinite(state(i))) {
      throw Error(FieldValue(std::string(field) + "[" + std::to_string(i) + "]", state(i)) +
                  ": must be finite");
    }
  }
}

}  // namespace rkhs::rl
