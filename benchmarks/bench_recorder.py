"""Throughput and file size of the recorder's worker path (decode + map + write), no Zenoh.

``uv run python benchmarks/bench_recorder.py [--messages 5000] [--batch 50] [--out /tmp/bench.rrd]``

Feeds encoded RollerState (and one ObjectPose per ``--pose-every``) samples through
:class:`~rg_recorder.core.Mapper` and :class:`~rg_recorder.writer.RerunWriter` in batches of
``--batch`` (the worker's batch at 100 Hz x 50 ms window is ~5 RollerStates + ~2 poses) and
prints messages per second and bytes per RollerState of the closed ``.rrd``.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time

from rg_common import codec, keys
from rg_common import messages as m
from rg_common.geometry import Pose

from rg_recorder.core import Mapper
from rg_recorder.writer import RerunWriter, SinkOptions, open_recording

T0_S = 1_700_000_000.0
DT_S = 0.01


def payloads(n: int, pose_every: int) -> list[tuple[str, bytes, float]]:
    out = []
    for i in range(n):
        t = T0_S + i * DT_S
        out.append((keys.state_rollers(), codec.encode(m.RollerState(t, tuple(math.sin(t + j) for j in range(12)), (0.0,) * 12)), t))
        if pose_every and i % pose_every == 0:
            out.append((keys.state_object_pose(), codec.encode(m.ObjectPose(t, Pose.identity(), "bench")), t))
    return out


def run(n: int, batch: int, pose_every: int, out: str) -> dict:
    items = payloads(n, pose_every)
    rec = open_recording("rg_recorder_bench", None, SinkOptions(out=out))
    writer = RerunWriter(rec)
    mapper = Mapper()
    t = time.perf_counter()
    for k in range(0, len(items), batch):
        writer.write([mapper.map_sample(key, p, arr) for key, p, arr in items[k:k + batch]])
    t_write = time.perf_counter() - t
    writer.close()
    t_total = time.perf_counter() - t
    size = os.path.getsize(out)
    return {"messages": len(items), "batch": batch, "msg_per_s_write": len(items) / t_write, "msg_per_s_incl_close": len(items) / t_total,
            "rrd_bytes": size, "bytes_per_1000_roller_states": size * 1000 / n}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="benchmarks/bench_recorder.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--messages", type=int, default=5000, help="RollerState messages (default: %(default)s)")
    p.add_argument("--batch", type=int, default=50, help="samples per write (default: %(default)s)")
    p.add_argument("--pose-every", type=int, default=0, help="add one ObjectPose every N RollerStates (default: none)")
    p.add_argument("--out", default=None, help="the .rrd to write (default: a temporary file)")
    a = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        r = run(a.messages, a.batch, a.pose_every, a.out or os.path.join(d, "bench.rrd"))
    for k, v in r.items():
        print(f"{k}: {v:.0f}" if isinstance(v, float) else f"{k}: {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
