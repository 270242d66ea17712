#pragma once
// The loop watchdog: a thread outside the control loop that makes the robot safe when the loop
// stops ticking while it commands the arm (the host kept the loop off the CPU, a blocking call
// hung). What "safe" means is the backend's: the PowerCube modules' HALT, the simulated arm's
// brakes.
#include <atomic>
#include <cstdint>
#include <functional>
#include <thread>

namespace armop::control {

/// Calls `on_stall` (once, on its own thread) when kick() has not been called for `timeout` while
/// armed. Allocation-free kick().
class LoopWatchdog {
 public:
  LoopWatchdog(double timeout, std::function<void()> on_stall);
  ~LoopWatchdog();
  LoopWatchdog(const LoopWatchdog&) = delete;
  LoopWatchdog& operator=(const LoopWatchdog&) = delete;
  void arm() {
    kick();
    armed_.store(true, std::memory_order_release);
  }
  void disarm() { armed_.store(false, std::memory_order_release); }
  void kick();
  bool fired() const { return fired_.load(std::memory_order_acquire); }
  /// After the robot was made safe and released again: a watchdog that fired may fire again.
  void rearm() {
    kick();
    fired_.store(false, std::memory_order_release);
  }

 private:
  double timeout_;
  std::function<void()> on_stall_;
  std::atomic<std::int64_t> last_kick_ns_{0};
  std::atomic<bool> armed_{false}, fired_{false}, quit_{false};
  std::thread thread_;
};

}  // namespace armop::control
