#pragma once
// Checked reading of YAML configuration (scene files). Every error names the file, the line and the
// full key path, so an operator can fix a scene without guessing. Allocates; setup-time only.
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "armop/model/error.hpp"
#include "armop/model/types.hpp"

namespace YAML {
class Node;
}

namespace armop {

/// A configuration error: `what()` reads "<file>:<line>: <key>: <problem>". A malformed document
/// (InvalidInput) or one that cannot be read (Io). `field` stays empty: the message already names
/// the file, line and key path, which no single request field could.
class ConfigError : public Error {
 public:
  explicit ConfigError(const std::string& message, ErrorKind kind = ErrorKind::InvalidInput)
      : Error(kind, "", message) {}
};

/// A read-only view of one YAML mapping node with its origin (file, key path) for messages.
class ConfigNode {
 public:
  /// Parses YAML text; `source_name` is used in messages. Throws ConfigError on a syntax error.
  static ConfigNode parse(std::string_view text, std::string source_name);
  /// Reads and parses a file. Throws ConfigError if it cannot be read or parsed.
  static ConfigNode load_file(const std::string& path);
  /// Like load_file, but a top-level `extends: <path>` (relative to the file) first loads that
  /// base file and deep-merges this file over it: mappings merge key by key, anything else is
  /// replaced. Chains up to 8 files deep; cycles are an error. Messages name the chain.
  static ConfigNode load_file_extending(const std::string& path);

  ConfigNode(const ConfigNode&);
  ConfigNode& operator=(const ConfigNode&);
  ~ConfigNode();

  bool has(std::string_view key) const;
  /// Required sub-mapping.
  ConfigNode child(std::string_view key) const;
  std::optional<ConfigNode> optional_child(std::string_view key) const;

  double number(std::string_view key) const;
  double number_or(std::string_view key, double fallback) const;
  /// A number that must be > 0.
  double positive(std::string_view key) const;
  double positive_or(std::string_view key, double fallback) const;
  int integer(std::string_view key) const;
  int integer_or(std::string_view key, int fallback) const;
  std::string string(std::string_view key) const;
  std::string string_or(std::string_view key, std::string fallback) const;
  /// A string that must be one of `choices`.
  std::string choice_or(std::string_view key, const std::vector<std::string>& choices,
                        std::string fallback) const;
  bool boolean_or(std::string_view key, bool fallback) const;
  /// A sequence of exactly `size` numbers.
  std::vector<double> numbers(std::string_view key, std::size_t size) const;
  Vec2 vec2(std::string_view key) const;
  Vec2 vec2_or(std::string_view key, const Vec2& fallback) const;
  /// Whether `key` holds a list (rather than a scalar or a mapping).
  bool is_list(std::string_view key) const;
  /// A required list of mappings; element i is named "<key>[i]" in messages.
  std::vector<ConfigNode> mapping_list(std::string_view key) const;

  /// Rejects keys not in `known` (catches typos such as `m_1`), naming the known keys.
  void expect_only(const std::vector<std::string>& known) const;

  /// Runs `validate` (which throws an InvalidRequest Error naming a bad value, like the
  /// validate() of a settings type) and reports its message as a ConfigError located at this
  /// node: in a file the bad value is the document's fault, and the location says where it is.
  template <class Validate>
  void validate_with(Validate&& validate) const {
    try {
      validate();
    } catch (const Error& e) {
      if (e.kind() != ErrorKind::InvalidRequest) throw;
      fail("", e.what());
    }
  }

  /// Throws ConfigError located at `key` (or at this node if empty) with `problem`.
  [[noreturn]] void fail(std::string_view key, const std::string& problem) const;

  const std::string& source_name() const { return *source_; }
  /// Full dotted path of this node ("" for the document root).
  const std::string& path() const { return path_; }

 private:
  ConfigNode(std::shared_ptr<const std::string> source, std::string path,
             std::unique_ptr<YAML::Node> node);
  std::string key_path(std::string_view key) const;
  int line_of(std::string_view key) const;
  YAML::Node value(std::string_view key) const;  // required scalar/sequence node

  // Shared because every child node of one document names the same file (immutable).
  std::shared_ptr<const std::string> source_;
  std::string path_;
  std::unique_ptr<YAML::Node> node_;
};

}  // namespace armop
