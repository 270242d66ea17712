// ConnectionGate (connection_gate.hpp): a poll() loop that holds connections until their request
// is complete, three fixed pools that run httplib's request processing on complete requests, and
// an httplib::Stream over the gate's buffered bytes and the socket.
#include "connection_gate.hpp"

#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>

#include "http_policy.hpp"

namespace armop::http {

namespace {

using Clock = std::chrono::steady_clock;

/// httplib::Server's protected per-request processing and listening-socket flag, reached through
/// a derived class's member pointers (the server object itself stays a plain httplib::Server).
struct ServerAccess : httplib::Server {
  static bool process(httplib::Server& s, httplib::Stream& strm, bool close_connection,
                      bool& connection_closed) {
    return (s.*(&ServerAccess::process_request))(strm, close_connection, connection_closed,
                                                 nullptr);
  }
  /// httplib ends chunked answers (the event stream) once this is INVALID_SOCKET.
  static void set_socket(httplib::Server& s, socket_t fd) { (s.*(&ServerAccess::svr_sock_)) = fd; }
};

thread_local bool tl_close_after_response = false;

bool iequals_prefix(std::string_view line, std::string_view name) {
  if (line.size() < name.size()) return false;
  for (std::size_t i = 0; i < name.size(); ++i) {
    if (std::tolower(static_cast<unsigned char>(line[i])) != name[i]) return false;
  }
  return true;
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

int ms_until(Clock::time_point deadline) {
  const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
  return static_cast<int>(std::clamp<std::int64_t>(left.count(), 0, 60000));
}

/// A short answer written by the gate itself (timeouts, limits): best effort, never blocks.
void answer_and_close(int fd, int status, const char* reason, std::string_view kind,
                      std::string_view message) {
  const std::string body = error_body(message, kind, "");
  std::string out = "HTTP/1.1 " + std::to_string(status) + " " + reason +
                    "\r\nContent-Type: application/json\r\nConnection: close\r\nContent-Length: " +
                    std::to_string(body.size()) + "\r\n\r\n" + body;
  [[maybe_unused]] const ssize_t n = send(fd, out.data(), out.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
  close(fd);
}

}  // namespace

Lane lane_of(std::string_view line) {
  const auto sp1 = line.find(' ');
  if (sp1 == std::string_view::npos) return Lane::General;
  const std::string_view method = line.substr(0, sp1);
  std::string_view target = line.substr(sp1 + 1);
  target = target.substr(0, target.find(' '));
  target = target.substr(0, target.find('?'));
  if (method == "GET" && target == "/api/events") return Lane::Stream;
  if (method != "POST") return Lane::General;
  if (target == "/api/stop") return Lane::Stop;
  constexpr std::string_view runs = "/api/runs/", stop = "/stop";
  if (target.size() > runs.size() + stop.size() && target.substr(0, runs.size()) == runs &&
      target.substr(target.size() - stop.size()) == stop) {
    const std::string_view id = target.substr(runs.size(), target.size() - runs.size() - stop.size());
    if (id.find('/') == std::string_view::npos) return Lane::Stop;
  }
  return Lane::General;
}

HeadScan scan_head(std::string_view buf, std::size_t max_head_bytes,
                   std::size_t max_buffered_body) {
  HeadScan s;
  const auto first_nl = buf.find('\n');
  if (first_nl == std::string_view::npos) {
    s.too_large = buf.size() > max_head_bytes;
    return s;
  }
  const std::string_view request_line = buf.substr(0, first_nl + 1);
  // "METHOD SP target SP HTTP/1.x CRLF"; anything else is httplib's to refuse (400), now.
  const auto sp1 = request_line.find(' ');
  const auto sp2 = sp1 == std::string_view::npos ? sp1 : request_line.find(' ', sp1 + 1);
  if (request_line.size() < 2 || request_line[request_line.size() - 2] != '\r' ||
      sp2 == std::string_view::npos ||
      request_line.substr(sp2 + 1, 7) != "HTTP/1.") {
    s.complete = true;
    s.malformed = true;
    return s;
  }
  // The head ends at the first line that is exactly CRLF (httplib skips lines without CR).
  const auto end = buf.find("\n\r\n", first_nl);
  if (end == std::string_view::npos) {
    s.too_large = buf.size() > max_head_bytes;
    return s;
  }
  const std::size_t head_bytes = end + 3;
  if (head_bytes > max_head_bytes) {
    s.too_large = true;
    return s;
  }
  s.lane = lane_of(request_line.substr(0, request_line.size() - 2));
  std::size_t body = 0;
  std::size_t pos = first_nl + 1;
  while (pos < end + 1) {
    const auto nl = buf.find('\n', pos);
    const std::string_view line = buf.substr(pos, nl - pos);
    pos = nl + 1;
    if (iequals_prefix(line, "content-length:")) {
      const std::string_view v = trim(line.substr(15));
      const auto r = std::from_chars(v.data(), v.data() + v.size(), body);
      if (v.empty() || r.ec != std::errc() || r.ptr != v.data() + v.size()) s.streamed_body = true;
    } else if (iequals_prefix(line, "transfer-encoding:")) {
      s.streamed_body = true;
    } else if (iequals_prefix(line, "expect:")) {
      s.streamed_body = true;  // the client waits for httplib's "100 Continue"
    }
  }
  if (body > max_buffered_body) s.streamed_body = true;
  // A Stop is only served by its own pool when nothing of it is left to wait for.
  if (s.streamed_body && s.lane == Lane::Stop) s.lane = Lane::General;
  s.request_bytes = s.streamed_body ? 0 : head_bytes + body;
  s.complete = s.streamed_body || buf.size() >= s.request_bytes;
  return s;
}

int listen_socket(const std::string& host, int port, int& bound_port) {
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE;
  addrinfo* found = nullptr;
  const std::string service = std::to_string(port);
  if (getaddrinfo(host.c_str(), service.c_str(), &hints, &found) != 0 || found == nullptr) {
    errno = 0;
    return -1;
  }
  int fd = -1;
  int err = 0;
  for (addrinfo* a = found; a != nullptr && fd < 0; a = a->ai_next) {
    fd = socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC | SOCK_NONBLOCK, a->ai_protocol);
    if (fd < 0) {
      err = errno;
      continue;
    }
    const int yes = 1;
    setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
    if (bind(fd, a->ai_addr, a->ai_addrlen) != 0 || listen(fd, SOMAXCONN) != 0) {
      err = errno;
      close(fd);
      fd = -1;
    }
  }
  freeaddrinfo(found);
  if (fd < 0) {
    errno = err;
    return -1;
  }
  sockaddr_storage addr{};
  socklen_t len = sizeof addr;
  getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len);
  bound_port = addr.ss_family == AF_INET6
                   ? ntohs(reinterpret_cast<const sockaddr_in6*>(&addr)->sin6_port)
                   : ntohs(reinterpret_cast<const sockaddr_in*>(&addr)->sin_port);
  return fd;
}

void ConnectionGate::close_after_response() { tl_close_after_response = true; }

namespace {

struct Conn {
  int fd = -1;
  std::string buf;       ///< bytes received and not yet consumed by httplib
  std::size_t off = 0;   ///< consumed prefix of buf
  Clock::time_point since;     ///< when it started waiting for this request
  Clock::time_point deadline;  ///< when the gate gives up on this request
  std::size_t requests = 0;
  HeadScan head;

