// The rkhs program's usage errors: one format ("rkhs: error: ...") and exit code 2 for every
// usage error, whether CLI11 or the toolkit finds it; help and version still exit 0.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "testing/run_rkhs.hpp"
#include "testing/temp_dir.hpp"

namespace cli_test {

using Result = rkhs::testing::CliResult;
using rkhs::testing::RunRkhs;

TEST(Cli, UsageErrorsHaveOneFormatAndExitCodeTwo) {
  const Result unknown = RunRkhs("bogus");
  EXPECT_EQ(unknown.code, 2);
  EXPECT_EQ(unknown.output.rfind("rkhs: error: unknown subcommand 'bogus' (known: ", 0), 0u)
      << unknown.output;
  for (const char* args : {"", "fit-q", "fit-q --data", "run --threads x",
                           "env trace --env cartpole --state=1 --actions 0"}) {
    const Result r = RunRkhs(args);
    EXPECT_EQ(r.code, 2) << args << ": " << r.output;
    EXPECT_EQ(r.output.rfind("rkhs: error: ", 0), 0u) << args << ": " << r.output;
  }
  EXPECT_EQ(RunRkhs("--help").code, 0);
  EXPECT_EQ(RunRkhs("fit-q --help").code, 0);
  const Result version = RunRkhs("--version");
  EXPECT_EQ(version.code, 0);
  EXPECT_FALSE(version.output.empty());
}

std::string Slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// fit-q's --output never replaces its input, a directory or a link, says so in one line before
// solving, and leaves nothing behind.
TEST(Cli, FitQOutputRefusesItsInputADirectoryAndALink) {
  rkhs::testing::TempDir dir("cli");
  const std::string data = dir.File("d.csv");
  ASSERT_EQ(RunRkhs("demo-eval --n 60 --write-data " + data).code, 0);
  const std::string before = Slurp(data);
  for (const std::string& out : {data, dir.path().string() + "/./d.csv"}) {
    const Result r = RunRkhs("fit-q --data " + data + " --output " + out);
    EXPECT_EQ(r.code, 2) << r.output;
    EXPECT_EQ(r.output, "rkhs: error: --output '" + out +
                            "' is the --data file; refusing to overwrite the input\n");
  }
  EXPECT_EQ(Slurp(data), before);
  std::filesystem::create_directory(dir.path() / "sub");
  const Result d = RunRkhs("fit-q --data " + data + " --output " + dir.File("sub"));
  EXPECT_EQ(d.code, 2);
  EXPECT_EQ(d.output,
            "rkhs: error: --output '" + dir.File("sub") + "' is a directory; give a file name\n");
  std::filesystem::create_symlink("d.csv", dir.path() / "link.json");
  const Result l = RunRkhs("fit-q --data " + data + " --output " + dir.File("link.json"));
  EXPECT_EQ(l.code, 2);
  EXPECT_TRUE(std::filesystem::is_symlink(dir.path() / "link.json"));
  EXPECT_EQ(Slurp(data), before);
  int entries = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(dir.path())) ++entries;
  EXPECT_EQ(entries, 3);  // d.csv, sub, link.json: no temporary left
}

