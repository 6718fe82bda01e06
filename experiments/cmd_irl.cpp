// `rkhs irl tabular | converge | geometry` (docs/interfaces.md "Tabular MDP JSON and `rkhs irl
// tabular`"): exact MaxEnt IRL on a tabular case file, JSON on stdout with 17 significant digits.
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "command.hpp"
#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/input_file.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/experiments/irl_continuous_experiment.hpp"
#include "rkhs/experiments/policy_files.hpp"
#include "rkhs/experiments/ppo_experiment.hpp"
#include "rkhs/experiments/runner.hpp"
#include "rkhs/irl/demonstrations.hpp"
#include "rkhs/irl/dual.hpp"
#include "rkhs/irl/dual_newton.hpp"
#include "rkhs/irl/expert.hpp"
#include "rkhs/irl/features.hpp"
#include "rkhs/irl/geometry.hpp"
#include "rkhs/irl/reward_update.hpp"
#include "rkhs/policy/rkhs_ppo.hpp"
#include "rkhs/tabular/mdp.hpp"

namespace rkhs::cli {
namespace {

using nlohmann::json;

constexpr const char* kThetaFileHelp =
    "A THETA FILE holds the d reward weights: a JSON array [t0, t1, ...] or the numbers "
    "separated by whitespace and/or commas (d = the feature dimension, S * A for one-hot "
    "features, entry s * A + a).";

// JSON with every number printed with 17 significant digits (%.17g); NaN and infinities as null.
void Dump(const json& j, std::string& out) {
  switch (j.type()) {
    case json::value_t::object: {
      out.push_back('{');
      bool first = true;
      for (const auto& item : j.items()) {
        if (!first) out.append(", ");
        first = false;
        out.append(json(item.key()).dump()).append(": ");
        Dump(item.value(), out);
      }
      out.push_back('}');
      break;
    }
    case json::value_t::array: {
      out.push_back('[');
      for (std::size_t i = 0; i < j.size(); ++i) {
        if (i) out.append(", ");
        Dump(j[i], out);
      }
      out.push_back(']');
      break;
    }
    case json::value_t::number_float: {
      const double v = j.get<double>();
      if (!std::isfinite(v)) {
        out.append("null");
      } else {
        char b[40];
        std::snprintf(b, sizeof b, "%.17g", v);
        out.append(b);
      }
      break;
    }
    default:
      out.append(j.dump());
  }
}

std::string Dump(const json& j) {
  std::string out;
  Dump(j, out);
  return out;
}

json Vector(const Eigen::VectorXd& v) {
  json a = json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) a.push_back(v(i));
  return a;
}

json Matrix(const Eigen::MatrixXd& m) {
  json a = json::array();
  for (Eigen::Index i = 0; i < m.rows(); ++i) a.push_back(Vector(m.row(i).transpose()));
  return a;
}

// A THETA FILE (kThetaFileHelp) of exactly d finite numbers.
Eigen::VectorXd ReadThetaFile(const std::string& path, Eigen::Index d, const std::string& flag) {
  const std::string text = base::ReadInputFile(path, flag);
  std::vector<double> values;
  const std::size_t first = text.find_first_not_of(" \t\r\n");
  if (first != std::string::npos && text[first] == '[') {
    base::CheckJsonDepth(text, flag + " = " + path);
    json j;
    try {
      j = json::parse(text);
    } catch (const json::exception& e) {
      throw Error(flag + " = " + path + ": not valid JSON: " + Excerpt(e.what(), 200));
    }
    for (std::size_t i = 0; i < j.size(); ++i) {
      if (!j[i].is_number())
        throw Error(path + ": entry " + std::to_string(i) + " = " + Excerpt(j[i].dump()) +
                    ": not a number");
      values.push_back(j[i].get<double>());
    }
  } else {
    std::string item;
    std::string normalized = text;
    for (char& c : normalized)
      if (c == ',') c = ' ';
    std::istringstream items(normalized);
    while (items >> item) {
      char* end = nullptr;
      const double v = std::strtod(item.c_str(), &end);
      if (end != item.c_str() + item.size())
        throw Error(path + ": entry " + std::to_string(values.size()) + " = '" + Excerpt(item) +
                    "': not a number");
      values.push_back(v);
    }
  }
  if (static_cast<Eigen::Index>(values.size()) != d) {
    throw Error(flag + " = " + path + ": has " + std::to_string(values.size()) +
                " numbers; the case's feature dimension d is " + std::to_string(d));
  }
  for (std::size_t i = 0; i < values.size(); ++i)
    if (!std::isfinite(values[i]))
      throw Error(path + ": entry " + std::to_string(i) + " is not finite");
  return Eigen::Map<const Eigen::VectorXd>(values.data(), d);
}

// --soft-method / --soft-tolerance of every irl command: how the soft values are solved. The
// program's default is soft policy iteration to 1e-13 (Newton: G to round-off on the small cases
// these commands are for; the library's default, value iteration to 1e-12, suits large MDPs).
struct SoftArgs {
  std::string method = "policy-iteration";
  std::string tolerance = "1e-13";
  SoftArgs() = default;
  SoftArgs(std::string m, std::string t) : method(std::move(m)), tolerance(std::move(t)) {}
  void Add(CLI::App* app) {
    app->add_option("--soft-method", method,
                    "soft Bellman solver: policy-iteration|value-iteration|anderson")
        ->capture_default_str();
    app->add_option("--soft-tolerance", tolerance, "guaranteed bound on |V - V*|_inf")
        ->capture_default_str();
  }
  irl::DualOptions Apply(irl::DualOptions o) const {
    const auto& schema = irl::DualOptions::Schema();
    for (const char* key : {"soft.method", "soft.tolerance"}) {
      try {
        schema.Set(o, key, std::string(key) == "soft.method" ? method : tolerance);
      } catch (const Error& e) {
        // The schema names its key ("soft.method = ..."); on this command line it is a flag.
        std::string why = e.what();
        throw Error("--" + why.replace(why.find('.'), 1, "-"));
      }
    }
    std::string why;
    if (!o.IsValid(&why)) throw Error("--" + why.replace(why.find('.'), 1, "-"));
    return o;
  }
};

// --occupancy / --occupancy-tolerance / --anderson-depth of `irl scale` and `irl converge`: the
// occupancy solve (and, for converge's Newton-CG G*, the Hessian products' solves) by UMFPACK or
// by Anderson sweeps; the depth is both mixers' (soft values and occupancy).
struct OccupancyArgs {
  std::string method, tolerance = "1e-12";
  int anderson_depth = 10;
  explicit OccupancyArgs(std::string m) : method(std::move(m)) {}
  void Add(CLI::App* app, const std::string& what) {
    app->add_option("--occupancy", method, what)->capture_default_str();
    app->add_option("--occupancy-tolerance", tolerance,
                    "anderson: guaranteed bound on |rho - rho*|_1")
        ->capture_default_str();
    app->add_option("--anderson-depth", anderson_depth,
                    "the differences Anderson's mixer keeps (soft values and occupancy)")
        ->capture_default_str();
  }
  // The keys set on `dual` (a schema error names the flag); the full validation is the caller's.
  irl::DualOptions Apply(irl::DualOptions dual) const {
    if (method != "umfpack" && method != "anderson")
      throw Error("--occupancy = " + method + ": must be umfpack or anderson");
    for (const auto& [key, value, flag] :
         {std::tuple{"occupancy.method", method, "--occupancy"},
          std::tuple{"occupancy.tolerance", tolerance, "--occupancy-tolerance"},
          std::tuple{"occupancy.anderson_depth", std::to_string(anderson_depth),
                     "--anderson-depth"},
          std::tuple{"soft.anderson_depth", std::to_string(anderson_depth),
                     "--anderson-depth"}}) {
      try {
        irl::DualOptions::Schema().Set(dual, key, value);
      } catch (const Error& e) {
        const std::string why = e.what();
        throw Error(flag + why.substr(why.find(" = ")));
      }
    }
    return dual;
  }
};

// A DualOptions validity message ("soft.threads = 0: ...") as the flag that set the key.
[[noreturn]] void ThrowAsFlag(const std::string& why) {
  const std::string key = why.substr(0, why.find(' '));
  const std::string flag = key == "soft.threads"             ? "--threads"
                           : key == "occupancy.tolerance"    ? "--occupancy-tolerance"
                           : key.ends_with("anderson_depth") ? "--anderson-depth"
                                                             : "--" + key;
  throw Error(flag + why.substr(key.size()));
}

// --case PATH of `irl tabular` (converge and geometry take --case or --gridworld:
// CaseOrGridworld).
void AddCaseFlag(CLI::App* app, std::string& path) {
  app->add_option("--case", path, "tabular MDP JSON (docs/interfaces.md)")->required();
}

// The case file of `rkhs irl COMMAND`, refused when it has no expert_occupancy.
tabular::TabularMdp LoadCaseWithExpert(const std::string& path, const std::string& command) {
  tabular::TabularMdp mdp = tabular::LoadTabularMdpJson(path);
  if (mdp.expert_occupancy.size() == 0)
    throw Error(path + ": expert_occupancy is missing; `rkhs irl " + command + "` needs it");
  return mdp;
}

// The gridworld case of `irl scale` and `irl converge --gridworld`: 4 actions, `slip`, mu0
// uniform (every state then has occupancy >= (1 - gamma) / S > 0, which the functional update's
// log(rho_E / rho_pi) needs: from a corner start, states many slips away underflow), expert =
// the soft-optimal policy of the goal reward (solved with `dual`), theta = zeros.
tabular::TabularMdp ScaleGridworld(int width, int height, double gamma, double slip,
                                   const irl::DualOptions& dual) {
  tabular::GridworldOptions g;
  g.width = width;
  g.height = height;
  g.gamma = gamma;
  g.slip = slip;
  tabular::TabularMdp grid = tabular::Gridworld(g);
  grid.initial.setConstant(1.0 / grid.num_states);
  return irl::WithSoftOptimalExpert(grid, dual);
}

// --gridworld WIDTHxHEIGHT: the two positive sizes.
std::pair<int, int> ParseGridSize(const std::string& text) {
  const std::size_t x = text.find('x');
  int w = 0, h = 0;
  try {
    if (x == std::string::npos) throw std::invalid_argument("no x");
    std::size_t used = 0;
    w = std::stoi(text.substr(0, x), &used);
    if (used != x) throw std::invalid_argument("width");
    h = std::stoi(text.substr(x + 1), &used);
    if (used != text.size() - x - 1) throw std::invalid_argument("height");
  } catch (const std::exception&) {
    throw Error("--gridworld = " + text + ": must be WIDTHxHEIGHT, e.g. 316x316");
  }
  if (w < 1 || h < 1) throw Error("--gridworld = " + text + ": both sizes must be >= 1");
  return {w, h};
}

// The case of `irl converge` and `irl geometry`: exactly one of --case PATH (with its
// expert_occupancy) and --gridworld WIDTHxHEIGHT (ScaleGridworld, its expert solved with `dual`).
tabular::TabularMdp CaseOrGridworld(const std::string& case_path, const std::string& gridworld,
                                    const std::string& command, const irl::DualOptions& dual) {
  if (case_path.empty() == gridworld.empty())
    throw Error("rkhs irl " + command + ": give exactly one of --case and --gridworld");
  if (gridworld.empty()) return LoadCaseWithExpert(case_path, command);
  const auto [w, h] = ParseGridSize(gridworld);
  return ScaleGridworld(w, h, 0.95, 0.1, dual);
}

// --gridworld of `irl converge` and `irl geometry`.
void AddGridworldFlag(CLI::App* app, std::string& gridworld) {
  app->add_option("--gridworld", gridworld,
                  "WIDTHxHEIGHT: instead of --case, the gridworld of `rkhs irl scale` (gamma 0.95, "
                  "slip 0.1, mu0 uniform, expert soft-optimal for the goal reward, theta = 0)");
}

// G* by the dense Newton solve (small cases) or the matrix-free Newton-CG one (any size), with
// what it cost; `method` auto: dense up to kDenseGStarPairs state-action pairs.
constexpr long long kDenseGStarPairs = 2000;
struct GStar {
  irl::DualNewtonReport report;
  std::string method;
  int cg_iterations = 0, evaluations = 0, factorizations = 0;
  long long product_sweeps = 0;
  int polish_iteration = -1;
};
GStar FindGStar(const tabular::TabularMdp& mdp, const Eigen::VectorXd& theta0,
                const std::string& method, const std::string& flag, const SoftArgs& soft,
                const OccupancyArgs* occupancy = nullptr,
                const irl::DualNewtonCgOptions& cg = {}) {
  if (method != "auto" && method != "newton" && method != "newton-cg")
    throw Error(flag + " = " + method + ": must be auto, newton or newton-cg");
  const long long pairs = static_cast<long long>(mdp.num_states) * mdp.num_actions;
  GStar g;
  g.method = method == "auto" ? (pairs <= kDenseGStarPairs ? "newton" : "newton-cg") : method;
  if (g.method == "newton") {
    g.report = irl::MinimizeDualNewton(mdp, theta0);
  } else {
    // The command's --soft-method / --soft-tolerance (default policy iteration to 1e-13, as the
    // dense solve's own).
    // --occupancy anderson: factorization-free (the occupancies and the Hessian products by
    // Anderson sweeps).
    irl::DualNewtonCgOptions o = cg;
    o.newton.dual = soft.Apply(o.newton.dual);
    if (occupancy != nullptr) o.newton.dual = occupancy->Apply(o.newton.dual);
    const irl::DualNewtonCgReport r = irl::MinimizeDualNewtonCg(mdp, theta0, o);
    g.report = r;
    g.cg_iterations = r.cg_iterations;
    g.evaluations = r.evaluations;
    g.factorizations = r.factorizations;
    g.product_sweeps = r.product_sweeps;
    g.polish_iteration = r.polish_iteration;
  }
  return g;
}

// `timing`: with the wall time (the output is otherwise deterministic).
json GStarJson(const GStar& g, bool timing) {
  json j = {{"method", g.method},
            {"newton_iterations", g.report.iterations},
            {"gradient_norm", g.report.gradient_norm}};
  if (timing) j["seconds"] = g.report.seconds;
  if (g.method == "newton-cg") {
    j["cg_iterations"] = g.cg_iterations;
    j["evaluations"] = g.evaluations;
    j["factorizations"] = g.factorizations;
    j["product_sweeps"] = g.product_sweeps;  // factorization-free products' sweeps (else 0)
    // The Newton iteration from which evaluations were factorized (-1: none / all).
    j["polish_iteration"] = g.polish_iteration;
  }
  return j;
}

// ---- irl tabular
struct TabularArgs {
  std::string case_path;
  SoftArgs soft;
};

void RunTabular(const TabularArgs& args) {
  const tabular::TabularMdp mdp = tabular::LoadTabularMdpJson(args.case_path);
  const irl::DualEvaluation e = irl::EvaluateDual(mdp, mdp.theta, args.soft.Apply({}));
  json j = json::object();
  j["V"] = Vector(e.values.v);
  j["Q"] = Matrix(e.values.q);
  j["policy"] = Matrix(e.values.policy);
  j["occupancy"] = Matrix(e.occupancy);
  if (e.has_dual) {
    j["dual"] = e.dual;
    j["gradient"] = Vector(e.gradient);
  }
  std::cout << Dump(j) << "\n";
}

// ---- irl converge
struct ConvergeArgs {
  std::string case_path, update, theta0 = "case";
  std::string gridworld;        // WIDTHxHEIGHT: the `irl scale` gridworld instead of --case
  std::string g_star = "auto";  // auto | newton | newton-cg
  bool timing = false;          // --timing: print wall times
  double step = 0.0;
  bool best_step = false;
  int iterations = 40;
  double tol = 1e-8;
  CLI::Option* step_option = nullptr;
  SoftArgs soft;
  OccupancyArgs occupancy{"umfpack"};
  // --g-star newton-cg: its stop rule and the switch to factorized evaluations.
  double g_star_gradient_tol = irl::DualNewtonOptions{}.gradient_tolerance;
  double polish_gradient = irl::DualNewtonCgOptions{}.polish_gradient;
};

void RunConverge(const ConvergeArgs& args) {
  const irl::DualOptions dual = args.occupancy.Apply(args.soft.Apply({}));
  if (std::string why; !dual.IsValid(&why)) ThrowAsFlag(why);
  const tabular::TabularMdp mdp = CaseOrGridworld(args.case_path, args.gridworld, "converge", dual);
  irl::RewardUpdateOptions o;
  o.rule = base::ParseEnum<irl::UpdateRule>(args.update, "--update");
  o.iterations = args.iterations;
  o.tolerance = args.tol;
  o.dual = args.occupancy.Apply(args.soft.Apply(o.dual));
  const bool given_step = args.step_option != nullptr && args.step_option->count() > 0;
  if (given_step) o.step = args.step;
  std::string why;
  if (!o.IsValid(&why)) {
    // The schema names its key; on this command line it is a flag.
    for (const char* key : {"step", "iterations", "tolerance"}) {
      if (why.rfind(std::string(key) + " ", 0) == 0) {
        throw Error("--" + std::string(key == std::string("tolerance") ? "tol" : key) +
                    why.substr(std::string(key).size()));
      }
    }
    throw Error(why);
  }
  Eigen::VectorXd theta0 = mdp.theta;
  if (args.theta0 == "zeros") {
    theta0 = Eigen::VectorXd::Zero(mdp.feature_dim());
  } else if (args.theta0 != "case") {
    theta0 = ReadThetaFile(args.theta0, mdp.feature_dim(), "--theta0");
  }
  irl::DualNewtonCgOptions cg;
  cg.newton.gradient_tolerance = args.g_star_gradient_tol;
  cg.polish_gradient = args.polish_gradient;
  // The options' schema owns the bounds; on this command line its keys are flags.
  if (!cg.IsValid(&why)) {
    for (const auto& [key, flag] :
         {std::pair<std::string, std::string>{"newton.gradient_tolerance", "--g-star-gradient-tol"},
          {"polish_gradient", "--polish-gradient"}})
      if (why.rfind(key + " ", 0) == 0) throw Error(flag + why.substr(key.size()));
    throw Error(why);
  }
  const GStar g_star =
      FindGStar(mdp, theta0, args.g_star, "--g-star", args.soft, &args.occupancy, cg);
  const irl::DualNewtonReport& newton = g_star.report;
  if (!newton.converged()) throw Error("G* not found: " + newton.BriefReport());
  json j = json::object();
  j["update"] = std::string(base::EnumName(o.rule));
  irl::RewardUpdateReport report;
  json search;
  if (given_step) {
    report = irl::RunRewardUpdates(mdp, theta0, newton.dual, o);
  } else {
    const irl::StepSearchResult s = irl::SearchBestStep(mdp, theta0, newton.dual, o);
    report = s.best;
    json its = json::array(), gaps = json::array();
    for (std::size_t i = 0; i < s.steps.size(); ++i) {
      its.push_back(s.iterations_to_tol[i] >= 0 ? json(s.iterations_to_tol[i]) : json());
      gaps.push_back(s.final_gaps[i]);
    }
    search = {{"grid", s.steps},
              {"iterations_to_tol", its},
              {"final_gap", gaps},
              {"rule", "fewest iterations to tol, then the smallest final gap"}};
  }
  j["step"] = report.step;
  j["G_star"] = newton.dual;
  j["iterations_to_tol"] = report.iterations_to_tol >= 0 ? json(report.iterations_to_tol) : json();
  json gap = json::array();
  for (const auto& r : report.records) gap.push_back(r.gap);
  j["gap"] = gap;
  if (o.rule == irl::UpdateRule::kTrustRegion) {
    // The write-up's deviation term K_i = KL(rho_i(s) || rho_{i-1}(s)), i = 1..N, and its bound
    // gamma zeta / (1 - gamma) at the step zeta used.
    json k = json::array();
    for (std::size_t i = 1; i < report.records.size(); ++i) k.push_back(report.records[i].state_kl);
    j["K"] = k;
    j["K_bound"] = report.state_kl_bound;
  }
  if (!search.is_null()) j["step_search"] = search;
  if (report.termination == tabular::Termination::kDiverged) j["message"] = report.message;
  j["G_star_solve"] = GStarJson(g_star, args.timing);
  if (args.timing) {
    json seconds = json::array();
    for (const auto& r : report.records) seconds.push_back(r.seconds);
    j["iteration_seconds"] = seconds;
  }
  std::cout << Dump(j) << "\n";
}

// ---- irl geometry
struct GeometryArgs {
  std::string case_path, theta;
  std::string gridworld;       // WIDTHxHEIGHT: the `irl scale` gridworld instead of --case
  std::string method = "dense";  // dense | lanczos
  bool timing = false;           // --timing: print wall times
  int quadrature_order = irl::GeometryOptions{}.quadrature_order;
  int lanczos_steps = irl::LanczosOptions{}.max_steps;
  double lanczos_tolerance = irl::LanczosOptions{}.tolerance;
  double product_tolerance = irl::GeometryOptions{}.product_tolerance;
  SoftArgs soft;
  OccupancyArgs occupancy{"umfpack"};
};

void RunGeometry(const GeometryArgs& args) {
  irl::GeometryOptions o;
  o.quadrature_order = args.quadrature_order;
  o.method = base::ParseEnum<irl::GeometryMethod>(args.method, "--method");
  o.lanczos.max_steps = args.lanczos_steps;
  o.lanczos.tolerance = args.lanczos_tolerance;
  o.product_tolerance = args.product_tolerance;
  o.dual = args.occupancy.Apply(args.soft.Apply(o.dual));
  std::string why;
  if (!o.IsValid(&why)) {
    // The schema names its key; on this command line it is a flag.
    for (const auto& [key, flag] : {std::pair<std::string, std::string>{"quadrature_order",
                                                                        "--quadrature-order"},
                                    {"lanczos.max_steps", "--lanczos-steps"},
                                    {"lanczos.tolerance", "--lanczos-tolerance"},
                                    {"product_tolerance", "--product-tolerance"}})
      if (why.rfind(key + " ", 0) == 0) throw Error(flag + why.substr(key.size()));
    if (why.rfind("dual.", 0) == 0) ThrowAsFlag(why.substr(5));
    throw Error(why);
  }
  const tabular::TabularMdp mdp =
      CaseOrGridworld(args.case_path, args.gridworld, "geometry", o.dual);
  const Eigen::VectorXd theta =
      args.theta.empty() ? mdp.theta : ReadThetaFile(args.theta, mdp.feature_dim(), "--theta");
  // theta*: the dense Newton solve, or with lanczos the matrix-free Newton-CG (factorization-free
  // with --occupancy anderson), as `irl converge --g-star newton-cg`.
  const bool lanczos = o.method == irl::GeometryMethod::kLanczos;
  const GStar g_star = FindGStar(mdp, theta, lanczos ? "newton-cg" : "newton", "--method",
                                 args.soft, &args.occupancy);
  const irl::DualNewtonReport& newton = g_star.report;
  if (!newton.converged()) throw Error("theta* not found: " + newton.BriefReport());
  const irl::GeometryReport g = irl::AnalyzeGeometry(mdp, theta, newton.theta, o);
  json j = json::object();
  j["kappa_hbar"] = g.kappa_hbar;
  j["kappa_preconditioned"] = g.kappa_preconditioned;
  j["contraction_hbar"] = g.contraction_hbar;
  j["contraction_preconditioned"] = g.contraction_preconditioned;
  j["changing_norm_factor"] = g.changing_norm_factor;
  j["functional_contraction"] = g.functional_contraction;
  j["alpha_star"] = g.alpha_star;
  j["epsilon_star"] = g.epsilon_star;
  j["hbar_eigenvalues"] = Vector(g.hbar_eigenvalues);
  j["preconditioned_eigenvalues"] = Vector(g.preconditioned_eigenvalues);
  j["G"] = g.dual;
  j["G_star"] = newton.dual;
  j["theta"] = Vector(theta);
  j["theta_star"] = Vector(newton.theta);
  j["next_theta"] = Vector(g.next_theta);
  j["next_theta_vanilla"] = Vector(g.next_theta_vanilla);
  j["subspace_dimension"] = g.subspace_dimension;
  j["quadrature_order"] = o.quadrature_order;
  j["method"] = std::string(base::EnumName(o.method));
  if (lanczos) {
    j["converged"] = g.converged();
    j["lanczos_steps"] = {{"hbar", g.hbar_lanczos.steps},
                          {"preconditioned", g.preconditioned_lanczos.steps},
                          {"changing_norm", g.change_lanczos.steps}};
    // The extreme Ritz values' residual estimates |beta_k e_k^T y| (lowest, highest).
    json residuals = json::object();
    for (const auto& [name, l] :
         {std::pair<const char*, const irl::LanczosReport*>{"hbar", &g.hbar_lanczos},
          {"preconditioned", &g.preconditioned_lanczos},
          {"changing_norm", &g.change_lanczos}})
      residuals[name] = {l->residuals(0), l->residuals(l->residuals.size() - 1)};
    j["lanczos_residuals"] = residuals;
    j["hessian_products"] = g.hessian_products;
    j["product_sweeps"] = g.product_sweeps;
    j["cg_iterations"] = g.cg_iterations;
    j["theta_star_solve"] = GStarJson(g_star, args.timing);
  }
  if (args.timing) j["seconds"] = g.seconds;
  std::cout << Dump(j) << "\n";
}

// ---- irl case
struct CaseArgs {
  std::string instance = "kakade";
  double gamma = 0.9, beta = 1.0;    // gamma: the discount of every instance
  tabular::InstanceOptions options;  // kakade_initial0, garnet, gridworld.{width,height}
};

void RunCase(const CaseArgs& a) {
  if (const std::string m = tabular::CheckInstanceName(a.instance); !m.empty())
    throw Error("--instance = " + a.instance + ": " + m);
  tabular::InstanceOptions o = a.options;
  o.kakade_gamma = o.garnet.gamma = o.gridworld.gamma = a.gamma;
  tabular::TabularMdp mdp = tabular::MakeInstance(a.instance, o);
  // The output's size is refused before the expert's (long) solve, not after it.
  tabular::CheckDenseJsonSize(mdp.num_states, mdp.num_actions);
  mdp.beta = a.beta;
  mdp.Validate();
  std::cout << tabular::TabularMdpToJson(irl::WithSoftOptimalExpert(mdp)) << "\n";
}

// ---- irl scale
struct ScaleArgs {
  int width = 100, height = 100, iterations = 30, threads = 1;
  double step = 0.2, gamma = 0.95, slip = 0.1;  // eps 0.5 oscillates upward on gridworlds
  // Anderson for both solves by default: at 10^6 states 2x faster than value iteration with a
  // UMFPACK occupancy, at half the memory (docs/performance.md).
  SoftArgs soft{"anderson", "1e-8"};
  OccupancyArgs occupancy{"anderson"};
};

double PeakRssMegabytes() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_maxrss) / 1024.0;  // Linux: kilobytes
}

