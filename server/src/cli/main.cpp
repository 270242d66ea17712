// armop: the command-line front end. Each subcommand lives in its own cli_*.cpp and registers
// itself here; the work is done by library calls in armop_app.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>

#include "cli_commands.hpp"

int main(int argc, char** argv) {
  CLI::App app{"armop - operator server for model-predictive, vision-guided robot arms"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "armop 0.1.0");
  armop::cli::CommandList commands;
  armop::cli::register_commands(app, commands);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    // Bad usage is exit code 2, whatever CLI11's internal code is.
    std::fprintf(stderr, "armop: %s\nRun 'armop --help' or 'armop <command> --help'.\n", e.what());
    return 2;
  }
  try {
    return commands.run_selected();
  } catch (const armop::Error& e) {
    std::fprintf(stderr, "armop: %s\n", e.what());
    return armop::cli::exit_code_of(e.kind());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "armop: %s\n", e.what());
    return 1;
  }
}
