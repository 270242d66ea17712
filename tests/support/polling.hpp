#pragma once
// Polling for the tests that watch something happen elsewhere (a server's run, a planning thread,
// the robot's mode): one loop, whose bound only keeps a broken component from hanging the suite.
// No assertion depends on how fast anything is.
#include <gtest/gtest.h>

#include <chrono>
#include <string>
#include <thread>

namespace armop::test {

/// Calls get() every `period` until done(answer) holds, and returns that answer. After `timeout`
/// the test fails naming `what`, and the last answer is returned.
template <class Get, class Done>
auto poll_until(Get get, Done done, const std::string& what,
                std::chrono::milliseconds timeout = std::chrono::seconds(120),
                std::chrono::milliseconds period = std::chrono::milliseconds(100)) {
  const auto until = std::chrono::steady_clock::now() + timeout;
  auto answer = get();
  while (!done(answer)) {
    if (std::chrono::steady_clock::now() > until) {
      ADD_FAILURE() << "timed out waiting for " << what;
      return answer;
    }
    std::this_thread::sleep_for(period);
    answer = get();
  }
  return answer;
}

}  // namespace armop::test
