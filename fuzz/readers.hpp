// fuzz/readers.hpp — the toolkit's readers of untrusted bytes, as the fuzz targets and the
// corpus test call them: the transitions CSV (base::ParseTransitionsCsv), the tabular MDP JSON
// (tabular::ParseTabularMdpJson) and an experiment config (experiments::ParseConfig, its kind,
// ExpandRuns with the kind's resolve). Each returns normally on valid input and on bad input
// refused with rkhs::Error; anything else (another exception type, a crash, a sanitizer report)
// is a bug.
#pragma once

#include <string>
#include <string_view>

namespace rkhs::fuzz {

/// Which reader an input goes to.
enum class Reader { kCsv, kJson, kToml };

/// Feeds `bytes` to `reader`. Returns the rkhs::Error message ("" if the input was accepted);
/// lets every other exception propagate.
std::string Feed(Reader reader, std::string_view bytes);

}  // namespace rkhs::fuzz
