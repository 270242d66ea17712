#include "armop/hardware/socketcand.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <vector>

#include "armop/model/error.hpp"

namespace armop::hardware {
namespace {

// Formats the id word: 3 hex digits for standard ids, 8 with flags for the rest.
int put_id(char* p, const CanFrame& f) {
  if (!f.is_extended() && !f.is_error()) return std::sprintf(p, "%03X", f.id & kCanSffMask);
  return std::sprintf(p, "%08X", f.is_error() ? (f.id & (kCanErrFlag | kCanEffMask)) : (f.id & kCanEffMask));
}

bool hex_word(std::string_view w, std::uint32_t& out) {
  if (w.empty() || w.size() > 8) return false;
  const auto r = std::from_chars(w.data(), w.data() + w.size(), out, 16);
  return r.ec == std::errc() && r.ptr == w.data() + w.size();
}

std::vector<std::string_view> words(std::string_view s) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && s[i] == ' ') ++i;
    const std::size_t j = s.find(' ', i);
    if (i < s.size()) out.push_back(s.substr(i, j == std::string_view::npos ? s.size() - i : j - i));
    if (j == std::string_view::npos) break;
    i = j;
  }
  return out;
}

bool write_all(int fd, const char* p, std::size_t n) {
  while (n > 0) {
    const ssize_t w = ::send(fd, p, n, MSG_NOSIGNAL);
    if (w < 0) {
      if (errno == EINTR) continue;
      if (errno == EAGAIN || errno == EWOULDBLOCK) {
        pollfd pfd{fd, POLLOUT, 0};
        if (::poll(&pfd, 1, 100) <= 0) return false;
        continue;
      }
      return false;
    }
    p += w;
    n -= static_cast<std::size_t>(w);
  }
  return true;
}

}  // namespace

std::string socketcand_send_line(const CanFrame& f) {
  char buf[64];
  int n = std::sprintf(buf, "< send ");
  n += put_id(buf + n, f);
  n += std::sprintf(buf + n, " %d", f.dlc);
  for (int i = 0; i < f.dlc && i < 8; ++i) n += std::sprintf(buf + n, " %02X", f.data[static_cast<std::size_t>(i)]);
  std::sprintf(buf + n, " >");
  return buf;
}

std::string socketcand_frame_line(const CanFrame& f, double t) {
  char buf[96];
  int n = std::sprintf(buf, "< frame ");
  n += put_id(buf + n, f);
  const double sec = std::floor(std::max(t, 0.0));
  n += std::sprintf(buf + n, " %.0f.%06ld", sec, static_cast<long>((t - sec) * 1e6));
  for (int i = 0; i < f.dlc && i < 8; ++i) n += std::sprintf(buf + n, " %02X", f.data[static_cast<std::size_t>(i)]);
  std::sprintf(buf + n, " >");
  return buf;
}

std::optional<CanFrame> parse_socketcand_frame(std::string_view body, bool with_time) {
  const std::vector<std::string_view> w = words(body);
  if (w.size() < 2) return std::nullopt;
  CanFrame f;
  std::uint32_t id = 0;
  if (!hex_word(w[0], id)) return std::nullopt;
  if (w[0].size() > 3 || id > kCanSffMask) {
    if ((id & kCanErrFlag) != 0) {
      // An error frame's id is the flag and the error class (linux/can/error.h), as written by
      // socketcand and socketcand_frame_line: the EFF and RTR flags on it would be a frame no
      // transport can carry (found by tests/fuzz/socketcand_fuzz).
      if ((id & ~(kCanErrFlag | kCanEffMask)) != 0) return std::nullopt;
      f.id = id;
    } else {
      if (id > kCanEffMask) return std::nullopt;
      f.id = id | kCanEffFlag;
    }
  } else {
    f.id = id;
  }
  std::size_t first = 1;
  if (with_time) {
    double t = 0.0;
    const auto r = std::from_chars(w[1].data(), w[1].data() + w[1].size(), t);
    if (r.ec != std::errc() || r.ptr != w[1].data() + w[1].size()) return std::nullopt;
    first = 2;
    if (w.size() - first > 8) return std::nullopt;
    f.dlc = static_cast<std::uint8_t>(w.size() - first);
  } else {
    std::uint32_t dlc = 0;
    if (!hex_word(w[1], dlc) || dlc > 8) return std::nullopt;
    f.dlc = static_cast<std::uint8_t>(dlc);
    first = 2;
    if (w.size() - first != dlc) return std::nullopt;
  }
  for (std::size_t i = first; i < w.size(); ++i) {
    std::uint32_t b = 0;
    if (w[i].size() != 2 || !hex_word(w[i], b)) return std::nullopt;
    f.data[i - first] = static_cast<std::uint8_t>(b);
  }
  return f;
}

