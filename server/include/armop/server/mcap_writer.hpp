#pragma once
// An MCAP writer (https://mcap.dev/spec): JSON-encoded channels with JSON-schema schemas,
// messages in chunks (uncompressed), then a summary section (schemas, channels, statistics, chunk
// indexes, metadata indexes) with summary offsets and the footer, so that readers such as
// Foxglove and @mcap/core open the file indexed. No package provides one on Debian 12.
// The whole file is built in memory (run logs are a few MB); every call may allocate, so none of
// them belongs on the control loop's thread.
#include <cstdint>
#include <map>
#include <memory>
#include <span>
#include <string>
#include <string_view>

#include "armop/control/run_log.hpp"

namespace armop {

class McapWriter {
 public:
  /// `chunk_size`: uncompressed bytes of messages per chunk before it is closed.
  explicit McapWriter(std::string library = "armop", std::size_t chunk_size = 256 * 1024);
  ~McapWriter();
  McapWriter(McapWriter&&) noexcept;
  McapWriter& operator=(McapWriter&&) noexcept;
  /// Registers a schema (encoding "jsonschema") and a channel (message encoding "json") on it.
  /// Returns the channel id (1, 2, ...). Throws Error{Internal} (a caller's bug) after finish()
  /// or for a topic already registered. Identical schemas share one record.
  std::uint16_t add_json_channel(const std::string& topic, const std::string& schema_name,
                                 const std::string& json_schema);
  /// A Metadata record (name plus string key/values), indexed in the summary. Throws
  /// Error{Internal} after finish().
  void add_metadata(const std::string& name, const std::map<std::string, std::string>& values);
  /// One message; log_time and publish_time in nanoseconds. Throws Error{Internal} for an
  /// unknown channel or after finish(). Messages carry a per-channel sequence
  /// number 0, 1, ... in write order.
  void write(std::uint16_t channel, std::uint64_t log_time_ns, std::string_view json);
  /// Closes the last chunk and writes data end, summary, summary offsets, footer and magic.
  /// Returns the whole file. The writer is unusable afterwards (a second call throws
  /// Error{Internal}).
  std::string finish();

 private:
  struct Encoder;
  std::unique_ptr<Encoder> impl_;  // pimpl: the record buffers stay out of the includers' view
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
/// (iterations, solve time, status, constrained, qp status, phase, timing). Fields are named
/// after the run-log CSV's columns and hold the same quantities in the same units (SI, times of
/// the controller in us as the CSV has them) at full double precision; every message also carries
/// t, k and phase. Sample k is logged at start_time_ns + round(k dt 1e9); a metadata record
/// "armop.run" holds info.metadata plus run_id, dt and start_time_ns.
std::string run_log_mcap(std::span<const control::RunLogRow> rows, const McapRunInfo& info);

}  // namespace armop
