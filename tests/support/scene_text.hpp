#pragma once
// Scene YAML text for tests that append a section of their own to a shipped scene: YAML keeps
// the first of two equal keys, so the shipped section has to go first.
#include <string>

namespace armop::test {

/// `yaml` without its top-level `key:` block (the key line and the indented or blank lines after
/// it, including trailing comment lines indented under it).
inline std::string without_section(const std::string& yaml, const std::string& key) {
  std::string out;
  bool skipping = false;
  std::size_t at = 0;
  while (at < yaml.size()) {
    std::size_t end = yaml.find('\n', at);
    end = end == std::string::npos ? yaml.size() : end + 1;
    const std::string line = yaml.substr(at, end - at);
    at = end;
    if (line.rfind(key + ":", 0) == 0) {
      skipping = true;
      continue;
    }
    if (skipping && (line.empty() || line[0] == ' ' || line[0] == '\n')) continue;
    skipping = false;
    out += line;
  }
  return out;
}

}  // namespace armop::test
