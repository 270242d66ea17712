#pragma once
// CAN frames and the one small interface every CAN transport implements (SocketCAN, socketcand
// over TCP, the in-process virtual bus). Frames carry Linux's id flags (CAN_EFF/RTR/ERR_FLAG), so
// an error frame looks the same whichever transport brought it. Wire time of a frame at a bitrate
// is computed bit-exactly (bit stuffing over the real CRC), which the virtual bus uses to model
// the bus and the benchmarks use as the I/O floor.
#include <array>
#include <cstdint>
#include <string>

namespace armop::hardware {

/// Linux's can_id flags (linux/can.h), kept so that frames map 1:1 to struct can_frame.
inline constexpr std::uint32_t kCanEffFlag = 0x80000000U;  ///< 29-bit identifier
inline constexpr std::uint32_t kCanRtrFlag = 0x40000000U;  ///< remote transmission request
inline constexpr std::uint32_t kCanErrFlag = 0x20000000U;  ///< error frame (class in the id)
inline constexpr std::uint32_t kCanSffMask = 0x000007FFU;
inline constexpr std::uint32_t kCanEffMask = 0x1FFFFFFFU;

struct CanFrame {
  std::uint32_t id = 0;  ///< identifier with the flags above
  std::uint8_t dlc = 0;  ///< 0..8
  std::array<std::uint8_t, 8> data{};
  double t = 0.0;  ///< receive time on the transport's clock [s] (0 for frames to send)

  bool is_error() const { return (id & kCanErrFlag) != 0; }
  bool is_extended() const { return (id & kCanEffFlag) != 0; }
  /// The identifier without flags.
  std::uint32_t ident() const { return id & (is_extended() ? kCanEffMask : kCanSffMask); }
};

bool operator==(const CanFrame& a, const CanFrame& b);  ///< id, dlc and the first dlc bytes

/// Bits a data frame occupies on the wire: SOF to the end of the intermission, with the stuff
/// bits its actual content needs (standard: 47 + 8 dlc + stuffing, at most 135 for dlc 8).
int frame_wire_bits(const CanFrame& f);
/// frame_wire_bits / bitrate [s]. Throws Error{InvalidRequest} unless bitrate > 0.
double frame_wire_time(const CanFrame& f, int bitrate);

/// What an error frame says (linux/can/error.h classes), decoded.
struct CanBusError {
  bool bus_off = false;
  bool error_passive = false;  ///< rx or tx error counter >= 128
  bool error_warning = false;  ///< counter >= 96
  bool lost_arbitration = false;
  bool bus_error = false;     ///< protocol violation (stuff, form, CRC, ...)
  bool no_ack = false;        ///< nobody acknowledged our frame
  bool tx_timeout = false;
  bool restarted = false;     ///< the controller left bus-off
  bool active_again = false;  ///< back to error-active
};
/// Decodes an error frame (f.is_error()); all false for a data frame.
CanBusError decode_error_frame(const CanFrame& f);
/// The error frame the kernel sends for bus-off / error-passive (for emulators and tests).
CanFrame bus_off_frame();
CanFrame error_passive_frame();
/// "bus-off", "error-passive (rx)", ... in words, for logs and faults.
std::string describe(const CanBusError& e);

/// CLOCK_MONOTONIC [s], the clock of the OS-backed transports.
double monotonic_seconds();
/// Sleeps until CLOCK_MONOTONIC reaches `t` [s] (absolute; restarts after signals).
void sleep_until_monotonic(double t);

enum class CanStatus {
  Ok,
  Timeout,  ///< nothing arrived in time
  BusOff,   ///< the controller is bus-off: nothing can be sent
  Closed,   ///< the transport was closed (peer went away)
  IoError,  ///< the OS refused (see last_error())
};
const char* to_string(CanStatus s);

/// One CAN bus as seen by one host. send() never blocks (a full queue is IoError); receive()
/// waits at most `timeout` for a data or error frame. Implementations state their thread safety.
class CanTransport {
 public:
  virtual ~CanTransport() = default;
  [[nodiscard]] virtual CanStatus send(const CanFrame& f) = 0;
  /// The next frame (data or error frame, stamped in out.t). timeout [s] >= 0; 0 polls.
  [[nodiscard]] virtual CanStatus receive(CanFrame& out, double timeout) = 0;
  /// Monotonic time of this transport's clock [s] (the virtual bus may run on simulated time).
  virtual double now() const = 0;
  /// Sleeps on the transport's clock until `t` [s] (simulated time jumps).
  virtual void sleep_until(double t) = 0;
  /// The bus bitrate when known [bit/s], else 0.
  virtual int bitrate() const = 0;
  /// e.g. "socketcan:can0"; stable for the transport's life.
  virtual const std::string& name() const = 0;
  /// What the last failing call met (OS error text), "" otherwise.
  virtual const std::string& last_error() const = 0;
};

}  // namespace armop::hardware
