#pragma once
// ConnectionGate: the front door of `armop serve`'s HTTP server, between the listening socket and
// httplib's request processing.
//
// cpp-httplib 0.11 gives every accepted connection a pool thread until the connection closes, so a
// few slow or idle clients (slowloris, a thousand idle sockets, streams nobody reads) can hold
// every thread and lock out POST /api/stop. The gate keeps that from happening:
//   - One thread accepts and holds every connection in poll() until a whole request head (and a
//     small body) has arrived; a connection whose head takes longer than `head_timeout` (or that
//     stays idle between requests longer than `keep_alive_timeout`) is closed. Waiting costs a
//     pollfd, never a thread.
//   - Complete requests go to one of three fixed pools by their request line: Stop
//     (POST /api/stop, POST /api/runs/{id}/stop, fully buffered, so its threads never wait for a
//     client), the live stream (GET /api/events, only while one of its threads is free) and
//     everything else. Slow handlers, uploads or streams therefore never delay a Stop.
//   - Each pool thread serves one request through httplib's own parser and routing, then hands
//     the connection back to the gate (keep-alive). Reads and writes on a pool thread are bounded
//     by the read/write timeouts (a stream client that stops reading is dropped after
//     `write_timeout`), a streamed body by `body_timeout`, and all of them end at once on stop().
//   - At most `max_connections` connections are open; beyond that (or when the process runs out
//     of file descriptors) the connection whose unfinished head is oldest is dropped to make room,
//     so a flood can delay a new client by one poll round, never lock it out.
#include <httplib.h>

#include <chrono>
#include <cstddef>
#include <memory>
#include <string>
#include <string_view>

namespace armop::http {

/// Which pool serves a request.
enum class Lane { Stop, Stream, General };

struct GateOptions {
  std::chrono::milliseconds head_timeout{5000};  ///< a request head (+ small body) must arrive within
  std::chrono::milliseconds keep_alive_timeout{2000};  ///< idle time allowed between requests
  std::chrono::milliseconds read_timeout{5000};   ///< one read of a streamed body
  std::chrono::milliseconds write_timeout{5000};  ///< one write (the client must read meanwhile)
  std::chrono::milliseconds body_timeout{60000};  ///< a whole streamed (large) body
  std::size_t max_connections = 4096;
  std::size_t max_head_bytes = std::size_t{64} << 10;      ///< larger heads: 431
  std::size_t max_buffered_body = std::size_t{64} << 10;   ///< larger bodies stream on the pool
  std::size_t keep_alive_max_count = 100;                  ///< requests per connection
  std::size_t stop_threads = 2;
  std::size_t stream_threads = 32;
  std::size_t general_threads = 16;
};

/// What the gate knows about the request at the start of `buffered`.
struct HeadScan {
  bool complete = false;  ///< enough bytes to hand the request to a pool
  bool malformed = false; ///< not an HTTP/1.x request line: httplib answers it (400) at once
  bool too_large = false; ///< the head is longer than max_head_bytes
  bool streamed_body = false;  ///< the body is read on the pool thread (chunked, 100-continue, large)
  /// Without a streamed body: the request's length (head + Content-Length; RFC 9112: no length,
  /// no body). The pool thread reads nothing beyond it, so it never waits on the client.
  std::size_t request_bytes = 0;
  Lane lane = Lane::General;
};
HeadScan scan_head(std::string_view buffered, std::size_t max_head_bytes,
                   std::size_t max_buffered_body);

/// The pool a request line ("METHOD target HTTP/1.1") belongs to.
Lane lane_of(std::string_view request_line);

/// Binds `host:port` (port 0: an ephemeral one) and listens, non-blocking and close-on-exec, with
/// SO_REUSEADDR and a full backlog. Returns the socket and sets `bound_port`, or -1 with errno set
/// (0 when the host does not resolve).
int listen_socket(const std::string& host, int port, int& bound_port);

/// Counters for the status document and tests; read from any thread.
struct GateCounters {
  std::size_t open = 0;          ///< connections open now
  std::size_t head_timeouts = 0; ///< closed because their head did not arrive in time
  std::size_t evicted = 0;       ///< dropped to make room for a new connection
  std::size_t refused = 0;       ///< closed at once: over the limit with nothing to drop
};

class ConnectionGate {
 public:
  /// Serves requests from `listen_fd` (taken over: closed by the gate) through `server`'s routes;
  /// `server` must outlive the gate and must not listen itself.
  ConnectionGate(httplib::Server& server, int listen_fd, GateOptions options);
  ~ConnectionGate();
  ConnectionGate(const ConnectionGate&) = delete;
  ConnectionGate& operator=(const ConnectionGate&) = delete;

  /// The gate's loop: returns after stop(), once every pool thread has finished.
  void run();
  /// Ends run(): closes the listener and every connection, aborts pending reads and writes and
  /// ends the streams. Any thread; idempotent.
  void stop();
  GateCounters counters() const;

  /// From a route handler (post-routing): close the connection after this response even though
  /// httplib would keep it alive (an error answer that says `Connection: close`).
  static void close_after_response();

 private:
  struct Poller;
  std::unique_ptr<Poller> impl_;
};

}  // namespace armop::http
