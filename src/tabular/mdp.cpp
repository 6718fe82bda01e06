// Tabular MDPs: validation, JSON I/O (nlohmann/json, header-only), instances and exact
// policy evaluation.
#include "rkhs/tabular/mdp.hpp"

#include <Eigen/IterativeLinearSolvers>
#include <Eigen/SparseLU>
#include <Eigen/UmfPackSupport>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <nlohmann/json.hpp>
#include <numeric>
#include <sstream>
#include <utility>
#include <vector>

#include "rkhs/base/atomic_file.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/input_file.hpp"
#include "rkhs/base/random.hpp"
#include "anderson.hpp"

namespace rkhs::tabular {

using base::Fail;
using base::MakeGenerator;
using base::Uniform01;
using base::UniformInt;

namespace {

constexpr double kSumTolerance = 1e-9;  // docs/interfaces.md: rows and mu0 sum to 1 within 1e-9

std::string StateAction(int s, int a) {
  return "(state " + std::to_string(s) + ", action " + std::to_string(a) + ")";
}

std::string Num(double x) {
  std::ostringstream os;
  os.precision(17);
  os << x;
  return os.str();
}

}  // namespace

// ---- the struct
// ----------------------------------------------------------------------------------

Eigen::Index TabularMdp::feature_dim() const {
  return one_hot_features() ? static_cast<Eigen::Index>(num_states) * num_actions : features.cols();
}

Eigen::MatrixXd TabularMdp::Rewards() const {
  Eigen::VectorXd r = one_hot_features() ? theta : Eigen::VectorXd(features * theta);
  // r is indexed s * A + a: a row-major S x A layout.
  return Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
      r.data(), num_states, num_actions);
}

void TabularMdp::Validate() const {
  if (num_states < 1) throw Error(FieldValue("num_states", num_states) + ": must be >= 1");
  if (num_actions < 1) throw Error(FieldValue("num_actions", num_actions) + ": must be >= 1");
  if (!(gamma >= 0.0 && gamma < 1.0))
    throw Error(FieldValue("gamma", gamma) + ": must be in [0, 1)");
  const Eigen::Index rows = static_cast<Eigen::Index>(num_states) * num_actions;
  if (transitions.rows() != rows || transitions.cols() != num_states) {
    throw Error("transitions is " + std::to_string(transitions.rows()) + " x " +
                std::to_string(transitions.cols()) + ": must be (num_states * num_actions) x " +
                "num_states = " + std::to_string(rows) + " x " + std::to_string(num_states));
  }
  for (int s = 0; s < num_states; ++s) {
    for (int a = 0; a < num_actions; ++a) {
      double sum = 0.0;
      for (SparseMatrix::InnerIterator it(transitions, Row(s, a)); it; ++it) {
        if (!std::isfinite(it.value()) || it.value() < 0.0) {
          throw Error("transitions " + StateAction(s, a) + ", next state " +
                      std::to_string(it.col()) + ": P = " + Num(it.value()) +
                      " is negative or not finite");
        }
        sum += it.value();
      }
      if (std::abs(sum - 1.0) > kSumTolerance) {
        throw Error("transitions " + StateAction(s, a) + ": probabilities sum to " + Num(sum) +
                    ", must sum to 1 within 1e-9");
      }
    }
  }
  if (initial.size() != num_states) {
    throw Error("initial has " + std::to_string(initial.size()) +
                " entries: must have num_states = " + std::to_string(num_states));
  }
  for (int s = 0; s < num_states; ++s) {
    if (!std::isfinite(initial(s)) || initial(s) < 0.0) {
      throw Error(FieldValue("initial[" + std::to_string(s) + "]", initial(s)) +
                  ": must be a non-negative probability");
    }
  }
  if (std::abs(initial.sum() - 1.0) > kSumTolerance) {
    throw Error("initial sums to " + Num(initial.sum()) + ": must sum to 1 within 1e-9");
  }
  if (!one_hot_features()) {
    if (features.rows() != rows || features.cols() < 1) {
      throw Error("features is " + std::to_string(features.rows()) + " x " +
                  std::to_string(features.cols()) +
                  ": must be (num_states * num_actions) x d, d >= 1");
    }
    if (!features.allFinite()) throw Error("features: not all finite");
  }
  if (theta.size() != feature_dim()) {
    throw Error("theta has " + std::to_string(theta.size()) +
                " entries: must have the feature dimension d = " + std::to_string(feature_dim()));
  }
  if (!theta.allFinite()) throw Error("theta: not all finite");
  if (!(beta > 0.0) || !std::isfinite(beta))
    throw Error(FieldValue("beta", beta) + ": must be > 0");
  if (expert_occupancy.size() > 0) {
    if (expert_occupancy.rows() != num_states || expert_occupancy.cols() != num_actions) {
      throw Error("expert_occupancy is " + std::to_string(expert_occupancy.rows()) + " x " +
                  std::to_string(expert_occupancy.cols()) + ": must be num_states x num_actions");
    }
    for (int s = 0; s < num_states; ++s) {
      for (int a = 0; a < num_actions; ++a) {
        const double v = expert_occupancy(s, a);
        if (!std::isfinite(v) || v < 0.0) {
          throw Error("expert_occupancy " + StateAction(s, a) + " = " + Num(v) +
                      ": must be non-negative");
        }
      }
    }
    if (std::abs(expert_occupancy.sum() - 1.0) > kSumTolerance) {
      throw Error("expert_occupancy sums to " + Num(expert_occupancy.sum()) +
                  ": must sum to 1 within 1e-9");
    }
  }
}

