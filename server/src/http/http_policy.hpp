#pragma once
// The HTTP layer's rules that need no socket: which Host/Origin a request may carry, what an id
// looks like, how a library error becomes a status code, how a media type is read. Kept apart
// from the server so the rules read in one place.
#include <string>
#include <string_view>

#include "armop/model/error.hpp"

namespace armop::http {

/// Which Host header values the server answers to, from the address it is bound to. Guards
/// against DNS rebinding: a page served from an attacker's domain that resolves to us carries
/// that domain in Host.
class HostPolicy {
 public:
  HostPolicy(std::string bind, int port);
  /// `host` is a Host header value ("127.0.0.1:8080", "[::1]:8080", "localhost:8080").
  bool accepts_host(std::string_view host) const;
  /// `origin` is an Origin header value; it must be "http://" + an accepted Host.
  bool accepts_origin(std::string_view origin) const;

 private:
  std::string bind_;  // lowercase, without IPv6 brackets
  int port_;
  bool loopback_;
  bool wildcard_;
};

/// Server-generated ids: `<kind>_<12 lowercase hex>`, e.g. "run_0123456789ab".
bool is_valid_id(std::string_view id, std::string_view kind);

int status_of(ErrorKind kind);

/// "Image/SVG+XML; charset=utf-8" -> "image/svg+xml".
std::string media_type(std::string_view content_type);

/// A JSON error document {"error", "kind", "field"} as one line.
std::string error_body(std::string_view message, std::string_view kind, std::string_view field);

}  // namespace armop::http
