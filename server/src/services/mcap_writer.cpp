// MCAP writer, written from the specification (https://mcap.dev/spec). Layout of the file:
//   magic, Header, { Metadata | Chunk(Schema*, Channel*, Message*) MessageIndex* }*, DataEnd,
//   summary: Schema*, Channel*, Statistics, ChunkIndex*, MetadataIndex*,
//   SummaryOffset per group, Footer, magic.
// Schemas and channels go into the chunk that is open when they are registered, so a streaming
// reader meets them before their first message; the summary repeats them for indexed readers.
#include "armop/server/mcap_writer.hpp"

#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <nlohmann/json.hpp>
#include <utility>
#include <vector>

#include "armop/model/error.hpp"

namespace armop {
namespace {

constexpr std::string_view kMagic{"\x89MCAP0\r\n", 8};

enum Op : std::uint8_t {
  kHeader = 0x01,
  kFooter = 0x02,
  kSchema = 0x03,
  kChannel = 0x04,
  kMessage = 0x05,
  kChunk = 0x06,
  kMessageIndex = 0x07,
  kChunkIndex = 0x08,
  kStatistics = 0x0B,
  kMetadata = 0x0C,
  kMetadataIndex = 0x0D,
  kSummaryOffset = 0x0E,
  kDataEnd = 0x0F,
};

// CRC-32/ISO-HDLC (the zlib one the spec means): reflected polynomial 0xEDB88320, initial value
// and final xor 0xFFFFFFFF. The table is built once at compile time.
constexpr std::array<std::uint32_t, 256> make_crc_table() {
  std::array<std::uint32_t, 256> t{};
  for (std::uint32_t i = 0; i < 256; ++i) {
    std::uint32_t c = i;
    for (int b = 0; b < 8; ++b) c = (c & 1u) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
    t[i] = c;
  }
  return t;
}
constexpr std::array<std::uint32_t, 256> kCrcTable = make_crc_table();

std::uint32_t crc32(std::string_view bytes) {
  std::uint32_t c = 0xFFFFFFFFu;
  for (const char ch : bytes) c = kCrcTable[(c ^ static_cast<std::uint8_t>(ch)) & 0xFFu] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

// Little-endian serialisation of the spec's field types, appended to a byte string.
void put_u8(std::string& o, std::uint8_t v) { o.push_back(static_cast<char>(v)); }
template <typename U>
void put_le(std::string& o, U v) {
  for (std::size_t i = 0; i < sizeof(U); ++i)
    o.push_back(static_cast<char>((v >> (8 * i)) & 0xFFu));
}
void put_u16(std::string& o, std::uint16_t v) { put_le(o, v); }
void put_u32(std::string& o, std::uint32_t v) { put_le(o, v); }
void put_u64(std::string& o, std::uint64_t v) { put_le(o, v); }

std::uint32_t checked_u32(std::size_t n, const char* what) {
  if (n > std::numeric_limits<std::uint32_t>::max()) {
    throw Error(ErrorKind::TooLarge, "",
                std::string("MCAP: ") + what + " exceeds 4 GiB (" + std::to_string(n) + " bytes)");
  }
  return static_cast<std::uint32_t>(n);
}
void put_string(std::string& o, std::string_view s) {
  put_u32(o, checked_u32(s.size(), "string"));
  o.append(s);
}
void put_string_map(std::string& o, const std::map<std::string, std::string>& m) {
  std::string body;
  for (const auto& [k, v] : m) {
    put_string(body, k);
    put_string(body, v);
  }
  put_u32(o, checked_u32(body.size(), "map"));
  o += body;
}
void put_u16_u64_map(std::string& o, const std::map<std::uint16_t, std::uint64_t>& m) {
  put_u32(o, checked_u32(m.size() * (2 + 8), "map"));
  for (const auto& [k, v] : m) {
    put_u16(o, k);
    put_u64(o, v);
  }
}
// <opcode><uint64 content length><content>
void put_record(std::string& o, std::uint8_t op, std::string_view content) {
  put_u8(o, op);
  put_u64(o, content.size());
  o.append(content);
}

struct ChunkIndexEntry {
  std::uint64_t start_time = 0, end_time = 0, chunk_offset = 0, chunk_length = 0;
  std::map<std::uint16_t, std::uint64_t> message_index_offsets;
  std::uint64_t message_index_length = 0, records_size = 0;
};

struct MetadataIndexEntry {
  std::uint64_t offset = 0, length = 0;
  std::string name;
};

}  // namespace

struct McapWriter::Encoder {
  std::size_t chunk_size;
  bool finished = false;
  std::string out;  // the file so far: magic, header and every closed chunk and metadata record

