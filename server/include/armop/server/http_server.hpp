#pragma once
// The HTTP front end of `armop serve` (server/API.md): routes -> Operator calls, roles, JSON
// errors from armop::Error, the live event stream (server-sent events) and the embedded browser
// UI. It is a thin translation layer: it never touches the robot; every answer comes from
// Operator.
//
// Bounds: connections wait in one poll() thread (server/src/http/connection_gate.hpp) until their
// request head has arrived (`head_timeout_ms`, else closed; at most `max_connections` open, the
// oldest unfinished one dropped for a newcomer), so slow or idle clients never hold a thread.
// Complete requests are served by fixed pools: Stop (POST /api/stop, POST /api/runs/{id}/stop)
// by its own threads, at most `max_stream_clients` streams (503 beyond) by theirs, the rest by
// `threads`. Request bodies are bounded by `max_upload_bytes` (413 beyond), reads and writes by
// timeouts (a stream client that stops reading is dropped).
//
// Thread safety: start() and stop() from one thread (the owner); handlers run on the pool.
#include <cstddef>
#include <memory>
#include <string>
#include <string_view>

#include "armop/server/tokens.hpp"

namespace armop {

class Operator;

struct HttpOptions {
  std::string bind = "127.0.0.1";  ///< address to listen on (IPv4/IPv6 literal or "localhost")
  int port = 8080;                 ///< 0: an ephemeral port; port() tells which
  std::size_t max_upload_bytes = std::size_t{16} << 20;  ///< largest request body [bytes]
  std::size_t max_stream_clients = 32;                   ///< concurrent GET /api/events clients
  std::size_t threads = 16;  ///< pool threads for requests other than streams and Stop
  std::size_t max_connections = 4096;  ///< open connections at once (waiting ones are dropped first)
  int head_timeout_ms = 5000;          ///< a request's head must arrive within this [ms]
};

class HttpServer {
 public:
  /// Keeps references to `op` and `tokens`: both must outlive the server. Allocates the routes;
  /// listens only in start().
  HttpServer(Operator& op, const AccessTokens& tokens, HttpOptions options);
  /// stop().
  ~HttpServer();
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  /// Binds and starts serving on a listener thread; returns the bound port. Throws armop::Error
  /// (Io, field "bind"/"port") when the address cannot be bound.
  int start();
  /// The bound port (0 before start()).
  int port() const;
  /// Answers one request given as the bytes a client sends (request line, headers, body) with
  /// the bytes of the answer, in memory: the same httplib parser, gate and routes as a request on
  /// a connection, without a socket (the HTTP fuzz target drives the server through it). Before
  /// start(), Host and Origin are checked against options.bind and options.port. A streamed
  /// answer (GET /api/events) ends after its head. Call from the owner's thread.
  std::string answer_raw(std::string_view request);
  /// Closes the listener, ends every event stream and joins the pool. Idempotent.
  void stop();

 private:
  struct Router;
  std::unique_ptr<Router> impl_;
};

/// True for addresses only this machine can reach (127.0.0.0/8, ::1, "localhost").
bool is_loopback_address(const std::string& address);

}  // namespace armop