// ---- JSON
// ----------------------------------------------------------------------------------------

namespace {

using nlohmann::json;

const json& Array(const json& j, const std::string& field, std::size_t size,
                  const std::string& size_name) {
  if (!j.is_array()) throw Error(field + ": must be an array");
  if (j.size() != size) {
    throw Error(field + " has " + std::to_string(j.size()) + " entries: must have " + size_name +
                " = " + std::to_string(size));
  }
  return j;
}

double Number(const json& j, const std::string& field) {
  if (!j.is_number()) throw Error(field + ": must be a number, got " + Excerpt(j.dump()));
  const double v = j.get<double>();
  if (!std::isfinite(v)) throw Error(field + ": must be finite");
  return v;
}

int Count(const json& root, const char* field) {
  if (!root.contains(field)) throw Error(std::string(field) + ": missing");
  const json& j = root.at(field);
  if (!j.is_number_integer() || j.get<long long>() < 1 || j.get<long long>() > 1'000'000'000) {
    throw Error(std::string(field) + " = " + Excerpt(j.dump()) + ": must be an integer >= 1");
  }
  return static_cast<int>(j.get<long long>());
}

TabularMdp ParseJson(const json& root) {
  if (!root.is_object()) throw Error("the top level must be a JSON object");
  static const std::array<const char*, 9> kKeys = {
      "num_states", "num_actions", "gamma", "transitions",     "initial",
      "features",   "theta",       "beta",  "expert_occupancy"};
  for (const auto& item : root.items()) {
    if (std::find_if(kKeys.begin(), kKeys.end(), [&](const char* k) { return item.key() == k; }) ==
        kKeys.end()) {
      throw Error("unknown field \"" + item.key() + "\"");
    }
  }
  TabularMdp mdp;
  mdp.num_states = Count(root, "num_states");
  mdp.num_actions = Count(root, "num_actions");
  const int num_s = mdp.num_states, num_a = mdp.num_actions;
  const std::size_t us = static_cast<std::size_t>(num_s), ua = static_cast<std::size_t>(num_a);
  if (!root.contains("gamma")) throw Error("gamma: missing");
  mdp.gamma = Number(root.at("gamma"), "gamma");

  if (!root.contains("transitions")) throw Error("transitions: missing");
  const json& tr = Array(root.at("transitions"), "transitions", us, "num_states");
  std::vector<Eigen::Triplet<double>> triplets;
  for (int s = 0; s < num_s; ++s) {
    const std::string fs = "transitions[" + std::to_string(s) + "]";
    const json& ts = Array(tr[static_cast<std::size_t>(s)], fs, ua, "num_actions");
    for (int a = 0; a < num_a; ++a) {
      const std::string fa = fs + "[" + std::to_string(a) + "]";
      const json& row =
          Array(ts[static_cast<std::size_t>(a)], fa + " " + StateAction(s, a), us, "num_states");
      for (int t = 0; t < num_s; ++t) {
        const double p = Number(row[static_cast<std::size_t>(t)],
                                fa + "[" + std::to_string(t) + "] " + StateAction(s, a));
        if (p < 0.0) {
          throw Error("transitions " + StateAction(s, a) + ", next state " + std::to_string(t) +
                      ": P = " + Num(p) + " is negative");
        }
        if (p != 0.0) triplets.emplace_back(static_cast<int>(mdp.Row(s, a)), t, p);
      }
    }
  }
  mdp.transitions.resize(static_cast<Eigen::Index>(num_s) * num_a, num_s);
  mdp.transitions.setFromTriplets(triplets.begin(), triplets.end());

  if (!root.contains("initial")) throw Error("initial: missing");
  const json& init = Array(root.at("initial"), "initial", us, "num_states");
  mdp.initial.resize(num_s);
  for (int s = 0; s < num_s; ++s) {
    mdp.initial(s) =
        Number(init[static_cast<std::size_t>(s)], "initial[" + std::to_string(s) + "]");
  }

  if (root.contains("features")) {
    const json& f = Array(root.at("features"), "features", us, "num_states");
    std::size_t d = 0;
    for (int s = 0; s < num_s; ++s) {
      const std::string fs = "features[" + std::to_string(s) + "]";
      const json& fsa = Array(f[static_cast<std::size_t>(s)], fs, ua, "num_actions");
      for (int a = 0; a < num_a; ++a) {
        const json& v = fsa[static_cast<std::size_t>(a)];
        const std::string fa = fs + "[" + std::to_string(a) + "]";
        if (!v.is_array() || v.empty()) throw Error(fa + ": must be a non-empty array");
        if (d == 0) {
          d = v.size();
          mdp.features.resize(static_cast<Eigen::Index>(num_s) * num_a,
                              static_cast<Eigen::Index>(d));
        }
        Array(v, fa, d, "the feature dimension d (from features[0][0])");
        for (std::size_t k = 0; k < d; ++k) {
          mdp.features(mdp.Row(s, a), static_cast<Eigen::Index>(k)) =
              Number(v[k], fa + "[" + std::to_string(k) + "]");
        }
      }
    }
  }

  if (!root.contains("theta")) throw Error("theta: missing");
  const std::size_t d = static_cast<std::size_t>(mdp.feature_dim());
  const json& th = Array(root.at("theta"), "theta", d, "the feature dimension d");
  mdp.theta.resize(static_cast<Eigen::Index>(d));
  for (std::size_t k = 0; k < d; ++k) {
    mdp.theta(static_cast<Eigen::Index>(k)) = Number(th[k], "theta[" + std::to_string(k) + "]");
  }
  if (root.contains("beta")) mdp.beta = Number(root.at("beta"), "beta");

  if (root.contains("expert_occupancy")) {
    const json& e = Array(root.at("expert_occupancy"), "expert_occupancy", us, "num_states");
    mdp.expert_occupancy.resize(num_s, num_a);
    for (int s = 0; s < num_s; ++s) {
      const std::string fs = "expert_occupancy[" + std::to_string(s) + "]";
      const json& es = Array(e[static_cast<std::size_t>(s)], fs, ua, "num_actions");
      for (int a = 0; a < num_a; ++a) {
        mdp.expert_occupancy(s, a) =
            Number(es[static_cast<std::size_t>(a)], fs + "[" + std::to_string(a) + "]");
      }
    }
  }
  mdp.Validate();
  return mdp;
}

}  // namespace

