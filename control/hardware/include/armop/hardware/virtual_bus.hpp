#pragma once
// An in-process CAN bus for tests, the default emulated backend and the emulator's socketcand
// server. It models the wire: one frame at a time, each occupying frame_wire_time() at the
// configured bitrate, the lowest identifier winning arbitration among the frames waiting when the
// bus falls idle, delivery to every other participant when its last bit has passed. Time comes
// from a BusTime: the wall clock (live runs, benchmarks) or a manual clock that jumps to the next
// event whenever a participant waits (fast, deterministic tests on the same timeline).
//
// Participants: ports (a CanTransport each, for hosts and bridges) and nodes (callbacks, the
// module emulator), which answer from inside the delivery. The bus is lazily driven: every call
// of a port first delivers what has finished by now. Thread safety: all members may be called
// from any thread (one mutex); node callbacks run with it held. Allocation happens when ports and
// nodes are added, never while frames move.
#include <array>
#include <atomic>
#include <cstdint>
#include <limits>
#include <memory>
#include <mutex>
#include <string>

#include "armop/hardware/can.hpp"

namespace armop::hardware {

/// The bus's clock [s].
class BusTime {
 public:
  virtual ~BusTime() = default;
  virtual double now() const = 0;
  virtual void sleep_until(double t) = 0;
};

/// CLOCK_MONOTONIC seconds since construction; sleeps to absolute deadlines.
class WallTime final : public BusTime {
 public:
  WallTime();
  double now() const override;
  void sleep_until(double t) override;

 private:
  double origin_;  // CLOCK_MONOTONIC at construction [s]
};

/// Simulated time: sleep_until() jumps. For one thread (tests and virtual-time runs).
class ManualTime final : public BusTime {
 public:
  double now() const override { return t_.load(std::memory_order_relaxed); }
  void sleep_until(double t) override;

 private:
  std::atomic<double> t_{0.0};
};

/// Simulated time paced by the wall clock: it advances only as sleep_until() asks, never faster
/// than the wall clock, and a stalled host delays it instead of making it jump (the lost wall
/// time is not caught up). What the emulated modules see (their watchdogs, injected faults at a
/// time) then depends on the loop's ticks alone, whatever the host does: `armop serve
/// --virtual-time`, for tests and demonstrations on loaded machines.
class PacedTime final : public BusTime {
 public:
  PacedTime();
  double now() const override { return t_.load(std::memory_order_relaxed); }
  void sleep_until(double t) override;

 private:
  std::atomic<double> t_{0.0};
  double origin_;    // CLOCK_MONOTONIC at construction [s]
  double lag_ = 0.0;  // wall time lost to stalls [s] (the sleeping thread's)
};

class VirtualBus;

/// A participant answering from inside the delivery (an emulated module).
class BusNode {
 public:
  virtual ~BusNode() = default;
  /// Called when `f` (stamped f.t = the time its last bit passed) reaches this node. May answer
  /// with VirtualBus::transmit_from(). Runs with the bus locked: must not call ports.
  virtual void on_frame(const CanFrame& f, VirtualBus& bus) = 0;
  /// Called whenever the bus is driven, with the current time [s] (timers: watchdogs, homing).
  virtual void on_time(double t, VirtualBus& bus) { (void)t, (void)bus; }
};

/// Traffic counters of the bus.
struct BusStats {
  std::uint64_t frames = 0;      ///< frames delivered
  std::uint64_t bits = 0;        ///< their wire bits
  double busy_time = 0.0;        ///< wire time of those frames [s]
  std::uint64_t rx_overruns = 0; ///< frames a full port queue lost
  std::uint64_t refused = 0;     ///< sends refused (bus-off, full queue)
};

class VirtualBus {
 public:
  static constexpr int kMaxPorts = 4;
  static constexpr int kMaxNodes = 4;
  static constexpr int kMaxPending = 512;   ///< frames waiting for the wire
  static constexpr int kPortQueue = 1024;   ///< frames a port holds before losing the oldest

  /// `time` must outlive the bus. Throws Error{InvalidRequest} unless bitrate > 0.
  VirtualBus(BusTime& time, int bitrate);
  ~VirtualBus();
  VirtualBus(const VirtualBus&) = delete;
  VirtualBus& operator=(const VirtualBus&) = delete;

  class Port;
  /// A host's view of the bus (`name` e.g. "virtual:host"). The bus keeps ownership; the
  /// reference is valid for the bus's life. Throws when kMaxPorts are open.
  CanTransport& open_port(const std::string& name);
  /// Adds a node (not owned; must outlive the bus). Throws when kMaxNodes are attached.
  void attach(BusNode& node);

  /// Node API (only from inside on_frame / on_time): queues `f` from `node`, ready at `ready`.
  void transmit_from(BusNode& node, const CanFrame& f, double ready);
  /// Node API: the bus goes bus-off now: an error frame reaches every port, frames waiting are
  /// lost and every send is refused with BusOff until recover().
  void go_bus_off();
  void recover();

  /// Delivers what has finished by now. Allocation-free.
  void pump();
  /// Time of the next delivery [s] (infinity when the wire is idle and nothing waits).
  double next_event() const;
  BusStats stats() const;
  /// Runs f() with the bus locked, so what nodes change in on_frame / on_time (an emulated
  /// plant) reads consistently on a thread other than the one sending (a watchdog's halt pumps
  /// the bus too). f must not call the bus.
  template <class F>
  decltype(auto) locked(F&& f) const {
    std::lock_guard<std::mutex> lock(mutex_);
    return f();
  }
  int bitrate() const { return bitrate_; }
  BusTime& time() { return time_; }

 private:
  struct Pending {
    CanFrame frame;
    double ready = 0.0;
    int source = 0;            // port index, or kMaxPorts + node index
    std::uint64_t order = 0;   // enqueue order (ties)
  };
  friend class Port;
  CanStatus enqueue_locked(int source, const CanFrame& f, double ready);
  void pump_locked(double now);
  int pick_locked() const;  // index into pending_ of the next frame on the wire, -1 if none
  double end_of_locked(int i) const;

  BusTime& time_;
  int bitrate_;
  mutable std::mutex mutex_;
  std::array<Pending, kMaxPending> pending_{};
  int pending_count_ = 0;
  std::uint64_t order_ = 0;
  double free_at_ = 0.0;  // when the wire falls idle [s]
  bool bus_off_ = false;
  // No `{}`: a default member initializer makes clang instantiate ~unique_ptr<Port> here, where
  // Port is incomplete (unique_ptr starts out null anyway).
  std::array<std::unique_ptr<Port>, kMaxPorts> ports_;
  int port_count_ = 0;
  std::array<BusNode*, kMaxNodes> nodes_{};
  int node_count_ = 0;
  BusStats stats_;
};

}  // namespace armop::hardware
