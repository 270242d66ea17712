#pragma once
// What the robot's loop thread shares with readers on other threads, without locks or
// allocation: the state snapshot (a seqlock over atomics) and a short text (why the backend
// faulted between runs).
#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <string>
#include <thread>

#include "armop/server/operator.hpp"  // RobotMode

namespace armop {

/// The wall clock since the epoch, as the store and the live stream's latency figures keep it.
inline std::int64_t wall_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}
inline std::int64_t wall_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// No torn reads, no locks, no data race in the memory model's sense.
class StateSnapshot {
 public:
  enum Field {
    T,
    Q1,
    Q2,
    QD1,
    QD2,
    U1,
    U2,
    QT1,
    QT2,
    MODE,
    RUN_K,
    PHASE,
    TICKS,
    MISSED,
    DROPPED,
    LATENESS,
    MAX_LATENESS,
    STEP,
    MAX_STEP,
    PERIOD,
    IO,        // the last cycle's CAN I/O [s] (read + apply; 0 on the simulated backend)
    M1_STATE,  // PowerCube modules: the last state word read, the last short state, and
    M1_SHORT,  // whether the state word is known (0/1)
    M1_KNOWN,
    M2_STATE,
    M2_SHORT,
    M2_KNOWN,
    kCount
  };
  struct Values {
    std::array<double, kCount> v{};
    double operator[](Field f) const { return v[f]; }
    RobotMode mode() const { return static_cast<RobotMode>(static_cast<int>(v[MODE])); }
  };
  void write(const Values& values) {
    const std::uint64_t s = seq_.load(std::memory_order_relaxed);
    seq_.store(s + 1, std::memory_order_relaxed);
    std::atomic_thread_fence(std::memory_order_release);
    for (int i = 0; i < kCount; ++i) v_[i].store(values.v[i], std::memory_order_relaxed);
    seq_.store(s + 2, std::memory_order_release);
  }
  Values read() const {
    Values out;
    for (;;) {
      const std::uint64_t s0 = seq_.load(std::memory_order_acquire);
      if (s0 & 1) {
        std::this_thread::yield();
        continue;
      }
      for (int i = 0; i < kCount; ++i) out.v[i] = v_[i].load(std::memory_order_relaxed);
      std::atomic_thread_fence(std::memory_order_acquire);
      if (seq_.load(std::memory_order_relaxed) == s0) return out;
    }
  }

 private:
  std::atomic<std::uint64_t> seq_{0};
  std::array<std::atomic<double>, kCount> v_{};
};

// A short text from the loop thread to readers (a seqlock over atomic chars).
class SharedText {
 public:
  void write(const char* text) {
    const std::uint32_t s = seq_.load(std::memory_order_relaxed);
    seq_.store(s + 1, std::memory_order_relaxed);
    std::atomic_thread_fence(std::memory_order_release);
    std::size_t i = 0;
    for (; i + 1 < c_.size() && text[i] != '\0'; ++i)
      c_[i].store(text[i], std::memory_order_relaxed);
    c_[i].store('\0', std::memory_order_relaxed);
    seq_.store(s + 2, std::memory_order_release);
  }
  std::string read() const {
    for (;;) {
      const std::uint32_t s0 = seq_.load(std::memory_order_acquire);
      if (s0 & 1U) {
        std::this_thread::yield();
        continue;
      }
      std::string out;
      for (const auto& ch : c_) {
        const char v = ch.load(std::memory_order_relaxed);
        if (v == '\0') break;
        out.push_back(v);
      }
      std::atomic_thread_fence(std::memory_order_acquire);
      if (seq_.load(std::memory_order_relaxed) == s0) return out;
    }
  }

 private:
  std::atomic<std::uint32_t> seq_{0};
  std::array<std::atomic<char>, 200> c_{};
};

}  // namespace armop