TabularMdp ParseTabularMdpJson(const std::string& text, const std::string& source) {
  base::CheckJsonDepth(text, source);  // 60,000 nested arrays overflowed the stack
  json root;
  try {
    root = json::parse(text);
  } catch (const json::exception& e) {
    // parse_error, and out_of_range for a number beyond double (1e309).
    throw Error(source + ": not valid JSON: " + Excerpt(e.what(), 200));
  }
  try {
    return ParseJson(root);
  } catch (const Error& e) {
    throw Error(source + ": " + e.what());
  } catch (const json::exception& e) {
    throw Error(source + ": " + Excerpt(e.what(), 200));
  }
}

TabularMdp LoadTabularMdpJson(const std::string& path) {
  return ParseTabularMdpJson(base::ReadInputFile(path, "tabular MDP file"), path);
}

void CheckDenseJsonSize(long long num_states, long long num_actions) {
  const double dense = static_cast<double>(num_states) * static_cast<double>(num_actions) *
                       static_cast<double>(num_states);
  if (dense > 1e8) {
    throw Error("TabularMdpToJson: S * A * S = " + Num(dense) +
                " exceeds 1e8; the dense JSON format is for small MDPs");
  }
}

std::string TabularMdpToJson(const TabularMdp& mdp) {
  mdp.Validate();
  CheckDenseJsonSize(mdp.num_states, mdp.num_actions);
  json root;
  root["num_states"] = mdp.num_states;
  root["num_actions"] = mdp.num_actions;
  root["gamma"] = mdp.gamma;
  json tr = json::array();
  for (int s = 0; s < mdp.num_states; ++s) {
    json ts = json::array();
    for (int a = 0; a < mdp.num_actions; ++a) {
      std::vector<double> row(static_cast<std::size_t>(mdp.num_states), 0.0);
      for (TabularMdp::SparseMatrix::InnerIterator it(mdp.transitions, mdp.Row(s, a)); it; ++it) {
        row[static_cast<std::size_t>(it.col())] = it.value();
      }
      ts.push_back(row);
    }
    tr.push_back(std::move(ts));
  }
  root["transitions"] = std::move(tr);
  root["initial"] =
      std::vector<double>(mdp.initial.data(), mdp.initial.data() + mdp.initial.size());
  if (!mdp.one_hot_features()) {
    json f = json::array();
    for (int s = 0; s < mdp.num_states; ++s) {
      json fs = json::array();
      for (int a = 0; a < mdp.num_actions; ++a) {
        const Eigen::VectorXd v = mdp.features.row(mdp.Row(s, a)).transpose();
        fs.push_back(std::vector<double>(v.data(), v.data() + v.size()));
      }
      f.push_back(std::move(fs));
    }
    root["features"] = std::move(f);
  }
  root["theta"] = std::vector<double>(mdp.theta.data(), mdp.theta.data() + mdp.theta.size());
  root["beta"] = mdp.beta;
  if (mdp.expert_occupancy.size() > 0) {
    json e = json::array();
    for (int s = 0; s < mdp.num_states; ++s) {
      std::vector<double> row(static_cast<std::size_t>(mdp.num_actions));
      for (int a = 0; a < mdp.num_actions; ++a)
        row[static_cast<std::size_t>(a)] = mdp.expert_occupancy(s, a);
      e.push_back(row);
    }
    root["expert_occupancy"] = std::move(e);
  }
  return root.dump(1);
}

void SaveTabularMdpJson(const std::string& path, const TabularMdp& mdp) {
  const std::string text = TabularMdpToJson(mdp);
  base::WriteTextAtomically(path, text + "\n", "tabular MDP file");
}

