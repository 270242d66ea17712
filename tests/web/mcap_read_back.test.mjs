// The MCAP that `armop simulate --mcap` writes (and `armop serve` serves as log.mcap), read back by an independent reader (@mcap/core,
// Foxglove's TypeScript library: McapIndexedReader through the summary and indexes, and
// McapStreamReader record by record) and compared with the CSV the same run wrote.
//
// Inputs (tests/web/mcap_read_back.sh and mcap_server_read_back.sh set them): ARMOP_MCAP,
// ARMOP_LOG_CSV, and ARMOP_TRAJ_CSV or ARMOP_EXPECT_TRAJECTORY (the metadata's "trajectory").
// Runs on Node 18 (node:test, no newer APIs). Nothing here skips: a missing input or a missing
// web/node_modules is a failure (install.sh installs them).
//
// How values are compared: the CSV prints most columns with 9 significant digits (%.9g), the
// MCAP holds full doubles. A number matches when it lies within half a unit of the CSV's last
// printed digit (i.e. the MCAP value printed to the CSV's digits is the CSV's text), or within
// 1e-12 relative when the CSV prints more digits than that. Integers, booleans and strings are
// compared exactly.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { createRequire } from 'node:module';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const root = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..', '..');
const TOPICS = ['/armop/joints', '/armop/currents', '/armop/tracking', '/armop/controller'];
// Every message carries these so a channel lines up with the CSV on its own.
const COMMON = ['t', 'k', 'phase'];

function env(name) {
  const v = process.env[name];
  if (!v) throw new Error(`${name} is not set (run through tests/web/mcap_read_back.sh)`);
  if (!fs.existsSync(v)) throw new Error(`${name}=${v} does not exist`);
  return v;
}

function loadLibraries() {
  const require = createRequire(path.join(root, 'web', 'package.json'));
  try {
    return { core: require('@mcap/core'), crc32: require('@foxglove/crc').crc32 };
  } catch (e) {
    throw new Error(`@mcap/core is not installed in web/node_modules (run bash install.sh): ${e.message}`);
  }
}

function readCsv(file) {
  const lines = fs.readFileSync(file, 'utf8').split('\n');
  assert.equal(lines.pop(), '', 'the CSV ends with a newline');
  const header = lines[0].split(',');
  const rows = lines.slice(1).map((line, i) => {
    const cells = line.split(',');
    assert.equal(cells.length, header.length, `CSV row ${i} has ${cells.length} cells`);
    return cells;
  });
  return { header, rows, column: (name) => header.indexOf(name) };
}

async function load() {
  const { core, crc32 } = loadLibraries();
  const bytes = new Uint8Array(fs.readFileSync(env('ARMOP_MCAP')));
  const readable = {
    size: async () => BigInt(bytes.byteLength),
    read: async (offset, size) => bytes.subarray(Number(offset), Number(offset + size)),
  };
  // Initialize checks magic, footer, summary CRC and reads every summary record.
  const reader = await core.McapIndexedReader.Initialize({ readable });
  const messages = [];
  for await (const m of reader.readMessages({ validateCrcs: true })) messages.push(m);
  const metadata = [];
  for await (const m of reader.readMetadata({ name: 'armop.run' })) metadata.push(m);
  return { core, crc32, bytes, reader, messages, metadata, csv: readCsv(env('ARMOP_LOG_CSV')) };
}
const loaded = load();

function topicOf(reader, channelId) {
  return reader.channelsById.get(channelId).topic;
}

function schemaOf(reader, topic) {
  for (const channel of reader.channelsById.values()) {
    if (channel.topic === topic) {
      const schema = reader.schemasById.get(channel.schemaId);
      return JSON.parse(new TextDecoder().decode(schema.data));
    }
  }
  throw new Error(`no channel ${topic}`);
}

function halfUnitOfLastDigit(text) {
  const m = /^[-+]?\d*(?:\.(\d*))?(?:[eE]([-+]?\d+))?$/.exec(text);
  const decimals = m[1] ? m[1].length : 0;
  const exponent = m[2] ? Number(m[2]) : 0;
  return 0.5 * 10 ** (exponent - decimals);
}

