#include "armop/hardware/virtual_bus.hpp"

#include <time.h>

#include <algorithm>
#include <cmath>

#include "armop/model/error.hpp"

namespace armop::hardware {

WallTime::WallTime() : origin_(monotonic_seconds()) {}

double WallTime::now() const { return monotonic_seconds() - origin_; }

void WallTime::sleep_until(double t) { sleep_until_monotonic(origin_ + t); }

void ManualTime::sleep_until(double t) {
  if (std::isfinite(t) && t > now()) t_.store(t, std::memory_order_relaxed);
}

PacedTime::PacedTime() : origin_(monotonic_seconds()) {}

void PacedTime::sleep_until(double t) {
  if (!std::isfinite(t) || t <= now()) return;
  const double deadline = origin_ + lag_ + t;  // when t is due on the wall clock
  const double wall = monotonic_seconds();
  if (wall < deadline) {
    sleep_until_monotonic(deadline);
  } else {
    lag_ += wall - deadline;  // stalled: the time goes on from here, it does not rush
  }
  t_.store(t, std::memory_order_relaxed);
}

// A host endpoint: a queue of delivered frames.
class VirtualBus::Port final : public CanTransport {
 public:
  Port(VirtualBus& bus, int index, std::string name) : bus_(bus), index_(index), name_(std::move(name)) {}

  CanStatus send(const CanFrame& f) override {
    std::lock_guard<std::mutex> lock(bus_.mutex_);
    const double now = bus_.time_.now();
    bus_.pump_locked(now);
    return bus_.enqueue_locked(index_, f, now);
  }

  CanStatus receive(CanFrame& out, double timeout) override {
    const double deadline = bus_.time_.now() + std::max(timeout, 0.0);
    for (;;) {
      double next = 0.0;
      {
        std::lock_guard<std::mutex> lock(bus_.mutex_);
        bus_.pump_locked(bus_.time_.now());
        if (count_ > 0) {
          out = queue_[static_cast<std::size_t>(head_)];
          head_ = (head_ + 1) % kPortQueue;
          --count_;
          return CanStatus::Ok;
        }
        const int i = bus_.pick_locked();
        next = i < 0 ? std::numeric_limits<double>::infinity() : bus_.end_of_locked(i);
      }
      if (bus_.time_.now() >= deadline) return CanStatus::Timeout;
      bus_.time_.sleep_until(std::min(next, deadline));
    }
  }

  double now() const override { return bus_.time_.now(); }
  void sleep_until(double t) override { bus_.time_.sleep_until(t); }
  int bitrate() const override { return bus_.bitrate_; }
  const std::string& name() const override { return name_; }
  const std::string& last_error() const override { return error_; }

  // Bus side, locked.
  void deliver(const CanFrame& f, BusStats& stats) {
    if (count_ == kPortQueue) {
      head_ = (head_ + 1) % kPortQueue;  // lose the oldest, as a socket buffer would
      --count_;
      ++stats.rx_overruns;
    }
    queue_[static_cast<std::size_t>((head_ + count_) % kPortQueue)] = f;
    ++count_;
  }

 private:
  VirtualBus& bus_;
  int index_;
  std::string name_;
  std::string error_;
  std::array<CanFrame, kPortQueue> queue_{};
  int head_ = 0, count_ = 0;
};

VirtualBus::VirtualBus(BusTime& time, int bitrate) : time_(time), bitrate_(bitrate) {
  if (bitrate <= 0)
    throw Error(ErrorKind::InvalidRequest, "bitrate",
                "virtual CAN bus: expected a bitrate > 0 bit/s");
}

VirtualBus::~VirtualBus() = default;

CanTransport& VirtualBus::open_port(const std::string& name) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (port_count_ == kMaxPorts)
    throw Error(ErrorKind::Internal, "", "virtual CAN bus: too many ports");
  ports_[static_cast<std::size_t>(port_count_)] = std::make_unique<Port>(*this, port_count_, name);
  return *ports_[static_cast<std::size_t>(port_count_++)];
}

void VirtualBus::attach(BusNode& node) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (node_count_ == kMaxNodes)
    throw Error(ErrorKind::Internal, "", "virtual CAN bus: too many nodes");
  nodes_[static_cast<std::size_t>(node_count_++)] = &node;
}

