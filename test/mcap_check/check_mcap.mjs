// Checks rosbag2 MCAP files the way Foxglove reads them, with Foxglove's own libraries.
//
//   node check_mcap.mjs FILE.mcap [FILE.mcap ...]
//
// For each file, on stdout one line of JSON: {"file", "profile", "library", "messages",
// "chunks", "schemas", "channels": {topic: {"schema", "messages"}}, "metadata": [names]}.
// The first problem ends the run with exit status 1 and "check_mcap: FILE: PROBLEM" on stderr.
//
// What is checked (what Foxglove, or a reader built on @mcap/core, trips on):
// - the whole file in one streaming pass (McapStreamReader, CRCs validated): leading and
//   trailing magic, every record well formed, chunk CRCs, a footer at the end and nothing after;
// - the data section CRC of the DataEnd record (no @mcap/core reader checks it);
// - the indexed view (McapIndexedReader): footer, summary CRC, summary offsets, chunk indexes,
//   statistics, metadata indexes;
// - the summary agrees with the data: the same schemas and channels as the data section, the
//   statistics' message count, per-channel counts, schema/channel/chunk/metadata counts and
//   message time range equal to what the streaming pass found;
// - the ros2 profile; every schema encoding "ros2msg" and every channel message encoding "cdr",
//   every channel's schema present and parsing (@foxglove/rosmsg, ros2 mode), the
//   offered_qos_profiles channel metadata that rosbag2 writes;
// - every message, read through the chunk indexes with CRCs validated, in log time order,
//   decodes (@foxglove/rosmsg2-serialization) and uses its whole payload (up to the padding to
//   4 bytes that DDS adds), and the indexed read yields as many messages per channel as the
//   stream.
import { crc32 } from "@foxglove/crc";
import { parse as parseMessageDefinition } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { readFile } from "node:fs/promises";

class BagProblem extends Error {}

function require(condition, problem) {
  if (!condition) {
    throw new BagProblem(problem);
  }
}

// An in-memory IReadable: the bags the tests record are small, and one read keeps it simple.
function bufferReadable(bytes) {
  return {
    size: async () => BigInt(bytes.byteLength),
    read: async (offset, size) => {
      require(offset + size <= BigInt(bytes.byteLength),
        `read of ${size} bytes at ${offset} past the end (${bytes.byteLength} bytes)`);
      return bytes.subarray(Number(offset), Number(offset + size));
    },
  };
}

function sameRecord(a, b, fields) {
  return fields.every((field) => {
    const x = a[field];
    const y = b[field];
    if (x instanceof Uint8Array && y instanceof Uint8Array) {
      return x.length === y.length && x.every((value, i) => value === y[i]);
    }
    if (x instanceof Map && y instanceof Map) {
      return x.size === y.size && [...x].every(([key, value]) => y.get(key) === value);
    }
    return x === y;
  });
}

function streamPass(bytes, decompressHandlers) {
  const stream = new McapStreamReader({ decompressHandlers, validateCrcs: true,
    includeChunks: true });
  stream.append(bytes);
  // what the data section holds (the summary section repeats schemas and channels)
  const seen = {
    header: undefined, schemas: new Map(), channels: new Map(), messages: new Map(),
    chunks: 0, metadata: 0, startTime: undefined, endTime: undefined, dataEnd: false,
    footer: false,
  };
  let record;
  while ((record = stream.nextRecord())) {
    if (seen.dataEnd && record.type !== "Footer") {
      continue;
    }
    switch (record.type) {
      case "Header":
        seen.header = record;
        break;
      case "Schema":
        seen.schemas.set(record.id, record);
        break;
      case "Channel":
        seen.channels.set(record.id, record);
        break;
      case "Chunk":
        seen.chunks += 1;
        break;
      case "Message":
        seen.messages.set(record.channelId, (seen.messages.get(record.channelId) ?? 0) + 1);
        if (seen.startTime === undefined || record.logTime < seen.startTime) {
          seen.startTime = record.logTime;
        }
        if (seen.endTime === undefined || record.logTime > seen.endTime) {
          seen.endTime = record.logTime;
        }
        break;
      case "Metadata":
        seen.metadata += 1;
        break;
      case "DataEnd":
        seen.dataEnd = true;
        break;
      case "Footer":
        seen.footer = true;
        break;
      default:
        break;
    }
  }
  require(stream.done(), "incomplete: no footer and closing magic at the end (or bytes after)");
  require(seen.header !== undefined, "no Header record");
  require(seen.dataEnd, "no DataEnd record");
  require(seen.footer, "no Footer record");
  return seen;
}

