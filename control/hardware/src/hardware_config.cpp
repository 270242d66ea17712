#include "armop/hardware/hardware_config.hpp"

#include <cmath>
#include <numbers>
#include <string>

#include "armop/model/config_reader.hpp"
#include "armop/model/error.hpp"

namespace armop::hardware {

void HardwareConfig::validate() const {
  for (int i = 0; i < 2; ++i) {
    if (modules[i] < 1 || modules[i] > 31)
      throw Error(ErrorKind::InvalidRequest, "modules",
                  "modules: expected ids 1..31, got " + std::to_string(modules[i]));
    if (directions[i] != 1.0 && directions[i] != -1.0)
      throw Error(ErrorKind::InvalidRequest, "directions",
                  "directions: expected +1 or -1 per joint");
    if (!std::isfinite(offsets[i]))
      throw Error(ErrorKind::InvalidRequest, "offsets_deg", "offsets_deg: expected finite values");
    if (!(max_current[i] > 0.0) || max_current[i] > 100.0)
      throw Error(ErrorKind::InvalidRequest, "max_current",
                  "max_current: expected 0 < value <= 100 A");
  }
  if (modules[0] == modules[1])
    throw Error(ErrorKind::InvalidRequest, "modules", "modules: the two joints need distinct ids");
  if (bitrate != 125000 && bitrate != 250000 && bitrate != 500000 && bitrate != 1000000)
    throw Error(
        ErrorKind::InvalidRequest, "bitrate",
        "bitrate: expected 125000, 250000, 500000 or 1000000, got " + std::to_string(bitrate));
  if (!(answer_timeout > 0.0) || answer_timeout > 1.0)
    throw Error(ErrorKind::InvalidRequest, "answer_timeout",
                "answer_timeout: expected 0 < value <= 1 s");
  if (!(setup_timeout > 0.0) || setup_timeout > 5.0)
    throw Error(ErrorKind::InvalidRequest, "setup_timeout",
                "setup_timeout: expected 0 < value <= 5 s");
  if (!(watchdog_refresh > 0.0))
    throw Error(ErrorKind::InvalidRequest, "watchdog_refresh", "watchdog_refresh: expected > 0 s");
  if (!(home_timeout > 0.0))
    throw Error(ErrorKind::InvalidRequest, "home_timeout", "home_timeout: expected > 0 s");
  if (!(gear_ratio_tolerance >= 0.0))
    throw Error(ErrorKind::InvalidRequest, "gear_ratio_tolerance",
                "gear_ratio_tolerance: expected >= 0");
  if (!(loop_watchdog > 0.0))
    throw Error(ErrorKind::InvalidRequest, "loop_watchdog", "loop_watchdog: expected > 0 s");
}

HardwareConfig load_hardware_config(const ConfigNode& n) {
  n.expect_only({"modules", "directions", "offsets_deg", "bitrate", "answer_timeout",
                 "setup_timeout", "max_current", "watchdog", "watchdog_refresh", "home_timeout",
                 "home_on_start", "gear_ratio_tolerance", "loop_watchdog"});
  HardwareConfig c;
  if (n.has("modules")) {
    const std::vector<double> m = n.numbers("modules", 2);
    for (int i = 0; i < 2; ++i) {
      if (m[static_cast<std::size_t>(i)] != std::floor(m[static_cast<std::size_t>(i)]))
        n.fail("modules", "expected integer module ids");
      c.modules[static_cast<std::size_t>(i)] = static_cast<int>(m[static_cast<std::size_t>(i)]);
    }
  }
  c.directions = n.vec2_or("directions", c.directions);
  c.offsets = n.vec2_or("offsets_deg", c.offsets * 180.0 / std::numbers::pi) * std::numbers::pi / 180.0;
  c.bitrate = n.integer_or("bitrate", c.bitrate);
  c.answer_timeout = n.positive_or("answer_timeout", c.answer_timeout);
  c.setup_timeout = n.positive_or("setup_timeout", c.setup_timeout);
  c.max_current = n.vec2_or("max_current", c.max_current);
  c.watchdog = n.boolean_or("watchdog", c.watchdog);
  c.watchdog_refresh = n.positive_or("watchdog_refresh", c.watchdog_refresh);
  c.home_timeout = n.positive_or("home_timeout", c.home_timeout);
  c.home_on_start = n.boolean_or("home_on_start", c.home_on_start);
  c.gear_ratio_tolerance = n.number_or("gear_ratio_tolerance", c.gear_ratio_tolerance);
  c.loop_watchdog = n.positive_or("loop_watchdog", c.loop_watchdog);
  n.validate_with([&c] { c.validate(); });
  return c;
}

}  // namespace armop::hardware
