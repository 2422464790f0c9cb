"""The MCAP logger rotates by size into files that are each valid alone, reads back as one set,
and stops logging — without raising — when the disk is full."""

import base64
import json
import os
import time

from safewbc.runtime.mcap_log import McapLogger, log_files, messages_by_topic, read_records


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
