#include "armop/model/config_reader.hpp"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

namespace armop {
namespace {

std::string join(const std::vector<std::string>& items) {
  std::string out;
  for (const auto& s : items) {
    if (!out.empty()) out += ", ";
    out += s;
  }
  return out;
}

std::string describe(const YAML::Node& n) {
  if (n.IsScalar()) return "'" + n.Scalar() + "'";
  if (n.IsSequence()) return "a list";
  if (n.IsMap()) return "a mapping";
  return "nothing";
}

}  // namespace

ConfigNode::ConfigNode(std::shared_ptr<const std::string> source, std::string path,
                       std::unique_ptr<YAML::Node> node)
    : source_(std::move(source)), path_(std::move(path)), node_(std::move(node)) {}

ConfigNode::ConfigNode(const ConfigNode& o)
    : source_(o.source_), path_(o.path_), node_(std::make_unique<YAML::Node>(*o.node_)) {}

ConfigNode& ConfigNode::operator=(const ConfigNode& o) {
  if (this != &o) {
    source_ = o.source_;
    path_ = o.path_;
    node_ = std::make_unique<YAML::Node>(*o.node_);
  }
  return *this;
}

ConfigNode::~ConfigNode() = default;

ConfigNode ConfigNode::parse(std::string_view text, std::string source_name) {
  auto source = std::make_shared<const std::string>(std::move(source_name));
  YAML::Node root;
  try {
    root = YAML::Load(std::string(text));
  } catch (const YAML::Exception& e) {
    throw ConfigError(*source + ":" + std::to_string(e.mark.line + 1) +
                      ": YAML syntax error: " + e.msg);
  }
  if (!root.IsMap()) {
    throw ConfigError(*source + ":1: expected a YAML mapping at the top level, got " +
                      describe(root));
  }
  return ConfigNode(source, "", std::make_unique<YAML::Node>(root));
}

ConfigNode ConfigNode::load_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ConfigError(path + ": cannot open file", ErrorKind::Io);
  std::ostringstream ss;
  ss << in.rdbuf();
  return parse(ss.str(), path);
}

namespace {

/// A mapping's key as text. YAML allows a list or a mapping as a key (`? [a, b]: 1`); no armop
/// file has such keys, and yaml-cpp would throw its own exception converting one.
std::string key_text(const YAML::Node& key, const std::string& source) {
  if (!key.IsScalar()) {
    const int line = key.Mark().line >= 0 ? key.Mark().line + 1 : 0;
    throw ConfigError(source + ":" + std::to_string(line) +
                      ": a key must be a plain name, not a list or mapping");
  }
  return key.Scalar();
}

YAML::Node merged(const YAML::Node& base, const YAML::Node& over, const std::string& source) {
  if (!base.IsMap() || !over.IsMap()) return YAML::Clone(over);
  YAML::Node out = YAML::Clone(base);
  for (const auto& kv : over) {
    const std::string key = key_text(kv.first, source);
    out[key] = out[key].IsDefined() ? merged(out[key], kv.second, source) : YAML::Clone(kv.second);
  }
  return out;
}

YAML::Node load_chain(const std::string& path, int depth, std::vector<std::string>& chain) {
  if (depth > 8) throw ConfigError(path + ": `extends` chain deeper than 8 files");
  for (const auto& seen : chain) {
    if (seen == path) throw ConfigError(path + ": `extends` cycle");
  }
  chain.push_back(path);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ConfigError(path + ": cannot open file", ErrorKind::Io);
  std::ostringstream ss;
  ss << in.rdbuf();
  YAML::Node root;
  try {
    root = YAML::Load(ss.str());
  } catch (const YAML::Exception& e) {
    throw ConfigError(path + ":" + std::to_string(e.mark.line + 1) +
                      ": YAML syntax error: " + e.msg);
  }
  if (!root.IsMap()) throw ConfigError(path + ":1: expected a YAML mapping at the top level");
  const YAML::Node ext = root["extends"];
  if (!ext.IsDefined()) return root;
  if (!ext.IsScalar()) {
    throw ConfigError(path + ":" + std::to_string(ext.Mark().line + 1) +
                      ": extends: expected a file name");
  }
  const std::string dir =
      path.find('/') == std::string::npos ? "" : path.substr(0, path.rfind('/') + 1);
  const std::string base_path =
      (!ext.Scalar().empty() && ext.Scalar()[0] == '/') ? ext.Scalar() : dir + ext.Scalar();
  YAML::Node base = load_chain(base_path, depth + 1, chain);
  root.remove("extends");
  return merged(base, root, path);
}

}  // namespace

