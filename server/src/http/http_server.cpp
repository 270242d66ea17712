// HttpServer: one route table drives both the routing and the GET /api endpoint list, so the two
// cannot disagree. Every request passes the same gate in the same order: Host/Origin (403), then
// for /api the token (401), the route (404/405), the role (403), the body (413/415/400), and
// only then Operator. Errors thrown by Operator become JSON by their kind.
#include "armop/server/http_server.hpp"

// Eigen (through operator.hpp) before httplib.h: httplib includes <resolv.h>, whose `_res` macro
// breaks Eigen's product kernels when they are parsed after it.
#include "armop/server/operator.hpp"
// clang-format off
#include <httplib.h>
// clang-format on
#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <charconv>
#include <chrono>
#include <cstring>
#include <functional>
#include <limits>
#include <nlohmann/json.hpp>
#include <thread>
#include <vector>

#include <sys/resource.h>

#include "armop/model/error.hpp"
#include "armop/server/event_hub.hpp"
#include "armop/web/assets.hpp"
#include "connection_gate.hpp"
#include "documents.hpp"
#include "http_policy.hpp"
#include "requests.hpp"

namespace armop {

namespace {

using nlohmann::json;
using namespace http;
using Clock = std::chrono::steady_clock;

constexpr const char* kJson = "application/json";
// JSON requests are a few numbers and ids; a far smaller bound than uploads keeps a client from
// making the server parse megabytes of JSON.
constexpr std::size_t kMaxJsonBody = std::size_t{1} << 20;
constexpr std::size_t kDefaultSampleLimit = 5000;
constexpr std::size_t kMaxSampleLimit = 100000;
constexpr auto kKeepAlivePeriod = std::chrono::seconds(5);
// How long a stream waits for an event before it looks at the clock and the server's state; it
// bounds how late a stream notices a stop, not how late events go out (they wake it).
constexpr auto kStreamPoll = std::chrono::milliseconds(250);
constexpr std::size_t kStreamBatch = 64;

std::string dump(const json& j) { return j.dump(-1, ' ', false, json::error_handler_t::replace); }

void send_json(httplib::Response& res, int status, const json& body) {
  res.status = status;
  res.set_content(dump(body), kJson);
}

void send_error(httplib::Response& res, int status, std::string_view kind, std::string_view message,
                std::string_view field = "") {
  res.status = status;
  res.set_content(http::error_body(message, kind, field), kJson);
}

/// What a route reads from the request body.
enum class BodyKind { None, Json, Svg };

struct Request {
  Request(const httplib::Request& h, httplib::Response& r) : http(h), res(r) {}
  const httplib::Request& http;
  httplib::Response& res;
  Role role = Role::None;
  std::vector<std::string> ids;  ///< the path's {id} segments, validated
  std::string body;              ///< raw JSON, or the SVG document
  std::string upload_name;       ///< multipart file name, when the SVG came as a form

