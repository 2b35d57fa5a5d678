#!/usr/bin/env python3
"""Read an MCAP file with the `mcap` Python package (Foxglove's reference reader) and print
what it holds as JSON, for tests/tests/bag_mcap_python.rs.

Every record is streamed with chunk and data-section CRC validation on; the summary section is
read with the seeking reader. Printed:

    {"profile", "library", "record_counts": {opcode name: n}, "chunk_compressions": [...],
     "schemas": [{"id", "name", "encoding", "data"}],
     "channels": [{"id", "topic", "schema_id", "message_encoding", "metadata"}],
     "messages_per_channel": {id: n}, "statistics": {"message_count", "channel_count",
     "schema_count", "chunk_count", "message_start_time", "message_end_time"}}

Usage: check_mcap.py FILE.mcap
"""

from __future__ import annotations

import json
import sys
from collections import Counter

from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import StreamReader


def main() -> int:
    path = sys.argv[1]
    counts: Counter = Counter()
    compressions: list[str] = []
    schemas: dict[int, dict] = {}
    channels: dict[int, dict] = {}
    per_channel: Counter = Counter()
    with open(path, 'rb') as f:
        for record in StreamReader(f, skip_magic=False, emit_chunks=False, validate_crcs=True).records:
            counts[type(record).__name__] += 1
            if isinstance(record, Schema):
                schemas[record.id] = {
                    'id': record.id,
                    'name': record.name,
                    'encoding': record.encoding,
                    'data': record.data.decode(),
                }
            elif isinstance(record, Channel):
                channels[record.id] = {
                    'id': record.id,
                    'topic': record.topic,
                    'schema_id': record.schema_id,
                    'message_encoding': record.message_encoding,
                    'metadata': dict(record.metadata),
                }
            elif isinstance(record, Message):
                per_channel[record.channel_id] += 1
    with open(path, 'rb') as f:
        for record in StreamReader(f, emit_chunks=True).records:
            if isinstance(record, Chunk):
                compressions.append(record.compression)
    with open(path, 'rb') as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        stats = summary.statistics if summary else None
    out = {
        'profile': header.profile,
        'library': header.library,
        'record_counts': dict(counts),
        'chunk_compressions': sorted(set(compressions)),
        'schemas': list(schemas.values()),
        'channels': list(channels.values()),
        'messages_per_channel': {str(k): v for k, v in per_channel.items()},
        'statistics': None if stats is None else {
            'message_count': stats.message_count,
            'channel_count': stats.channel_count,
            'schema_count': stats.schema_count,
            'chunk_count': stats.chunk_count,
            'message_start_time': stats.message_start_time,
            'message_end_time': stats.message_end_time,
        },
    }
    json.dump(out, sys.stdout)
    return 0


if __name__ == '__main__':
    sys.exit(main())
