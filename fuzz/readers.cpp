#include "readers.hpp"

#include <sstream>

#include "rkhs/base/error.hpp"
#include "rkhs/base/transitions.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/experiments/runner.hpp"
#include "rkhs/tabular/mdp.hpp"

namespace rkhs::fuzz {

std::string Feed(Reader reader, std::string_view bytes) {
  try {
    switch (reader) {
      case Reader::kCsv: {
        std::istringstream in{std::string(bytes)};
        base::ParseTransitionsCsv(in, "fuzz.csv");
        break;
      }
      case Reader::kJson:
        tabular::ParseTabularMdpJson(std::string(bytes), "fuzz.json");
        break;
      case Reader::kToml: {
        const toml::table config = experiments::ParseConfig(bytes, "fuzz.toml");
        const experiments::ExperimentKind& kind = experiments::KindOfConfig(config);
        experiments::ExpandRuns(config, kind.driver);
        break;
      }
    }
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace rkhs::fuzz