  const std::string& id(std::size_t i = 0) const { return ids.at(i); }
  json json_body() const {
    json j = json::parse(body, nullptr, /*allow_exceptions=*/false);
    if (j.is_discarded()) {
      throw Error(ErrorKind::InvalidRequest, "", "the request body is not valid JSON");
    }
    if (!j.is_object()) {
      throw Error(ErrorKind::InvalidRequest, "", "the request body must be a JSON object");
    }
    return j;
  }
};

struct Route {
  const char* method;
  /// Segments; "{path}", "{plan}", "{run}", "{module}" stand for an id of that kind.
  const char* pattern;
  Role role;
  BodyKind body;
  std::function<void(Request&)> handle;
};

/// Splits "/api/runs/x/stop" into {"api", "runs", "x", "stop"}; an empty segment (a doubled or
/// trailing slash) is kept so that it never matches.
std::vector<std::string_view> segments(std::string_view path) {
  std::vector<std::string_view> out;
  if (path.empty() || path.front() != '/') return out;
  path.remove_prefix(1);
  while (true) {
    const auto slash = path.find('/');
    out.push_back(path.substr(0, slash));
    if (slash == std::string_view::npos) break;
    path.remove_prefix(slash + 1);
  }
  return out;
}

/// Matches `path` against `pattern`; fills `ids` (unvalidated) and the kinds they must have.
bool match(std::string_view pattern, const std::vector<std::string_view>& path,
           std::vector<std::string>& ids, std::vector<std::string>& kinds) {
  const auto pat = segments(pattern);
  if (pat.size() != path.size()) return false;
  ids.clear();
  kinds.clear();
  for (std::size_t i = 0; i < pat.size(); ++i) {
    if (pat[i].size() > 2 && pat[i].front() == '{' && pat[i].back() == '}') {
      if (path[i].empty()) return false;
      ids.emplace_back(path[i]);
      kinds.emplace_back(pat[i].substr(1, pat[i].size() - 2));
    } else if (pat[i] != path[i]) {
      return false;
    }
  }
  return true;
}

std::string bearer_token(const httplib::Request& req) {
  const std::string auth = req.get_header_value("Authorization");
  constexpr std::string_view scheme = "Bearer ";
  if (auth.size() <= scheme.size()) return "";
  if (!std::equal(scheme.begin(), scheme.end(), auth.begin(),
                  [](char a, char b) { return std::tolower(a) == std::tolower(b); })) {
    return "";
  }
  return auth.substr(scheme.size());
}

std::string sse_event(std::string_view name, std::string_view data, const std::uint64_t* seq) {
  std::string out;
  out.reserve(data.size() + name.size() + 32);
  out += "event: ";
  out += name;
  out += '\n';
  if (seq) {
    out += "id: ";
    out += std::to_string(*seq);
    out += '\n';
  }
  // One data line per line of the payload: a bare newline inside would end the event early.
  std::size_t start = 0;
  while (true) {
    const auto nl = data.find('\n', start);
    out += "data: ";
    out += data.substr(start, nl == std::string_view::npos ? nl : nl - start);
    out += '\n';
    if (nl == std::string_view::npos) break;
    start = nl + 1;
  }
  out += '\n';
  return out;
}

std::uint64_t content_length(const httplib::Request& req) {
  return req.has_header("Content-Length") ? req.get_header_value<std::uint64_t>("Content-Length")
                                          : 0;
}

std::size_t parse_count(const httplib::Request& req, const char* name, std::size_t fallback) {
  if (!req.has_param(name)) return fallback;
  const std::string v = req.get_param_value(name);
  std::size_t n = 0;
  const auto r = std::from_chars(v.data(), v.data() + v.size(), n);
  if (v.empty() || r.ec != std::errc() || r.ptr != v.data() + v.size()) {
    throw Error(ErrorKind::InvalidRequest, name,
                std::string(name) + " must be a non-negative integer, got '" + v + "'");
  }
  return n;
}

/// httplib's server with its per-request processing (protected in httplib) reachable, so that
/// answer_raw() runs a request through exactly what a connection's request goes through.
class Listener : public httplib::Server {
 public:
  void process(httplib::Stream& stream) {
    bool closed = false;
    process_request(stream, /*close_connection=*/true, closed, [](httplib::Request&) {});
  }
};

/// A connection in memory: reads the given request bytes, collects the answer's. Writable until
/// the answer's head is out, so a streamed answer (the event stream) ends after its head instead
/// of waiting for events.
class MemoryStream : public httplib::Stream {
 public:
  explicit MemoryStream(std::string_view in) : in_(in) {}
  bool is_readable() const override { return true; }
  bool is_writable() const override { return out_.empty(); }
  ssize_t read(char* ptr, std::size_t size) override {
    const std::size_t n = std::min(size, in_.size() - pos_);
    std::memcpy(ptr, in_.data() + pos_, n);
    pos_ += n;
    return static_cast<ssize_t>(n);
  }
  ssize_t write(const char* ptr, std::size_t size) override {
    out_.append(ptr, size);
    return static_cast<ssize_t>(size);
  }
  void get_remote_ip_and_port(std::string& ip, int& port) const override {
    ip = "127.0.0.1";
    port = 40000;
  }
  void get_local_ip_and_port(std::string& ip, int& port) const override {
    ip = "127.0.0.1";
    port = 0;
  }
  socket_t socket() const override { return INVALID_SOCKET; }
  std::string take_output() { return std::move(out_); }