std::optional<std::string> SocketcandReader::next() {
  while (true) {
    const std::size_t open = buf_.find('<');
    if (open == std::string::npos) {
      buf_.clear();
      return std::nullopt;
    }
    const std::size_t close = buf_.find('>', open);
    if (close == std::string::npos) {
      if (open > 0) buf_.erase(0, open);
      // A peer that never closes its element must not grow the buffer without end: what it sent
      // cannot be a frame; the stream picks up again at the next '<'.
      if (buf_.size() > kMaxBuffered) buf_.clear();
      return std::nullopt;
    }
    if (close - open > kMaxBuffered) {  // likewise an element no frame could be
      buf_.erase(0, close + 1);
      continue;
    }
    std::string body = buf_.substr(open + 1, close - open - 1);
    buf_.erase(0, close + 1);
    const std::size_t a = body.find_first_not_of(' ');
    const std::size_t b = body.find_last_not_of(' ');
    return a == std::string::npos ? std::string() : body.substr(a, b - a + 1);
  }
}

// --- client ---

SocketcandClient::SocketcandClient(const std::string& host, int port, const std::string& interface,
                                   int bitrate, double connect_timeout)
    : bitrate_(bitrate), name_("socketcand:" + host + ":" + std::to_string(port) + ":" + interface) {
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* res = nullptr;
  const std::string port_s = std::to_string(port);
  if (const int rc = ::getaddrinfo(host.c_str(), port_s.c_str(), &hints, &res); rc != 0) {
    throw Error(ErrorKind::Io, "backend", name_ + ": cannot resolve " + host + ": " + gai_strerror(rc));
  }
  std::string why = "no address";
  for (addrinfo* a = res; a != nullptr; a = a->ai_next) {
    const int fd = ::socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC, a->ai_protocol);
    if (fd < 0) continue;
    if (::connect(fd, a->ai_addr, a->ai_addrlen) == 0) {
      fd_ = fd;
      break;
    }
    why = std::strerror(errno);
    ::close(fd);
  }
  ::freeaddrinfo(res);
  if (fd_ < 0) throw Error(ErrorKind::Io, "backend", name_ + ": cannot connect: " + why);
  const int one = 1;
  ::setsockopt(fd_, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  ::fcntl(fd_, F_SETFL, ::fcntl(fd_, F_GETFL) | O_NONBLOCK);
  line_.reserve(128);
  try {
    const std::string hi = expect_element(connect_timeout);
    if (hi != "hi") throw Error(ErrorKind::Io, "backend", name_ + ": expected the greeting < hi >, got < " + hi + " >");
    const std::string open = "< open " + interface + " >";
    if (!write_all(fd_, open.data(), open.size())) throw Error(ErrorKind::Io, "backend", name_ + ": write failed");
    const std::string ok = expect_element(connect_timeout);
    if (ok != "ok") throw Error(ErrorKind::Io, "backend", name_ + ": the server refused '" + interface + "': < " + ok + " >");
    const std::string raw = "< rawmode >";
    if (!write_all(fd_, raw.data(), raw.size())) throw Error(ErrorKind::Io, "backend", name_ + ": write failed");
    const std::string ok2 = expect_element(connect_timeout);
    if (ok2 != "ok") throw Error(ErrorKind::Io, "backend", name_ + ": rawmode refused: < " + ok2 + " >");
  } catch (...) {
    ::close(fd_);
    fd_ = -1;
    throw;
  }
}

