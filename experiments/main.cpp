// The `rkhs` program: one binary, one subcommand per experiments/cmd_*.cpp file.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <csignal>
#include <cstdio>
#include <exception>
#include <iostream>
#include <string>
#include <vector>

#include "command.hpp"
#include "rkhs/base/comm.hpp"
#include "rkhs/base/error.hpp"

namespace {

// Standard output is an output too (fit-q's summary, irl's JSON): a failed write or flush there
// (a full disk, `ulimit -f`) fails the program instead of exiting 0 with a cut line.
int CheckStdout(int code) {
  std::cout.flush();
  if (!std::cout || std::fflush(stdout) != 0) {
    std::cerr << "rkhs: error: writing the standard output failed (disk full or file too large?)\n";
    return code == 0 ? 2 : code;
  }
  return code;
}

int Main(int argc, char** argv);

}  // namespace

int main(int argc, char** argv) {
  // A write beyond the file-size limit (ulimit -f) fails with EFBIG, which every writer checks
  // and reports, instead of SIGXFSZ killing the program in the middle of a file.
  std::signal(SIGXFSZ, SIG_IGN);
  return CheckStdout(Main(argc, argv));
}

namespace {

int Main(int argc, char** argv) {
  CLI::App app{"rkhs — kernel methods for reinforcement learning (rkhs-rl " RKHS_VERSION ")"};
  app.require_subcommand(1);
  app.set_version_flag("--version", RKHS_VERSION);
  for (const auto& install : rkhs::cli::CommandInstallers()) install(app);
  // Under mpirun every rank runs this program and meets the same error (or, in a distributed
  // fit, the same agreed one, naming the rank that failed): only rank 0 prints it.
  const bool quiet = rkhs::base::LaunchedRank() > 0;
  // Every usage error has one format and exit code 2, as rkhs::Error does.
  auto usage_error = [quiet](const std::string& message) {
    if (!quiet) std::cerr << "rkhs: error: " << message << "\n";
    return 2;
  };
  if (argc >= 2 && argv[1][0] != '-') {
    std::vector<std::string> known;
    for (const CLI::App* sub : app.get_subcommands([](CLI::App*) { return true; }))
      known.push_back(sub->get_name());
    if (std::find(known.begin(), known.end(), argv[1]) == known.end()) {
      std::string list;
      for (const auto& k : known) list += (list.empty() ? "" : ", ") + k;
      return usage_error("unknown subcommand '" + std::string(argv[1]) + "' (known: " + list + ")");
    }
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return quiet ? e.get_exit_code() : app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return quiet ? e.get_exit_code() : app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return quiet ? e.get_exit_code() : app.exit(e);
  } catch (const CLI::RuntimeError& e) {
    return e.get_exit_code();  // a command's own exit status (e.g. 1: some runs failed)
  } catch (const CLI::ParseError& e) {
    return usage_error(e.what());
  } catch (const rkhs::Error& e) {
    if (!quiet) std::cerr << "rkhs: error: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    if (!quiet) std::cerr << "rkhs: internal error: " << e.what() << "\n";
    return 3;
  }
  return 0;
}

}  // namespace