// ---- instances
// -------------------------------------------------------------------------------------

TabularMdp KakadeTwoStateMdp(double gamma, double initial0) {
  TabularMdp mdp;
  mdp.num_states = 2;
  mdp.num_actions = 2;
  mdp.gamma = gamma;
  mdp.transitions.resize(4, 2);
  // Rows s * 2 + a: (0, stay) -> 0, (0, move) -> 1, (1, stay) -> 1, (1, move) -> 0.
  std::vector<Eigen::Triplet<double>> t = {{0, 0, 1.0}, {1, 1, 1.0}, {2, 1, 1.0}, {3, 0, 1.0}};
  mdp.transitions.setFromTriplets(t.begin(), t.end());
  mdp.initial = Eigen::Vector2d(initial0, 1.0 - initial0);
  mdp.theta = Eigen::Vector4d(1.0, 0.0, 2.0, 0.0);
  mdp.Validate();
  return mdp;
}

const base::OptionSchema<GarnetOptions>& GarnetOptions::Schema() {
  using O = GarnetOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("states", &O::num_states, "Garnet: number of states S", base::InRange(1, kMaxStates))
          .Add("actions", &O::num_actions, "Garnet: number of actions A",
               base::InRange(1, kMaxActions))
          .Add("branching", &O::branching, "Garnet: distinct next states per (s, a), <= states",
               base::InRange(1, kMaxStates))
          .Add("gamma", &O::gamma, "discount", base::InHalfOpen(0.0, 1.0))
          .Add("mdp_seed", &O::seed, "seed of the Garnet's transitions and rewards")
          .Check([](const O& o) -> std::string {
            if (o.branching > o.num_states) {
              return "branching = " + std::to_string(o.branching) +
                     ": must be <= states = " + std::to_string(o.num_states);
            }
            // In double: S A b of three ints overflows 64 bits; exact below 2^53.
            const double sa = static_cast<double>(o.num_states) * o.num_actions;
            const std::string why = " (S A branching transition entries of 12 bytes: 1.2 GB)";
            if (sa > kMaxTransitionEntries) {
              return "states = " + std::to_string(o.num_states) + ": must be <= 1e8 / actions = " +
                     Num(std::floor(kMaxTransitionEntries / o.num_actions)) + why;
            }
            if (sa * o.branching > kMaxTransitionEntries) {
              return "branching = " + std::to_string(o.branching) +
                     ": must be <= 1e8 / (states * actions) = " +
                     Num(std::floor(kMaxTransitionEntries / sa)) + why;
            }
            return {};
          });
  return schema;
}

bool GarnetOptions::IsValid(std::string* why) const { return Schema().Validate(*this, why); }

TabularMdp Garnet(const GarnetOptions& o) {
  std::string why;
  if (!o.IsValid(&why)) throw Error("Garnet: " + why);
  std::mt19937_64 rng = MakeGenerator(o.seed);
  TabularMdp mdp;
  mdp.num_states = o.num_states;
  mdp.num_actions = o.num_actions;
  mdp.gamma = o.gamma;
  const Eigen::Index rows = static_cast<Eigen::Index>(o.num_states) * o.num_actions;
  mdp.transitions.resize(rows, o.num_states);
  mdp.transitions.reserve(Eigen::VectorXi::Constant(rows, o.branching));
  std::vector<int> perm(static_cast<std::size_t>(o.num_states));
  std::iota(perm.begin(), perm.end(), 0);
  std::vector<double> cuts(static_cast<std::size_t>(o.branching) + 1);
  std::vector<std::pair<int, double>> entries(static_cast<std::size_t>(o.branching));
  mdp.theta.resize(rows);
  for (Eigen::Index row = 0; row < rows; ++row) {
    // b distinct next states: a partial Fisher-Yates shuffle of the running permutation.
    for (int k = 0; k < o.branching; ++k) {
      const int j = k + UniformInt(rng, o.num_states - k);
      std::swap(perm[static_cast<std::size_t>(k)], perm[static_cast<std::size_t>(j)]);
    }
    // Probabilities: gaps between b - 1 sorted uniform cut points of [0, 1].
    cuts.front() = 0.0;
    cuts.back() = 1.0;
    for (int k = 1; k < o.branching; ++k) cuts[static_cast<std::size_t>(k)] = Uniform01(rng);
    std::sort(cuts.begin() + 1, cuts.end() - 1);
    for (int k = 0; k < o.branching; ++k) {
      entries[static_cast<std::size_t>(k)] = {
          perm[static_cast<std::size_t>(k)],
          cuts[static_cast<std::size_t>(k) + 1] - cuts[static_cast<std::size_t>(k)]};
    }
    std::sort(entries.begin(), entries.end());
    for (const auto& [col, p] : entries) {
      if (p > 0.0) mdp.transitions.insert(row, col) = p;
    }
    mdp.theta(row) = Uniform01(rng);
  }
  mdp.transitions.makeCompressed();
  mdp.initial = Eigen::VectorXd::Constant(o.num_states, 1.0 / o.num_states);
  mdp.Validate();
  return mdp;
}