// The output JSON carries every option that determines the fit, in its JSON type; fitting again
// with exactly those options as flags gives the same coefficients.
TEST(Cli, FitQOutputRecordsEveryOptionAndReproduces) {
  rkhs::testing::TempDir dir("cli");
  const std::string data = dir.File("d.csv");
  ASSERT_EQ(RunRkhs("demo-eval --n 80 --write-data " + data).code, 0);
  ASSERT_EQ(RunRkhs("fit-q --data " + data +
                    " --kernel matern32 --bandwidth 0.7 --standardize "
                    "--next-action sampled --solver gmres --tol 1e-12 --output " +
                    dir.File("a.json"))
                .code,
            0);
  const auto a = nlohmann::json::parse(Slurp(dir.File("a.json")));
  const auto& kernel = a.at("options").at("kernel");
  const auto& krr = a.at("options").at("krr");
  EXPECT_EQ(kernel.at("type"), "matern32");
  EXPECT_EQ(kernel.at("bandwidth"), 0.7);
  EXPECT_EQ(krr.at("standardize"), true);
  EXPECT_EQ(krr.at("next_action"), "sampled");
  EXPECT_EQ(krr.at("solver"), "gmres");
  EXPECT_EQ(krr.at("tolerance"), 1e-12);
  EXPECT_EQ(krr.at("lambda"), a.at("lambda"));
  // Every option back as a flag --key (kernel keys as --kernel-key).
  std::string flags;
  auto add = [&](const std::string& prefix, const nlohmann::json& options) {
    for (const auto& [key, value] : options.items()) {
      std::string flag = prefix + key;
      for (char& c : flag) c = c == '_' ? '-' : c;
      std::string text;  // empty: the flag is left out
      if (value.is_array()) {
        for (const auto& x : value) text.append(text.empty() ? "" : ",").append(x.dump());
      } else if (value.is_string()) {
        text = value.get<std::string>();
      } else if (!value.is_boolean()) {
        text = value.dump();
      }
      if (value.is_boolean() ? !value.get<bool>() : text.empty()) continue;
      flags.append(" --").append(flag);
      if (!value.is_boolean()) flags.append(" ").append(text);
    }
  };
  add("kernel-", kernel);
  add("", krr);
  ASSERT_EQ(RunRkhs("fit-q --data " + data + flags + " --output " + dir.File("b.json")).code, 0)
      << flags;
  const auto b = nlohmann::json::parse(Slurp(dir.File("b.json")));
  EXPECT_EQ(b.at("options"), a.at("options"));
  EXPECT_EQ(b.at("beta"), a.at("beta"));
}

// fit-q prints the solve's termination by its name (eval::Termination's table) and exits 1
// when it did not converge, writing q_hat = null when asked (--output-unconverged): on a 4-state,
// 2-action tabular file with the delta kernel, one case per termination type (the solvers' own
// tests check the figures).
TEST(Cli, FitQPrintsEachTerminationAndExitsOneWhenNotConverged) {
  rkhs::testing::TempDir dir("cli");
  const std::string data = dir.File("tabular.csv");
  {
    std::ofstream out(data);
    out << "s0,a,r,ns0,done,pi0,pi1\n";
    for (int i = 0; i < 64; ++i)
      out << i % 4 << "," << (i / 4) % 2 << "," << 0.25 * (i % 7) << "," << (i * 5 / 3) % 4
          << ",0,0.3,0.7\n";
  }
  struct Case {
    std::string flags, termination;
  };
  const Case cases[] = {
      {"--solver lu --lambda 1e-3", "converged"},
      {"--solver gmres --lambda 1e-3 --max-iter 2", "max-iterations"},
      // I - gamma P_pi singular to 1e-13: condition ~1e13 > max_condition 1e12.
      {"--solver nystrom --landmarks 8 --nystrom-krylov-above 0 --lambda 1e-15 "
       "--gamma 0.9999999999999",
       "refused-ill-conditioned"},
      // lambda = 0: K has rank 8, so A = K - gamma C has the eigenvalue 0.
      {"--solver kgd --lambda 0", "refused-divergent"},
  };
  for (const Case& c : cases) {
    const std::string out = dir.File("q.json");
    const Result r = RunRkhs("fit-q --data " + data + " --kernel delta " + c.flags + " --output " +
                             out + " --output-unconverged");
    SCOPED_TRACE(c.flags + ": " + r.output);
    const bool converged = c.termination == "converged";
    EXPECT_EQ(r.code, converged ? 0 : 1);
    const auto line = nlohmann::json::parse(r.output.substr(0, r.output.find('\n')));
    EXPECT_EQ(line.at("termination"), c.termination);
    EXPECT_EQ(line.at("converged"), converged);
    const auto full = nlohmann::json::parse(Slurp(out));
    EXPECT_EQ(full.at("termination"), c.termination);
    EXPECT_EQ(full.at("q_hat").is_null(), !converged);
  }
}

