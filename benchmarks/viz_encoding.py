"""Protobuf against JSON for the Foxglove channels of a log (not a test): bytes per message of each
`viz/*` channel as logged (protobuf, Foxglove's schemas) and as the same messages in Foxglove's
JSON form, raw (what the live dashboard's WebSocket carries) and zstd-compressed (what the MCAP
chunks hold).

    .venv/bin/python benchmarks/viz_encoding.py out/arms/run.mcap
"""

from __future__ import annotations

import json
import sys

import zstandard
from google.protobuf import descriptor_pb2, descriptor_pool, json_format, message_factory
from mcap.reader import make_reader


def main(path: str) -> int:
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        channels = {}
        for ch in summary.channels.values():
            if "/viz/" not in ch.topic:
                continue
            schema = summary.schemas[ch.schema_id]
            pool = descriptor_pool.DescriptorPool()
            for fd in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
                pool.Add(fd)
            channels[ch.topic] = (
                message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name)),
                [],
            )
        for _schema, ch, m in reader.iter_messages():
            if ch.topic in channels:
                channels[ch.topic][1].append(m.data)
    z = zstandard.ZstdCompressor()
    for topic, (cls, datas) in channels.items():
        if not datas:
            continue
        pb = b"".join(datas)
        js = b"".join(
            json.dumps(json_format.MessageToDict(cls.FromString(d)), separators=(",", ":")).encode()
            for d in datas
        )
        n = len(datas)
        print(
            f"{topic}: {n} messages; protobuf {len(pb) / n:.0f} B (zstd {len(z.compress(pb)) / n:.0f}), "
            f"JSON {len(js) / n:.0f} B (zstd {len(z.compress(js)) / n:.0f}) per message"
        )
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: benchmarks/viz_encoding.py RUN.mcap")
    sys.exit(main(sys.argv[1]))