 private:
  std::string_view in_;
  std::size_t pos_ = 0;
  std::string out_;
};

}  // namespace

struct HttpServer::Router {
  Operator& op;
  const json scene_doc;  // GET /api/scene: the scene does not change while the server runs
  const AccessTokens& tokens;
  HttpOptions options;
  Listener server;
  std::vector<Route> routes;
  std::thread listener;
  std::atomic<int> port{0};
  std::atomic<bool> stopping{false};
  std::atomic<bool> listener_done{false};
  std::atomic<std::size_t> streams{0};
  std::unique_ptr<http::HostPolicy> hosts;  // known once the port is bound
  // Accepts, holds connections until their request is complete and serves them on fixed pools
  // (connection_gate.hpp); runs on `listener`. httplib itself never listens.
  std::unique_ptr<http::ConnectionGate> gate;

  Router(Operator& o, const AccessTokens& t, HttpOptions opts)
      : op(o), scene_doc(scene_document(o.scene())), tokens(t), options(std::move(opts)) {
    build_routes();
    configure();
  }

  void build_routes();
  void configure();
  void dispatch(const httplib::Request& req, httplib::Response& res,
                const httplib::ContentReader* reader);
  void serve_static(const httplib::Request& req, httplib::Response& res);
  bool read_body(Request& r, const Route& route, const httplib::ContentReader* reader);
  void events(Request& r);
  json endpoint_list() const;
};

void HttpServer::Router::configure() {
  server.set_payload_max_length(options.max_upload_bytes);
  // Connections, their timeouts and the pools are the gate's (start()); these two only shape the
  // Keep-Alive header httplib writes, which tells clients the gate's limits.
  server.set_keep_alive_timeout(2);
  server.set_keep_alive_max_count(100);
  // An answer that says "Connection: close" closes the connection even when the client asked to
  // keep it (httplib would read the next request from it).
  server.set_post_routing_handler([](const httplib::Request&, httplib::Response& res) {
    if (res.get_header_value("Connection") == "close") http::ConnectionGate::close_after_response();
  });
  server.set_default_headers({
      {"Content-Security-Policy",
       "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; "
       "connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'none'"},
      {"X-Content-Type-Options", "nosniff"},
      {"X-Frame-Options", "DENY"},
      {"Referrer-Policy", "no-referrer"},
  });

  auto plain = [this](const httplib::Request& req, httplib::Response& res) {
    dispatch(req, res, nullptr);
  };
  auto with_body = [this](const httplib::Request& req, httplib::Response& res,
                          const httplib::ContentReader& reader) { dispatch(req, res, &reader); };
  // Everything goes through dispatch(); httplib only parses. Methods with a body are registered
  // with a content reader so that the body is read by our bounded reader, never by httplib's
  // (which has no size limit for chunked bodies in 0.11).
  server.Get(".*", plain);
  server.Options(".*", plain);
  server.Post(".*", with_body);
  server.Delete(".*", with_body);
  server.Put(".*", with_body);
  server.Patch(".*", with_body);

  // httplib's own errors (a malformed request line, an oversized URI) get a JSON body too.
  server.set_error_handler(
      httplib::Server::HandlerWithResponse([](const httplib::Request&, httplib::Response& res) {
        if (!res.body.empty() || res.is_chunked_content_provider_) {
          return httplib::Server::HandlerResponse::Unhandled;
        }
        const bool too_large = res.status == 413 || res.status == 414;
        send_error(res, res.status, too_large ? "too_large" : "invalid_request",
                   too_large ? "the request is too large" : "the request could not be parsed");
        return httplib::Server::HandlerResponse::Handled;
      }));
  // Last resort: dispatch() catches everything itself; this keeps an escaped exception from
  // reaching the client as a header with its what().
  server.set_exception_handler(
      [](const httplib::Request& req, httplib::Response& res, std::exception_ptr ep) {
        try {
          if (ep) std::rethrow_exception(ep);
        } catch (const std::exception& e) {
          spdlog::error("http {} {}: {}", req.method, req.path, e.what());
        } catch (...) {
          spdlog::error("http {} {}: unknown exception", req.method, req.path);
        }
        res.headers.erase("EXCEPTION_WHAT");
        send_error(res, 500, to_string(ErrorKind::Internal), "internal server error");
      });
  // The path only: the query may hold a stream token, and tokens are never logged.
  server.set_logger([](const httplib::Request& req, const httplib::Response& res) {
    spdlog::debug("http {} {} {} from {}", req.method, req.path, res.status, req.remote_addr);
  });
}

json HttpServer::Router::endpoint_list() const {
  json list = json::array();
  for (const auto& r : routes) {
    list.push_back({{"method", r.method},
                    {"path", r.pattern},
                    {"role", r.role == Role::Operator ? "operator" : "viewer"}});
  }
  return list;
}

void HttpServer::Router::build_routes() {
  const Role V = Role::Viewer, O = Role::Operator;
  const BodyKind none = BodyKind::None, js = BodyKind::Json, svg = BodyKind::Svg;
  auto text = [](Request& r, std::string body, const char* type, const std::string& filename) {
    r.res.status = 200;
    if (!filename.empty()) {
      r.res.set_header("Content-Disposition", "attachment; filename=\"" + filename + "\"");
    }
    r.res.set_content(std::move(body), type);
  };
  routes = {
      {"GET", "/api", V, none,
       [this](Request& r) {
         send_json(r.res, 200,
                   {{"name", "armop"},
                    {"version", "0.1.0"},
                    {"api_version", 1},
                    {"role", r.role == Role::Operator ? "operator" : "viewer"},
                    {"endpoints", endpoint_list()}});
       }},
      {"GET", "/api/status", V, none, [this](Request& r) { send_json(r.res, 200, status_document(op.status())); }},
      {"GET", "/api/camera/snapshot.jpg", V, none,
       [this](Request& r) {
         const std::string a = r.http.has_param("annotate") ? r.http.get_param_value("annotate") : "0";
         if (a != "0" && a != "1") {
           throw Error(ErrorKind::InvalidRequest, "annotate", "annotate must be 0 or 1");
         }
         std::optional<std::string> jpeg = op.camera_snapshot(a == "1");
         if (!jpeg) {
           r.res.set_header("Retry-After", "1");
           send_error(r.res, 503, "unavailable", "the camera has not delivered a frame yet");
           return;
         }
         r.res.status = 200;
         r.res.set_content(std::move(*jpeg), "image/jpeg");
       }},
      {"GET", "/api/events", V, none, [this](Request& r) { events(r); }},
      {"GET", "/api/scene", V, none,
       [this](Request& r) { send_json(r.res, 200, scene_doc); }},
      {"GET", "/api/scene/template.svg", V, none,
       [this, text](Request& r) { text(r, op.template_svg(), "image/svg+xml", "template.svg"); }},

      {"POST", "/api/paths", O, svg,
       [this](Request& r) {
         std::string name =
             r.http.has_param("name") ? r.http.get_param_value("name") : r.upload_name;
         if (name.empty()) name = "drawing.svg";
         send_json(r.res, 201, path_document(op.add_path(r.body, name)));
       }},
      {"GET", "/api/paths", V, none, [this](Request& r) { send_json(r.res, 200, paths_document(op.paths())); }},
      {"GET", "/api/paths/{path}", V, none,
       [this](Request& r) { send_json(r.res, 200, path_document(op.path(r.id()))); }},
      {"DELETE", "/api/paths/{path}", O, none,
       [this](Request& r) {
         op.delete_path(r.id());
         send_json(r.res, 200, {{"id", r.id()}, {"deleted", true}});
       }},

      {"POST", "/api/plans", O, js,
       [this](Request& r) {
         send_json(r.res, 202, {{"id", op.submit_plan(plan_submission(r.json_body()))}});
       }},
      {"GET", "/api/plans", V, none, [this](Request& r) { send_json(r.res, 200, plans_document(op.plans())); }},
      {"GET", "/api/plans/{plan}", V, none,
       [this](Request& r) { send_json(r.res, 200, plan_document(op.plan(r.id()))); }},
      {"GET", "/api/plans/{plan}/trajectory.csv", V, none,
       [this, text](Request& r) {
         text(r, op.plan_csv(r.id()), "text/csv; charset=utf-8", r.id() + ".csv");
       }},
      {"POST", "/api/plans/{plan}/cancel", O, none,
       [this](Request& r) {
         op.cancel_plan(r.id());
         send_json(r.res, 200, {{"id", r.id()}, {"cancelled", true}});
       }},
      {"DELETE", "/api/plans/{plan}", O, none,
       [this](Request& r) {
         op.delete_plan(r.id());
         send_json(r.res, 200, {{"id", r.id()}, {"deleted", true}});
       }},

      {"POST", "/api/runs", O, js,
       [this](Request& r) {
         send_json(r.res, 201, {{"id", op.start_run(run_submission(r.json_body()))}});
       }},
      {"POST", "/api/stop", V, none,
       [this](Request& r) {
         send_json(r.res, 200, {{"stopping", op.stop_all()}});
       }},
      {"POST", "/api/runs/{run}/stop", V, none,
       [this](Request& r) {
         send_json(r.res, 200, {{"stopping", op.stop_run(r.id())}});
       }},
      {"GET", "/api/runs", V, none, [this](Request& r) { send_json(r.res, 200, runs_document(op.runs())); }},
      {"GET", "/api/runs/{run}", V, none,
       [this](Request& r) { send_json(r.res, 200, run_document(op.run(r.id()))); }},
      {"GET", "/api/runs/{run}/samples", V, none,
       [this](Request& r) {
         const std::size_t from = parse_count(r.http, "from", 0);
         const std::size_t limit =
             std::min(parse_count(r.http, "limit", kDefaultSampleLimit), kMaxSampleLimit);
         if (from > std::numeric_limits<std::uint32_t>::max()) {
           throw Error(ErrorKind::InvalidRequest, "from", "from is beyond any run's length");
         }
         const auto f = static_cast<std::uint32_t>(from);
         send_json(r.res, 200, samples_document(r.id(), f, op.run_samples(r.id(), f, limit)));
       }},
      {"GET", "/api/runs/{run}/log.csv", V, none,
       [this, text](Request& r) {
         text(r, op.run_csv(r.id()), "text/csv; charset=utf-8", r.id() + ".csv");
       }},
      {"GET", "/api/runs/{run}/log.mcap", V, none,
       [this, text](Request& r) {
         text(r, op.run_mcap(r.id()), "application/octet-stream", r.id() + ".mcap");
       }},
      {"DELETE", "/api/runs/{run}", O, none,
       [this](Request& r) {
         op.delete_run(r.id());
         send_json(r.res, 200, {{"id", r.id()}, {"deleted", true}});
       }},

      {"POST", "/api/robot/clear-fault", O, none,
       [this](Request& r) {
         op.clear_fault();
         send_json(r.res, 200, {{"cleared", true}});
       }},
      {"POST", "/api/modules/{module}/reset", O, none,
       [this](Request& r) { send_json(r.res, 200, module_document(op.reset_module(std::stoi(r.id())))); }},
      {"POST", "/api/modules/{module}/home", O, none,
       [this](Request& r) { send_json(r.res, 200, module_document(op.home_module(std::stoi(r.id())))); }},
  };
}

bool HttpServer::Router::read_body(Request& r, const Route& route,
                                 const httplib::ContentReader* reader) {
  auto& res = r.res;
  const std::string type = http::media_type(r.http.get_header_value("Content-Type"));
  const bool multipart = type == "multipart/form-data";
  // httplib reads a body as a form only for the lower-case spelling; handing it another spelling
  // as a form called an empty callback inside httplib (a 500 found by the HTTP fuzz target).
  if (multipart && !r.http.is_multipart_form_data()) {
    send_error(res, 415, "invalid_request",
               "write the media type as 'multipart/form-data' (lower case) for a form upload",
               "Content-Type");
    res.set_header("Connection", "close");
    return false;
  }
  if (route.body == BodyKind::Svg && !multipart && type != "image/svg+xml" &&
      type != "application/xml" && type != "text/xml") {
    send_error(res, 415, "invalid_request",
               "a drawing is uploaded as image/svg+xml or as multipart/form-data with a field "
               "'file', not as '" +
                   type + "'",
               "Content-Type");
    res.set_header("Connection", "close");
    return false;
  }
  const std::uint64_t length = content_length(r.http);
  const bool has_body = length > 0 || r.http.has_header("Transfer-Encoding");
  if (route.body == BodyKind::Json && has_body && type != "application/json") {
    send_error(res, 415, "invalid_request",
               "a JSON request is sent as application/json, not as '" + type + "'", "Content-Type");
    res.set_header("Connection", "close");
    return false;
  }
  const std::size_t limit = route.body == BodyKind::Svg ? options.max_upload_bytes : kMaxJsonBody;
  auto too_large = [&] {
    send_error(res, 413, "too_large",
               "the request body is larger than the limit of " + std::to_string(limit) + " bytes",
               "body");
    res.set_header("Connection", "close");
    return false;
  };
  // Decided from Content-Length before a byte of the body is stored. The body is still read
  // and discarded (httplib skips it itself beyond max_upload_bytes), so that the client gets to
  // read our answer instead of a connection reset in the middle of its upload.
  if (length > limit) {
    if (reader != nullptr) (*reader)([](const char*, std::size_t) { return true; });
    return too_large();
  }
  if (reader == nullptr) return true;

  std::size_t total = 0;
  bool over = false;
  auto count = [&](std::size_t n) {
    total += n;
    if (total > limit) over = true;
    return !over;
  };
  bool ok = false;
  if (multipart && route.body == BodyKind::Svg) {
    std::string part;
    bool have_file = false, in_file = false;
    ok = (*reader)(
        [&](const httplib::MultipartFormData& header) {
          in_file = header.name == "file" && !have_file;
          if (in_file) {
            have_file = true;
            r.upload_name = header.filename;
          }
          return true;
        },
        [&](const char* data, std::size_t n) {
          if (!count(n)) return false;
          if (in_file) r.body.append(data, n);
          return true;
        });
    if (ok && !have_file) {
      send_error(res, 400, "invalid_request", "the form has no field 'file'", "file");
      return false;
    }
  } else if (r.http.is_multipart_form_data()) {
    // A form sent to a route that takes none: httplib hands a form only to a reader with a part
    // callback (without one it called an empty callback: a 500 found by the HTTP fuzz target).
    // Read it, bounded, and drop it; the route then answers as it does without a body.
    ok = (*reader)([](const httplib::MultipartFormData&) { return true; },
                   [&](const char*, std::size_t n) { return count(n); });
  } else {
    ok = (*reader)([&](const char* data, std::size_t n) {
      if (!count(n)) return false;
      // A route that takes no body still reads one (bounded), so the connection stays usable.
      if (route.body != BodyKind::None) r.body.append(data, n);
      return true;
    });
  }
  if (over) return too_large();
  if (!ok) {
    send_error(res, 400, "invalid_request", "the request body could not be read", "body");
    res.set_header("Connection", "close");
    return false;
  }
  return true;
}

void HttpServer::Router::events(Request& r) {
  // Both bounds: ours keeps streams from taking every pool thread, the hub's its own.
  if (streams.fetch_add(1) >= options.max_stream_clients) {
    streams.fetch_sub(1);
    send_error(r.res, 503, "conflict", "too many live-stream clients; try again later");
    return;
  }
  struct Stream {
    Stream(std::atomic<std::size_t>& c, std::unique_ptr<EventHub::Subscription> s)
        : count(c), sub(std::move(s)) {}
    Stream(const Stream&) = delete;
    Stream& operator=(const Stream&) = delete;
    ~Stream() {
      sub.reset();
      count.fetch_sub(1);
    }
    std::atomic<std::size_t>& count;
    std::unique_ptr<EventHub::Subscription> sub;
    std::string pending;  // the hello event, sent by the first provider call
    Clock::time_point last_write = Clock::now();
  };
  // std::function must be copyable, so the provider shares its state; it is destroyed with the
  // response, on the pool thread, before the pool (and the hub) go away.
  auto stream = std::make_shared<Stream>(streams, op.events().subscribe());
  if (!stream->sub) {
    send_error(r.res, 503, "conflict", "too many live-stream clients; try again later");
    return;
  }
  const json hello = {{"role", r.role == Role::Operator ? "operator" : "viewer"},
                      {"status", status_document(op.status())}};
  stream->pending = "retry: 2000\n" + sse_event("hello", dump(hello), nullptr);

  r.res.status = 200;
  r.res.set_header("X-Accel-Buffering", "no");
  r.res.set_chunked_content_provider(
      "text/event-stream", [this, stream](std::size_t, httplib::DataSink& sink) {
        if (stopping.load()) {
          sink.done();
          return true;
        }
        std::string out = std::move(stream->pending);
        stream->pending.clear();
        EventHub::Event e;
        if (stream->sub->next(e, kStreamPoll)) {
          // Whatever else is queued goes out in the same write, a bounded batch at a time.
          std::size_t n = 0;
          do {
            out += sse_event(e.name, e.data, &e.seq);
          } while (++n < kStreamBatch && stream->sub->next(e, std::chrono::milliseconds(0)));
        } else if (stream->sub->closed()) {
          if (!out.empty()) sink.write(out.data(), out.size());
          sink.done();
          return true;
        }
        const auto now = Clock::now();
        if (out.empty() && now - stream->last_write >= kKeepAlivePeriod) out = ": keep-alive\n\n";
        if (out.empty()) return true;
        stream->last_write = now;
        // A failed write is a client that went away: ends the stream and frees the thread.
        return sink.write(out.data(), out.size());
      });
}

void HttpServer::Router::serve_static(const httplib::Request& req, httplib::Response& res) {
  if (req.method != "GET" && req.method != "HEAD") {
    res.set_header("Allow", "GET, HEAD");
    send_error(res, 405, "invalid_request", "only GET reads the user interface's files");
    return;
  }
  const web::Asset* asset = web::find_asset(req.path);
  if (asset == nullptr) {
    send_error(res, 404, "not_found", "no such file");
    return;
  }
  res.status = 200;
  res.set_content(std::string(asset->body), std::string(asset->content_type));
}

void HttpServer::Router::dispatch(const httplib::Request& req, httplib::Response& res,
                                const httplib::ContentReader* reader) {
  try {
    // DNS rebinding and cross-site requests are refused before anything else, UI files included.
    if (!hosts->accepts_host(req.get_header_value("Host"))) {
      send_error(res, 403, "forbidden", "this server does not answer to that Host", "Host");
      res.set_header("Connection", "close");
      return;
    }
    if (req.has_header("Origin") && !hosts->accepts_origin(req.get_header_value("Origin"))) {
      send_error(res, 403, "forbidden", "requests from other sites are refused", "Origin");
      res.set_header("Connection", "close");
      return;
    }
    const bool api = req.path == "/api" || req.path.rfind("/api/", 0) == 0;
    if (!api) {
      serve_static(req, res);
      return;
    }
    res.set_header("Cache-Control", "no-store");

    std::string token = bearer_token(req);
    const bool head_or_get = req.method == "GET" || req.method == "HEAD";
    // EventSource cannot set headers; only the stream takes the token from the address.
    if (token.empty() && head_or_get && req.path == "/api/events") {
      token = req.get_param_value("token");
    }
    Request r(req, res);
    r.role = role_of(tokens, token);
    if (r.role == Role::None) {
      res.set_header("WWW-Authenticate", "Bearer");
      send_error(res, 401, "unauthorized",
                 token.empty() ? "this request needs a token (Authorization: Bearer <token>)"
                               : "the token is not valid");
      res.set_header("Connection", "close");
      return;
    }

    const auto path = segments(req.path);
    const std::string method = req.method == "HEAD" ? "GET" : req.method;
    const Route* route = nullptr;
    std::string allow;
    std::vector<std::string> kinds;
    for (const auto& candidate : routes) {
      if (!match(candidate.pattern, path, r.ids, kinds)) continue;
      if (candidate.method == method) {
        route = &candidate;
        break;
      }
      allow += allow.empty() ? "" : ", ";
      allow += candidate.method;
    }
    if (route == nullptr) {
      if (allow.empty()) {
        send_error(res, 404, "not_found", "no such endpoint (GET /api lists them)");
      } else {
        res.set_header("Allow", allow);
        send_error(res, 405, "invalid_request", req.method + " is not allowed here");
      }
      res.set_header("Connection", "close");
      return;
    }
    // An id the server cannot have generated never reaches Operator (nor a file name).
    match(route->pattern, path, r.ids, kinds);
    for (std::size_t i = 0; i < r.ids.size(); ++i) {
      if (!http::is_valid_id(r.ids[i], kinds[i])) {
        send_error(res, 404, "not_found", "no " + kinds[i] + " with that id", kinds[i] + "_id");
        res.set_header("Connection", "close");
        return;
      }
    }
    if (route->role == Role::Operator && r.role != Role::Operator) {
      send_error(res, 403, "forbidden",
                 "a viewer may watch and stop, not " + req.method + " " + route->pattern);
      res.set_header("Connection", "close");
      return;
    }
    if (!read_body(r, *route, reader)) return;
    try {
      route->handle(r);
    } catch (const json::exception&) {
      // Operator reads request documents with typed accessors; a value of the wrong JSON type
      // surfaces here. Only routes that take JSON can have that cause.
      if (route->body != BodyKind::Json) throw;
      send_error(res, 400, "invalid_request", "a field of the request has the wrong type");
    }
  } catch (const Error& e) {
    const int status = http::status_of(e.kind());
    send_error(res, status, to_string(e.kind()), e.what(), e.field());
    // Unavailable (a full plan queue): the same request may succeed once the planner caught up.
    if (status == 503) res.set_header("Retry-After", "5");
  } catch (const std::exception& e) {
    // The details go to the server's log, not to the client.
    spdlog::error("http {} {}: {}", req.method, req.path, e.what());
    send_error(res, 500, "internal", "internal server error");
  }
}

HttpServer::HttpServer(Operator& op, const AccessTokens& tokens, HttpOptions options)
    : impl_(std::make_unique<Router>(op, tokens, std::move(options))) {}

HttpServer::~HttpServer() { stop(); }

int HttpServer::start() {
  auto& s = *impl_;
  if (s.listener.joinable()) return s.port.load();
  const auto& o = s.options;
  if (o.port < 0 || o.port > 65535) {
    throw Error(ErrorKind::InvalidRequest, "port",
                "port must be 0..65535, got " + std::to_string(o.port));
  }
  errno = 0;
  int port = -1;
  const int fd = http::listen_socket(o.bind, o.port, port);
  if (fd < 0) {
    const std::string why = errno != 0 ? std::strerror(errno) : "the address is not available";
    throw Error(ErrorKind::Io, o.port == 0 ? "bind" : "port",
                "cannot listen on " + o.bind + ":" + std::to_string(o.port) + ": " + why);
  }
  // Every open connection is a descriptor: let the gate's limit, not the shell's default soft
  // limit (often 1024), decide how many clients wait at once.
  rlimit files{};
  if (getrlimit(RLIMIT_NOFILE, &files) == 0) {
    const rlim_t want = std::min<rlim_t>(files.rlim_max, o.max_connections + 256);
    if (files.rlim_cur < want) {
      files.rlim_cur = want;
      setrlimit(RLIMIT_NOFILE, &files);
    }
  }
  http::GateOptions g;
  g.head_timeout = std::chrono::milliseconds(o.head_timeout_ms);
  g.max_connections = std::max<std::size_t>(o.max_connections, 1);
  g.stream_threads = std::max<std::size_t>(o.max_stream_clients, 1);
  g.general_threads = std::max<std::size_t>(o.threads, 1);
  s.port = port;
  s.hosts = std::make_unique<http::HostPolicy>(o.bind, port);
  s.gate = std::make_unique<http::ConnectionGate>(s.server, fd, g);
  s.listener = std::thread([&s] {
    s.gate->run();
    s.listener_done = true;
  });
  return port;
}

int HttpServer::port() const { return impl_->port.load(); }

std::string HttpServer::answer_raw(std::string_view request) {
  auto& s = *impl_;
  if (!s.hosts) s.hosts = std::make_unique<http::HostPolicy>(s.options.bind, s.options.port);
  MemoryStream stream(request);
  s.server.process(stream);
  return stream.take_output();
}

void HttpServer::stop() {
  auto& s = *impl_;
  if (!s.listener.joinable()) return;
  s.stopping = true;
  s.gate->stop();
  s.listener.join();
}

}  // namespace armop
