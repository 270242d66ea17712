#pragma once
// SIGINT / SIGTERM for commands that run until stopped (serve, run, emulate): blocked in every
// thread and taken only by sigtimedwait(), so that no work happens in a signal handler.
#include <pthread.h>

#include <cerrno>
#include <csignal>
#include <ctime>

namespace armop::cli {

/// Blocks SIGINT and SIGTERM in this thread and, because threads inherit the mask, in every
/// thread started after it. SIGPIPE is ignored: a peer that goes away costs a failed write.
inline sigset_t block_stop_signals() {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
  std::signal(SIGPIPE, SIG_IGN);
  return set;
}

/// Waits up to `seconds` for SIGINT/SIGTERM; the signal number, or 0 on timeout.
inline int wait_for_stop_signal(const sigset_t& set, double seconds) {
  timespec timeout{};
  timeout.tv_sec = static_cast<time_t>(seconds);
  timeout.tv_nsec = static_cast<long>((seconds - static_cast<double>(timeout.tv_sec)) * 1e9);
  while (true) {
    const int sig = sigtimedwait(&set, nullptr, &timeout);
    if (sig > 0) return sig;
    if (errno == EAGAIN) return 0;
    // EINTR: another signal interrupted the wait; waiting again is good enough.
  }
}

}  // namespace armop::cli