// The two-state IRL case (Kakade's MDP, gamma 0.9, beta 1, mu0 = (1/2, 1/2), theta = 0; the
// expert occupancy of the soft-optimal policy of theta = (1, 0, 2, 0), from an independent NumPy
// soft value iteration). At theta = 0: V = log 2 / (1 - gamma), the policy is uniform, the
// occupancy is 1/4 everywhere, G = log 2 and grad G = 1/4 - rho_E (closed forms).
constexpr const char* kKakadeCase = R"({"num_states": 2, "num_actions": 2, "gamma": 0.9,
  "transitions": [[[1, 0], [0, 1]], [[0, 1], [1, 0]]], "initial": [0.5, 0.5],
  "theta": [0, 0, 0, 0], "beta": 1.0,
  "expert_occupancy": [[0.05044734885916875, 0.07169596198675464],
                       [0.84814480374, 0.029711885414079337]]})";

nlohmann::json ParseStdout(const Result& r) {
  return nlohmann::json::parse(r.output.substr(0, r.output.find('\n')));
}

TEST(Cli, IrlTabularPrintsTheInterfaceKeysAndTheClosedForms) {
  rkhs::testing::TempDir dir("cli_irl");
  const std::string path = dir.File("kakade.json");
  std::ofstream(path) << kKakadeCase;
  const Result r = RunRkhs("irl tabular --case " + path);
  ASSERT_EQ(r.code, 0) << r.output;
  const nlohmann::json j = ParseStdout(r);
  std::vector<std::string> keys;
  for (const auto& item : j.items()) keys.push_back(item.key());
  std::sort(keys.begin(), keys.end());
  EXPECT_EQ(keys, (std::vector<std::string>{"Q", "V", "dual", "gradient", "occupancy", "policy"}));
  EXPECT_NEAR(j["V"][0].get<double>(), std::log(2.0) / 0.1, 1e-11);
  EXPECT_NEAR(j["Q"][1][0].get<double>(), 0.9 * std::log(2.0) / 0.1, 1e-11);
  EXPECT_NEAR(j["policy"][1][1].get<double>(), 0.5, 1e-14);
  EXPECT_NEAR(j["occupancy"][0][1].get<double>(), 0.25, 1e-13);
  EXPECT_NEAR(j["dual"].get<double>(), std::log(2.0), 1e-12);
  EXPECT_NEAR(j["gradient"][2].get<double>(), 0.25 - 0.84814480374, 1e-12);
  // 17 significant digits.
  EXPECT_NE(r.output.find("6.931471805599"), std::string::npos) << r.output;

  // Without an expert occupancy: no dual, no gradient.
  std::string no_expert = kKakadeCase;
  no_expert =
      no_expert.substr(0, no_expert.rfind(',', no_expert.find("\"expert_occupancy\""))) + "}";
  std::ofstream(dir.File("plain.json")) << no_expert;
  const Result p = RunRkhs("irl tabular --case " + dir.File("plain.json"));
  ASSERT_EQ(p.code, 0) << p.output;
  EXPECT_FALSE(ParseStdout(p).contains("dual"));
  EXPECT_FALSE(ParseStdout(p).contains("gradient"));
}