const NUMBER = /^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$/;

function assertCell(csvText, value, type, where) {
  if (type === 'string') {
    assert.equal(value, csvText, where);
  } else if (type === 'boolean') {
    assert.equal(typeof value, 'boolean', where);
    assert.equal(csvText, value ? '1' : '0', where);
  } else if (type === 'integer') {
    assert.ok(Number.isInteger(value), `${where}: ${value} is not an integer`);
    assert.match(csvText, /^-?\d+$/, where);
    assert.equal(value, Number(csvText), where);
  } else if (value === null) {
    // JSON has no NaN or infinity: the writer emits null where the CSV prints nan/inf.
    assert.match(csvText, /^[-+]?(nan|inf)/i, `${where}: MCAP null, CSV '${csvText}'`);
  } else {
    assert.equal(typeof value, 'number', where);
    assert.match(csvText, NUMBER, `${where}: CSV '${csvText}' is not a number, MCAP ${value}`);
    const c = Number(csvText);
    const tol = Math.max(1e-12 * Math.abs(c), halfUnitOfLastDigit(csvText) * (1 + 1e-9));
    assert.ok(Math.abs(value - c) <= tol,
      `${where}: MCAP ${value} vs CSV ${csvText} (|diff| ${Math.abs(value - c)} > ${tol})`);
  }
}

test('the indexed reader opens the file: header, schemas, channels, statistics, CRCs', async () => {
  const { reader, bytes, crc32, csv } = await loaded;
  assert.equal(reader.header.profile, '');
  assert.match(reader.header.library, /^armop/);
  assert.notEqual(reader.footer.summaryCrc, 0, 'the footer carries a summary CRC (checked by Initialize)');

  // Data End sits right before the summary: opcode, uint64 length 4, uint32 CRC of all before it.
  const dataEnd = Number(reader.footer.summaryStart) - 13;
  assert.equal(bytes[dataEnd], 0x0f);
  assert.ok(reader.dataSectionCrc !== undefined, 'the data section CRC is present');
  assert.equal(reader.dataSectionCrc, crc32(bytes.subarray(0, dataEnd)));

  assert.deepEqual([...reader.channelsById.values()].map((c) => c.topic).sort(), [...TOPICS].sort());
  for (const channel of reader.channelsById.values()) {
    assert.equal(channel.messageEncoding, 'json');
    const schema = reader.schemasById.get(channel.schemaId);
    assert.equal(schema.encoding, 'jsonschema');
    assert.equal(schemaOf(reader, channel.topic).type, 'object');
  }

  const stats = reader.statistics;
  assert.ok(stats, 'a Statistics record is in the summary');
  assert.equal(stats.messageCount, BigInt(TOPICS.length * csv.rows.length));
  assert.equal(stats.channelCount, TOPICS.length);
  assert.equal(stats.chunkCount, reader.chunkIndexes.length);
  assert.equal(stats.metadataCount, 1);
  for (const [id, count] of stats.channelMessageCounts) {
    assert.equal(count, BigInt(csv.rows.length), topicOf(reader, id));
  }
  assert.ok(reader.chunkIndexes.length >= 1);
  for (const ci of reader.chunkIndexes) assert.equal(ci.compression, '');
});

test('a sequential read with the stream reader sees the same records and CRCs', async () => {
  const { core, bytes, reader, messages, crc32 } = await loaded;
  // The stream reader checks both magics, every record's framing and every chunk's CRC.
  const stream = new core.McapStreamReader({ validateCrcs: true });
  stream.append(bytes);
  let count = 0;
  let dataEndCrc;
  for (let r; (r = stream.nextRecord()); ) {
    if (r.type === 'Message') ++count;
    if (r.type === 'DataEnd') dataEndCrc = r.dataSectionCrc;
  }
  assert.ok(stream.done(), 'the stream reader reached the trailing magic');
  assert.equal(count, messages.length);
  const dataEnd = Number(reader.footer.summaryStart) - 13;
  assert.equal(dataEndCrc, crc32(bytes.subarray(0, dataEnd)));
});

