#pragma once
// Registration of the CLI subcommands. Each subcommand adds its options to its own CLI::App and a
// run function that returns the process exit code: 0 success, 1 failure of the work, 2 bad usage.
#include <CLI/CLI.hpp>
#include <functional>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace armop::cli {

/// Bad usage detected after parsing (e.g. a malformed "X,Y" value): exit code 2.
class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class CommandList {
 public:
  void add(CLI::App* sub, std::function<int()> run) { commands_.push_back({sub, std::move(run)}); }
  int run_selected() const {
    for (const auto& c : commands_) {
      if (c.sub->parsed()) return c.run();
    }
    throw UsageError("no command given");
  }

 private:
  struct Command {
    CLI::App* sub;
    std::function<int()> run;
  };
  std::vector<Command> commands_;
};

void register_commands(CLI::App& app, CommandList& commands);

// One per cli_<name>.cpp.
void register_info(CLI::App& app, CommandList& commands);
void register_plan(CLI::App& app, CommandList& commands);
void register_simulate(CLI::App& app, CommandList& commands);
void register_template(CLI::App& app, CommandList& commands);
void register_sweep(CLI::App& app, CommandList& commands);
void register_serve(CLI::App& app, CommandList& commands);
void register_run(CLI::App& app, CommandList& commands);
void register_emulate(CLI::App& app, CommandList& commands);
void register_measure(CLI::App& app, CommandList& commands);
void register_calibrate(CLI::App& app, CommandList& commands);

/// One command's translation of library field names (armop::Error::field, e.g. "duration") to
/// its flags ("--duration"). Fields without an entry are shown without a flag.
using FlagNames = std::map<std::string, std::string, std::less<>>;

/// Runs a command's work and maps what it throws to the exit-code contract, reporting it as one
/// line "armop <command>: [<flag>: ]<what>" on stderr, the flag being flags[error.field()]:
///   armop::Error of kind InvalidRequest, UsageError          -> exit 2 (bad usage)
///   armop::Error of any other kind, any other std::exception -> exit 1 (the work failed)
/// A std::invalid_argument is no exception to that: one escaping a library is a bug, not bad usage.
int run_reporting_failures(const char* command, const FlagNames& flags,
                           const std::function<int()>& work);

/// Parses "X,Y" (two finite numbers) or throws UsageError naming the option.
std::pair<double, double> parse_pair(const std::string& text, const std::string& option);

}  // namespace armop::cli