TEST(Cli, IrlConvergeAndGeometryPrintTheirKeys) {
  rkhs::testing::TempDir dir("cli_irl");
  const std::string path = dir.File("kakade.json");
  std::ofstream(path) << kKakadeCase;
  const Result c = RunRkhs("irl converge --case " + path +
                           " --update functional --step 0.5 --theta0 zeros --iterations 12 "
                           "--tol 1e-8");
  ASSERT_EQ(c.code, 0) << c.output;
  const nlohmann::json j = ParseStdout(c);
  EXPECT_EQ(j["update"], "functional");
  EXPECT_EQ(j["step"].get<double>(), 0.5);
  // G* from SciPy BFGS on an independent NumPy model (tests/irl/dual_test.cpp).
  EXPECT_NEAR(j["G_star"].get<double>(), 0.346631650404876, 1e-12);
  ASSERT_EQ(j["gap"].size(), 13u);
  EXPECT_NEAR(j["gap"][0].get<double>(), std::log(2.0) - 0.346631650404876, 1e-12);
  EXPECT_TRUE(j.contains("iterations_to_tol"));
  // A THETA FILE in either form.
  std::ofstream(dir.File("theta.txt")) << "0.1, 0.2\n0.3 0.4\n";
  std::ofstream(dir.File("theta.json")) << "[0.1, 0.2, 0.3, 0.4]";
  const Result t1 = RunRkhs("irl converge --case " + path + " --update vanilla --step 1 " +
                            "--theta0 " + dir.File("theta.txt") + " --iterations 3 --tol 1e-8");
  const Result t2 = RunRkhs("irl converge --case " + path + " --update vanilla --step 1 " +
                            "--theta0 " + dir.File("theta.json") + " --iterations 3 --tol 1e-8");
  ASSERT_EQ(t1.code, 0) << t1.output;
  EXPECT_EQ(t1.output, t2.output);
  std::ofstream(dir.File("short.txt")) << "1 2 3";
  const Result bad = RunRkhs("irl converge --case " + path + " --update vanilla --theta0 " +
                             dir.File("short.txt"));
  EXPECT_EQ(bad.code, 2);
  EXPECT_NE(bad.output.find("has 3 numbers"), std::string::npos) << bad.output;
  const Result u = RunRkhs("irl converge --case " + path + " --update sideways");
  EXPECT_EQ(u.code, 2);
  EXPECT_NE(u.output.find("sideways"), std::string::npos) << u.output;

  const Result g = RunRkhs("irl geometry --case " + path);
  ASSERT_EQ(g.code, 0) << g.output;
  const nlohmann::json k = ParseStdout(g);
  for (const char* key : {"kappa_hbar", "kappa_preconditioned", "contraction_hbar",
                          "contraction_preconditioned", "changing_norm_factor"}) {
    ASSERT_TRUE(k.contains(key)) << key;
    EXPECT_TRUE(k[key].is_number()) << key;
  }
  const double kappa = k["kappa_hbar"].get<double>();
  EXPECT_NEAR(k["contraction_hbar"].get<double>(), (kappa - 1) / (kappa + 1), 1e-15);
  EXPECT_EQ(RunRkhs("irl converge --help").code, 0);
  EXPECT_EQ(RunRkhs("irl geometry --help").code, 0);
}

// `irl scale` on a small gridworld: the functional update at its default eps = 0.2 decreases G
// monotonically here and settles (the run's smallest G is reached within the iterations).
TEST(Cli, IrlScaleReportsTimesAndAFallingDual) {
  const Result r = RunRkhs("irl scale --width 6 --height 5 --iterations 40");
  ASSERT_EQ(r.code, 0) << r.output;
  const nlohmann::json j = ParseStdout(r);
  EXPECT_EQ(j["states"], 30);
  ASSERT_EQ(j["dual"].size(), 41u);
  EXPECT_NEAR(j["dual"][0].get<double>(), std::log(4.0), 1e-7);  // theta = 0: log A
  for (std::size_t i = 1; i < 41; ++i)
    EXPECT_LE(j["dual"][i].get<double>(), j["dual"][i - 1].get<double>() + 1e-12) << i;
  EXPECT_TRUE(j["iterations_to_1e-6_of_best"].is_number());
  EXPECT_LT(j["last_decrease"].get<double>(), 1e-8);
  EXPECT_GT(j["peak_rss_mb"].get<double>(), 0.0);
}

