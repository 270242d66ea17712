#include "cli_commands.hpp"

#include <charconv>
#include <cmath>
#include <cstdio>

#include "armop/model/error.hpp"

namespace armop::cli {

void register_commands(CLI::App& app, CommandList& commands) {
  register_info(app, commands);
  register_plan(app, commands);
  register_simulate(app, commands);
  register_template(app, commands);
  register_serve(app, commands);
  register_sweep(app, commands);
  register_run(app, commands);
  register_emulate(app, commands);
  register_measure(app, commands);
  register_calibrate(app, commands);
}

int exit_code_of(ErrorKind kind) { return kind == ErrorKind::InvalidRequest ? 2 : 1; }

int run_reporting_failures(const char* command, const FlagNames& flags,
                           const std::function<int()>& work) {
  try {
    return work();
  } catch (const Error& e) {
    const auto flag = flags.find(e.field());
    if (flag != flags.end()) {
      std::fprintf(stderr, "armop %s: %s: %s\n", command, flag->second.c_str(), e.what());
    } else {
      std::fprintf(stderr, "armop %s: %s\n", command, e.what());
    }
    return exit_code_of(e.kind());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "armop %s: %s\n", command, e.what());
    return 1;
  }
}

std::pair<double, double> parse_pair(const std::string& text, const std::string& option) {
  const auto comma = text.find(',');
  auto number = [&](std::string_view s, double& out) {
    const auto r = std::from_chars(s.data(), s.data() + s.size(), out);
    return r.ec == std::errc() && r.ptr == s.data() + s.size() && std::isfinite(out);
  };
  double a = 0, b = 0;
  if (comma == std::string::npos || !number(std::string_view(text).substr(0, comma), a) ||
      !number(std::string_view(text).substr(comma + 1), b)) {
    throw UsageError(option + ": expected two numbers as X,Y, got '" + text + "'", option);
  }
  return {a, b};
}

}  // namespace armop::cli