  std::string_view unread() const { return std::string_view(buf).substr(off); }
  void compact() {
    if (off == 0) return;
    buf.erase(0, off);
    off = 0;
  }
  ~Conn() {
    if (fd >= 0) close(fd);
  }
};

using ConnPtr = std::unique_ptr<Conn>;

}  // namespace

struct ConnectionGate::Poller {
  struct Pool {
    std::mutex mutex;
    std::condition_variable cv;
    std::deque<ConnPtr> jobs;
    std::vector<std::thread> threads;
    std::size_t assigned = 0;  ///< queued + being served
    bool stopping = false;
  };

  httplib::Server& server;
  GateOptions o;
  int listen_fd;
  int wake_fd;  ///< the gate's poll wakes on it: a connection came back, or stop()
  int stop_fd;  ///< readable forever once stopping: every pool wait ends at once
  int spare_fd = -1;  ///< kept open so that an fd can be freed when accept() hits EMFILE
  std::atomic<bool> stopping{false};
  Pool pools[3];  // indexed by Lane

  std::mutex back_mutex;
  std::vector<ConnPtr> back;  ///< connections the pools handed back (keep-alive)

  std::atomic<std::size_t> open{0}, head_timeouts{0}, evicted{0}, refused{0};

  Poller(httplib::Server& s, int fd, GateOptions opts)
      : server(s),
        o(opts),
        listen_fd(fd),
        wake_fd(eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC)),
        stop_fd(eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC)),
        spare_fd(::open("/dev/null", O_RDONLY | O_CLOEXEC)) {
    ServerAccess::set_socket(server, listen_fd);
    const std::size_t sizes[3] = {std::max<std::size_t>(o.stop_threads, 1),
                                  std::max<std::size_t>(o.stream_threads, 1),
                                  std::max<std::size_t>(o.general_threads, 1)};
    for (int lane = 0; lane < 3; ++lane) {
      for (std::size_t i = 0; i < sizes[lane]; ++i) {
        pools[lane].threads.emplace_back([this, lane] { worker(pools[lane]); });
      }
    }
  }
  ~Poller() {
    shutdown_pools();
    if (listen_fd >= 0) close(listen_fd);
    close(wake_fd);
    close(stop_fd);
    if (spare_fd >= 0) close(spare_fd);
  }

  void wake() const {
    const std::uint64_t one = 1;
    [[maybe_unused]] const ssize_t n = write(wake_fd, &one, sizeof one);
  }

  void shutdown_pools() {
    for (auto& p : pools) {
      {
        std::lock_guard lock(p.mutex);
        p.stopping = true;
      }
      p.cv.notify_all();
    }
    for (auto& p : pools) {
      for (auto& t : p.threads) {
        if (t.joinable()) t.join();
      }
      std::lock_guard lock(p.mutex);
      p.jobs.clear();
    }
  }

  void drop(ConnPtr& c) {
    c.reset();
    open.fetch_sub(1);
  }

  /// Hands a complete request to its pool (the stream pool only while it has a free thread).
  void dispatch(ConnPtr c) {
    Lane lane = c->head.malformed ? Lane::General : c->head.lane;
    if (lane == Lane::Stream) {
      std::lock_guard lock(pools[1].mutex);
      if (pools[1].assigned >= pools[1].threads.size()) lane = Lane::General;
    }
    Pool& p = pools[static_cast<int>(lane)];
    {
      std::lock_guard lock(p.mutex);
      ++p.assigned;
      p.jobs.push_back(std::move(c));
    }
    p.cv.notify_one();
  }

  void worker(Pool& p) {
    for (;;) {
      ConnPtr c;
      {
        std::unique_lock lock(p.mutex);
        p.cv.wait(lock, [&] { return p.stopping || !p.jobs.empty(); });
        if (p.stopping) return;
        c = std::move(p.jobs.front());
        p.jobs.pop_front();
      }
      const bool keep = serve(*c);
      {
        std::lock_guard lock(p.mutex);
        --p.assigned;
      }
      if (!keep || stopping.load()) {
        drop(c);
        continue;
      }
      {
        std::lock_guard lock(back_mutex);
        back.push_back(std::move(c));
      }
      wake();
    }
  }

  /// One request through httplib; true when the connection stays open for the next one.
  bool serve(Conn& c);

  void run();
  void accept_new(std::vector<ConnPtr>& waiting);
  bool make_room(std::vector<ConnPtr>& waiting);
  /// Reads what arrived; false when the connection is finished (closed, refused, dispatched).
  bool receive(ConnPtr& c);
  bool check(ConnPtr& c);
};

