// The MCAP writer against the specification (https://mcap.dev/spec), read back by a small record
// walker written here from the spec's tables, not from the writer: it shares no code with it (its
// CRC is the bitwise form, checked against the standard check value). The independent reader,
// @mcap/core, checks the CLI's files in tests/web/mcap_read_back.test.mjs.
#include "armop/server/mcap_writer.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "expect_error.hpp"

namespace armop {
namespace {

// ---- A reader written from the spec ----------------------------------------------------------

const std::string kMagic("\x89MCAP0\r\n", 8);

std::uint32_t crc32_bitwise(std::string_view s) {
  std::uint32_t c = 0xFFFFFFFFu;
  for (const char ch : s) {
    c ^= static_cast<std::uint8_t>(ch);
    for (int b = 0; b < 8; ++b) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
  }
  return ~c;
}

// Little-endian cursor over a byte range; throws on reading past its end, so a wrong length
// anywhere fails the test instead of reading garbage.
struct Cursor {
  std::string_view b;
  std::size_t p = 0;
  std::uint64_t le(int n) {
    if (p + n > b.size()) throw std::out_of_range("read past the end");
    std::uint64_t v = 0;
    for (int i = 0; i < n; ++i) v |= std::uint64_t(static_cast<std::uint8_t>(b[p + i])) << (8 * i);
    p += n;
    return v;
  }
  std::uint8_t u8() { return static_cast<std::uint8_t>(le(1)); }
  std::uint16_t u16() { return static_cast<std::uint16_t>(le(2)); }
  std::uint32_t u32() { return static_cast<std::uint32_t>(le(4)); }
  std::uint64_t u64() { return le(8); }
  std::string_view bytes(std::size_t n) {
    if (p + n > b.size()) throw std::out_of_range("bytes past the end");
    auto v = b.substr(p, n);
    p += n;
    return v;
  }
  std::string str() { return std::string(bytes(u32())); }
  std::map<std::string, std::string> str_map() {
    Cursor m{bytes(u32())};
    std::map<std::string, std::string> out;
    while (!m.done()) {
      std::string k = m.str();
      out[k] = m.str();
    }
    return out;
  }
  std::map<std::uint16_t, std::uint64_t> u16_u64_map() {
    Cursor m{bytes(u32())};
    std::map<std::uint16_t, std::uint64_t> out;
    while (!m.done()) {
      const std::uint16_t k = m.u16();
      out[k] = m.u64();
    }
    return out;
  }
  bool done() const { return p == b.size(); }
};

struct Record {
  std::uint8_t op;
  std::uint64_t offset;  // of the opcode byte, within the walked range's base
  std::uint64_t size;    // opcode + length + content
  std::string_view content;
};

// <opcode><uint64 length><content>... covering [begin, end) exactly.
std::vector<Record> walk(std::string_view file, std::size_t begin, std::size_t end) {
  std::vector<Record> out;
  Cursor c{file.substr(0, end), begin};
  while (!c.done()) {
    const std::size_t at = c.p;
    const std::uint8_t op = c.u8();
    const std::uint64_t len = c.u64();
    out.push_back({op, at, 9 + len, c.bytes(len)});
  }
  return out;
}

struct Message {
  std::uint16_t channel;
  std::uint32_t sequence;
  std::uint64_t log_time, publish_time;
  std::string data;
};
Message parse_message(std::string_view content) {
  Cursor c{content};
  Message m;
  m.channel = c.u16();
  m.sequence = c.u32();
  m.log_time = c.u64();
  m.publish_time = c.u64();
  m.data = std::string(content.substr(c.p));
  return m;
}

struct Chunk {
  std::uint64_t start, end, uncompressed_size;
  std::uint32_t crc;
  std::string compression;
  std::string_view records;
};
Chunk parse_chunk(std::string_view content) {
  Cursor c{content};
  Chunk k;
  k.start = c.u64();
  k.end = c.u64();
  k.uncompressed_size = c.u64();
  k.crc = c.u32();
  k.compression = c.str();
  k.records = c.bytes(c.u64());
  EXPECT_TRUE(c.done());
  return k;
}

// Everything a test asserts on, gathered by walking the file from the spec.
struct Parsed {
  std::vector<Record> top;  // every record between the magics
  std::vector<Message> messages;
  std::map<std::uint16_t, std::string> channel_topic;
  std::map<std::uint16_t, std::pair<std::string, std::string>> schemas;  // id -> (encoding, data)
  std::map<std::string, std::map<std::string, std::string>> metadata;
  std::size_t chunks = 0, summary_index = 0;  // summary_index: first record after DataEnd
};

Parsed parse(const std::string& file) {
  Parsed r;
  EXPECT_GE(file.size(), 2 * kMagic.size() + 29);
  EXPECT_EQ(file.substr(0, 8), kMagic);
  EXPECT_EQ(file.substr(file.size() - 8), kMagic);
  r.top = walk(file, 8, file.size() - 8);
  for (std::size_t i = 0; i < r.top.size(); ++i) {
    const Record& rec = r.top[i];
    if (rec.op == 0x0F) r.summary_index = i + 1;
    if (rec.op == 0x06) {
      ++r.chunks;
      const Chunk ch = parse_chunk(rec.content);
      for (const Record& in : walk(ch.records, 0, ch.records.size())) {
        Cursor c{in.content};
        if (in.op == 0x05) {
          r.messages.push_back(parse_message(in.content));
        } else if (in.op == 0x04) {
          const std::uint16_t id = c.u16();
          c.u16();
          r.channel_topic[id] = c.str();
        } else if (in.op == 0x03) {
          const std::uint16_t id = c.u16();
          c.str();
          std::string enc = c.str();
          r.schemas[id] = {enc, c.str()};
        }
      }
    } else if (rec.op == 0x0C) {
      Cursor c{rec.content};
      std::string name = c.str();
      r.metadata[name] = c.str_map();
    }
  }
  return r;
}

// ---- Tests -----------------------------------------------------------------------------------

TEST(McapCrc, TestReaderCrcIsTheStandardCrc32) {
  // The CRC-32/ISO-HDLC check value from the CRC catalogue.
  EXPECT_EQ(crc32_bitwise("123456789"), 0xCBF43926u);
  EXPECT_EQ(crc32_bitwise(""), 0u);
}

// A file with two channels (one shared schema, one own), small chunks so there are several,
// messages whose times are not monotonic inside a chunk, and two metadata records.
struct SmallFile {
  std::vector<Message> written;
  std::string bytes;
  SmallFile() {
    McapWriter w("armop-test", 300);
    const std::string schema_a = R"({"type":"object"})";
    const auto a = w.add_json_channel("/a", "A", schema_a);
    w.add_metadata("first", {{"x", "1"}, {"y", "two"}});
    const auto b = w.add_json_channel("/b", "B", R"({"type":"object","properties":{}})");
    const auto a2 = w.add_json_channel("/a2", "A", schema_a);
    std::uint32_t seq[4] = {0, 0, 0, 0};
    for (int i = 0; i < 40; ++i) {
      const std::uint16_t ch = i % 3 == 0 ? a : (i % 3 == 1 ? b : a2);
      // Times jump back every fifth message: chunk start/end must be min/max, not first/last.
      const std::uint64_t t = 1'000'000'000ull + 10'000ull * i - (i % 5 == 4 ? 35'000ull : 0ull);
      const std::string data = R"({"i":)" + std::to_string(i) + "}";
      w.write(ch, t, data);
      written.push_back({ch, seq[ch]++, t, t, data});
      if (i == 20) w.add_metadata("second", {{"z", ""}});
    }
    bytes = w.finish();
  }
};

TEST(McapWriter, MagicRecordSequenceAndFooterOffsets) {
  const SmallFile f;
  const Parsed p = parse(f.bytes);
  ASSERT_FALSE(p.top.empty());
  EXPECT_EQ(p.top.front().op, 0x01);
  {
    Cursor c{p.top.front().content};
    EXPECT_EQ(c.str(), "");
    EXPECT_EQ(c.str(), "armop-test");
    EXPECT_TRUE(c.done());
  }
  ASSERT_GT(p.chunks, 2u) << "chunk_size 300 should split 40 messages";

  // Data section: Header, then chunks each followed by its message indexes, metadata, DataEnd.
  ASSERT_GT(p.summary_index, 0u);
  for (std::size_t i = 1; i + 1 < p.summary_index; ++i) {
    const std::uint8_t op = p.top[i].op;
    EXPECT_TRUE(op == 0x06 || op == 0x07 || op == 0x0C) << "record " << i << " op " << int(op);
    if (op == 0x07) {
      EXPECT_TRUE(p.top[i - 1].op == 0x06 || p.top[i - 1].op == 0x07);
    }
  }
  EXPECT_EQ(p.top[p.summary_index - 1].op, 0x0F);

  // Summary: groups in the order Schema, Channel, Statistics, ChunkIndex, MetadataIndex, then
  // Summary Offsets and the Footer last.
  std::vector<std::uint8_t> ops;
  for (std::size_t i = p.summary_index; i < p.top.size(); ++i) {
    if (ops.empty() || ops.back() != p.top[i].op) ops.push_back(p.top[i].op);
  }
  EXPECT_EQ(ops, (std::vector<std::uint8_t>{0x03, 0x04, 0x0B, 0x08, 0x0D, 0x0E, 0x02}));

  const Record& footer = p.top.back();
  ASSERT_EQ(footer.op, 0x02);
  EXPECT_EQ(footer.offset + footer.size + 8, f.bytes.size());
  Cursor c{footer.content};
  const std::uint64_t summary_start = c.u64(), summary_offset_start = c.u64();
  c.u32();
  EXPECT_TRUE(c.done());
  EXPECT_EQ(summary_start, p.top[p.summary_index].offset);
  std::size_t first_offset = 0;
  for (std::size_t i = 0; i < p.top.size() && first_offset == 0; ++i) {
    if (p.top[i].op == 0x0E) first_offset = i;
  }
  EXPECT_EQ(summary_offset_start, p.top[first_offset].offset);
}

TEST(McapWriter, DataChunkAndSummaryCrcsVerify) {
  const SmallFile f;
  const Parsed p = parse(f.bytes);
  const Record& data_end = p.top[p.summary_index - 1];
  Cursor d{data_end.content};
  EXPECT_EQ(d.u32(), crc32_bitwise(std::string_view(f.bytes).substr(0, data_end.offset)));

  for (const Record& r : p.top) {
    if (r.op != 0x06) continue;
    const Chunk ch = parse_chunk(r.content);
    EXPECT_EQ(ch.compression, "");
    EXPECT_EQ(ch.uncompressed_size, ch.records.size());
    EXPECT_EQ(ch.crc, crc32_bitwise(ch.records));
  }

  const Record& footer = p.top.back();
  Cursor c{footer.content};
  const std::uint64_t summary_start = c.u64();
  c.u64();
  const std::uint32_t crc = c.u32();
  // From the summary's start through the footer's summary_offset_start field.
  const std::size_t end = footer.offset + 1 + 8 + 8 + 8;
  EXPECT_EQ(crc,
            crc32_bitwise(std::string_view(f.bytes).substr(summary_start, end - summary_start)));

  // A flipped byte inside a message is caught by the chunk's CRC.
  std::string broken = f.bytes;
  const std::size_t at = broken.find(R"({"i":17})");
  ASSERT_NE(at, std::string::npos);
  broken[at + 5] = '8';
  bool mismatch = false;
  for (const Record& r : walk(broken, 8, broken.size() - 8)) {
    if (r.op == 0x06) {
      const Chunk ch = parse_chunk(r.content);
      mismatch = mismatch || ch.crc != crc32_bitwise(ch.records);
    }
  }
  EXPECT_TRUE(mismatch);
}

TEST(McapWriter, MessagesComeBackAsWrittenWithChannelsAndSchemas) {
  const SmallFile f;
  const Parsed p = parse(f.bytes);
  ASSERT_EQ(p.messages.size(), f.written.size());
  for (std::size_t i = 0; i < f.written.size(); ++i) {
    EXPECT_EQ(p.messages[i].channel, f.written[i].channel) << i;
    EXPECT_EQ(p.messages[i].sequence, f.written[i].sequence) << i;
    EXPECT_EQ(p.messages[i].log_time, f.written[i].log_time) << i;
    EXPECT_EQ(p.messages[i].publish_time, f.written[i].log_time) << i;
    EXPECT_EQ(p.messages[i].data, f.written[i].data) << i;
  }
  EXPECT_EQ(p.channel_topic,
            (std::map<std::uint16_t, std::string>{{1, "/a"}, {2, "/b"}, {3, "/a2"}}));
  // "/a" and "/a2" registered the same schema: one record serves both.
  ASSERT_EQ(p.schemas.size(), 2u);
  EXPECT_EQ(p.schemas.at(1).first, "jsonschema");
  EXPECT_EQ(p.schemas.at(1).second, R"({"type":"object"})");
  EXPECT_EQ(p.metadata.at("first"), (std::map<std::string, std::string>{{"x", "1"}, {"y", "two"}}));
  EXPECT_EQ(p.metadata.at("second"), (std::map<std::string, std::string>{{"z", ""}}));

  // The summary's channels name the schemas and the message encoding.
  for (std::size_t i = p.summary_index; i < p.top.size(); ++i) {
    if (p.top[i].op != 0x04) continue;
    Cursor c{p.top[i].content};
    const std::uint16_t id = c.u16(), schema = c.u16();
    EXPECT_EQ(c.str(), p.channel_topic.at(id));
    EXPECT_EQ(c.str(), "json");
    EXPECT_TRUE(c.str_map().empty());
    EXPECT_TRUE(c.done());
    EXPECT_EQ(schema, id == 2 ? 2 : 1);
  }
}

TEST(McapWriter, ChunkTimesMessageIndexesAndChunkIndexesAgree) {
  const SmallFile f;
  const Parsed p = parse(f.bytes);
  std::map<std::uint64_t, const Record*> by_offset;
  for (const Record& r : p.top) by_offset[r.offset] = &r;

  std::vector<std::uint64_t> chunk_offsets;
  for (std::size_t i = 0; i < p.top.size(); ++i) {
    if (p.top[i].op != 0x06) continue;
    chunk_offsets.push_back(p.top[i].offset);
    const Chunk ch = parse_chunk(p.top[i].content);
    std::uint64_t lo = UINT64_MAX, hi = 0;
    std::map<std::uint16_t, std::vector<std::pair<std::uint64_t, std::uint64_t>>> expected;
    for (const Record& in : walk(ch.records, 0, ch.records.size())) {
      if (in.op != 0x05) continue;
      const Message m = parse_message(in.content);
      lo = std::min(lo, m.log_time);
      hi = std::max(hi, m.log_time);
      expected[m.channel].emplace_back(m.log_time, in.offset);
    }
    if (expected.empty()) lo = hi = 0;
    EXPECT_EQ(ch.start, lo);
    EXPECT_EQ(ch.end, hi);

    // Exactly one message index per channel with messages, right after the chunk.
    std::map<std::uint16_t, std::vector<std::pair<std::uint64_t, std::uint64_t>>> found;
    for (std::size_t j = i + 1; j < p.top.size() && p.top[j].op == 0x07; ++j) {
      Cursor c{p.top[j].content};
      const std::uint16_t channel = c.u16();
      EXPECT_EQ(found.count(channel), 0u);
      Cursor a{c.bytes(c.u32())};
      auto& v = found[channel];
      while (!a.done()) {
        const std::uint64_t t = a.u64();
        v.emplace_back(t, a.u64());
      }
      EXPECT_TRUE(c.done());
    }
    EXPECT_EQ(found, expected);
  }

  // Chunk indexes: one per chunk, pointing at it and at its message indexes.
  std::size_t n = 0;
  for (std::size_t i = p.summary_index; i < p.top.size(); ++i) {
    if (p.top[i].op != 0x08) continue;
    Cursor c{p.top[i].content};
    const std::uint64_t start = c.u64(), end = c.u64(), offset = c.u64(), length = c.u64();
    const auto mi = c.u16_u64_map();
    const std::uint64_t mi_length = c.u64();
    EXPECT_EQ(c.str(), "");
    const std::uint64_t compressed = c.u64(), uncompressed = c.u64();
    EXPECT_TRUE(c.done());
    ASSERT_LT(n, chunk_offsets.size());
    EXPECT_EQ(offset, chunk_offsets[n++]);
    ASSERT_EQ(by_offset.count(offset), 1u);
    const Record& chunk = *by_offset.at(offset);
    EXPECT_EQ(chunk.size, length);
    const Chunk ch = parse_chunk(chunk.content);
    EXPECT_EQ(start, ch.start);
    EXPECT_EQ(end, ch.end);
    EXPECT_EQ(compressed, ch.records.size());
    EXPECT_EQ(uncompressed, ch.records.size());
    std::uint64_t total = 0;
    for (const auto& [channel, at] : mi) {
      ASSERT_EQ(by_offset.count(at), 1u);
      const Record& r = *by_offset.at(at);
      EXPECT_EQ(r.op, 0x07);
      EXPECT_EQ(Cursor{r.content}.u16(), channel);
      total += r.size;
    }
    EXPECT_EQ(mi_length, total);
    ASSERT_FALSE(mi.empty());
    std::uint64_t first = UINT64_MAX;
    for (const auto& [channel, at] : mi) first = std::min(first, at);
    EXPECT_EQ(first, offset + length);  // the indexes follow the chunk directly
    EXPECT_EQ(by_offset.count(offset + length + mi_length), 1u);
  }
  EXPECT_EQ(n, chunk_offsets.size());
}

TEST(McapWriter, StatisticsSummaryOffsetsAndMetadataIndexes) {
  const SmallFile f;
  const Parsed p = parse(f.bytes);
  std::map<std::uint64_t, const Record*> by_offset;
  for (const Record& r : p.top) by_offset[r.offset] = &r;

  std::size_t stats = 0;
  std::map<std::uint8_t, std::pair<std::uint64_t, std::uint64_t>> groups;  // op -> start, length
  for (std::size_t i = p.summary_index; i < p.top.size(); ++i) {
    const Record& r = p.top[i];
    auto& g = groups[r.op];
    if (g.second == 0) g.first = r.offset;
    g.second += r.size;
    Cursor c{r.content};
    if (r.op == 0x0B) {
      ++stats;
      EXPECT_EQ(c.u64(), f.written.size());
      EXPECT_EQ(c.u16(), 2u);  // schemas
      EXPECT_EQ(c.u32(), 3u);  // channels
      EXPECT_EQ(c.u32(), 0u);  // attachments
      EXPECT_EQ(c.u32(), 2u);  // metadata
      EXPECT_EQ(c.u32(), p.chunks);
      std::uint64_t lo = UINT64_MAX, hi = 0;
      std::map<std::uint16_t, std::uint64_t> counts;
      for (const Message& m : f.written) {
        lo = std::min(lo, m.log_time);
        hi = std::max(hi, m.log_time);
        ++counts[m.channel];
      }
      EXPECT_EQ(c.u64(), lo);
      EXPECT_EQ(c.u64(), hi);
      EXPECT_EQ(c.u16_u64_map(), counts);
      EXPECT_TRUE(c.done());
    } else if (r.op == 0x0D) {
      const std::uint64_t at = c.u64(), length = c.u64();
      const std::string name = c.str();
      EXPECT_TRUE(c.done());
      ASSERT_EQ(by_offset.count(at), 1u);
      const Record& m = *by_offset.at(at);
      EXPECT_EQ(m.op, 0x0C);
      EXPECT_EQ(m.size, length);
      EXPECT_EQ(Cursor{m.content}.str(), name);
    }
  }
  EXPECT_EQ(stats, 1u);

  // One summary offset per group, covering exactly that group's records.
  std::size_t offsets = 0;
  for (const Record& r : p.top) {
    if (r.op != 0x0E) continue;
    ++offsets;
    Cursor c{r.content};
    const std::uint8_t op = c.u8();
    const std::uint64_t start = c.u64(), length = c.u64();
    EXPECT_TRUE(c.done());
    ASSERT_EQ(groups.count(op), 1u) << int(op);
    EXPECT_EQ(start, groups.at(op).first) << int(op);
    EXPECT_EQ(length, groups.at(op).second) << int(op);
  }
  EXPECT_EQ(offsets, 5u);
}

TEST(McapWriter, RefusesUnknownChannelsDuplicateTopicsAndUseAfterFinish) {
  McapWriter w;
  const auto a = w.add_json_channel("/a", "A", "{}");
  EXPECT_ERROR(w.write(0, 1, "{}"), ErrorKind::Internal, "channel");
  EXPECT_ERROR(w.write(a + 1, 1, "{}"), ErrorKind::Internal, "channel");
  EXPECT_ERROR(w.add_json_channel("/a", "B", "{}"), ErrorKind::Internal, "topic");
  w.write(a, 1, "{}");
  const std::string file = w.finish();
  EXPECT_EQ(parse(file).messages.size(), 1u);
  EXPECT_ERROR(w.finish(), ErrorKind::Internal, "");
  EXPECT_ERROR(w.write(a, 2, "{}"), ErrorKind::Internal, "");
  EXPECT_ERROR(w.add_json_channel("/c", "C", "{}"), ErrorKind::Internal, "");
  EXPECT_ERROR(w.add_metadata("m", {}), ErrorKind::Internal, "");
}

TEST(McapWriter, EmptyFileIsValid) {
  McapWriter w;
  const std::string file = w.finish();
  const Parsed p = parse(file);
  std::vector<std::uint8_t> ops;
  for (const Record& r : p.top) ops.push_back(r.op);
  // Header, DataEnd, Statistics, its Summary Offset, Footer.
  EXPECT_EQ(ops, (std::vector<std::uint8_t>{0x01, 0x0F, 0x0B, 0x0E, 0x02}));
  Cursor c{p.top[2].content};
  EXPECT_EQ(c.u64(), 0u);  // messages
  c.bytes(2 + 4 * 4);      // schema, channel, attachment, metadata and chunk counts
  EXPECT_EQ(c.u64(), 0u);  // start and end time are zero without messages
  EXPECT_EQ(c.u64(), 0u);
}

// ---- The run log ------------------------------------------------------------------------------

std::vector<control::RunLogRow> sample_rows(std::size_t n) {
  std::vector<control::RunLogRow> rows(n);
  for (std::size_t i = 0; i < n; ++i) {
    control::RunLogRow& r = rows[i];
    const double x = 0.1 * static_cast<double>(i) + 1.0 / 3.0;  // digits that need 17 places
    r.k = static_cast<std::uint32_t>(i);
    r.phase = i < 3 ? control::RunPhase::Approach : control::RunPhase::Trajectory;
    r.t = i < 3 ? -0.02 * static_cast<double>(3 - i) : 0.02 * static_cast<double>(i - 3);
    r.q_des = {std::sin(x), std::cos(x)};
    r.qd_des = {x, -x};
    r.q = {std::sin(x) + 1e-7, std::cos(x) - 1e-7};
    r.qd = {x * 1.01, -x * 0.99};
    r.q_true = {std::sin(x) + 2e-7, std::cos(x) - 3e-7};
    r.u = {std::exp(-x), -std::exp(-x)};
    r.u_ff = {x / 7.0, -x / 9.0};
    r.e_ee = 1e-4 * x;
    r.e_ee_true = 2e-4 * x;
    r.iterations = static_cast<int>(i % 4);
    r.solve_time = 1.234567e-5 * x;
    r.status = i == 5 ? control::StepStatus::Fallback : control::StepStatus::Ok;
    r.constrained = i % 2 == 1;
    r.qp_status = static_cast<control::QpStatus>(i % 3);
    r.solved_qp = i % 4 != 0;
    r.lateness = 1e-6 * x;
    r.t_estimate = 1e-7 * x;
    r.t_build = 2e-7 * x;
    r.t_solve = 3e-7 * x;
    r.t_io = 4e-7 * x;
  }
  return rows;
}

TEST(McapRunLog, ChannelsCarryEveryRowWithFullPrecision) {
  const auto rows = sample_rows(12);
  McapRunInfo info;
  info.run_id = "run-7";
  info.start_time_ns = 1'700'000'000'123'456'789ull;
  info.dt = 0.02;
  info.metadata = {{"controller", "mpc"}, {"scene", "s.yaml"}};
  const std::string file = run_log_mcap(rows, info);
  const Parsed p = parse(file);

  EXPECT_EQ(p.channel_topic, (std::map<std::uint16_t, std::string>{{1, "/armop/joints"},
                                                                   {2, "/armop/currents"},
                                                                   {3, "/armop/tracking"},
                                                                   {4, "/armop/controller"}}));
  const auto& meta = p.metadata.at("armop.run");
  EXPECT_EQ(meta.at("run_id"), "run-7");
  EXPECT_EQ(meta.at("controller"), "mpc");
  EXPECT_EQ(meta.at("scene"), "s.yaml");
  EXPECT_EQ(std::stod(meta.at("dt")), 0.02);

  std::map<std::string, std::vector<nlohmann::json>> by_topic;
  for (const Message& m : p.messages) {
    // Times from the sample index, not accumulated: k dt rounded to the nanosecond.
    const nlohmann::json j = nlohmann::json::parse(m.data);
    const std::uint64_t k = j.at("k").get<std::uint64_t>();
    EXPECT_EQ(m.log_time, info.start_time_ns + static_cast<std::uint64_t>(
                                                   std::llround(static_cast<double>(k) * 0.02e9)));
    EXPECT_EQ(m.sequence, k);
    by_topic[p.channel_topic.at(m.channel)].push_back(j);
  }
  for (const auto& [topic, msgs] : by_topic) {
    ASSERT_EQ(msgs.size(), rows.size()) << topic;
    // Each message has exactly the fields its schema lists.
    std::uint16_t id = 0;
    for (const auto& [i, t] : p.channel_topic) id = t == topic ? i : id;
    const nlohmann::json schema = nlohmann::json::parse(p.schemas.at(id).second);
    EXPECT_EQ(p.schemas.at(id).first, "jsonschema");
    for (const nlohmann::json& m : msgs) {
      EXPECT_EQ(m.size(), schema.at("properties").size()) << topic;
      for (const auto& item : m.items()) {
        EXPECT_TRUE(schema.at("properties").contains(item.key())) << item.key();
      }
    }
  }
  // Together the channels carry exactly the CSV's columns, under the CSV's names.
  std::set<std::string> fields, columns;
  for (const auto& [id, schema] : p.schemas) {
    const nlohmann::json parsed = nlohmann::json::parse(schema.second);
    for (const auto& item : parsed.at("properties").items()) fields.insert(item.key());
  }
  std::stringstream header(control::run_log_csv_header());
  for (std::string c; std::getline(header, c, ',');) columns.insert(c);
  EXPECT_EQ(fields, columns);

  for (std::size_t i = 0; i < rows.size(); ++i) {
    const control::RunLogRow& r = rows[i];
    const auto& jo = by_topic["/armop/joints"][i];
    const auto& cu = by_topic["/armop/currents"][i];
    const auto& tr = by_topic["/armop/tracking"][i];
    const auto& co = by_topic["/armop/controller"][i];
    for (const auto* j : {&jo, &cu, &tr, &co}) {
      EXPECT_EQ(j->at("t").get<double>(), r.t);
      EXPECT_EQ(j->at("k").get<std::uint32_t>(), r.k);
      EXPECT_EQ(j->at("phase").get<std::string>(), i < 3 ? "approach" : "trajectory");
    }
    // Exact equality: the JSON numbers must round-trip the doubles.
    EXPECT_EQ(jo.at("q1_des").get<double>(), r.q_des[0]);
    EXPECT_EQ(jo.at("q2_des").get<double>(), r.q_des[1]);
    EXPECT_EQ(jo.at("qd1_des").get<double>(), r.qd_des[0]);
    EXPECT_EQ(jo.at("qd2_des").get<double>(), r.qd_des[1]);
    EXPECT_EQ(jo.at("q1").get<double>(), r.q[0]);
    EXPECT_EQ(jo.at("q2").get<double>(), r.q[1]);
    EXPECT_EQ(jo.at("qd1").get<double>(), r.qd[0]);
    EXPECT_EQ(jo.at("qd2").get<double>(), r.qd[1]);
    EXPECT_EQ(jo.at("q1_true").get<double>(), r.q_true[0]);
    EXPECT_EQ(jo.at("q2_true").get<double>(), r.q_true[1]);
    EXPECT_EQ(cu.at("u1").get<double>(), r.u[0]);
    EXPECT_EQ(cu.at("u2").get<double>(), r.u[1]);
    EXPECT_EQ(cu.at("u1_ff").get<double>(), r.u_ff[0]);
    EXPECT_EQ(cu.at("u2_ff").get<double>(), r.u_ff[1]);
    EXPECT_EQ(tr.at("e_ee").get<double>(), r.e_ee);
    EXPECT_EQ(tr.at("e_ee_true").get<double>(), r.e_ee_true);
    EXPECT_EQ(co.at("iterations").get<int>(), r.iterations);
    EXPECT_EQ(co.at("solve_time_us").get<double>(), r.solve_time * 1e6);
    EXPECT_EQ(co.at("status").get<std::string>(), i == 5 ? "fallback" : "ok");
    EXPECT_EQ(co.at("constrained").get<bool>(), r.constrained);
    EXPECT_EQ(co.at("qp_status").get<int>(), static_cast<int>(r.qp_status));
    EXPECT_EQ(co.at("qp_outcome").get<std::string>(), std::string(control::qp_outcome(r)));
    EXPECT_EQ(co.at("lateness_us").get<double>(), r.lateness * 1e6);
    EXPECT_EQ(co.at("estimate_us").get<double>(), r.t_estimate * 1e6);
    EXPECT_EQ(co.at("build_us").get<double>(), r.t_build * 1e6);
    EXPECT_EQ(co.at("solve_us").get<double>(), r.t_solve * 1e6);
    EXPECT_EQ(co.at("io_us").get<double>(), r.t_io * 1e6);
  }
}

TEST(McapRunLog, LongRunSplitsIntoTimeOrderedChunks) {
  const auto rows = sample_rows(6000);  // two minutes at 50 Hz, a few MB of JSON
  McapRunInfo info;
  info.start_time_ns = 5'000'000'000ull;
  const std::string file = run_log_mcap(rows, info);  // Parsed's views point into it
  const Parsed p = parse(file);
  EXPECT_GT(p.chunks, 4u);
  EXPECT_EQ(p.messages.size(), 4 * rows.size());
  std::uint64_t last_end = 0;
  for (const Record& r : p.top) {
    if (r.op != 0x06) continue;
    const Chunk ch = parse_chunk(r.content);
    EXPECT_LE(ch.start, ch.end);
    EXPECT_GE(ch.start, last_end);  // rows are written in time order: chunks do not overlap
    last_end = ch.end;
  }
  EXPECT_EQ(last_end, info.start_time_ns + static_cast<std::uint64_t>(std::llround(5999 * 0.02e9)));
}

}  // namespace
}  // namespace armop
