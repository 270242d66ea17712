#pragma once
// A bounded single-producer single-consumer ring: the control loop pushes, one writer thread pops.
// Sized once at construction; push and pop are wait-free and allocation-free. A full ring refuses
// the push (the producer counts what it could not hand over) instead of blocking the loop.
#include <atomic>
#include <cstddef>
#include <new>
#include <vector>

#include "armop/model/error.hpp"

namespace armop::control {

template <class T>
class SpscRing {
 public:
  /// Holds up to `capacity` items (>= 1), each slot a copy of `prototype` (so that items with
  /// storage of their own, e.g. matrices, are sized before the loop starts). Allocates.
  explicit SpscRing(std::size_t capacity, const T& prototype = T{})
      : slots_(capacity + 1, prototype) {
    if (capacity == 0)
      throw Error(ErrorKind::Internal, "capacity", "SpscRing: capacity must be >= 1");
  }
  SpscRing(const SpscRing&) = delete;
  SpscRing& operator=(const SpscRing&) = delete;

  /// Producer only. False when full.
  bool try_push(const T& item) {
    const std::size_t head = head_.load(std::memory_order_relaxed);
    const std::size_t next = head + 1 == slots_.size() ? 0 : head + 1;
    if (next == tail_.load(std::memory_order_acquire)) return false;
    slots_[head] = item;
    head_.store(next, std::memory_order_release);
    return true;
  }
  /// Consumer only. False when empty.
  bool try_pop(T& out) {
    const std::size_t tail = tail_.load(std::memory_order_relaxed);
    if (tail == head_.load(std::memory_order_acquire)) return false;
    out = slots_[tail];
    tail_.store(tail + 1 == slots_.size() ? 0 : tail + 1, std::memory_order_release);
    return true;
  }
  /// Producer only: the slot the next push fills in place (for items too large to copy twice),
  /// or nullptr when full. publish() hands it over.
  T* producer_slot() {
    const std::size_t head = head_.load(std::memory_order_relaxed);
    const std::size_t next = head + 1 == slots_.size() ? 0 : head + 1;
    return next == tail_.load(std::memory_order_acquire) ? nullptr : &slots_[head];
  }
  void publish() {
    const std::size_t head = head_.load(std::memory_order_relaxed);
    head_.store(head + 1 == slots_.size() ? 0 : head + 1, std::memory_order_release);
  }
  /// Consumer only: the oldest item in place, or nullptr when empty; pop() releases it.
  T* consumer_slot() {
    const std::size_t tail = tail_.load(std::memory_order_relaxed);
    return tail == head_.load(std::memory_order_acquire) ? nullptr : &slots_[tail];
  }
  void pop() {
    const std::size_t tail = tail_.load(std::memory_order_relaxed);
    tail_.store(tail + 1 == slots_.size() ? 0 : tail + 1, std::memory_order_release);
  }
  bool empty() const {
    return tail_.load(std::memory_order_acquire) == head_.load(std::memory_order_acquire);
  }
  std::size_t capacity() const { return slots_.size() - 1; }

 private:
  std::vector<T> slots_;
  // Apart, so the producer's and the consumer's index do not share a cache line.
  alignas(64) std::atomic<std::size_t> head_{0};
  alignas(64) std::atomic<std::size_t> tail_{0};
};

}  // namespace armop::control