namespace {

/// httplib's view of one request on a gate connection: the gate's buffered bytes first, then the
/// socket, every wait bounded and ended by stop.
class GateStream final : public httplib::Stream {
 public:
  /// `buffered_end`: where in the connection's buffer a wholly buffered request ends (reads stop
  /// there); 0 for a request whose body streams from the socket.
  GateStream(Conn& c, int stop_fd, int read_ms, int write_ms, Clock::time_point read_deadline,
             std::size_t buffered_end)
      : c_(c),
        stop_fd_(stop_fd),
        read_ms_(read_ms),
        write_ms_(write_ms),
        deadline_(read_deadline),
        end_(buffered_end) {}

  bool is_readable() const override {
    if (end_ != 0) return c_.off < end_;
    return c_.off < c_.buf.size() || wait(POLLIN, read_ms_);
  }
  bool is_writable() const override { return !failed_ && wait(POLLOUT, write_ms_); }

  ssize_t read(char* ptr, std::size_t size) override {
    if (end_ != 0) {  // everything of this request is buffered; what follows is the next one's
      const std::size_t n = std::min(size, end_ - std::min(end_, c_.off));
      std::memcpy(ptr, c_.buf.data() + c_.off, n);
      c_.off += n;
      return static_cast<ssize_t>(n);
    }
    if (c_.off >= c_.buf.size()) {
      c_.buf.clear();
      c_.off = 0;
      if (!wait(POLLIN, std::min(read_ms_, ms_until(deadline_)))) return -1;
      char chunk[16384];
      const ssize_t n = recv(c_.fd, chunk, sizeof chunk, 0);
      if (n <= 0) return n == 0 ? 0 : -1;
      c_.buf.assign(chunk, static_cast<std::size_t>(n));
    }
    const std::size_t n = std::min(size, c_.buf.size() - c_.off);
    std::memcpy(ptr, c_.buf.data() + c_.off, n);
    c_.off += n;
    return static_cast<ssize_t>(n);
  }

