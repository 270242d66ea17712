#pragma once
// socketcand: CAN over one TCP connection in ASCII (rawmode). The server greets "< hi >"; the
// client opens a bus "< open can0 >" -> "< ok >", switches to "< rawmode >" -> "< ok >"; then
// frames travel as "< send 0E1 6 0B 12 00 00 80 3F >" (client -> server: id hex, dlc, bytes) and
// "< frame 0A1 1700000000.000123 0B 12 00 00 80 3F 00 00 >" (server -> client: id, time, bytes).
// Standard ids have 3 hex digits, extended (and error frames, CAN_ERR_FLAG in the id) 8.
//
// SocketcandClient is a CanTransport to a socketcand on another machine (or armop emulate);
// SocketcandServer serves one CanTransport (a virtual bus port) to TCP clients, one at a time.
#include <atomic>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <thread>

#include "armop/hardware/can.hpp"

namespace armop::hardware {

/// "< send 0E1 6 0B 12 00 00 80 3F >".
std::string socketcand_send_line(const CanFrame& f);
/// "< frame 0A1 12.000123 0B ... >" with the time `t` [s].
std::string socketcand_frame_line(const CanFrame& f, double t);
/// Parses the inside of "< frame ... >" or "< send ... >" (the words after the command).
/// nullopt when malformed. `with_time`: frame (time word) or send (dlc word).
std::optional<CanFrame> parse_socketcand_frame(std::string_view body, bool with_time);

/// Splits complete "< ... >" elements off the front of a byte stream.
class SocketcandReader {
 public:
  /// The longest element kept (a frame line is under 80 bytes; greetings and errors are short):
  /// an element that grows beyond it is dropped, so a misbehaving peer cannot grow the buffer.
  static constexpr std::size_t kMaxBuffered = 4096;
  void feed(const char* data, std::size_t n) { buf_.append(data, n); }
  /// The next element's body (between "< " and " >"), trimmed; nullopt when none is complete.
  /// Once it returns nullopt, buffered() <= kMaxBuffered.
  std::optional<std::string> next();
  std::size_t buffered() const { return buf_.size(); }

 private:
  std::string buf_;
};

class SocketcandClient final : public CanTransport {
 public:
  /// Connects and enters rawmode on `interface`; throws armop::Error(Io, "backend") with what
  /// failed (connection refused, unexpected greeting, the server refused the interface).
  /// `bitrate` is what the remote bus runs at (socketcand does not say) [bit/s].
  SocketcandClient(const std::string& host, int port, const std::string& interface, int bitrate,
                   double connect_timeout = 2.0);
  ~SocketcandClient() override;

  /// Thread-safe (one writer lock).
  [[nodiscard]] CanStatus send(const CanFrame& f) override;
  /// One reader thread.
  [[nodiscard]] CanStatus receive(CanFrame& out, double timeout) override;
  double now() const override;
  void sleep_until(double t) override;
  int bitrate() const override { return bitrate_; }
  const std::string& name() const override { return name_; }
  const std::string& last_error() const override { return error_; }

 private:
  bool read_some(double timeout);  // false on timeout; closed_ set on EOF
  std::string expect_element(double timeout);

  int fd_ = -1;
  int bitrate_;
  std::string name_, error_;
  SocketcandReader reader_;
  std::mutex write_mutex_;
  std::string line_;  // send buffer (reserved once)
  bool closed_ = false;
};

/// Serves `bus` (e.g. a virtual bus port) on TCP: frames the client sends go to the bus, frames
/// on the bus go to the client. One client at a time; a new one waits for the previous to leave.
class SocketcandServer {
 public:
  /// Binds `bind`:`port` (port 0: any free port) and starts the serving thread. `interfaces`:
  /// the bus names a client may open. Throws armop::Error(Io) if the address cannot be bound.
  SocketcandServer(CanTransport& bus, const std::string& bind, int port, std::string interface);
  ~SocketcandServer();
  int port() const { return port_; }
  /// Clients served so far.
  int clients() const { return clients_.load(); }
  void stop();

 private:
  void serve();
  void serve_client(int fd);

  CanTransport& bus_;
  std::string interface_;
  int listen_fd_ = -1;
  int port_ = 0;
  std::atomic<bool> quit_{false};
  std::atomic<int> clients_{0};
  std::thread thread_;
};

}  // namespace armop::hardware
