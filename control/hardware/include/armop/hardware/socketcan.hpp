#pragma once
// SocketCAN: a raw PF_CAN socket bound to an interface by name (can0, vcan0, ...), non-blocking
// with poll() timeouts, receive filters for the PowerCube answer ids, error frames enabled
// (bus-off, error-passive, lost arbitration arrive as error frames and are decoded by the
// driver). The bitrate is set through libsocketcan when the process may (CAP_NET_ADMIN, a real
// CAN interface); otherwise the `ip link` line to run is said in bitrate_note().
#include <string>

#include "armop/hardware/can.hpp"

namespace armop::hardware {

/// True when this kernel offers PF_CAN raw sockets (socket() does not fail with EAFNOSUPPORT).
bool socketcan_available();

class SocketCanTransport final : public CanTransport {
 public:
  /// Opens `interface`. Filters: the answer ids 0x0A1..0x0BF and the state messages 0x061..0x07F
  /// (and error frames); `accept_all` takes every frame (tools, the emulator side). `bitrate` > 0
  /// asks libsocketcan to configure the interface. Throws armop::Error(Io, "backend") naming the
  /// failing call (PF_CAN unavailable, no such interface, ...).
  SocketCanTransport(const std::string& interface, int bitrate, bool accept_all = false);
  ~SocketCanTransport() override;

  /// Thread-safe (the kernel serialises writes on one socket).
  [[nodiscard]] CanStatus send(const CanFrame& f) override;
  [[nodiscard]] CanStatus receive(CanFrame& out, double timeout) override;
  double now() const override;
  void sleep_until(double t) override;
  int bitrate() const override { return bitrate_; }
  const std::string& name() const override { return name_; }
  const std::string& last_error() const override { return error_; }
  /// What happened to the bitrate: "set to 250000 bit/s", or why not and the line to run.
  const std::string& bitrate_note() const { return bitrate_note_; }

 private:
  int fd_ = -1;
  int bitrate_;
  std::string name_, error_, bitrate_note_;
};

}  // namespace armop::hardware
