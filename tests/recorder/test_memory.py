"""The recorder's memory stays flat however long it records (issue 16's soak: +124 % in 30 min).

Cause: Rerun's ``FileSink`` with its default ``write_footer=True`` keeps a manifest entry per
chunk in memory until the file is closed (documented in ``rerun.FileSink``). A live recorder
makes many small chunks (the batcher flushes every 200 ms, one chunk per entity), so its memory
grew with the recording's length. Here every row is made its own chunk (``RERUN_FLUSH_NUM_ROWS=1``,
Rerun's documented variable, read when the stream is created), so thousands of chunks go through
the recorder's own ``open_recording`` + ``Mapper`` + ``RerunWriter`` in a second or two.

Measured on this machine (2 cores): ~3 kB of resident memory per chunk with the footer (5000
RollerStates, ~17 600 chunks: +54 MB), ~0 without (+0.3 MB).
"""

from __future__ import annotations

import gc

import pytest

from rg_common import codec, keys
from rg_common import messages as m
from rg_recorder.core import Mapper
from rg_recorder.writer import RerunWriter, SinkOptions, open_recording

from tests.recorder.rrd import read_rrd

HAND = "rg3"
T0 = 1_700_000_000.0
WARMUP_MSGS = 2500
"""As many as measured, so that allocator pools and Rerun's buffers have settled (after a warm-up
of only 500 the fixed recorder still grew 5 MB once on a loaded machine)."""
MSGS = 2500
"""RollerStates after the warm-up: ~2.8 rows each (position, velocity, and the hand's 4 entities
every 4th message, at 50 Hz of stamp time), so ~7000 chunks; with the footer 2.4-3.7 kB each here
(before the fix, measured here: +17 MB and +26 MB over these 7000 chunks; after: +1.8 to +2.8 MB
on a machine loaded by a soak)."""
MAX_GROWTH_KIB = 8192
"""Bound: under 1.2 kB per chunk, half or less of what the per-chunk manifest costs."""


def rss_kib() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError("no VmRSS")


@pytest.mark.slow
def test_recorder_memory_does_not_grow_with_the_number_of_chunks(tmp_path, monkeypatch):
    monkeypatch.setenv("RERUN_FLUSH_NUM_ROWS", "1")  # every row its own chunk: the worst case, fast
    out = tmp_path / "long.rrd"
    writer = RerunWriter(open_recording("rg_test", "memory-test", SinkOptions(out=str(out))))
    mapper = Mapper(HAND)
    key = keys.state_rollers(HAND)

    def record(first: int, n: int) -> None:
        for i in range(first, first + n):
            t = T0 + 0.005 * i
            msg = m.RollerState(t, [0.001 * i] * 12, [0.0] * 12)
            writer.write([mapper.map_sample(key, codec.encode(msg), t)])
        writer.flush()

    try:
        record(0, WARMUP_MSGS)
        gc.collect()
        before = rss_kib()
        rows_before = writer.rows
        record(WARMUP_MSGS, MSGS)
        gc.collect()
        growth = rss_kib() - before
        chunks = writer.rows - rows_before
    finally:
        writer.close()
    assert chunks > 6000  # the measurement is about many chunks
    assert growth < MAX_GROWTH_KIB, f"recorder RSS grew {growth} kiB over {chunks} chunks"
    # the file is still complete and readable without a footer
    _, ents = read_rrd(out)
    assert ents[f"/{key}/position"].rows == WARMUP_MSGS + MSGS