void RunScale(const ScaleArgs& a) {
  irl::DualOptions dual = a.occupancy.Apply(a.soft.Apply({}));
  dual.soft.threads = a.threads;
  if (std::string why; !dual.IsValid(&why)) ThrowAsFlag(why);
  const auto t0 = std::chrono::steady_clock::now();
  const tabular::TabularMdp mdp = ScaleGridworld(a.width, a.height, a.gamma, a.slip, dual);
  const double expert_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  irl::RewardUpdateOptions o;
  o.rule = irl::UpdateRule::kFunctional;
  o.step = a.step;
  o.iterations = a.iterations;
  o.dual = dual;
  const irl::RewardUpdateReport r =
      irl::RunRewardUpdates(mdp, Eigen::VectorXd::Zero(mdp.feature_dim()), 0.0, o);
  // G* is not known at this size (the Newton solve is dense): gaps are to the smallest G of the
  // run, which is meaningful when the last decrease is far below the 1e-6 threshold.
  double best = r.records.front().dual;
  for (const auto& it : r.records) best = std::min(best, it.dual);
  json duals = json::array(), seconds = json::array(), soft_seconds = json::array(),
       soft_sweeps = json::array(), occupancy_seconds = json::array(),
       occupancy_sweeps = json::array();
  int reached = -1;
  for (const auto& it : r.records) {
    duals.push_back(it.dual);
    seconds.push_back(it.seconds);
    soft_seconds.push_back(it.soft_seconds);
    soft_sweeps.push_back(it.soft_iterations);
    occupancy_seconds.push_back(it.occupancy_seconds);
    occupancy_sweeps.push_back(it.occupancy_sweeps);
    if (reached < 0 && it.dual - best < 1e-6) reached = it.iteration;
  }
  std::vector<double> per_iteration;
  for (std::size_t i = 1; i < r.records.size(); ++i) per_iteration.push_back(r.records[i].seconds);
  std::vector<double> sorted = per_iteration;
  std::sort(sorted.begin(), sorted.end());
  json j = json::object();
  j["states"] = mdp.num_states;
  j["actions"] = mdp.num_actions;
  j["transition_nonzeros"] = mdp.transitions.nonZeros();
  j["expert_seconds"] = expert_seconds;
  j["termination"] = std::string(base::EnumName(r.termination));
  j["dual"] = duals;
  j["iteration_seconds"] = seconds;
  j["soft_value_seconds"] = soft_seconds;  // of which the soft value solve
  j["soft_value_iterations"] = soft_sweeps;
  j["occupancy_seconds"] = occupancy_seconds;  // of which the occupancy solve
  j["occupancy_sweeps"] = occupancy_sweeps;    // anderson's sweeps (0: umfpack)
  j["soft_method"] = std::string(base::EnumName(dual.soft.method));
  j["occupancy_method"] = a.occupancy.method;
  j["anderson_depth"] = a.occupancy.anderson_depth;
  j["threads"] = a.threads;
  j["median_iteration_seconds"] = sorted.empty() ? json() : json(sorted[sorted.size() / 2]);
  j["max_iteration_seconds"] = sorted.empty() ? json() : json(sorted.back());
  j["iterations_to_1e-6_of_best"] = reached >= 0 ? json(reached) : json();
  j["last_decrease"] = r.records.size() > 1
                           ? json(r.records[r.records.size() - 2].dual - r.records.back().dual)
                           : json();
  j["peak_rss_mb"] = PeakRssMegabytes();
  std::cout << Dump(j) << "\n";
}

