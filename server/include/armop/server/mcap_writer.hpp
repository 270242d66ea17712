#pragma once
// An MCAP writer (https://mcap.dev/spec): JSON-encoded channels with JSON-schema schemas,
// messages in chunks (uncompressed), then a summary section (schemas, channels, statistics, chunk
// indexes, metadata indexes) with summary offsets and the footer, so that readers such as
// Foxglove and @mcap/core open the file indexed. No package provides one on Debian 12.
#include <cstdint>
#include <map>
#include <span>
#include <string>
#include <string_view>

#include "armop/control/run_log.hpp"

namespace armop {

class McapWriter {
 public:
  /// `chunk_size`: uncompressed bytes of messages per chunk before it is closed.
  explicit McapWriter(std::string library = "armop", std::size_t chunk_size = 256 * 1024);
  /// Registers a schema (encoding "jsonschema") and a channel (message encoding "json") on it.
  /// Returns the channel id. Throws std::logic_error after finish().
  std::uint16_t add_json_channel(const std::string& topic, const std::string& schema_name,
                                 const std::string& json_schema);
  /// A Metadata record (name plus string key/values), indexed in the summary.
  void add_metadata(const std::string& name, const std::map<std::string, std::string>& values);
  /// One message; log_time and publish_time in nanoseconds. Throws std::invalid_argument for an
  /// unknown channel.
  void write(std::uint16_t channel, std::uint64_t log_time_ns, std::string_view json);
  /// Closes the last chunk and writes data end, summary, summary offsets, footer and magic.
  /// Returns the whole file. The writer is unusable afterwards.
  std::string finish();
};

/// Describes the run whose log is written.
struct McapRunInfo {
  std::string run_id;
  std::uint64_t start_time_ns = 0;  ///< wall clock of sample 0 [ns since the Unix epoch]
  double dt = 0.02;                 ///< controller period [s]; sample k is at start + k dt
  std::map<std::string, std::string> metadata;  ///< plan, controller, scene, outcome, ...
};

/// A run log as MCAP, one JSON channel per signal group: /armop/joints (q, qd, q_des, qd_des,
/// q_true), /armop/currents (u, u_ff), /armop/tracking (e_ee, e_ee_true), /armop/controller
/// (iterations, solve time, status, constrained, qp status, phase, timing). Field values are the
/// RunLogRow's in SI units, as the CSV has them.
std::string run_log_mcap(std::span<const control::RunLogRow> rows, const McapRunInfo& info);

}  // namespace armop