test('every channel holds the CSV columns of every row', async () => {
  const { reader, messages, csv } = await loaded;
  // Together the channels carry exactly the CSV's columns, under the CSV's names.
  const fields = new Set();
  const types = {};
  for (const topic of TOPICS) {
    const schema = schemaOf(reader, topic);
    for (const c of COMMON) assert.ok(c in schema.properties, `${topic} carries ${c}`);
    for (const [name, prop] of Object.entries(schema.properties)) {
      fields.add(name);
      types[name] = Array.isArray(prop.type) ? prop.type[0] : prop.type;
    }
  }
  assert.deepEqual([...fields].sort(), [...csv.header].sort());

  const byTopic = Object.fromEntries(TOPICS.map((t) => [t, []]));
  for (const m of messages) byTopic[topicOf(reader, m.channelId)].push(m);
  for (const topic of TOPICS) {
    const list = byTopic[topic];
    assert.equal(list.length, csv.rows.length, `${topic}: one message per CSV row`);
    const schema = schemaOf(reader, topic);
    list.forEach((m, i) => {
      assert.equal(m.sequence, i, `${topic} message ${i}: sequence`);
      assert.equal(m.publishTime, m.logTime);
      const json = JSON.parse(new TextDecoder().decode(m.data));
      assert.deepEqual(Object.keys(json).sort(), Object.keys(schema.properties).sort(), topic);
      for (const [name, value] of Object.entries(json)) {
        assertCell(csv.rows[i][csv.column(name)], value, types[name], `${topic} row ${i} ${name}`);
      }
    });
  }
});

test('log times follow the sample index and the file is in time order', async () => {
  const { reader, messages, metadata, csv } = await loaded;
  assert.equal(metadata.length, 1);
  const meta = metadata[0].metadata;
  for (const key of ['run_id', 'controller', 'scene', 'trajectory', 'dt', 'start_time_ns']) {
    assert.ok(meta.get(key), `armop.run metadata has ${key}`);
  }
  // What the run followed: the trajectory file (armop simulate) or the plan (armop serve).
  assert.equal(meta.get('trajectory'), process.env.ARMOP_EXPECT_TRAJECTORY || process.env.ARMOP_TRAJ_CSV);
  const start = BigInt(meta.get('start_time_ns'));
  const dt = Number(meta.get('dt'));
  const kColumn = csv.column('k');

  let previous = -1n;
  const lastByChannel = new Map();
  for (const m of messages) {
    assert.ok(m.logTime >= previous, 'the indexed reader yields messages in log-time order');
    previous = m.logTime;
    const k = JSON.parse(new TextDecoder().decode(m.data)).k;
    assert.equal(m.logTime, start + BigInt(Math.round(k * dt * 1e9)), `k ${k}`);
    const last = lastByChannel.get(m.channelId);
    if (last !== undefined) assert.ok(m.logTime > last, 'one sample per period per channel');
    lastByChannel.set(m.channelId, m.logTime);
  }
  // The CSV's k counts its rows; the first row is sample 0.
  csv.rows.forEach((row, i) => assert.equal(Number(row[kColumn]), i));
  assert.equal(reader.statistics.messageStartTime, start);
  assert.equal(reader.statistics.messageEndTime,
    start + BigInt(Math.round((csv.rows.length - 1) * dt * 1e9)));

  // A time window through the chunk indexes returns exactly the samples inside it, in reverse too.
  const lo = start + BigInt(Math.round(100 * dt * 1e9));
  const hi = start + BigInt(Math.round(199 * dt * 1e9));
  const windowed = [];
  for await (const m of reader.readMessages({ startTime: lo, endTime: hi, reverse: true })) windowed.push(m);
  assert.equal(windowed.length, 100 * TOPICS.length);
  for (let i = 1; i < windowed.length; ++i) assert.ok(windowed[i].logTime <= windowed[i - 1].logTime);
  assert.ok(windowed.every((m) => m.logTime >= lo && m.logTime <= hi));
});
