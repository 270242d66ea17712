#pragma once
// Registration of the CLI subcommands. Each subcommand adds its options to its own CLI::App and a
// run function that returns the process exit code: 0 success, 1 failure of the work, 2 bad usage.
#include <CLI/CLI.hpp>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "armop/model/error.hpp"

namespace armop::cli {

/// Bad usage detected after parsing (e.g. a malformed "X,Y" value): InvalidRequest, so exit
/// code 2. The field is the flag itself (the message already names it), which no FlagNames maps
/// again.
class UsageError : public Error {
 public:
  explicit UsageError(const std::string& message, std::string flag = {})
      : Error(ErrorKind::InvalidRequest, std::move(flag), message) {}
};

/// The exit-code contract: 2 for bad usage (InvalidRequest), 1 for any other failure.
int exit_code_of(ErrorKind kind);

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
///   armop::Error of kind InvalidRequest (UsageError is one)  -> exit 2 (bad usage)
///   armop::Error of any other kind, any other std::exception -> exit 1 (the work failed)
/// A standard exception escaping a library is a bug, not bad usage.
int run_reporting_failures(const char* command, const FlagNames& flags,
                           const std::function<int()>& work);

/// Parses "X,Y" (two finite numbers) or throws UsageError naming the option.
std::pair<double, double> parse_pair(const std::string& text, const std::string& option);

}  // namespace armop::cli