// `irl scale`'s two occupancy solves and three soft solvers agree on G to their guarantees: with
// soft values to 1e-10 (sup norm) G moves by <= (1 - gamma) 1e-10, the occupancy to 1e-12 (l1)
// moves the next theta by <= eps 1e-12 / rho_min relative; 1e-9 covers both over 5 updates on
// 30 states. Bad values name their flag.
TEST(Cli, IrlScaleSolversAgreeAndBadFlagsAreNamed) {
  const std::string run = "irl scale --width 6 --height 5 --iterations 5 --soft-tolerance 1e-10 ";
  const Result aa = RunRkhs(run);
  const Result lu = RunRkhs(run + "--soft-method value-iteration --occupancy umfpack");
  const Result newton = RunRkhs(run + "--soft-method policy-iteration --occupancy umfpack");
  for (const Result* r : {&aa, &lu, &newton}) ASSERT_EQ(r->code, 0) << r->output;
  const nlohmann::json a = ParseStdout(aa), b = ParseStdout(lu), c = ParseStdout(newton);
  EXPECT_EQ(a["occupancy_method"], "anderson");
  EXPECT_EQ(a["soft_method"], "anderson");
  EXPECT_EQ(b["occupancy_method"], "umfpack");
  EXPECT_GT(a["occupancy_sweeps"][1].get<int>(), 0);
  EXPECT_EQ(b["occupancy_sweeps"][1].get<int>(), 0);
  for (std::size_t i = 0; i < 6; ++i) {
    EXPECT_NEAR(a["dual"][i].get<double>(), b["dual"][i].get<double>(), 1e-9) << i;
    EXPECT_NEAR(c["dual"][i].get<double>(), b["dual"][i].get<double>(), 1e-9) << i;
  }
  for (const auto& [flag, name] :
       {std::pair{"--occupancy lu", "--occupancy = lu"},
        std::pair{"--occupancy-tolerance 0", "--occupancy-tolerance = 0"},
        std::pair{"--anderson-depth 0", "--anderson-depth = 0"},
        std::pair{"--threads 0", "--threads = 0"}}) {
    const Result bad = RunRkhs(run + flag);
    EXPECT_EQ(bad.code, 2) << flag;
    EXPECT_NE(bad.output.find(name), std::string::npos) << bad.output;
  }
}