// ---- irl demos
struct DemosArgs {
  std::string config, expert, env, backend, output;
  int episodes = 10;
  std::uint64_t seed = 0;
};

void RunDemos(const DemosArgs& a) {
  if (a.config.empty() == a.expert.empty())
    throw Error(
        "rkhs irl demos: give exactly one of --config (train an RKHS-PPO expert) and "
        "--expert (a policy file)");
  if (a.expert.empty() && (!a.env.empty() || !a.backend.empty()))
    throw Error(
        "rkhs irl demos: --env and --backend go with --expert (a config names its "
        "environment)");
  if (a.episodes < 1 || a.episodes > 1'000'000)
    throw Error("--episodes = " + std::to_string(a.episodes) + ": must be in [1, 1000000]");
  // The output's folder (results/demos/ on a fresh checkout) is made once the expert file has
  // been read, or before the expert trains.
  auto make_output_folder = [&a] {
    const std::filesystem::path parent = std::filesystem::path(a.output).parent_path();
    std::error_code ec;
    if (!parent.empty()) std::filesystem::create_directories(parent, ec);
    if (ec) throw Error("--output " + a.output + ": cannot create its folder: " + ec.message());
  };
  json j;
  std::unique_ptr<rl::Environment> env;
  std::unique_ptr<rl::StochasticPolicy> loaded;
  std::optional<policy::RkhsPpo> trainer;
  std::string env_name, backend, source;
  if (!a.expert.empty()) {
    experiments::OpenedPolicy o = experiments::OpenPolicyFile(a.expert, a.env, a.backend);
    env = std::move(o.env);
    loaded = std::move(o.policy);
    env_name = o.env_name;
    backend = o.env_options.backend;
    source = "the " + o.file.kind + " policy " + a.expert;
    j["expert_policy"] = a.expert;
    j["expert_policy_kind"] = o.file.kind;
    j["expert_policy_git_commit"] = o.file.provenance.git_commit;
    make_output_folder();
  } else {
    make_output_folder();
    const experiments::PpoRunConfig run =
        experiments::ResolvePpoConfig(experiments::LoadConfig(a.config));
    env = envs::MakeEnvironment(run.env_name, run.env);
    env_name = run.env_name;
    backend = run.env.backend;
    trainer.emplace(run.options);
    const policy::Summary s = trainer->Train(*env);
    if (!s.usable()) throw Error("expert training failed: " + s.message);
    source = "the RKHS-PPO expert of " + a.config;
    j["config"] = a.config;
    j["expert_training_iterations"] = s.iterations.size();
    j["expert_training_env_steps"] = s.env_steps;
    j["expert_final_mean_return"] =
        std::isfinite(s.final_mean_return) ? json(s.final_mean_return) : json();
  }
  const rl::StochasticPolicy& expert =
      loaded ? *loaded : static_cast<const rl::StochasticPolicy&>(trainer->policy());
  const irl::Demonstrations d = irl::RecordEpisodes(expert, *env, a.episodes, a.seed);
  const policy::SoftmaxPolicy uniform(env->spec().num_actions, env->spec().obs_dim);
  const double random_return = policy::RkhsPpo::Evaluate(uniform, *env, 20, a.seed, false);
  const std::string head = "rkhs irl demos: " + std::to_string(a.episodes) + " episodes of " +
                           source + " on " + env_name + " (" + backend + ")";
  j["env"] = env_name;
  j["backend"] = backend;
  j["random_return"] = random_return;
  j["seed"] = a.seed;
  experiments::WriteDemos(a.output, d, head, j);
  j["expert_return"] = d.MeanReturn();
  j["episodes"] = a.episodes;
  j["transitions"] = d.data.size();
  j["output"] = a.output;
  std::cout << j.dump() << "\n";
}