void VirtualBus::transmit_from(BusNode& node, const CanFrame& f, double ready) {
  for (int i = 0; i < node_count_; ++i) {
    if (nodes_[static_cast<std::size_t>(i)] == &node) {
      (void)enqueue_locked(kMaxPorts + i, f, ready);
      return;
    }
  }
}

void VirtualBus::go_bus_off() {
  bus_off_ = true;
  pending_count_ = 0;
  CanFrame e = bus_off_frame();
  e.t = time_.now();
  for (int i = 0; i < port_count_; ++i) ports_[static_cast<std::size_t>(i)]->deliver(e, stats_);
}

void VirtualBus::recover() { bus_off_ = false; }

CanStatus VirtualBus::enqueue_locked(int source, const CanFrame& f, double ready) {
  if (bus_off_) {
    ++stats_.refused;
    return CanStatus::BusOff;
  }
  if (pending_count_ == kMaxPending || f.dlc > 8) {
    ++stats_.refused;
    return CanStatus::IoError;
  }
  Pending& p = pending_[static_cast<std::size_t>(pending_count_++)];
  p.frame = f;
  p.ready = ready;
  p.source = source;
  p.order = order_++;
  return CanStatus::Ok;
}

int VirtualBus::pick_locked() const {
  // Arbitration: of the frames waiting when the wire falls idle the lowest identifier wins; if
  // none waits yet, the first to become ready goes.
  int best = -1;
  for (int i = 0; i < pending_count_; ++i) {
    const Pending& p = pending_[static_cast<std::size_t>(i)];
    if (p.ready > free_at_) continue;
    if (best < 0 || p.frame.ident() < pending_[static_cast<std::size_t>(best)].frame.ident() ||
        (p.frame.ident() == pending_[static_cast<std::size_t>(best)].frame.ident() &&
         p.order < pending_[static_cast<std::size_t>(best)].order)) {
      best = i;
    }
  }
  if (best >= 0) return best;
  for (int i = 0; i < pending_count_; ++i) {
    const Pending& p = pending_[static_cast<std::size_t>(i)];
    const Pending* b = best < 0 ? nullptr : &pending_[static_cast<std::size_t>(best)];
    if (b == nullptr || p.ready < b->ready ||
        (p.ready == b->ready && p.frame.ident() < b->frame.ident())) {
      best = i;
    }
  }
  return best;
}

double VirtualBus::end_of_locked(int i) const {
  const Pending& p = pending_[static_cast<std::size_t>(i)];
  return std::max(free_at_, p.ready) + frame_wire_time(p.frame, bitrate_);
}

void VirtualBus::pump_locked(double now) {
  for (;;) {
    const int i = pick_locked();
    if (i < 0) break;
    const double end = end_of_locked(i);
    if (end > now) break;
    Pending p = pending_[static_cast<std::size_t>(i)];
    pending_[static_cast<std::size_t>(i)] = pending_[static_cast<std::size_t>(pending_count_ - 1)];
    --pending_count_;
    const int bits = frame_wire_bits(p.frame);
    stats_.busy_time += end - std::max(free_at_, p.ready);
    free_at_ = end;
    ++stats_.frames;
    stats_.bits += static_cast<std::uint64_t>(bits);
    CanFrame f = p.frame;
    f.t = end;
    for (int k = 0; k < port_count_; ++k) {
      if (k != p.source) ports_[static_cast<std::size_t>(k)]->deliver(f, stats_);
    }
    for (int k = 0; k < node_count_; ++k) {
      if (kMaxPorts + k != p.source) nodes_[static_cast<std::size_t>(k)]->on_frame(f, *this);
      if (bus_off_) break;
    }
  }
  for (int k = 0; k < node_count_; ++k) nodes_[static_cast<std::size_t>(k)]->on_time(now, *this);
}

void VirtualBus::pump() {
  std::lock_guard<std::mutex> lock(mutex_);
  pump_locked(time_.now());
}

double VirtualBus::next_event() const {
  std::lock_guard<std::mutex> lock(mutex_);
  const int i = pick_locked();
  return i < 0 ? std::numeric_limits<double>::infinity() : end_of_locked(i);
}

BusStats VirtualBus::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

}  // namespace armop::hardware