  ssize_t write(const char* ptr, std::size_t size) override {
    if (failed_) return -1;
    if (!wait(POLLOUT, write_ms_)) {
      failed_ = true;  // a client that does not read is dropped
      return -1;
    }
    const ssize_t n = send(c_.fd, ptr, size, MSG_NOSIGNAL);
    if (n < 0) {
      if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) return 0;
      failed_ = true;
      return -1;
    }
    return n;
  }

  void get_remote_ip_and_port(std::string& ip, int& port) const override {
    address(getpeername, ip, port);
  }
  void get_local_ip_and_port(std::string& ip, int& port) const override {
    address(getsockname, ip, port);
  }
  socket_t socket() const override { return c_.fd; }
  bool failed() const { return failed_; }

 private:
  /// Waits for `events` on the socket, at most `ms`; false on timeout or stop.
  bool wait(short events, int ms) const {
    pollfd fds[2] = {{c_.fd, events, 0}, {stop_fd_, POLLIN, 0}};
    for (;;) {
      const int r = poll(fds, 2, ms);
      if (r < 0 && errno == EINTR) continue;
      if (r <= 0 || (fds[1].revents & POLLIN)) return false;
      return (fds[0].revents & (events | POLLERR | POLLHUP)) != 0;
    }
  }
  void address(int (*get)(int, sockaddr*, socklen_t*), std::string& ip, int& port) const {
    sockaddr_storage addr{};
    socklen_t len = sizeof addr;
    ip.clear();
    port = 0;
    if (get(c_.fd, reinterpret_cast<sockaddr*>(&addr), &len) != 0) return;
    char host[NI_MAXHOST], serv[NI_MAXSERV];
    if (getnameinfo(reinterpret_cast<sockaddr*>(&addr), len, host, sizeof host, serv, sizeof serv,
                    NI_NUMERICHOST | NI_NUMERICSERV) == 0) {
      ip = host;
      port = std::atoi(serv);
    }
  }

  Conn& c_;
  int stop_fd_;
  int read_ms_, write_ms_;
  Clock::time_point deadline_;
  std::size_t end_;
  bool failed_ = false;
};

}  // namespace