// @mcap/support (zstd, lz4, bz2 in WebAssembly) costs most of a run's time to import and load,
// and most bags are uncompressed: it is loaded for the first file that needs it.
let supportHandlers;

async function decompressHandlersLoaded() {
  if (supportHandlers === undefined) {
    const { loadDecompressHandlers } = await import("@mcap/support");
    supportHandlers = await loadDecompressHandlers();
  }
  return supportHandlers;
}

async function checkFile(file) {
  const bytes = new Uint8Array(await readFile(file));
  let decompressHandlers = supportHandlers ?? {};
  let seen;
  try {
    try {
      seen = streamPass(bytes, decompressHandlers);
    } catch (error) {
      if (!/Unsupported compression/.test(error.message) || supportHandlers !== undefined) {
        throw error;
      }
      decompressHandlers = await decompressHandlersLoaded();
      seen = streamPass(bytes, decompressHandlers);
    }
  } catch (error) {
    throw new BagProblem(`streaming read: ${error.message}`);
  }
  require(seen.header.profile === "ros2", `profile "${seen.header.profile}", not "ros2"`);

  let reader;
  try {
    reader = await McapIndexedReader.Initialize({ readable: bufferReadable(bytes),
      decompressHandlers });
  } catch (error) {
    throw new BagProblem(`indexed read: ${error.message}`);
  }
  if (reader.dataSectionCrc !== undefined) {
    const crc = crc32(bytes.subarray(0, Number(reader.dataEndOffset)));
    require(crc === reader.dataSectionCrc,
      `data section CRC ${crc}, DataEnd says ${reader.dataSectionCrc}`);
  }

  const stats = reader.statistics;
  require(stats !== undefined, "no Statistics record in the summary");
  const streamed = [...seen.messages.values()].reduce((a, b) => a + b, 0);
  require(Number(stats.messageCount) === streamed,
    `statistics: ${stats.messageCount} messages, the data section has ${streamed}`);
  require(stats.schemaCount === seen.schemas.size,
    `statistics: ${stats.schemaCount} schemas, the data section has ${seen.schemas.size}`);
  require(stats.channelCount === seen.channels.size,
    `statistics: ${stats.channelCount} channels, the data section has ${seen.channels.size}`);
  require(stats.chunkCount === seen.chunks,
    `statistics: ${stats.chunkCount} chunks, the data section has ${seen.chunks}`);
  require(stats.chunkCount === reader.chunkIndexes.length,
    `statistics: ${stats.chunkCount} chunks, ${reader.chunkIndexes.length} chunk indexes`);
  require(stats.metadataCount === seen.metadata,
    `statistics: ${stats.metadataCount} metadata records, the data section has ${seen.metadata}`);
  require(reader.metadataIndexes.length === seen.metadata,
    `${reader.metadataIndexes.length} metadata indexes, ${seen.metadata} metadata records`);
  if (streamed > 0) {
    require(stats.messageStartTime === seen.startTime && stats.messageEndTime === seen.endTime,
      `statistics: messages from ${stats.messageStartTime} to ${stats.messageEndTime}, the ` +
      `data section has ${seen.startTime} to ${seen.endTime}`);
  }

  require(reader.schemasById.size === seen.schemas.size,
    `summary: ${reader.schemasById.size} schemas, the data section has ${seen.schemas.size}`);
  require(reader.channelsById.size === seen.channels.size,
    `summary: ${reader.channelsById.size} channels, the data section has ${seen.channels.size}`);
  for (const [id, schema] of seen.schemas) {
    const summary = reader.schemasById.get(id);
    require(summary !== undefined && sameRecord(schema, summary, ["name", "encoding", "data"]),
      `schema ${id} (${schema.name}) differs between data and summary`);
  }

  const decoders = new Map();
  const channels = {};
  for (const [id, channel] of reader.channelsById) {
    const inData = seen.channels.get(id);
    require(inData !== undefined && sameRecord(channel, inData,
      ["topic", "schemaId", "messageEncoding", "metadata"]),
    `channel ${id} (${channel.topic}) differs between data and summary`);
    const schema = reader.schemasById.get(channel.schemaId);
    require(schema !== undefined, `channel ${channel.topic}: no schema ${channel.schemaId}`);
    require(schema.encoding === "ros2msg",
      `channel ${channel.topic}: schema encoding "${schema.encoding}", not "ros2msg"`);
    require(channel.messageEncoding === "cdr",
      `channel ${channel.topic}: message encoding "${channel.messageEncoding}", not "cdr"`);
    require(channel.metadata.has("offered_qos_profiles"),
      `channel ${channel.topic}: no offered_qos_profiles metadata`);
    let definitions;
    try {
      definitions = parseMessageDefinition(new TextDecoder().decode(schema.data), { ros2: true });
    } catch (error) {
      throw new BagProblem(`schema ${schema.name} does not parse: ${error.message}`);
    }
    decoders.set(id, new MessageReader(definitions));
    const count = Number(stats.channelMessageCounts.get(id) ?? 0n);
    require(count === (seen.messages.get(id) ?? 0),
      `statistics: ${count} messages on ${channel.topic}, the data section has ` +
      `${seen.messages.get(id) ?? 0}`);
    require(!(channel.topic in channels), `two channels for topic ${channel.topic}`);
    channels[channel.topic] = { schema: schema.name, messages: count };
  }

  const indexed = new Map();
  let last = -1n;
  for await (const message of reader.readMessages({ validateCrcs: true })) {
    const decoder = decoders.get(message.channelId);
    const topic = reader.channelsById.get(message.channelId)?.topic;
    require(decoder !== undefined, `message on unknown channel ${message.channelId}`);
    require(message.logTime >= last, `${topic}: messages out of log time order`);
    last = message.logTime;
    try {
      decoder.readMessage(message.data);
    } catch (error) {
      throw new BagProblem(`${topic}: message ${message.sequence} at ${message.logTime} does ` +
        `not decode: ${error.message}`);
    }
    // DDS pads a serialized payload to a multiple of 4 bytes (Fast DDS without saying so in
    // the encapsulation options); more than that means schema and payload disagree.
    const used = decoder.lastReadByteLength();
    const size = message.data.byteLength;
    require(size === used || size === 4 * Math.ceil(used / 4),
      `${topic}: message at ${message.logTime} decodes from ${used} of its ` +
      `${size} bytes (schema and payload disagree)`);
    indexed.set(message.channelId, (indexed.get(message.channelId) ?? 0) + 1);
  }
  for (const [id, channel] of reader.channelsById) {
    require((indexed.get(id) ?? 0) === (seen.messages.get(id) ?? 0),
      `${channel.topic}: ${indexed.get(id) ?? 0} messages through the chunk indexes, ` +
      `${seen.messages.get(id) ?? 0} in the data section`);
  }

  const metadata = [];
  for await (const record of reader.readMetadata()) {
    metadata.push(record.name);
  }
  require(metadata.length === seen.metadata,
    `${metadata.length} metadata records through the indexes, ${seen.metadata} in the data`);

  return {
    file, profile: seen.header.profile, library: seen.header.library, messages: streamed,
    chunks: seen.chunks, schemas: seen.schemas.size, channels, metadata,
  };
}

const files = process.argv.slice(2);
if (files.length === 0) {
  console.error("usage: node check_mcap.mjs FILE.mcap [FILE.mcap ...]");
  process.exit(2);
}
for (const file of files) {
  try {
    console.log(JSON.stringify(await checkFile(file)));
  } catch (error) {
    const problem = error instanceof BagProblem ? error.message : (error.stack ?? String(error));
    console.error(`check_mcap: ${file}: ${problem}`);
    process.exit(1);
  }
}
