#!/usr/bin/env python3
"""Read a pkmctl MCAP log with the reference Python `mcap` package and print JSON.

usage: read_mcap.py FILE [--log-times] [--chunks]

Reads the file linearly with mcap's StreamReader (which also works on a file whose
writer was killed: reading stops at the first incomplete record) and, when the file has
a footer, also through the summary and indexes with make_reader (what Foxglove uses).

Prints one JSON object:
  complete         footer and closing magic read
  error            why linear reading stopped early (null for a complete file)
  library          the Header's library string
  topics           {topic: {schema_name, schema_encoding, message_encoding, count}}
  message_count    messages read
  invalid_json     messages of json channels whose body is not JSON, and jsonschema
                   schemas that are not JSON (protobuf channels are the SDK's types)
  summary          for a complete file: counts from the summary section and from the
                   indexed reader (null otherwise)
  log_times        with --log-times: {topic: [log_time_ns, ...]}
  chunks           with --chunks, for a complete file: [{offset, length}, ...] of the
                   summary's chunk indexes, in file order
  metadata         for a complete file: {name: {key: value}} of the metadata records
  attachments      for a complete file: {name: {media_type, size}}
"""

import json
import sys

try:
    from mcap.reader import make_reader
    from mcap.records import Channel, Footer, Header, Message, Schema
    from mcap.stream_reader import StreamReader
except ImportError:
    sys.stderr.write("python package `mcap` missing: run `pip install mcap`\n")
    sys.exit(3)


def linear(path, want_times):
    schemas, channels = {}, {}
    counts, times = {}, {}
    out = {"complete": False, "error": None, "library": None, "invalid_json": []}
    with open(path, "rb") as f:
        reader = StreamReader(f, validate_crcs=True, record_size_limit=256 * 2**20)
        try:
            for record in reader.records:
                if isinstance(record, Header):
                    out["library"] = record.library
                elif isinstance(record, Schema):
                    schemas[record.id] = record
                    try:
                        if record.encoding == "jsonschema":
                            json.loads(record.data)
                    except ValueError:
                        out["invalid_json"].append("schema " + record.name)
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    channel = channels[record.channel_id]
                    counts[channel.topic] = counts.get(channel.topic, 0) + 1
                    if want_times:
                        times.setdefault(channel.topic, []).append(record.log_time)
                    try:
                        if channel.message_encoding == "json":
                            json.loads(record.data)
                    except ValueError:
                        out["invalid_json"].append(channel.topic)
                elif isinstance(record, Footer):
                    out["complete"] = True
        except Exception as e:  # a truncated file ends in an exception; report it
            out["error"] = "%s: %s" % (type(e).__name__, e)
    topics = {}
    for channel in channels.values():
        schema = schemas.get(channel.schema_id)
        topics[channel.topic] = {
            "schema_name": schema.name if schema else "",
            "schema_encoding": schema.encoding if schema else "",
            "message_encoding": channel.message_encoding,
            "count": counts.get(channel.topic, 0),
        }
    out["topics"] = topics
    out["message_count"] = sum(counts.values())
    if want_times:
        out["log_times"] = times
    return out


def indexed(path, want_chunks):
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        chunks = sorted(
            (c.chunk_start_offset, c.chunk_length) for c in summary.chunk_indexes
        )
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = {
            a.name: {"media_type": a.media_type, "size": len(a.data)}
            for a in reader.iter_attachments()
        }
        stats = summary.statistics
        by_channel = {
            summary.channels[cid].topic: n
            for cid, n in stats.channel_message_counts.items()
        }
        counted = {}
        for _schema, channel, _message in reader.iter_messages():
            counted[channel.topic] = counted.get(channel.topic, 0) + 1
        return {
            "message_count": stats.message_count,
            "chunk_count": stats.chunk_count,
            "channel_message_counts": by_channel,
            "indexed_counts": counted,
            "chunks": [{"offset": o, "length": n} for o, n in chunks]
            if want_chunks
            else None,
            "metadata": metadata,
            "attachments": attachments,
        }


def main():
    args = sys.argv[1:]
    if not args:
        sys.stderr.write(__doc__)
        sys.exit(2)
    path = args[0]
    out = linear(path, "--log-times" in args)
    out["summary"] = indexed(path, "--chunks" in args) if out["complete"] else None
    print(json.dumps(out, sort_keys=True))


if __name__ == "__main__":
    main()