TabularMdp Garnet(int num_states, int num_actions, int branching, std::uint64_t seed,
                  double gamma) {
  GarnetOptions o;
  o.num_states = num_states;
  o.num_actions = num_actions;
  o.branching = branching;
  o.seed = seed;
  o.gamma = gamma;
  return Garnet(o);
}

bool GridworldOptions::IsValid(std::string* why) const {
  if (width < 1) return Fail(why, FieldValue("width", width) + ": must be >= 1");
  if (height < 1) return Fail(why, FieldValue("height", height) + ": must be >= 1");
  const long long cells = static_cast<long long>(width) * height;
  if (cells > 100'000'000)
    return Fail(why, "width * height = " + std::to_string(cells) + ": too large");
  if (!(slip >= 0.0 && slip <= 1.0))
    return Fail(why, FieldValue("slip", slip) + ": must be in [0, 1]");
  if (!(gamma >= 0.0 && gamma < 1.0))
    return Fail(why, FieldValue("gamma", gamma) + ": must be in [0, 1)");
  if (!std::isfinite(goal_reward) || !std::isfinite(step_reward)) {
    return Fail(why, "goal_reward / step_reward: must be finite");
  }
  if (start < 0 || start >= cells) return Fail(why, FieldValue("start", start) + ": not a cell");
  if (goal < -1 || goal >= cells) return Fail(why, FieldValue("goal", goal) + ": not a cell");
  return true;
}

TabularMdp Gridworld(const GridworldOptions& o) {
  std::string why;
  if (!o.IsValid(&why)) throw Error("Gridworld: " + why);
  const int num_s = o.width * o.height;
  const int goal = o.goal < 0 ? num_s - 1 : o.goal;
  constexpr int kA = 4;
  TabularMdp mdp;
  mdp.num_states = num_s;
  mdp.num_actions = kA;
  mdp.gamma = o.gamma;
  const Eigen::Index rows = static_cast<Eigen::Index>(num_s) * kA;
  mdp.transitions.resize(rows, num_s);
  mdp.transitions.reserve(Eigen::VectorXi::Constant(rows, 5));
  mdp.theta = Eigen::VectorXd::Constant(rows, o.step_reward);
  // The cell reached by a move (a wall keeps the agent in place).
  auto move = [&](int s, int a) {
    const int x = s % o.width, y = s / o.width;
    switch (a) {
      case 0:
        return y + 1 < o.height ? s + o.width : s;  // up
      case 1:
        return x + 1 < o.width ? s + 1 : s;  // right
      case 2:
        return y > 0 ? s - o.width : s;  // down
      default:
        return x > 0 ? s - 1 : s;  // left
    }
  };
  std::array<std::pair<int, double>, kA> entries;
  for (int s = 0; s < num_s; ++s) {
    for (int a = 0; a < kA; ++a) {
      const Eigen::Index row = mdp.Row(s, a);
      if (s == goal) {
        mdp.transitions.insert(row, s) = 1.0;
        mdp.theta(row) = o.goal_reward;
        continue;
      }
      for (int b = 0; b < kA; ++b) {
        entries[static_cast<std::size_t>(b)] = {move(s, b),
                                                (b == a ? 1.0 - o.slip : 0.0) + o.slip / kA};
      }
      std::sort(entries.begin(), entries.end());
      // Merge moves that land on the same cell (walls), then insert in column order.
      int col = -1;
      double p = 0.0;
      for (const auto& [c, q] : entries) {
        if (c != col) {
          if (col >= 0 && p > 0.0) mdp.transitions.insert(row, col) = p;
          col = c;
          p = 0.0;
        }
        p += q;
      }
      if (p > 0.0) mdp.transitions.insert(row, col) = p;
    }
  }
  mdp.transitions.makeCompressed();
  mdp.initial = Eigen::VectorXd::Zero(num_s);
  mdp.initial(o.start) = 1.0;
  mdp.Validate();
  return mdp;
}

const std::vector<std::string>& InstanceNames() {
  static const std::vector<std::string> names = {"kakade", "garnet", "gridworld"};
  return names;
}

std::string CheckInstanceName(const std::string& name) {
  const std::vector<std::string>& names = InstanceNames();
  std::string list;
  for (std::size_t k = 0; k < names.size(); ++k) {
    if (names[k] == name) return {};
    list += (k == 0 ? "" : k + 1 == names.size() ? " or " : ", ") + names[k];
  }
  return "must be " + list;
}

TabularMdp MakeInstance(const std::string& name, const InstanceOptions& o) {
  if (const std::string m = CheckInstanceName(name); !m.empty())
    throw Error("instance = " + name + ": " + m);
  if (name == "kakade") return KakadeTwoStateMdp(o.kakade_gamma, o.kakade_initial0);
  if (name == "garnet") return Garnet(o.garnet);
  return Gridworld(o.gridworld);
}

// ---- evaluation
// --------------------------------------------------------------------------------------