// `irl converge --gridworld WxH`: the scale study's gridworld without a (dense) case file, G* by
// the matrix-free Newton-CG solve equal to the dense Newton's to 1e-10 relative (the methods'
// own test bar, tests/irl/dual_newton_cg_test.cpp); the input is checked.
TEST(Cli, IrlConvergeOnAGridworldFindsGStarByNewtonCg) {
  const std::string run =
      "irl converge --gridworld 6x5 --update functional --step 0.2 "
      "--iterations 5 --tol 1e-3 --g-star ";
  const Result cg = RunRkhs(run + "newton-cg --timing");
  const Result dense = RunRkhs(run + "newton");
  // Factorization-free: occupancies and Hessian products by Anderson sweeps.
  const Result sweeps =
      RunRkhs(run + "newton-cg --occupancy anderson --soft-method anderson --soft-tolerance 1e-13");
  ASSERT_EQ(cg.code, 0) << cg.output;
  ASSERT_EQ(dense.code, 0) << dense.output;
  ASSERT_EQ(sweeps.code, 0) << sweeps.output;
  const nlohmann::json a = ParseStdout(cg), b = ParseStdout(dense), c = ParseStdout(sweeps);
  EXPECT_EQ(a["G_star_solve"]["method"], "newton-cg");
  EXPECT_EQ(b["G_star_solve"]["method"], "newton");
  const double ga = a["G_star"].get<double>(), gb = b["G_star"].get<double>();
  EXPECT_LE(std::abs(ga - gb), 1e-10 * std::abs(gb));
  EXPECT_LE(std::abs(c["G_star"].get<double>() - gb), 1e-10 * std::abs(gb));
  EXPECT_GT(c["G_star_solve"]["product_sweeps"].get<long long>(), 0);
  EXPECT_EQ(a["G_star_solve"]["polish_iteration"], -1);
  EXPECT_EQ(a["G_star_solve"]["product_sweeps"], 0);
  const Result bad_occupancy = RunRkhs(run + "newton-cg --occupancy lu");
  EXPECT_EQ(bad_occupancy.code, 2);
  EXPECT_NE(bad_occupancy.output.find("--occupancy = lu: must be umfpack or anderson"),
            std::string::npos)
      << bad_occupancy.output;
  ASSERT_EQ(a["gap"].size(), 6u);
  EXPECT_GE(a["gap"][5].get<double>(), -1e-12);  // G >= G*
  EXPECT_EQ(a["iteration_seconds"].size(), 6u);
  const Result bad = RunRkhs("irl converge --gridworld 6by5 --update functional");
  EXPECT_EQ(bad.code, 2);
  EXPECT_NE(bad.output.find("--gridworld = 6by5: must be WIDTHxHEIGHT"), std::string::npos)
      << bad.output;
  const Result none = RunRkhs("irl converge --update functional");
  EXPECT_EQ(none.code, 2);
  EXPECT_NE(none.output.find("exactly one of --case and --gridworld"), std::string::npos)
      << none.output;
  const Result method = RunRkhs(run + "bfgs");
  EXPECT_NE(method.output.find("--g-star = bfgs: must be auto, newton or newton-cg"),
            std::string::npos)
      << method.output;
  // Factorization-free to the end (--polish-gradient 0) with a looser stop: no factorization,
  // the same G* as the dense solve to 1e-10 relative (at |grad G|_inf <= 1e-9 the gap G - G* is
  // ~|grad|^2 / lambda_min, below 1e-12 here); the two flags' bad values are named.
  const Result free = RunRkhs(run +
                              "newton-cg --occupancy anderson --soft-method anderson "
                              "--soft-tolerance 1e-13 --polish-gradient 0 --g-star-gradient-tol 1e-9");
  ASSERT_EQ(free.code, 0) << free.output;
  const nlohmann::json f = ParseStdout(free);
  EXPECT_EQ(f["G_star_solve"]["factorizations"], 0);
  EXPECT_LE(f["G_star_solve"]["gradient_norm"].get<double>(), 1e-9);
  EXPECT_LE(std::abs(f["G_star"].get<double>() - gb), 1e-10 * std::abs(gb));
  const Result negative = RunRkhs(run + "newton-cg --polish-gradient -1");
  EXPECT_EQ(negative.code, 2);
  EXPECT_NE(negative.output.find("--polish-gradient = -1"), std::string::npos) << negative.output;
  const Result zero_tol = RunRkhs(run + "newton-cg --g-star-gradient-tol 0");
  EXPECT_EQ(zero_tol.code, 2);
  EXPECT_NE(zero_tol.output.find("--g-star-gradient-tol = 0"), std::string::npos)
      << zero_tol.output;
}