ConfigNode ConfigNode::load_file_extending(const std::string& path) {
  std::vector<std::string> chain;
  YAML::Node root = load_chain(path, 0, chain);
  std::string name = chain.front();
  // Line numbers of inherited keys refer to the file that set them; name the whole chain.
  for (std::size_t i = 1; i < chain.size(); ++i) name += (i == 1 ? " (extends " : ", ") + chain[i];
  if (chain.size() > 1) name += ")";
  return ConfigNode(std::make_shared<const std::string>(name), "",
                    std::make_unique<YAML::Node>(root));
}

std::string ConfigNode::key_path(std::string_view key) const {
  if (path_.empty()) return std::string(key);
  if (key.empty()) return path_;
  return path_ + "." + std::string(key);
}

int ConfigNode::line_of(std::string_view key) const {
  if (!key.empty()) {
    const YAML::Node n = (*node_)[std::string(key)];
    if (n.IsDefined() && n.Mark().line >= 0) return n.Mark().line + 1;
  }
  const int line = node_->Mark().line;
  return line >= 0 ? line + 1 : 1;
}

void ConfigNode::fail(std::string_view key, const std::string& problem) const {
  throw ConfigError(*source_ + ":" + std::to_string(line_of(key)) + ": " + key_path(key) + ": " +
                    problem);
}

bool ConfigNode::has(std::string_view key) const {
  return (*node_)[std::string(key)].IsDefined() && !(*node_)[std::string(key)].IsNull();
}

YAML::Node ConfigNode::value(std::string_view key) const {
  const YAML::Node n = (*node_)[std::string(key)];
  if (!n.IsDefined() || n.IsNull()) fail(key, "missing required key");
  return n;
}

ConfigNode ConfigNode::child(std::string_view key) const {
  const YAML::Node n = value(key);
  if (!n.IsMap()) fail(key, "expected a mapping, got " + describe(n));
  return ConfigNode(source_, key_path(key), std::make_unique<YAML::Node>(n));
}

std::optional<ConfigNode> ConfigNode::optional_child(std::string_view key) const {
  if (!has(key)) return std::nullopt;
  return child(key);
}

namespace {
bool to_double(const YAML::Node& n, double& out) {
  if (!n.IsScalar()) return false;
  const std::string& s = n.Scalar();
  // yaml-cpp accepts ".inf"/".nan"; physical parameters must be finite.
  try {
    std::size_t used = 0;
    out = std::stod(s, &used);
    return used == s.size() && std::isfinite(out);
  } catch (const std::exception&) {
    return false;
  }
}
}  // namespace

double ConfigNode::number(std::string_view key) const {
  const YAML::Node n = value(key);
  double v = 0.0;
  if (!to_double(n, v)) fail(key, "expected a finite number, got " + describe(n));
  return v;
}

double ConfigNode::number_or(std::string_view key, double fallback) const {
  return has(key) ? number(key) : fallback;
}

double ConfigNode::positive(std::string_view key) const {
  const double v = number(key);
  if (!(v > 0.0)) fail(key, "expected a number > 0, got " + std::to_string(v));
  return v;
}