void CheckPolicy(const TabularMdp& mdp, const Eigen::Ref<const Eigen::MatrixXd>& pi) {
  if (pi.rows() != mdp.num_states || pi.cols() != mdp.num_actions) {
    throw Error("policy is " + std::to_string(pi.rows()) + " x " + std::to_string(pi.cols()) +
                ": must be num_states x num_actions = " + std::to_string(mdp.num_states) + " x " +
                std::to_string(mdp.num_actions));
  }
  for (int s = 0; s < mdp.num_states; ++s) {
    double sum = 0.0;
    for (int a = 0; a < mdp.num_actions; ++a) {
      if (!std::isfinite(pi(s, a)) || pi(s, a) < 0.0) {
        throw Error("policy " + StateAction(s, a) + " = " + Num(pi(s, a)) +
                    ": must be a non-negative probability");
      }
      sum += pi(s, a);
    }
    if (std::abs(sum - 1.0) > kSumTolerance) {
      throw Error("policy (state " + std::to_string(s) + ") sums to " + Num(sum) +
                  ": must sum to 1 within 1e-9");
    }
  }
}

TabularMdp::SparseMatrix PolicyTransitions(const TabularMdp& mdp,
                                           const Eigen::Ref<const Eigen::MatrixXd>& pi) {
  CheckPolicy(mdp, pi);
  std::vector<Eigen::Triplet<double>> triplets;
  triplets.reserve(static_cast<std::size_t>(mdp.transitions.nonZeros()));
  for (int s = 0; s < mdp.num_states; ++s) {
    for (int a = 0; a < mdp.num_actions; ++a) {
      const double w = pi(s, a);
      if (w == 0.0) continue;
      for (TabularMdp::SparseMatrix::InnerIterator it(mdp.transitions, mdp.Row(s, a)); it; ++it) {
        triplets.emplace_back(s, static_cast<int>(it.col()), w * it.value());
      }
    }
  }
  TabularMdp::SparseMatrix p_pi(mdp.num_states, mdp.num_states);
  p_pi.setFromTriplets(triplets.begin(), triplets.end());
  return p_pi;
}

namespace {

// I - gamma P (column-major, as SparseLU wants).
Eigen::SparseMatrix<double> IdentityMinus(double gamma, const TabularMdp::SparseMatrix& p) {
  Eigen::SparseMatrix<double> identity(p.rows(), p.cols());
  identity.setIdentity();
  Eigen::SparseMatrix<double> m = identity - gamma * Eigen::SparseMatrix<double>(p);
  m.makeCompressed();
  return m;
}

Eigen::VectorXd SolveSparse(const Eigen::SparseMatrix<double>& m, const Eigen::VectorXd& b,
                            const PolicyEvaluationOptions& options, int* iterations,
                            const char* what) {
  if (options.method == PolicyEvaluationOptions::Method::kSparseLu) {
    Eigen::SparseLU<Eigen::SparseMatrix<double>, Eigen::COLAMDOrdering<int>> lu;
    lu.analyzePattern(m);
    lu.factorize(m);
    if (lu.info() != Eigen::Success) {
      throw Error(std::string(what) + ": sparse LU failed: " + lu.lastErrorMessage());
    }
    *iterations = 0;
    return lu.solve(b);
  }
  Eigen::BiCGSTAB<Eigen::SparseMatrix<double>, Eigen::DiagonalPreconditioner<double>> solver;
  solver.setTolerance(options.tolerance);
  solver.setMaxIterations(options.max_iterations);
  solver.compute(m);
  Eigen::VectorXd x = solver.solve(b);
  *iterations = static_cast<int>(solver.iterations());
  if (solver.info() != Eigen::Success) {
    throw Error(std::string(what) + ": BiCGSTAB did not converge in " +
                std::to_string(solver.iterations()) + " iterations (error " + Num(solver.error()) +
                ")");
  }
  return x;
}

}  // namespace

PolicyValues EvaluatePolicy(const TabularMdp& mdp, const Eigen::Ref<const Eigen::MatrixXd>& pi,
                            const PolicyEvaluationOptions& options) {
  return EvaluatePolicy(mdp, pi, mdp.Rewards(), options);
}

PolicyValues EvaluatePolicy(const TabularMdp& mdp, const Eigen::Ref<const Eigen::MatrixXd>& pi,
                            const Eigen::Ref<const Eigen::MatrixXd>& rewards,
                            const PolicyEvaluationOptions& options) {
  if (rewards.rows() != mdp.num_states || rewards.cols() != mdp.num_actions) {
    throw Error("rewards is " + std::to_string(rewards.rows()) + " x " +
                std::to_string(rewards.cols()) + ": must be num_states x num_actions");
  }
  const TabularMdp::SparseMatrix p_pi = PolicyTransitions(mdp, pi);
  const Eigen::VectorXd r_pi = pi.cwiseProduct(rewards).rowwise().sum();
  const Eigen::SparseMatrix<double> m = IdentityMinus(mdp.gamma, p_pi);
  PolicyValues out;
  out.v = SolveSparse(m, r_pi, options, &out.iterations, "EvaluatePolicy");
  const double r_norm = r_pi.norm();
  out.relative_residual = (m * out.v - r_pi).norm() / (r_norm > 0.0 ? r_norm : 1.0);
  const Eigen::VectorXd pv = mdp.transitions * out.v;  // index s * A + a
  out.q =
      rewards +
      mdp.gamma *
          Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
              pv.data(), mdp.num_states, mdp.num_actions);
  out.expected_return = mdp.initial.dot(out.v);
  return out;
}

