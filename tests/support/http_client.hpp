#pragma once
// The HTTP tests' client for one `armop serve` child on loopback (ServeProcess): timeouts that
// only keep a broken server from hanging the suite.
#include <httplib.h>

#include <nlohmann/json.hpp>
#include <string>

namespace armop::test {

inline httplib::Client loopback_client(int port) {
  httplib::Client c("127.0.0.1", port);
  c.set_connection_timeout(30, 0);
  c.set_read_timeout(120, 0);
  c.set_write_timeout(120, 0);
  return c;
}

inline httplib::Headers bearer(const std::string& token) {
  return {{"Authorization", "Bearer " + token}};
}

/// The answer's body as JSON; a discarded value (is_discarded()) when it is not JSON.
inline nlohmann::json body_of(const httplib::Result& r) {
  return nlohmann::json::parse(r->body, nullptr, false);
}

}  // namespace armop::test
