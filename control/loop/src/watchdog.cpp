// The loop watchdog (see watchdog.hpp).
#include "armop/control/watchdog.hpp"

#include <chrono>

namespace armop::control {

namespace {
std::int64_t steady_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}
}  // namespace

LoopWatchdog::LoopWatchdog(double timeout, std::function<void()> on_stall)
    : timeout_(timeout), on_stall_(std::move(on_stall)) {
  kick();
  thread_ = std::thread([this] {
    const auto step = std::chrono::duration<double>(timeout_ / 4.0);
    while (!quit_.load(std::memory_order_acquire)) {
      std::this_thread::sleep_for(step);
      if (!armed_.load(std::memory_order_acquire) || fired_.load()) continue;
      const double idle = 1e-9 * static_cast<double>(steady_ns() - last_kick_ns_.load());
      if (idle > timeout_) {
        fired_.store(true, std::memory_order_release);
        on_stall_();
      }
    }
  });
}

LoopWatchdog::~LoopWatchdog() {
  quit_.store(true, std::memory_order_release);
  if (thread_.joinable()) thread_.join();
}

void LoopWatchdog::kick() { last_kick_ns_.store(steady_ns(), std::memory_order_release); }

}  // namespace armop::control
