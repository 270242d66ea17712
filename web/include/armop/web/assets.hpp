#pragma once
// The browser UI's files, embedded into the binary at build time (web/CMakeLists.txt), so that
// `armop serve` needs no install step and the page works with no internet.
#include <span>
#include <string_view>

namespace armop::web {

struct Asset {
  std::string_view path;          ///< URL path, e.g. "/index.html", "/assets/app.js"
  std::string_view content_type;  ///< e.g. "text/html; charset=utf-8"
  std::string_view body;
};

/// The asset served at `path` ("/" is "/index.html"); nullptr if there is none.
const Asset* find_asset(std::string_view path);
/// Every embedded asset (for the first-page-size figure and tests).
std::span<const Asset> assets();

}  // namespace armop::web
