#include "armop/control/controller.hpp"

#include <cmath>

namespace armop::control {

const char* to_string(StepStatus s) {
  switch (s) {
    case StepStatus::Ok:
      return "ok";
    case StepStatus::Fallback:
      return "fallback";
    case StepStatus::Error:
      return "error";
  }
  return "unknown";
}

std::size_t sample_index(double t, double dt, std::size_t n) {
  if (n == 0 || !(t > 0.0)) return 0;
  const double k = std::floor(t / dt + 0.5);
  return k >= static_cast<double>(n - 1) ? n - 1 : static_cast<std::size_t>(k);
}

}  // namespace armop::control
