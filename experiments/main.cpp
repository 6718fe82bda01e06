// The `rkhs` program: one binary, one subcommand per experiments/cmd_*.cpp file.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>
#include <iostream>

#include "command.hpp"
#include "rkhs/base/error.hpp"

int main(int argc, char** argv) {
  CLI::App app{"rkhs — kernel methods for reinforcement learning (rkhs-rl " RKHS_VERSION ")"};
  app.require_subcommand(1);
  app.set_version_flag("--version", RKHS_VERSION);
  for (const auto& install : rkhs::cli::CommandInstallers()) install(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const rkhs::Error& e) {
    std::cerr << "rkhs: error: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "rkhs: internal error: " << e.what() << "\n";
    return 3;
  }
  return 0;
}