const base::OptionSchema<OccupancyOptions>& OccupancyOptions::Schema() {
  using O = OccupancyOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("method", &O::method,
               "occupancy linear solver: auto (dense up to dense_max_states, else umfpack), "
               "dense-lu, sparse-lu, umfpack, anderson (iterative, warm-started, to tolerance)")
          .Add("dense_max_states", &O::dense_max_states,
               "auto: the largest number of states solved by dense LU",
               base::InRange(1, 100000))
          .Add("tolerance", &O::tolerance,
               "anderson: guaranteed bound on |rho - rho*|_1 at termination",
               base::FiniteAbove(0.0))
          .Add("max_iterations", &O::max_iterations, "anderson: sweeps cap",
               base::InRange(1, 100000000))
          .Add("anderson_depth", &O::anderson_depth,
               "anderson: the differences kept by the mixer (m of Anderson(m))",
               base::InRange(1, 50));
  return schema;
}

bool OccupancyOptions::IsValid(std::string* why) const { return Schema().Validate(*this, why); }

Eigen::VectorXd SolveTransitionSystemAnderson(const TabularMdp& mdp,
                                              const Eigen::Ref<const Eigen::MatrixXd>& pi,
                                              const Eigen::Ref<const Eigen::VectorXd>& b,
                                              bool transpose, const TransitionSolveOptions& options,
                                              const Eigen::VectorXd* warm, int* sweeps,
                                              const std::string& what) {
  CheckPolicy(mdp, pi);
  const int num_s = mdp.num_states, num_a = mdp.num_actions;
  if (b.size() != num_s)
    throw Error(what + ": the right-hand side has " + std::to_string(b.size()) + " entries, not " +
                std::to_string(num_s));
  if (options.depth < 1 || options.max_iterations < 1 || !(options.tolerance >= 0.0))
    throw Error(what + ": anderson needs depth >= 1, max_iterations >= 1 and tolerance >= 0");
  const double gamma = mdp.gamma;
  const double factor = gamma / (1.0 - gamma);
  Eigen::VectorXd x = b / (1.0 - gamma);
  if (warm != nullptr && warm->size() == num_s && warm->allFinite()) x = *warm;
  Eigen::VectorXd g(num_s);
  const int* outer = mdp.transitions.outerIndexPtr();
  const int* inner = mdp.transitions.innerIndexPtr();
  const double* values = mdp.transitions.valuePtr();
  internal::AndersonMixer mixer(num_s, options.depth);
  const double floor = 8.0 * (1.0 + gamma) / (1.0 - gamma) * std::numeric_limits<double>::epsilon();
  auto norm = [transpose](const Eigen::VectorXd& v) {
    return transpose ? v.lpNorm<1>() : v.lpNorm<Eigen::Infinity>();
  };
  double bound = std::numeric_limits<double>::infinity();
  for (int it = 0; it < options.max_iterations; ++it) {
    g = b;
    if (transpose) {  // g += gamma P_pi^T x, scattered (s, a) at a time
      for (int s = 0; s < num_s; ++s) {
        const double xs = gamma * x[s];
        if (xs == 0.0) continue;
        for (int a = 0; a < num_a; ++a) {
          const double w = xs * pi(s, a);
          if (w == 0.0) continue;
          const Eigen::Index row = static_cast<Eigen::Index>(s) * num_a + a;
          for (int k = outer[row]; k < outer[row + 1]; ++k) g[inner[k]] += w * values[k];
        }
      }
    } else {  // g += gamma P_pi x, gathered
      for (int s = 0; s < num_s; ++s) {
        double acc = 0.0;
        for (int a = 0; a < num_a; ++a) {
          const double w = pi(s, a);
          if (w == 0.0) continue;
          const Eigen::Index row = static_cast<Eigen::Index>(s) * num_a + a;
          double px = 0.0;
          for (int k = outer[row]; k < outer[row + 1]; ++k) px += values[k] * x[inner[k]];
          acc += w * px;
        }
        g[s] += gamma * acc;
      }
    }
    const double change = norm(g - x);
    if (!std::isfinite(change)) break;
    bound = factor * change;
    if (bound <= options.tolerance || change <= floor * norm(g)) {
      if (sweeps != nullptr) *sweeps = it + 1;
      return g;
    }
    mixer.Next(x, g, change);
  }
  throw Error(what + ": anderson reached |x - x*|" + (transpose ? "_1" : "_inf") + " <= " +
              Num(bound) + ", above " + options.tolerance_name + " = " + Num(options.tolerance) +
              ", in " + std::to_string(options.max_iterations) + " sweeps (" +
              options.max_iterations_name + ")");
}

