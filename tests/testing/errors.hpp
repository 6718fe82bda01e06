// testing/errors.hpp — the message of the rkhs::Error a call throws, for tests of failure paths
// ("bad input gets a clear error naming the field").
#pragma once

#include <functional>
#include <string>

#include "rkhs/base/error.hpp"

namespace rkhs::testing {

/// The what() of the rkhs::Error that f throws; "" if it throws none (other exceptions pass).
inline std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace rkhs::testing