double ConfigNode::positive_or(std::string_view key, double fallback) const {
  return has(key) ? positive(key) : fallback;
}

int ConfigNode::integer(std::string_view key) const {
  const double v = number(key);
  if (v != std::floor(v) || std::abs(v) > 1e9) fail(key, "expected an integer");
  return static_cast<int>(v);
}

int ConfigNode::integer_or(std::string_view key, int fallback) const {
  return has(key) ? integer(key) : fallback;
}

std::string ConfigNode::string(std::string_view key) const {
  const YAML::Node n = value(key);
  if (!n.IsScalar()) fail(key, "expected a string, got " + describe(n));
  return n.Scalar();
}

std::string ConfigNode::string_or(std::string_view key, std::string fallback) const {
  return has(key) ? string(key) : fallback;
}

std::string ConfigNode::choice_or(std::string_view key, const std::vector<std::string>& choices,
                                  std::string fallback) const {
  if (!has(key)) return fallback;
  std::string v = string(key);
  if (std::find(choices.begin(), choices.end(), v) == choices.end()) {
    fail(key, "expected one of " + join(choices) + ", got '" + v + "'");
  }
  return v;
}

bool ConfigNode::boolean_or(std::string_view key, bool fallback) const {
  if (!has(key)) return fallback;
  const std::string v = string(key);
  if (v == "true" || v == "yes" || v == "on") return true;
  if (v == "false" || v == "no" || v == "off") return false;
  fail(key, "expected true or false, got '" + v + "'");
}

std::vector<double> ConfigNode::numbers(std::string_view key, std::size_t size) const {
  const YAML::Node n = value(key);
  if (!n.IsSequence() || n.size() != size) {
    fail(key, "expected a list of " + std::to_string(size) + " numbers, got " + describe(n) +
                  (n.IsSequence() ? " of " + std::to_string(n.size()) : ""));
  }
  std::vector<double> out(size);
  for (std::size_t i = 0; i < size; ++i) {
    if (!to_double(n[i], out[i])) {
      fail(key,
           "element " + std::to_string(i) + ": expected a finite number, got " + describe(n[i]));
    }
  }
  return out;
}

Vec2 ConfigNode::vec2(std::string_view key) const {
  const auto v = numbers(key, 2);
  return Vec2(v[0], v[1]);
}

Vec2 ConfigNode::vec2_or(std::string_view key, const Vec2& fallback) const {
  return has(key) ? vec2(key) : fallback;
}

bool ConfigNode::is_list(std::string_view key) const {
  return has(key) && (*node_)[std::string(key)].IsSequence();
}

std::vector<ConfigNode> ConfigNode::mapping_list(std::string_view key) const {
  const YAML::Node n = value(key);
  if (!n.IsSequence()) fail(key, "expected a list, got " + describe(n));
  std::vector<ConfigNode> out;
  for (std::size_t i = 0; i < n.size(); ++i) {
    const std::string name = key_path(key) + "[" + std::to_string(i) + "]";
    if (!n[i].IsMap()) {
      const int line = n[i].Mark().line >= 0 ? n[i].Mark().line + 1 : line_of(key);
      throw ConfigError(*source_ + ":" + std::to_string(line) + ": " + name +
                        ": expected a mapping, got " + describe(n[i]));
    }
    out.push_back(ConfigNode(source_, name, std::make_unique<YAML::Node>(n[i])));
  }
  return out;
}

void ConfigNode::expect_only(const std::vector<std::string>& known) const {
  for (const auto& kv : *node_) {
    const std::string k = key_text(kv.first, *source_);
    if (std::find(known.begin(), known.end(), k) == known.end()) {
      const int line = kv.first.Mark().line >= 0 ? kv.first.Mark().line + 1 : line_of("");
      throw ConfigError(*source_ + ":" + std::to_string(line) + ": " + key_path(k) +
                        ": unknown key (known keys: " + join(known) + ")");
    }
  }
}

}  // namespace armop