bool ConnectionGate::Poller::serve(Conn& c) {
  const auto read_budget = c.head.streamed_body ? o.body_timeout : o.read_timeout;
  const bool buffered = !c.head.streamed_body && !c.head.malformed;
  GateStream strm(c, stop_fd, static_cast<int>(o.read_timeout.count()),
                  static_cast<int>(o.write_timeout.count()), Clock::now() + read_budget,
                  buffered ? c.off + c.head.request_bytes : 0);
  const bool last = c.requests + 1 >= o.keep_alive_max_count || stopping.load();
  bool closed = false;
  tl_close_after_response = false;
  bool ok = false;
  try {
    ok = ServerAccess::process(server, strm, last, closed);
  } catch (...) {
    ok = false;  // httplib catches handler exceptions itself; this is a last resort
  }
  ++c.requests;
  const bool keep = ok && !closed && !last && !tl_close_after_response && !strm.failed();
  tl_close_after_response = false;
  return keep;
}

bool ConnectionGate::Poller::make_room(std::vector<ConnPtr>& waiting) {
  // The oldest unfinished request goes first: it has had the longest chance.
  auto oldest = waiting.end();
  for (auto it = waiting.begin(); it != waiting.end(); ++it) {
    if (*it && (oldest == waiting.end() || (*it)->since < (*oldest)->since)) oldest = it;
  }
  if (oldest == waiting.end()) return false;
  drop(*oldest);
  evicted.fetch_add(1);
  return true;
}

void ConnectionGate::Poller::accept_new(std::vector<ConnPtr>& waiting) {
  for (int round = 0; round < 256; ++round) {
    const int fd = accept4(listen_fd, nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (fd < 0) {
      if (errno == EINTR) continue;
      if ((errno == EMFILE || errno == ENFILE) && spare_fd >= 0) {
        // Out of descriptors: make room among the waiting, or take the newcomer in with the
        // spare descriptor only to close it (so it is not left hanging in the backlog).
        if (make_room(waiting)) continue;
        close(spare_fd);
        const int victim = accept4(listen_fd, nullptr, nullptr, SOCK_CLOEXEC);
        if (victim >= 0) {
          answer_and_close(victim, 503, "Service Unavailable", "unavailable",
                           "too many connections; try again later");
          refused.fetch_add(1);
        }
        spare_fd = ::open("/dev/null", O_RDONLY | O_CLOEXEC);
        continue;
      }
      return;  // EAGAIN: nothing more to accept (or a transient error)
    }
    if (open.load() >= o.max_connections && !make_room(waiting)) {
      answer_and_close(fd, 503, "Service Unavailable", "unavailable",
                       "too many connections; try again later");
      refused.fetch_add(1);
      continue;
    }
    const int yes = 1;
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &yes, sizeof yes);
    auto c = std::make_unique<Conn>();
    c->fd = fd;
    c->since = Clock::now();
    c->deadline = c->since + o.head_timeout;
    open.fetch_add(1);
    waiting.push_back(std::move(c));
  }
}

bool ConnectionGate::Poller::check(ConnPtr& c) {
  c->head = scan_head(c->unread(), o.max_head_bytes, o.max_buffered_body);
  if (c->head.too_large) {
    const int fd = std::exchange(c->fd, -1);
    answer_and_close(fd, 431, "Request Header Fields Too Large", "too_large",
                     "the request head is larger than the limit of " +
                         std::to_string(o.max_head_bytes) + " bytes");
    drop(c);
    return false;
  }
  if (!c->head.complete) return true;
  dispatch(std::move(c));
  return false;
}