SocketcandClient::~SocketcandClient() {
  if (fd_ >= 0) ::close(fd_);
}

std::string SocketcandClient::expect_element(double timeout) {
  const double deadline = monotonic_seconds() + timeout;
  for (;;) {
    if (auto e = reader_.next()) return *e;
    if (closed_) throw Error(ErrorKind::Io, "backend", name_ + ": the server closed the connection");
    const double left = deadline - monotonic_seconds();
    if (left <= 0.0) throw Error(ErrorKind::Io, "backend", name_ + ": no answer from the server");
    (void)read_some(left);
  }
}

bool SocketcandClient::read_some(double timeout) {
  pollfd pfd{fd_, POLLIN, 0};
  const int ms = static_cast<int>(std::ceil(std::max(timeout, 0.0) * 1e3));
  // poll() has ms resolution; sub-ms waits use ppoll.
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(std::max(timeout, 0.0));
  ts.tv_nsec = static_cast<long>((std::max(timeout, 0.0) - static_cast<double>(ts.tv_sec)) * 1e9);
  (void)ms;
  const int r = ::ppoll(&pfd, 1, &ts, nullptr);
  if (r <= 0) return false;
  char buf[4096];
  const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
  if (n == 0) {
    closed_ = true;
    return false;
  }
  if (n < 0) {
    if (errno != EAGAIN && errno != EINTR) {
      error_ = std::strerror(errno);
      closed_ = true;
    }
    return false;
  }
  reader_.feed(buf, static_cast<std::size_t>(n));
  return true;
}

CanStatus SocketcandClient::send(const CanFrame& f) {
  if (f.is_error() || f.dlc > 8) return CanStatus::IoError;
  char buf[64];
  int n = std::sprintf(buf, "< send ");
  n += put_id(buf + n, f);
  n += std::sprintf(buf + n, " %d", f.dlc);
  for (int i = 0; i < f.dlc; ++i) n += std::sprintf(buf + n, " %02X", f.data[static_cast<std::size_t>(i)]);
  n += std::sprintf(buf + n, " >");
  std::lock_guard<std::mutex> lock(write_mutex_);
  if (closed_) return CanStatus::Closed;
  if (!write_all(fd_, buf, static_cast<std::size_t>(n))) {
    error_ = std::strerror(errno);
    return CanStatus::IoError;
  }
  return CanStatus::Ok;
}

CanStatus SocketcandClient::receive(CanFrame& out, double timeout) {
  const double deadline = monotonic_seconds() + std::max(timeout, 0.0);
  for (;;) {
    while (auto e = reader_.next()) {
      if (e->rfind("frame ", 0) == 0) {
        if (auto f = parse_socketcand_frame(std::string_view(*e).substr(6), true)) {
          out = *f;
          out.t = monotonic_seconds();
          return CanStatus::Ok;
        }
      }
      // ok, echo, error elements and malformed lines are not frames: skipped
    }
    if (closed_) return CanStatus::Closed;
    const double left = deadline - monotonic_seconds();
    if (!read_some(std::max(left, 0.0)) && left <= 0.0) return closed_ ? CanStatus::Closed : CanStatus::Timeout;
  }
}

double SocketcandClient::now() const { return monotonic_seconds(); }
void SocketcandClient::sleep_until(double t) { sleep_until_monotonic(t); }

// --- server ---