// `irl geometry --gridworld 6x5 --method lanczos` (Lanczos on Hessian- and FIM-vector products,
// theta* by Newton-CG) agrees with --method dense (dense eigensolvers, theta* by dense Newton) to
// 1e-8 relative: Lanczos with full reorthogonalization reaches the extreme eigenvalues of the
// d = 120 operators to round-off (tests/irl/lanczos_test.cpp), and the two theta* agree to
// |grad G|_inf <= 1e-11 over lambda_min(Hbar) ~ 1e-9 relative; the factorization-free products
// (Anderson sweeps, the products to 1e-10) add at most ~1e-9. The flags' bad values are named.
TEST(Cli, IrlGeometryOnAGridworldByLanczosAgreesWithTheDenseOne) {
  const std::string run = "irl geometry --gridworld 6x5 --quadrature-order 8 --method ";
  const Result dense = RunRkhs(run + "dense");
  const Result lanczos = RunRkhs(run + "lanczos --timing");
  const Result sweeps = RunRkhs(
      run + "lanczos --occupancy anderson --soft-method anderson --soft-tolerance 1e-13");
  ASSERT_EQ(dense.code, 0) << dense.output;
  ASSERT_EQ(lanczos.code, 0) << lanczos.output;
  ASSERT_EQ(sweeps.code, 0) << sweeps.output;
  const nlohmann::json d = ParseStdout(dense), l = ParseStdout(lanczos), s = ParseStdout(sweeps);
  EXPECT_EQ(d["method"], "dense");
  EXPECT_EQ(l["method"], "lanczos");
  EXPECT_FALSE(d.contains("lanczos_steps"));
  for (const nlohmann::json* j : {&l, &s}) {
    EXPECT_TRUE((*j)["converged"].get<bool>());
    EXPECT_EQ((*j)["subspace_dimension"], d["subspace_dimension"]);
    for (const char* key : {"kappa_hbar", "kappa_preconditioned", "alpha_star", "epsilon_star",
                            "changing_norm_factor", "functional_contraction"}) {
      const double want = d[key].get<double>(), got = (*j)[key].get<double>();
      EXPECT_LE(std::abs(got - want), 1e-8 * std::abs(want)) << key;
    }
    EXPECT_GT((*j)["lanczos_steps"]["hbar"].get<int>(), 1);
    EXPECT_LE((*j)["lanczos_steps"]["hbar"].get<int>(), 119);
    EXPECT_EQ((*j)["theta_star_solve"]["method"], "newton-cg");
  }
  EXPECT_GT(s["product_sweeps"].get<long long>(), 0);
  EXPECT_EQ(l["product_sweeps"].get<long long>(), 0);
  EXPECT_TRUE(l.contains("seconds"));
  EXPECT_FALSE(s.contains("seconds"));  // deterministic without --timing
  for (const auto& [flag, name] :
       {std::pair{"qr", "--method = 'qr': unknown geometry method (expected dense or lanczos)"},
        std::pair{"lanczos --lanczos-steps 0", "--lanczos-steps = 0"},
        std::pair{"lanczos --lanczos-tolerance 1", "--lanczos-tolerance = 1"},
        std::pair{"lanczos --product-tolerance 0", "--product-tolerance = 0"}}) {
    const Result bad = RunRkhs(run + flag);
    EXPECT_EQ(bad.code, 2) << flag;
    EXPECT_NE(bad.output.find(name), std::string::npos) << bad.output;
  }
  const Result none = RunRkhs("irl geometry --method lanczos");
  EXPECT_EQ(none.code, 2);
  EXPECT_NE(none.output.find("exactly one of --case and --gridworld"), std::string::npos)
      << none.output;
}

TEST(Cli, IrlMalformedCasesNameTheStateAndAction) {
  rkhs::testing::TempDir dir("cli_irl");
  // (command, text replaced in the case, its replacement, what the message must contain).
  const std::vector<std::array<std::string, 4>> cases = {
      {"tabular", "[[0, 1], [1, 0]]", "[[0, 0.9], [1, 0]]", "(state 1, action 0)"},
      {"tabular", "[[0, 1], [1, 0]]", "[[0, 0.9], [1, 0]]", "sum to 0.9"},
      {"geometry", "0.029711885414079337", "-0.029711885414079337",
       "expert_occupancy (state 1, action 1)"},
      {"converge --update functional", "[[1, 0], [0, 1]]", "[[1, 0], [0.5, 0.5, 0]]",
       "transitions[0][1] (state 0, action 1) has 3 entries"}};
  for (const auto& [command, from, to, expected] : cases) {
    std::string text = kKakadeCase;
    text.replace(text.find(from), from.size(), to);
    std::ofstream(dir.File("bad.json")) << text;
    const Result r = RunRkhs("irl " + command + " --case " + dir.File("bad.json"));
    EXPECT_EQ(r.code, 2) << command;
    EXPECT_NE(r.output.find(expected), std::string::npos) << command << ": " << r.output;
  }
}

}  // namespace cli_test
