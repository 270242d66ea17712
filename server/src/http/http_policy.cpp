#include "http_policy.hpp"

#include <arpa/inet.h>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <nlohmann/json.hpp>

#include "armop/server/http_server.hpp"

namespace armop {

bool is_loopback_address(const std::string& address) {
  std::string a = address;
  if (a.size() > 2 && a.front() == '[' && a.back() == ']') a = a.substr(1, a.size() - 2);
  if (a == "localhost" || a == "::1") return true;
  in_addr v4{};
  if (inet_pton(AF_INET, a.c_str(), &v4) == 1) return (ntohl(v4.s_addr) >> 24) == 127;
  return false;
}

namespace http {

namespace {

std::string lower(std::string_view s) {
  std::string out(s);
  std::transform(out.begin(), out.end(), out.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return out;
}

bool is_ip_literal(const std::string& host) {
  in_addr v4{};
  in6_addr v6{};
  return inet_pton(AF_INET, host.c_str(), &v4) == 1 || inet_pton(AF_INET6, host.c_str(), &v6) == 1;
}

}  // namespace

HostPolicy::HostPolicy(std::string bind, int port) : port_(port) {
  bind = lower(bind);
  if (bind.size() > 2 && bind.front() == '[' && bind.back() == ']') {
    bind = bind.substr(1, bind.size() - 2);
  }
  bind_ = bind;
  loopback_ = is_loopback_address(bind_);
  wildcard_ = bind_ == "0.0.0.0" || bind_ == "::" || bind_.empty();
}

bool HostPolicy::accepts_host(std::string_view host_header) const {
  const std::string h = lower(host_header);
  std::string name;
  std::string_view port_text;
  if (!h.empty() && h.front() == '[') {
    const auto close = h.find(']');
    if (close == std::string::npos) return false;
    name = h.substr(1, close - 1);
    const std::string_view rest = std::string_view(h).substr(close + 1);
    if (!rest.empty()) {
      if (rest.front() != ':') return false;
      port_text = rest.substr(1);
    }
  } else {
    const auto colon = h.rfind(':');
    name = h.substr(0, colon);
    if (colon != std::string::npos) port_text = std::string_view(h).substr(colon + 1);
    // An unbracketed IPv6 literal is not a valid Host.
    if (name.find(':') != std::string::npos) return false;
  }
  if (name.empty()) return false;
  // Browsers leave the port out when it is the scheme's default.
  if (port_text.empty()) {
    if (port_ != 80) return false;
  } else {
    int p = -1;
    const auto r = std::from_chars(port_text.data(), port_text.data() + port_text.size(), p);
    if (r.ec != std::errc() || r.ptr != port_text.data() + port_text.size() || p != port_) {
      return false;
    }
  }
  if (name == bind_) return true;
  if (loopback_) return name == "localhost" || name == "127.0.0.1" || name == "::1";
  // Bound to every interface, the server cannot know its own names; an IP literal cannot be
  // rebound by a DNS answer, a domain name could be, so only literals (and localhost) pass.
  if (wildcard_) return name == "localhost" || is_ip_literal(name);
  return false;
}

bool HostPolicy::accepts_origin(std::string_view origin) const {
  constexpr std::string_view scheme = "http://";
  const std::string o = lower(origin);
  if (o.rfind(scheme, 0) != 0) return false;
  const std::string_view host = std::string_view(o).substr(scheme.size());
  if (host.find('/') != std::string_view::npos) return false;
  return accepts_host(host);
}

bool is_valid_id(std::string_view id, std::string_view kind) {
  if (kind == "module") {  // a PowerCube CAN id: 1..31 in decimal
    if (id.empty() || id.size() > 2 || id[0] == '0') return false;
    if (!std::all_of(id.begin(), id.end(), [](char c) { return c >= '0' && c <= '9'; })) {
      return false;
    }
    return std::stoi(std::string(id)) <= 31;
  }
  constexpr std::size_t hex_digits = 12;
  if (id.size() != kind.size() + 1 + hex_digits) return false;
  if (id.substr(0, kind.size()) != kind || id[kind.size()] != '_') return false;
  return std::all_of(id.begin() + static_cast<std::ptrdiff_t>(kind.size() + 1), id.end(),
                     [](char c) { return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'); });
}

int status_of(ErrorKind kind) {
  switch (kind) {
    case ErrorKind::InvalidRequest:
    case ErrorKind::InvalidInput:
    case ErrorKind::Infeasible:
      return 400;
    case ErrorKind::NotFound:
      return 404;
    case ErrorKind::Conflict:
    case ErrorKind::Cancelled:
      return 409;
    case ErrorKind::TooLarge:
      return 413;
    case ErrorKind::Io:
    case ErrorKind::Internal:
      return 500;
    // 503, not 429: a full plan queue is the server's capacity, shared by every operator, not
    // one client's request rate; the same request succeeds once the planner has caught up, which
    // Retry-After says (http_server.cpp sets it with every 503 from an Error).
    case ErrorKind::Unavailable:
      return 503;
  }
  return 500;
}

std::string media_type(std::string_view content_type) {
  std::string_view t = content_type.substr(0, content_type.find(';'));
  while (!t.empty() && std::isspace(static_cast<unsigned char>(t.front()))) t.remove_prefix(1);
  while (!t.empty() && std::isspace(static_cast<unsigned char>(t.back()))) t.remove_suffix(1);
  return lower(t);
}

std::string error_body(std::string_view message, std::string_view kind, std::string_view field) {
  const nlohmann::json j = {{"error", message}, {"kind", kind}, {"field", field}};
  // Messages may quote an uploaded file's bytes (a parser's excerpt); never fail on bad UTF-8.
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

}  // namespace http
}  // namespace armop
