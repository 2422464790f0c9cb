"""The MCAP logger rotates by size into files that are each valid alone, reads back as one set,
and stops logging — without raising — when the disk is full."""

import base64
import json
import os
import time

from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer

from safewbc.runtime.mcap_log import (
    McapLogger,
    _pack_chunk_index,
    log_files,
    messages_by_topic,
    read_records,
)


def _fill(logger, n, size=1500):
    for i in range(n):  # random padding: zstd cannot shrink it
        pad = base64.b64encode(os.urandom(size)).decode()
        logger.write("safewbc/g1/state", json.dumps({"i": i, "pad": pad}).encode(), time.time_ns(), i)


def test_rotation_gives_files_valid_alone_that_read_back_as_one_log(tmp_path):
    path = tmp_path / "run.mcap"
    logger = McapLogger(path, "g1", chunk_bytes=16 * 1024, rotate_bytes=1024 * 1024)
    logger.metadata("stack", {"json": "{}"})
    logger.write("safewbc/g1/config", b'{"config": 1}', 1, 0)
    _fill(logger, 3000)  # ~6 MB before compression
    logger.close()
    files = log_files(path)
    assert len(files) >= 2 and files == logger.files and files[0] == path
    assert log_files(tmp_path) == files  # the directory names the same set
    for f in files:  # every file alone: complete (summary), with the configuration
        _, channels, messages = read_records(f)
        topics = [channels[m.channel_id].topic for m in messages]
        assert "safewbc/g1/config" in topics, f
        assert f.read_bytes().endswith(b"\x89MCAP0\r\n"), f"{f} has no footer"
    by_topic = messages_by_topic(path)
    assert [json.loads(raw)["i"] for _, raw in by_topic["safewbc/g1/state"]] == list(range(3000))
    assert len(by_topic["safewbc/g1/config"]) == 1  # repeated per file, read once
    assert len(messages_by_topic(files[-1])["safewbc/g1/state"]) < 3000  # one file alone


def test_a_full_disk_stops_the_logging_not_the_caller():
    logger = McapLogger("/dev/full", "g1", chunk_bytes=4096, flush_s=0.01)
    _fill(logger, 200)  # never raises
    time.sleep(0.05)
    assert logger.error is not None and "No space left" in logger.error, logger.error
    logger.close()


def _write_chunks(path, pack: bool) -> None:
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=2048, compression=CompressionType.ZSTD, index_types=IndexType.CHUNK)
        if pack:
            _pack_chunk_index(w)
        w.start(profile="", library="test")
        sid = w.register_schema("S", "jsonschema", b"{}")
        cid = w.register_channel("safewbc/g1/state", "json", sid)
        for i in range(400):
            w.add_message(cid, 1000 + i, json.dumps({"i": i, "x": [i * 0.1] * 20}).encode(), 1000 + i, i)
        w.finish()


def test_the_packed_chunk_index_writes_the_same_file_as_the_library(tmp_path):
    """The logger keeps the chunk index as bytes (bounded memory); the file must not change."""
    _write_chunks(tmp_path / "packed.mcap", pack=True)
    _write_chunks(tmp_path / "plain.mcap", pack=False)
    packed = (tmp_path / "packed.mcap").read_bytes()
    assert packed == (tmp_path / "plain.mcap").read_bytes()
    with open(tmp_path / "packed.mcap", "rb") as f:  # the index leads a reader to every chunk
        reader = make_reader(f)
        summary = reader.get_summary()
        assert len(summary.chunk_indexes) > 20
        assert [m.sequence for _, _, m in reader.iter_messages()] == list(range(400))
