"""Imperative shell around a Rerun ``RecordingStream``: sinks, batching, flushing.

Scalar samples of a batch are grouped by entity and sent with one ``send_columns`` per entity
(a Python ``rr.log`` costs ~50-80 us; a joint state has 24 series); everything else is
``rr.log`` with both timelines set. One writer is used from one thread only.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import rerun as rr

from .core import ARRIVAL_TIMELINE, STAMP_TIMELINE, LogOp, Mapped, ScalarOp

log = logging.getLogger("rg.recorder")

DEFAULT_APPLICATION_ID = "roller_grasper"
SPAWN_PORT = 9876
"""gRPC port of a spawned native viewer (Rerun's default)."""
DEFAULT_GRPC_PORT = 9876
DEFAULT_WEB_PORT = 9090
FLUSH_TIMEOUT_S = 10.0


@dataclass(frozen=True)
class SinkOptions:
    out: str | None = "recording.rrd"
    spawn: bool = False
    connect_viewer: str | None = None
    serve_web: bool = False
    grpc_port: int = DEFAULT_GRPC_PORT
    web_port: int = DEFAULT_WEB_PORT
    open_browser: bool = False


def proxy_url(port: int, host: str = "127.0.0.1") -> str:
    return f"rerun+http://{host}:{port}/proxy"


def open_recording(application_id: str, recording_id: str | None, sinks: SinkOptions) -> rr.RecordingStream:
    """A recording stream with the requested sinks (file, spawned/remote viewer, web)."""
    rec = rr.RecordingStream(application_id, recording_id=recording_id)
    targets: list = []
    if sinks.out:
        targets.append(rr.FileSink(sinks.out))
    urls: list[str] = []
    if sinks.spawn:
        rr.spawn(port=SPAWN_PORT, connect=False, recording=rec)
        urls.append(proxy_url(SPAWN_PORT))
    if sinks.connect_viewer and sinks.connect_viewer not in urls:
        urls.append(sinks.connect_viewer)
    targets.extend(rr.GrpcSink(u) for u in urls)
    if sinks.serve_web:
        targets.append(rr.GrpcServerSink(port=sinks.grpc_port))
    if not targets:
        raise ValueError("no Rerun sink: give --out, --spawn, --connect-viewer or --serve-web")
    rec.set_sinks(*targets)
    if sinks.serve_web:
        rr.serve_web_viewer(web_port=sinks.web_port, open_browser=sinks.open_browser, connect_to=proxy_url(sinks.grpc_port))
        log.info("web viewer on http://127.0.0.1:%d (data at %s)", sinks.web_port, proxy_url(sinks.grpc_port))
    return rec


class RerunWriter:
    """Writes :class:`~rg_recorder.core.Mapped` batches into one recording stream."""

    def __init__(self, rec: rr.RecordingStream):
        self.rec = rec
        self.rows = 0
        """Rows written (scalar samples plus log calls)."""

    def write(self, batch: Iterable[Mapped]) -> None:
        columns: dict[str, tuple[list[float], list[float], list[float]]] = {}
        last_times: tuple[float, float] | None = None
        for m in batch:
            for op in m.ops:
                if isinstance(op, ScalarOp):
                    col = columns.get(op.path)
                    if col is None:
                        col = columns[op.path] = ([], [], [])
                    col[0].append(m.stamp_s)
                    col[1].append(m.arrival_s)
                    col[2].append(op.value)
                    continue
                assert isinstance(op, LogOp)
                if op.static:
                    self.rec.log(op.path, *op.archetypes, static=True)
                else:
                    if last_times != (m.stamp_s, m.arrival_s):
                        self.rec.set_time(STAMP_TIMELINE, timestamp=m.stamp_s)
                        self.rec.set_time(ARRIVAL_TIMELINE, timestamp=m.arrival_s)
                        last_times = (m.stamp_s, m.arrival_s)
                    self.rec.log(op.path, *op.archetypes)
                self.rows += 1
        for path, (stamps, arrivals, values) in columns.items():
            self.rec.send_columns(
                path,
                indexes=[rr.TimeColumn(STAMP_TIMELINE, timestamp=np.asarray(stamps)),
                         rr.TimeColumn(ARRIVAL_TIMELINE, timestamp=np.asarray(arrivals))],
                columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)),
            )
            self.rows += len(values)

    def flush(self, timeout_s: float = FLUSH_TIMEOUT_S) -> None:
        self.rec.flush(timeout_sec=timeout_s)

    def close(self) -> None:
        """Flush everything and close all sinks (writes the .rrd footer)."""
        try:
            self.flush()
        finally:
            self.rec.disconnect()