void Install(CLI::App& app) {
  CLI::App* irl = app.add_subcommand(
      "irl", "Inverse RL: tabular MDPs (exact, MaxEnt, reverse KL) and expert demonstrations.");
  irl->require_subcommand(1);

  const auto [t, ta] = AddCommand(
      irl, "tabular", RunTabular,
      "Soft values (entropy weight 1), the soft-optimal policy of r = theta . psi, its "
      "normalized discounted occupancy, and with expert_occupancy the dual G(theta) and its "
      "gradient. Prints {\"V\", \"Q\", \"policy\", \"occupancy\", \"dual\", \"gradient\"}.");
  AddCaseFlag(t, ta->case_path);
  ta->soft.Add(t);

  const auto [cv, c] = AddCommand(
      irl, "converge", RunConverge,
      "Runs a reward update from theta0 and prints {\"update\", \"step\", \"G_star\", "
      "\"iterations_to_tol\", \"gap\": [G(theta_i) - G*, i = 0..N]} with G* from a converged "
      "Newton solve of the dual. --step is eps (functional; natural: the Fisher length of "
      "theta -= eps F^+ grad G / sqrt(grad G^T F^+ grad G), F = F(theta) the Fisher information "
      "of the occupancy in the reward parameters), alpha (vanilla; natural-occupancy: theta -= "
      "alpha Cov_rho_pi[psi]^-1 grad G) or the KL bound zeta in nats (trust-region: the "
      "functional direction with the largest eps <= 0.5 meeting E_rho KL(pi_new || pi_old) <= "
      "zeta, by bisection; also prints \"K\": [KL(rho_i(s) || rho_{i-1}(s)), i = 1..N] and "
      "\"K_bound\" = gamma zeta / (1 - gamma)). Without --step the step is chosen by a grid "
      "search (8 log-spaced steps per decade over [1e-3, 1e3], trust-region [1e-5, 10]; "
      "fewest iterations to --tol, then the smallest final gap), reported under "
      "\"step_search\".");
  cv->footer(kThetaFileHelp);
  cv->add_option("--case", c->case_path, "tabular MDP JSON with expert_occupancy");
  AddGridworldFlag(cv, c->gridworld);
  cv->add_option("--g-star", c->g_star,
                 "G* solver: newton (dense), newton-cg (matrix-free, any size) or auto (dense up "
                 "to 2000 state-action pairs)")
      ->capture_default_str();
  cv->add_flag("--timing", c->timing,
               "also print wall times: G_star_solve.seconds and iteration_seconds");
  cv->add_option("--update", c->update, "functional|vanilla|natural|natural-occupancy|trust-region")
      ->required();
  c->step_option = cv->add_option("--step", c->step, "the step (see above)");
  CLI::Option* best =
      cv->add_flag("--best-step", c->best_step,
                   "choose the step by the grid search (the default without --step)");
  c->step_option->excludes(best);
  cv->add_option("--theta0", c->theta0,
                 "start: zeros, a THETA FILE, or (default) the case's theta");
  cv->add_option("--iterations", c->iterations, "reward updates N (default 40)");
  cv->add_option("--tol", c->tol, "gap tolerance T of iterations_to_tol (default 1e-8)");
  cv->add_option("--g-star-gradient-tol", c->g_star_gradient_tol,
                 "newton-cg: stop at |grad G|_inf <= this")
      ->capture_default_str();
  cv->add_option("--polish-gradient", c->polish_gradient,
                 "newton-cg with --occupancy anderson: factorized evaluations from |grad G|_inf "
                 "<= this on (0: never; at 10^6 states each factorization costs 11-17 s)")
      ->capture_default_str();
  c->soft.Add(cv);
  c->occupancy.Add(cv,
                   "occupancy solves: umfpack, or anderson (sweeps; with --g-star newton-cg "
                   "also its Hessian products: no factorization)");

  const auto [ge, g] = AddCommand(
      irl, "geometry", RunGeometry,
      "Condition numbers at theta on the subspace orthogonal to the null (constant-shift) "
      "directions: kappa_hbar = kappa(Hbar) (integral Hessian from theta* to theta), "
      "kappa_preconditioned = kappa(H^-1 Hbar) (H: the integral FIM from rho_hat to rho_pi), "
      "their contraction factors (kappa-1)/(kappa+1), and changing_norm_factor = "
      "sqrt(lambda_max(H_i^-1 H_{i+1})) of Corollary C.3 for the functional step at "
      "epsilon_star; integrals by Gauss-Legendre quadrature.");
  ge->footer(kThetaFileHelp);
  ge->add_option("--case", g->case_path, "tabular MDP JSON with expert_occupancy");
  AddGridworldFlag(ge, g->gridworld);
  ge->add_option("--theta", g->theta, "THETA FILE (default: the case's theta)");
  ge->add_option("--quadrature-order", g->quadrature_order,
                 "Gauss-Legendre nodes of H and Hbar (default 32)");
  ge->add_option("--method", g->method,
                 "dense (d x d matrices, theta* by dense Newton; S A <= 20000) or lanczos "
                 "(Hessian- and FIM-vector products, theta* by Newton-CG; any size)")
      ->capture_default_str();
  ge->add_option("--lanczos-steps", g->lanczos_steps, "lanczos: steps cap of each eigenproblem")
      ->capture_default_str();
  ge->add_option("--lanczos-tolerance", g->lanczos_tolerance,
                 "lanczos: the extreme Ritz values' relative residual bound")
      ->capture_default_str();
  ge->add_option("--product-tolerance", g->product_tolerance,
                 "lanczos with --occupancy anderson: the Hessian products' solves' relative bound")
      ->capture_default_str();
  ge->add_flag("--timing", g->timing,
               "also print wall times: seconds (the geometry) and theta_star_solve.seconds");
  g->soft.Add(ge);
  g->occupancy.Add(ge,
                   "occupancy solves: umfpack, or anderson (sweeps; with --method lanczos also "
                   "the Hessian products and theta*'s Newton-CG: no factorization)");

  const auto [ca, k] = AddCommand(
      irl, "case", RunCase,
      "Prints a case JSON: an instance with its reward, expert_occupancy = the occupancy of the "
      "soft-optimal policy of that reward (the write-up's expert), and theta = zeros.");
  ca->add_option("--instance", k->instance, "kakade|garnet|gridworld")->capture_default_str();
  ca->add_option("--gamma", k->gamma, "discount")->capture_default_str();
  ca->add_option("--beta", k->beta, "KL weight beta of the dual")->capture_default_str();
  ca->add_option("--initial0", k->options.kakade_initial0, "kakade: mu0(state 0)")
      ->capture_default_str();
  ca->add_option("--states", k->options.garnet.num_states, "garnet: S")->capture_default_str();
  ca->add_option("--actions", k->options.garnet.num_actions, "garnet: A")->capture_default_str();
  ca->add_option("--branching", k->options.garnet.branching, "garnet: next states per (s, a)")
      ->capture_default_str();
  ca->add_option("--seed", k->options.garnet.seed, "garnet: seed")->capture_default_str();
  ca->add_option("--width", k->options.gridworld.width, "gridworld: width")->capture_default_str();
  ca->add_option("--height", k->options.gridworld.height, "gridworld: height")
      ->capture_default_str();

  const auto [sa, sc] = AddCommand(
      irl, "scale", RunScale,
      "The functional update on a width x height gridworld (4 actions, slip, sparse, mu0 "
      "uniform), expert = "
      "the soft-optimal policy of the goal reward, theta0 = 0: per-iteration wall time (soft "
      "values to --soft-tolerance, warm-started, plus the occupancy solve: UMFPACK with the "
      "symbolic analysis reused, or --occupancy anderson), G per iteration, the first iteration within 1e-6 of the "
      "run's smallest G, and the peak resident memory.");
  sa->add_option("--width", sc->width, "grid width")->capture_default_str();
  sa->add_option("--height", sc->height, "grid height")->capture_default_str();
  sa->add_option("--iterations", sc->iterations, "functional updates")->capture_default_str();
  sa->add_option("--step", sc->step, "eps of the functional update")->capture_default_str();
  sa->add_option("--gamma", sc->gamma, "discount")->capture_default_str();
  sa->add_option("--slip", sc->slip, "slip probability")->capture_default_str();
  sa->add_option("--threads", sc->threads, "OpenMP threads of value iteration's sweep")
      ->capture_default_str();
  sc->occupancy.Add(sa,
                    "occupancy solve: umfpack (one symbolic analysis, a numeric factorization "
                    "per update) or anderson (sweeps warm-started from the previous occupancy)");
  sc->soft.Add(sa);

  const auto [de, dm] = AddCommand(
      irl, "demos", RunDemos,
      "Trains an RKHS-PPO expert from an RKHS-PPO config (kind ppo), or loads one from a policy "
      "file (--expert: policy.bin of a ppo or ppo-clip run, on the environment it records unless "
      "--env / --backend say otherwise), and writes N of its "
      "episodes (actions sampled from the policy) as a transitions CSV "
      "(docs/interfaces.md; `# expert_return = R` heads the file) and OUT.json (the CSV path + "
      ".json) beside it: expert_return (mean over the N episodes), random_return (uniform "
      "policy, 20 episodes), episode_returns, episode_lengths. The demonstrations of the "
      "irl-continuous kind (demos.path).");
  de->add_option("--config", dm->config, "RKHS-PPO config of the expert (trained first)");
  de->add_option("--expert", dm->expert, "policy file of the expert (instead of --config)");
  de->add_option("--env", dm->env, "with --expert: environment (default: the recorded one)");
  de->add_option("--backend", dm->backend, "with --expert: backend (default: the recorded one)");
  de->add_option("--episodes", dm->episodes, "episodes N")->capture_default_str();
  de->add_option("--output", dm->output, "the transitions CSV to write")->required();
  de->add_option("--seed", dm->seed, "seed of the demonstration episodes")->capture_default_str();
}

RKHS_REGISTER_COMMAND(Install);

}  // namespace
}  // namespace rkhs::cli