SocketcandServer::SocketcandServer(CanTransport& bus, const std::string& bind, int port,
                                   std::string interface)
    : bus_(bus), interface_(std::move(interface)) {
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE | AI_NUMERICHOST;
  addrinfo* res = nullptr;
  const std::string port_s = std::to_string(port);
  if (const int rc = ::getaddrinfo(bind.c_str(), port_s.c_str(), &hints, &res); rc != 0) {
    throw Error(ErrorKind::InvalidRequest, "bind", "cannot use address '" + bind + "': " + gai_strerror(rc));
  }
  const int fd = ::socket(res->ai_family, SOCK_STREAM | SOCK_CLOEXEC, 0);
  const int one = 1;
  ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  if (fd < 0 || ::bind(fd, res->ai_addr, res->ai_addrlen) != 0 || ::listen(fd, 4) != 0) {
    const std::string why = std::strerror(errno);
    ::freeaddrinfo(res);
    if (fd >= 0) ::close(fd);
    throw Error(ErrorKind::Io, "port", "cannot listen on " + bind + ":" + port_s + ": " + why);
  }
  ::freeaddrinfo(res);
  sockaddr_storage ss{};
  socklen_t len = sizeof ss;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&ss), &len);
  port_ = ntohs(ss.ss_family == AF_INET6 ? reinterpret_cast<sockaddr_in6*>(&ss)->sin6_port
                                         : reinterpret_cast<sockaddr_in*>(&ss)->sin_port);
  listen_fd_ = fd;
  thread_ = std::thread([this] { serve(); });
}

SocketcandServer::~SocketcandServer() { stop(); }

void SocketcandServer::stop() {
  quit_.store(true);
  if (thread_.joinable()) thread_.join();
  if (listen_fd_ >= 0) {
    ::close(listen_fd_);
    listen_fd_ = -1;
  }
}

void SocketcandServer::serve() {
  while (!quit_.load()) {
    // Between clients the bus still runs (the emulated modules' timers, their watchdogs).
    pollfd pfd{listen_fd_, POLLIN, 0};
    const int r = ::poll(&pfd, 1, 5);
    CanFrame f;
    while (bus_.receive(f, 0.0) == CanStatus::Ok) {
    }
    if (r <= 0) continue;
    const int c = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC);
    if (c < 0) continue;
    ++clients_;
    serve_client(c);
    ::close(c);
  }
}

void SocketcandServer::serve_client(int fd) {
  const int one = 1;
  ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  const char hi[] = "< hi >";
  if (!write_all(fd, hi, sizeof hi - 1)) return;
  SocketcandReader reader;
  bool raw = false, open = false;
  std::string out;
  char buf[4096];
  while (!quit_.load()) {
    // Alternate between the client (not waiting) and the bus (waiting up to 100 us, woken
    // exactly when a frame arrives), so neither direction waits long for the other.
    pollfd pfd{fd, POLLIN, 0};
    const int r = ::poll(&pfd, 1, 0);
    if (r > 0) {
      const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
      if (n <= 0) return;  // the client left
      reader.feed(buf, static_cast<std::size_t>(n));
      while (auto e = reader.next()) {
        std::string reply;
        if (!open && e->rfind("open ", 0) == 0) {
          const std::string name = e->substr(5);
          if (name == interface_) {
            open = true;
            reply = "< ok >";
          } else {
            reply = "< error could not open bus '" + name + "' >";
          }
        } else if (open && *e == "rawmode") {
          raw = true;
          reply = "< ok >";
        } else if (raw && e->rfind("send ", 0) == 0) {
          if (auto f = parse_socketcand_frame(std::string_view(*e).substr(5), false)) {
            (void)bus_.send(*f);  // a refused frame is lost, as on a bus-off controller
          } else {
            reply = "< error malformed frame >";
          }
        } else if (*e == "echo") {
          reply = "< echo >";
        } else {
          reply = "< error unexpected command '" + *e + "' >";
        }
        if (!reply.empty() && !write_all(fd, reply.data(), reply.size())) return;
      }
    }
    out.clear();
    CanFrame f;
    double wait = 100e-6;
    while (bus_.receive(f, wait) == CanStatus::Ok) {
      if (raw) out += socketcand_frame_line(f, f.t);
      wait = 0.0;
    }
    if (!out.empty() && !write_all(fd, out.data(), out.size())) return;
  }
}

}  // namespace armop::hardware
