#pragma once
// Abusive HTTP clients against one `armop serve` on loopback, for the abuse tests and
// armop-abuse-bench: N raw sockets driven by one thread, each re-opened whenever the server closes
// it, so that the pressure stays on for as long as the object lives.
//   Slowloris        sends a request head one byte at a time and never finishes it
//   SilentStreams    opens the live stream (GET /api/events) and never reads a byte of it
//   IdleConnections  connects and sends nothing
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstddef>
#include <string>
#include <thread>
#include <vector>

namespace armop::test {

enum class Abuse { Slowloris, SilentStreams, IdleConnections };

inline const char* to_string(Abuse a) {
  switch (a) {
    case Abuse::Slowloris:
      return "slowloris";
    case Abuse::SilentStreams:
      return "never-reading streams";
    case Abuse::IdleConnections:
      return "idle connections";
  }
  return "?";
}

/// Raises this process's soft descriptor limit so that `n` sockets fit; false if they cannot.
inline bool allow_descriptors(std::size_t n) {
  rlimit r{};
  if (getrlimit(RLIMIT_NOFILE, &r) != 0) return false;
  const rlim_t want = static_cast<rlim_t>(n + 256);
  if (r.rlim_cur >= want) return true;
  if (r.rlim_max < want) return false;
  r.rlim_cur = want;
  return setrlimit(RLIMIT_NOFILE, &r) == 0;
}

/// A blocking TCP connection to 127.0.0.1:port, -1 on failure; `rcvbuf` > 0 sets SO_RCVBUF first.
inline int connect_loopback(int port, int rcvbuf = 0) {
  const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return -1;
  if (rcvbuf > 0) setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    close(fd);
    return -1;
  }
  return fd;
}

/// Sends what it can of `bytes` (the server may answer and close before all of a huge request is
/// in), optionally shuts the sending side, then reads until the server closes (at most
/// `timeout_s` per read, only against a server that never answers) and closes `fd`.
inline std::string exchange_raw(int fd, const std::string& bytes, bool shut_write = false,
                                int timeout_s = 60) {
  std::size_t off = 0;
  while (off < bytes.size()) {
    const ssize_t n = send(fd, bytes.data() + off, bytes.size() - off, MSG_NOSIGNAL);
    if (n <= 0) break;
    off += static_cast<std::size_t>(n);
  }
  if (shut_write) shutdown(fd, SHUT_WR);
  timeval tv{timeout_s, 0};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  std::string got;
  char buf[4096];
  for (ssize_t n; (n = recv(fd, buf, sizeof buf, 0)) > 0;) {
    got.append(buf, static_cast<std::size_t>(n));
  }
  close(fd);
  return got;
}

class AbusiveClients {
 public:
  /// `token` authorises the streams (SilentStreams); the others send none.
  AbusiveClients(int port, Abuse kind, int n, std::string token = "")
      : port_(port), kind_(kind), socks_(static_cast<std::size_t>(n), -1), sent_(socks_.size(), 0) {
    const std::string host = "Host: 127.0.0.1:" + std::to_string(port) + "\r\n";
    if (kind == Abuse::SilentStreams) {
      request_ = "GET /api/events HTTP/1.1\r\n" + host + "Authorization: Bearer " + token +
                 "\r\nAccept: text/event-stream\r\n\r\n";
    } else if (kind == Abuse::Slowloris) {
      request_ = "GET /api/status HTTP/1.1\r\n" + host + "X-Slow: ";
    }
    thread_ = std::thread([this] { loop(); });
  }
  AbusiveClients(const AbusiveClients&) = delete;
  AbusiveClients& operator=(const AbusiveClients&) = delete;
  ~AbusiveClients() {
    stop_ = true;
    thread_.join();
    for (int fd : socks_) {
      if (fd >= 0) close(fd);
    }
  }

  /// Sockets open now.
  int open() const { return open_.load(); }
  /// Connections made so far (the first round and every re-open).
  std::size_t connects() const { return connects_.load(); }
  /// Connections the server closed (each is re-opened).
  std::size_t closed_by_server() const { return closed_by_server_.load(); }
  /// Connections that could not be made (refused, or no descriptor).
  std::size_t failed_connects() const { return failed_.load(); }
  Abuse kind() const { return kind_; }

 private:
  int connect_one() {
    // Streams get a small receive window: the server's writes back up sooner, as with a stalled
    // client.
    const int fd = connect_loopback(port_, kind_ == Abuse::SilentStreams ? 4096 : 0);
    if (fd < 0) return -1;
    fcntl(fd, F_SETFL, fcntl(fd, F_GETFL, 0) | O_NONBLOCK);
    if (kind_ == Abuse::SilentStreams) {
      [[maybe_unused]] auto n = send(fd, request_.data(), request_.size(), MSG_NOSIGNAL);
    }
    return fd;
  }

  void reopen(std::size_t i) {
    if (socks_[i] >= 0) {
      close(socks_[i]);
      --open_;
    }
    socks_[i] = connect_one();
    sent_[i] = 0;
    if (socks_[i] >= 0) {
      ++open_;
      ++connects_;
    } else {
      ++failed_;
    }
  }

  void loop() {
    using namespace std::chrono_literals;
    for (std::size_t i = 0; i < socks_.size() && !stop_; ++i) reopen(i);
    std::vector<pollfd> fds(socks_.size());
    auto next_byte = std::chrono::steady_clock::now();
    while (!stop_) {
      for (std::size_t i = 0; i < socks_.size(); ++i) {
        fds[i] = {socks_[i], static_cast<short>(POLLRDHUP), 0};
      }
      poll(fds.data(), fds.size(), 50);
      for (std::size_t i = 0; i < socks_.size() && !stop_; ++i) {
        if (socks_[i] < 0) {
          reopen(i);
          continue;
        }
        if (fds[i].revents & (POLLRDHUP | POLLHUP | POLLERR)) {
          ++closed_by_server_;
          reopen(i);
        }
      }
      // Slowloris: one more byte of the head on every socket, five times a second; the head
      // never ends (after the request line it is one header that keeps growing).
      if (kind_ == Abuse::Slowloris && std::chrono::steady_clock::now() >= next_byte) {
        next_byte += 200ms;
        for (std::size_t i = 0; i < socks_.size(); ++i) {
          if (socks_[i] < 0) continue;
          const char c = sent_[i] < request_.size() ? request_[sent_[i]] : 'x';
          if (send(socks_[i], &c, 1, MSG_NOSIGNAL) == 1) ++sent_[i];
        }
      }
    }
  }

  int port_;
  Abuse kind_;
  std::string request_;
  std::vector<int> socks_;
  std::vector<std::size_t> sent_;
  std::atomic<bool> stop_{false};
  std::atomic<int> open_{0};
  std::atomic<std::size_t> connects_{0}, closed_by_server_{0}, failed_{0};
  std::thread thread_;
};

}  // namespace armop::test