bool ConnectionGate::Poller::receive(ConnPtr& c) {
  c->compact();
  const bool had_bytes = !c->buf.empty();
  char chunk[16384];
  bool ended = false;  // the client closed its side (or the connection failed)
  for (;;) {
    const ssize_t n = recv(c->fd, chunk, sizeof chunk, 0);
    if (n > 0) {
      c->buf.append(chunk, static_cast<std::size_t>(n));
      if (c->buf.size() > o.max_head_bytes + o.max_buffered_body) break;
      continue;
    }
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) break;
    ended = true;
    break;
  }
  if (ended) {
    // A client may send its request and shut its side down: a complete request is still
    // answered; anything else is finished.
    c->head = scan_head(c->unread(), o.max_head_bytes, o.max_buffered_body);
    if (c->buf.size() > c->off && c->head.complete && !c->head.too_large) {
      dispatch(std::move(c));
    } else {
      drop(c);
    }
    return false;
  }
  // An idle keep-alive connection gets the head timeout once its next request begins.
  if (!had_bytes && !c->buf.empty()) {
    c->deadline = std::max(c->deadline, Clock::now() + o.head_timeout);
  }
  return check(c);
}

void ConnectionGate::Poller::run() {
  std::vector<ConnPtr> waiting;  // connections whose next request is not complete yet
  std::vector<pollfd> fds;
  while (!stopping.load()) {
    fds.clear();
    fds.push_back({wake_fd, POLLIN, 0});
    fds.push_back({listen_fd, POLLIN, 0});
    auto next = Clock::now() + std::chrono::seconds(1);
    for (const auto& c : waiting) {
      fds.push_back({c->fd, POLLIN, 0});
      next = std::min(next, c->deadline);
    }
    const int r = poll(fds.data(), fds.size(), ms_until(next) + 1);
    if (r < 0 && errno != EINTR) break;
    if (stopping.load()) break;
    const std::size_t polled = waiting.size();
    if (r > 0) {
      for (std::size_t i = 0; i < polled; ++i) {
        if (fds[i + 2].revents != 0 && waiting[i]) {
          if (!receive(waiting[i])) waiting[i].reset();
        }
      }
    }
    const auto now = Clock::now();
    for (auto& c : waiting) {
      if (!c || now < c->deadline) continue;
      // Silently for an idle keep-alive connection (a client may reuse it at that very moment
      // and retries), with an answer for a request that began and did not finish.
      if (c->buf.size() > c->off) {
        head_timeouts.fetch_add(1);
        const int fd = std::exchange(c->fd, -1);
        answer_and_close(fd, 408, "Request Timeout", "invalid_request",
                         "the request did not arrive in time");
      }
      drop(c);
    }
    waiting.erase(std::remove(waiting.begin(), waiting.end(), nullptr), waiting.end());
    if (fds[0].revents & POLLIN) {
      std::uint64_t n = 0;
      [[maybe_unused]] const ssize_t got = read(wake_fd, &n, sizeof n);
      std::vector<ConnPtr> returned;
      {
        std::lock_guard lock(back_mutex);
        returned.swap(back);
      }
      for (auto& c : returned) {
        c->compact();
        c->since = Clock::now();
        c->deadline = c->since + (c->buf.empty() ? o.keep_alive_timeout : o.head_timeout);
        // A pipelined request may already be complete.
        if (check(c)) waiting.push_back(std::move(c));
      }
    }
    if (fds[1].revents & POLLIN) accept_new(waiting);
  }
  // Shutdown: no new connections, no waiting ones; the pools end their requests at once.
  close(listen_fd);
  listen_fd = -1;
  for (auto& c : waiting) drop(c);
  waiting.clear();
  shutdown_pools();
  std::lock_guard lock(back_mutex);
  for (auto& c : back) drop(c);
  back.clear();
}

ConnectionGate::ConnectionGate(httplib::Server& server, int listen_fd, GateOptions options)
    : impl_(std::make_unique<Poller>(server, listen_fd, options)) {}

ConnectionGate::~ConnectionGate() { stop(); }

void ConnectionGate::run() { impl_->run(); }

void ConnectionGate::stop() {
  auto& s = *impl_;
  if (s.stopping.exchange(true)) return;
  ServerAccess::set_socket(s.server, INVALID_SOCKET);
  const std::uint64_t one = 1;
  [[maybe_unused]] const ssize_t a = write(s.stop_fd, &one, sizeof one);
  s.wake();
}

GateCounters ConnectionGate::counters() const {
  return {impl_->open.load(), impl_->head_timeouts.load(), impl_->evicted.load(),
          impl_->refused.load()};
}

}  // namespace armop::http