  // The open chunk: its records, time range and per-channel (log_time, offset) message index.
  std::string chunk;
  std::uint64_t chunk_start = 0, chunk_end = 0;
  bool chunk_has_messages = false;
  std::map<std::uint16_t, std::vector<std::pair<std::uint64_t, std::uint64_t>>> chunk_index;

  // Summary material.
  std::vector<std::string> schema_records, channel_records;                 // record contents
  std::map<std::pair<std::string, std::string>, std::uint16_t> schema_ids;  // (name, data) -> id
  std::map<std::string, std::uint16_t> topics;
  std::vector<std::uint32_t> sequence;  // next sequence number, by channel id - 1
  std::map<std::uint16_t, std::uint64_t> channel_counts;
  std::uint64_t message_count = 0, first_time = 0, last_time = 0;
  std::vector<ChunkIndexEntry> chunks;
  std::vector<MetadataIndexEntry> metadata;

  void require_open(const char* call) const {
    if (finished)
      throw Error(ErrorKind::Internal, "", std::string("McapWriter::") + call + " after finish()");
  }

  void close_chunk() {
    if (chunk.empty()) return;
    ChunkIndexEntry e;
    e.start_time = chunk_has_messages ? chunk_start : 0;
    e.end_time = chunk_has_messages ? chunk_end : 0;
    e.chunk_offset = out.size();
    e.records_size = chunk.size();
    std::string c;
    put_u64(c, e.start_time);
    put_u64(c, e.end_time);
    put_u64(c, chunk.size());  // uncompressed_size
    put_u32(c, crc32(chunk));
    put_string(c, "");  // no compression
    put_u64(c, chunk.size());
    c += chunk;
    put_record(out, kChunk, c);
    e.chunk_length = out.size() - e.chunk_offset;

    const std::uint64_t index_start = out.size();
    for (const auto& [channel, entries] : chunk_index) {
      e.message_index_offsets[channel] = out.size();
      std::string m;
      put_u16(m, channel);
      put_u32(m, checked_u32(entries.size() * 16, "message index"));
      for (const auto& [time, offset] : entries) {
        put_u64(m, time);
        put_u64(m, offset);
      }
      put_record(out, kMessageIndex, m);
    }
    e.message_index_length = out.size() - index_start;
    chunks.push_back(std::move(e));

    chunk.clear();
    chunk_index.clear();
    chunk_has_messages = false;
  }
};

McapWriter::McapWriter(std::string library, std::size_t chunk_size)
    : impl_(std::make_unique<Encoder>()) {
  impl_->chunk_size = chunk_size == 0 ? 1 : chunk_size;
  impl_->out.append(kMagic);
  std::string h;
  put_string(h, "");  // profile: none of the well-known ones (ros1, ros2) applies to JSON
  put_string(h, library);
  put_record(impl_->out, kHeader, h);
}

McapWriter::~McapWriter() = default;
McapWriter::McapWriter(McapWriter&&) noexcept = default;
McapWriter& McapWriter::operator=(McapWriter&&) noexcept = default;

std::uint16_t McapWriter::add_json_channel(const std::string& topic, const std::string& schema_name,
                                           const std::string& json_schema) {
  Encoder& w = *impl_;
  w.require_open("add_json_channel");
  if (w.topics.count(topic) != 0) {
    throw Error(ErrorKind::Internal, "topic", "MCAP: topic '" + topic + "' is already registered");
  }
  if (w.topics.size() >= std::numeric_limits<std::uint16_t>::max()) {
    throw Error(ErrorKind::Internal, "", "MCAP: more than 65535 channels");
  }
  std::uint16_t schema_id = 0;
  const auto key = std::make_pair(schema_name, json_schema);
  if (const auto it = w.schema_ids.find(key); it != w.schema_ids.end()) {
    schema_id = it->second;
  } else {
    schema_id = static_cast<std::uint16_t>(w.schema_records.size() + 1);  // 0 means "no schema"
    std::string s;
    put_u16(s, schema_id);
    put_string(s, schema_name);
    put_string(s, "jsonschema");
    put_string(s, json_schema);  // data: uint32 length-prefixed bytes, the same wire form
    put_record(w.chunk, kSchema, s);
    w.schema_records.push_back(std::move(s));
    w.schema_ids.emplace(key, schema_id);
  }
  const auto channel_id = static_cast<std::uint16_t>(w.topics.size() + 1);
  std::string c;
  put_u16(c, channel_id);
  put_u16(c, schema_id);
  put_string(c, topic);
  put_string(c, "json");
  put_string_map(c, {});
  put_record(w.chunk, kChannel, c);
  w.channel_records.push_back(std::move(c));
  w.topics.emplace(topic, channel_id);
  w.sequence.push_back(0);
  w.channel_counts[channel_id] = 0;
  return channel_id;
}

void McapWriter::add_metadata(const std::string& name,
                              const std::map<std::string, std::string>& values) {
  Encoder& w = *impl_;
  w.require_open("add_metadata");
  // Metadata may not live inside a chunk; written straight to the data section, it lands before
  // the open chunk, which is still allowed (the spec orders nothing between them).
  std::string m;
  put_string(m, name);
  put_string_map(m, values);
  MetadataIndexEntry e{w.out.size(), 0, name};
  put_record(w.out, kMetadata, m);
  e.length = w.out.size() - e.offset;
  w.metadata.push_back(std::move(e));
}

void McapWriter::write(std::uint16_t channel, std::uint64_t log_time_ns, std::string_view json) {
  Encoder& w = *impl_;
  w.require_open("write");
  if (channel == 0 || channel > w.sequence.size()) {
    throw Error(ErrorKind::Internal, "channel",
                "MCAP: unknown channel id " + std::to_string(channel) + " (" +
                    std::to_string(w.sequence.size()) + " channels registered)");
  }
  // Offsets in a message index count from the start of the chunk's (uncompressed) records.
  w.chunk_index[channel].emplace_back(log_time_ns, w.chunk.size());
  std::string m;
  m.reserve(22 + json.size());
  put_u16(m, channel);
  put_u32(m, w.sequence[channel - 1]++);
  put_u64(m, log_time_ns);
  put_u64(m, log_time_ns);  // publish_time: no separate publisher clock
  m.append(json);
  put_record(w.chunk, kMessage, m);

  if (!w.chunk_has_messages) {
    w.chunk_start = w.chunk_end = log_time_ns;
    w.chunk_has_messages = true;
  } else {
    w.chunk_start = std::min(w.chunk_start, log_time_ns);
    w.chunk_end = std::max(w.chunk_end, log_time_ns);
  }
  if (w.message_count == 0) {
    w.first_time = w.last_time = log_time_ns;
  } else {
    w.first_time = std::min(w.first_time, log_time_ns);
    w.last_time = std::max(w.last_time, log_time_ns);
  }
  ++w.message_count;
  ++w.channel_counts[channel];
  if (w.chunk.size() >= w.chunk_size) w.close_chunk();
}

std::string McapWriter::finish() {
  Encoder& w = *impl_;
  w.require_open("finish");
  w.finished = true;
  w.close_chunk();

  std::string& o = w.out;
  std::string d;
  put_u32(d, crc32(o));  // every byte from the file's start up to the DataEnd record
  put_record(o, kDataEnd, d);

  const std::uint64_t summary_start = o.size();
  struct Group {
    std::uint8_t op;
    std::uint64_t start, length;
  };
  std::vector<Group> groups;
  auto group = [&](std::uint8_t op, auto&& write_records) {
    const std::uint64_t start = o.size();
    write_records();
    if (o.size() > start) groups.push_back({op, start, o.size() - start});
  };
  group(kSchema, [&] {
    for (const std::string& s : w.schema_records) put_record(o, kSchema, s);
  });
  group(kChannel, [&] {
    for (const std::string& c : w.channel_records) put_record(o, kChannel, c);
  });
  group(kStatistics, [&] {
    std::string s;
    put_u64(s, w.message_count);
    put_u16(s, static_cast<std::uint16_t>(w.schema_records.size()));
    put_u32(s, static_cast<std::uint32_t>(w.channel_records.size()));
    put_u32(s, 0);  // attachments
    put_u32(s, checked_u32(w.metadata.size(), "metadata count"));
    put_u32(s, checked_u32(w.chunks.size(), "chunk count"));
    put_u64(s, w.first_time);  // zero when there are no messages, as the spec asks
    put_u64(s, w.last_time);
    put_u16_u64_map(s, w.channel_counts);
    put_record(o, kStatistics, s);
  });
  group(kChunkIndex, [&] {
    for (const ChunkIndexEntry& e : w.chunks) {
      std::string c;
      put_u64(c, e.start_time);
      put_u64(c, e.end_time);
      put_u64(c, e.chunk_offset);
      put_u64(c, e.chunk_length);
      put_u16_u64_map(c, e.message_index_offsets);
      put_u64(c, e.message_index_length);
      put_string(c, "");
      put_u64(c, e.records_size);  // compressed_size = uncompressed_size: no compression
      put_u64(c, e.records_size);
      put_record(o, kChunkIndex, c);
    }
  });
  group(kMetadataIndex, [&] {
    for (const MetadataIndexEntry& e : w.metadata) {
      std::string m;
      put_u64(m, e.offset);
      put_u64(m, e.length);
      put_string(m, e.name);
      put_record(o, kMetadataIndex, m);
    }
  });

  const std::uint64_t summary_offset_start = o.size();
  for (const Group& g : groups) {
    std::string s;
    put_u8(s, g.op);
    put_u64(s, g.start);
    put_u64(s, g.length);
    put_record(o, kSummaryOffset, s);
  }

  // The footer's CRC covers the summary and summary offset sections and the footer itself up to
  // and including summary_offset_start (its opcode and length prefix too).
  put_u8(o, kFooter);
  put_u64(o, 8 + 8 + 4);
  put_u64(o, summary_start);
  put_u64(o, summary_offset_start);
  put_u32(o, crc32(std::string_view(o).substr(summary_start)));
  o.append(kMagic);
  return std::move(o);
}

// ---------------------------------------------------------------------------------------------
// The run log as MCAP.

namespace {

using Json = nlohmann::ordered_json;  // keeps the CSV's column order in every message

struct Field {
  const char* name;
  const char* type;  // JSON-schema type
  const char* description;
};

std::string json_schema(const char* title, std::initializer_list<Field> fields) {
  Json props = Json::object();
  Json required = Json::array();
  for (const Field& f : fields) {
    // nlohmann writes a non-finite double as null (JSON has no NaN), so numbers may be null.
    const Json type = std::string_view(f.type) == "number" ? Json{"number", "null"} : Json(f.type);
    props[f.name] = {{"type", type}, {"description", f.description}};
    required.push_back(f.name);
  }
  return Json{{"$schema", "http://json-schema.org/draft-07/schema#"},
              {"title", title},
              {"type", "object"},
              {"properties", std::move(props)},
              {"required", std::move(required)}}
      .dump();
}

// Every message starts with these, so each channel can be lined up with the CSV on its own.
constexpr Field kT{"t", "number", "time along the phase's trajectory [s]; approach samples t < 0"};
constexpr Field kK{"k", "integer", "sample index within the run, approach first"};
constexpr Field kPhase{"phase", "string", "approach or trajectory"};

void put_common(Json& j, const control::RunLogRow& r) {
  j["t"] = r.t;
  j["k"] = r.k;
  j["phase"] = control::to_string(r.phase);
}

}  // namespace

std::string run_log_mcap(std::span<const control::RunLogRow> rows, const McapRunInfo& info) {
  McapWriter w;
  const auto joints = w.add_json_channel(
      "/armop/joints", "armop.Joints",
      json_schema("armop.Joints",
                  {kT,
                   kK,
                   kPhase,
                   {"q1_des", "number", "planned angle alpha [rad]"},
                   {"q2_des", "number", "planned angle beta [rad]"},
                   {"qd1_des", "number", "planned velocity [rad/s]"},
                   {"qd2_des", "number", "planned velocity [rad/s]"},
                   {"q1", "number", "measured angle alpha [rad]"},
                   {"q2", "number", "measured angle beta [rad]"},
                   {"qd1", "number", "measured velocity [rad/s]"},
                   {"qd2", "number", "measured velocity [rad/s]"},
                   {"q1_true", "number", "plant's true angle alpha [rad] (= q1 on hardware)"},
                   {"q2_true", "number", "plant's true angle beta [rad] (= q2 on hardware)"}}));
  const auto currents = w.add_json_channel(
      "/armop/currents", "armop.Currents",
      json_schema("armop.Currents", {kT,
                                     kK,
                                     kPhase,
                                     {"u1", "number", "applied motor current [A]"},
                                     {"u2", "number", "applied motor current [A]"},
                                     {"u1_ff", "number", "feed-forward current, eq. 12 [A]"},
                                     {"u2_ff", "number", "feed-forward current, eq. 12 [A]"}}));
  const auto tracking = w.add_json_channel(
      "/armop/tracking", "armop.Tracking",
      json_schema("armop.Tracking",
                  {kT,
                   kK,
                   kPhase,
                   {"e_ee", "number", "end-effector error, eq. 33, measured angles [m]"},
                   {"e_ee_true", "number", "end-effector error, eq. 33, true angles [m]"}}));
  const auto controller = w.add_json_channel(
      "/armop/controller", "armop.Controller",
      json_schema("armop.Controller",
                  {kT,
                   kK,
                   kPhase,
                   {"iterations", "integer", "QP solver iterations"},
                   {"solve_time_us", "number", "controller step time [us]"},
                   {"status", "string", "controller step status"},
                   {"constrained", "boolean", "an input or state bound was active"},
                   {"qp_status", "integer", "QP solver status code"},
                   {"qp_outcome", "string",
                    "the QP's answer: solved, infeasible, iteration_limit, a rejected call "
                    "(invalid_dimensions, non_finite_input, hessian_not_symmetric, "
                    "hessian_not_positive_definite), or none (no QP this step)"},
                   {"lateness_us", "number", "wake-up later than the sample's deadline [us]"},
                   {"estimate_us", "number", "state estimation time [us]"},
                   {"build_us", "number", "QP build (condensing) time [us]"},
                   {"solve_us", "number", "QP solve time [us]"},
                   {"io_us", "number", "backend read + apply time [us]"}}));

  std::map<std::string, std::string> meta = info.metadata;
  meta["run_id"] = info.run_id;
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", info.dt);
  meta["dt"] = buf;
  meta["start_time_ns"] = std::to_string(info.start_time_ns);
  w.add_metadata("armop.run", meta);

  for (const control::RunLogRow& r : rows) {
    const double offset_ns = std::round(static_cast<double>(r.k) * info.dt * 1e9);
    if (!(offset_ns >= 0.0) || offset_ns > 1.8e19) {
      throw Error(ErrorKind::InvalidInput, "dt",
                  "MCAP run log: sample " + std::to_string(r.k) + " at dt " +
                      std::to_string(info.dt) + " s has no valid log time");
    }
    const std::uint64_t time = info.start_time_ns + static_cast<std::uint64_t>(offset_ns);

    Json j;
    put_common(j, r);
    j["q1_des"] = r.q_des[0];
    j["q2_des"] = r.q_des[1];
    j["qd1_des"] = r.qd_des[0];
    j["qd2_des"] = r.qd_des[1];
    j["q1"] = r.q[0];
    j["q2"] = r.q[1];
    j["qd1"] = r.qd[0];
    j["qd2"] = r.qd[1];
    j["q1_true"] = r.q_true[0];
    j["q2_true"] = r.q_true[1];
    w.write(joints, time, j.dump());

    Json c;
    put_common(c, r);
    c["u1"] = r.u[0];
    c["u2"] = r.u[1];
    c["u1_ff"] = r.u_ff[0];
    c["u2_ff"] = r.u_ff[1];
    w.write(currents, time, c.dump());

    Json e;
    put_common(e, r);
    e["e_ee"] = r.e_ee;
    e["e_ee_true"] = r.e_ee_true;
    w.write(tracking, time, e.dump());

    Json s;
    put_common(s, r);
    s["iterations"] = r.iterations;
    // Times in microseconds, named and scaled as the CSV's columns are.
    s["solve_time_us"] = r.solve_time * 1e6;
    s["status"] = control::to_string(r.status);
    s["constrained"] = r.constrained;
    s["qp_status"] = static_cast<int>(r.qp_status);
    s["qp_outcome"] = control::qp_outcome(r);
    s["lateness_us"] = r.lateness * 1e6;
    s["estimate_us"] = r.t_estimate * 1e6;
    s["build_us"] = r.t_build * 1e6;
    s["solve_us"] = r.t_solve * 1e6;
    s["io_us"] = r.t_io * 1e6;
    w.write(controller, time, s.dump());
  }
  return w.finish();
}

}  // namespace armop