namespace {

// The occupancy by SolveTransitionSystemAnderson (transpose: rho <- (1 - gamma) mu0 + gamma
// P_pi^T rho, a gamma-contraction in l1), from `warm` (or mu0 = b / (1 - gamma)), to the l1 bound
// options.tolerance, clipped at 0 (rho* >= 0, so clipping only moves entries towards it).
Eigen::VectorXd AndersonStateOccupancy(const TabularMdp& mdp,
                                       const Eigen::Ref<const Eigen::MatrixXd>& pi,
                                       const OccupancyOptions& options,
                                       const Eigen::VectorXd* warm, int* sweeps) {
  TransitionSolveOptions o;
  o.tolerance = options.tolerance;
  o.depth = options.anderson_depth;
  o.max_iterations = options.max_iterations;
  o.tolerance_name = "occupancy.tolerance";
  o.max_iterations_name = "occupancy.max_iterations";
  // Cold: from mu0 itself (b / (1 - gamma) may differ from it in the last bit).
  const Eigen::VectorXd& start =
      warm != nullptr && warm->size() == mdp.num_states && warm->allFinite() ? *warm : mdp.initial;
  return SolveTransitionSystemAnderson(mdp, pi, (1.0 - mdp.gamma) * mdp.initial, true, o, &start,
                                       sweeps, "DiscountedOccupancy")
      .cwiseMax(0.0);
}

}  // namespace

Eigen::VectorXd DiscountedStateOccupancy(const TabularMdp& mdp,
                                         const Eigen::Ref<const Eigen::MatrixXd>& pi,
                                         const OccupancyOptions& options,
                                         const Eigen::VectorXd* warm, int* sweeps) {
  std::string why;
  if (!options.IsValid(&why)) throw Error("DiscountedOccupancy: " + why);
  if (sweeps != nullptr) *sweeps = 0;
  if (options.method == OccupancyMethod::kAnderson)
    return AndersonStateOccupancy(mdp, pi, options, warm, sweeps);
  const TabularMdp::SparseMatrix p_pi = PolicyTransitions(mdp, pi);
  const Eigen::VectorXd b = (1.0 - mdp.gamma) * mdp.initial;
  OccupancyMethod method = options.method;
  if (method == OccupancyMethod::kAuto) {
    method = mdp.num_states <= options.dense_max_states ? OccupancyMethod::kDenseLu
                                                        : OccupancyMethod::kUmfpack;
  }
  const Eigen::SparseMatrix<double> m =
      IdentityMinus(mdp.gamma, TabularMdp::SparseMatrix(p_pi.transpose()));
  Eigen::VectorXd rho;
  switch (method) {
    case OccupancyMethod::kDenseLu:
      rho = Eigen::MatrixXd(m).partialPivLu().solve(b);
      break;
    case OccupancyMethod::kUmfpack: {
      Eigen::UmfPackLU<Eigen::SparseMatrix<double>> lu;
      lu.analyzePattern(m);
      lu.factorize(m);
      if (lu.info() != Eigen::Success)
        throw Error("DiscountedOccupancy: UMFPACK factorization failed");
      rho = lu.solve(b);
      break;
    }
    case OccupancyMethod::kAuto:
    case OccupancyMethod::kAnderson:  // returned above
    case OccupancyMethod::kSparseLu: {
      int iterations = 0;
      rho = SolveSparse(m, b, {}, &iterations, "DiscountedOccupancy");
      break;
    }
  }
  if (!rho.allFinite()) throw Error("DiscountedOccupancy: the solve returned non-finite values");
  return rho;
}

Eigen::MatrixXd DiscountedOccupancy(const TabularMdp& mdp,
                                    const Eigen::Ref<const Eigen::MatrixXd>& pi,
                                    const OccupancyOptions& options) {
  return DiscountedStateOccupancy(mdp, pi, options).asDiagonal() * pi;
}

OptimalValues ValueIteration(const TabularMdp& mdp, double tolerance, int max_iterations) {
  mdp.Validate();
  if (!(tolerance > 0.0)) throw Error(FieldValue("tolerance", tolerance) + ": must be > 0");
  if (max_iterations < 1)
    throw Error(FieldValue("max_iterations", max_iterations) + ": must be >= 1");
  const Eigen::MatrixXd r = mdp.Rewards();
  using RowMajorMap =
      Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>;
  OptimalValues out;
  out.v = Eigen::VectorXd::Zero(mdp.num_states);
  const double threshold = mdp.gamma > 0.0 ? tolerance * (1.0 - mdp.gamma) / mdp.gamma : tolerance;
  Eigen::VectorXd pv;
  for (out.iterations = 1; out.iterations <= max_iterations; ++out.iterations) {
    pv = mdp.transitions * out.v;
    out.q = r + mdp.gamma * RowMajorMap(pv.data(), mdp.num_states, mdp.num_actions);
    const Eigen::VectorXd v_new = out.q.rowwise().maxCoeff();
    const double change = (v_new - out.v).lpNorm<Eigen::Infinity>();
    out.v = v_new;
    if (change <= threshold) {
      out.converged = true;
      break;
    }
  }
  if (out.iterations > max_iterations) out.iterations = max_iterations;
  pv = mdp.transitions * out.v;
  out.q = r + mdp.gamma * RowMajorMap(pv.data(), mdp.num_states, mdp.num_actions);
  out.policy = Eigen::MatrixXd::Zero(mdp.num_states, mdp.num_actions);
  for (int s = 0; s < mdp.num_states; ++s) {
    Eigen::Index best = 0;
    out.q.row(s).maxCoeff(&best);
    out.policy(s, best) = 1.0;
  }
  return out;
}

}  // namespace rkhs::tabular
