"""Imperative shell around a Rerun ``RecordingStream``: sinks, batching, flushing.

Every operation is one ``rr.log`` with both timelines set; Rerun's batcher packs the rows into
chunks. (``send_columns`` per entity was tried: each call makes its own chunk, so with the
small batches of a live recorder the file grew to ~6 MB per 1000 RollerStates.) One writer is
used from one thread only.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from dataclasses import dataclass

import rerun as rr

from . import scene

from .core import ARRIVAL_TIMELINE, STAMP_TIMELINE, Mapped

log = logging.getLogger("rg.recorder")

DEFAULT_APPLICATION_ID = "roller_grasper"
SPAWN_PORT = 9876
"""gRPC port of a spawned native viewer (Rerun's default)."""
DEFAULT_GRPC_PORT = 9876
DEFAULT_WEB_PORT = 9090
FLUSH_TIMEOUT_S = 3.0


@dataclass(frozen=True)
class SinkOptions:
    out: str | None = "recording.rrd"
    spawn: bool = False
    connect_viewer: str | None = None
    serve_web: bool = False
    grpc_port: int = DEFAULT_GRPC_PORT
    web_port: int = DEFAULT_WEB_PORT
    open_browser: bool = False
    write_footer: bool = False
    """Write Rerun's RRD footer (a manifest of every chunk) when the file is closed. Off by
    default: to write it, the ``FileSink`` keeps per-chunk metadata in memory for its whole
    life, so a live recorder grew linearly (~165 kB/s, +124 % in 30 min; see the README). A
    file without it is a valid RRD; ``rerun rrd optimize`` (or ``merge``) adds one afterwards."""


def proxy_url(port: int, host: str = "127.0.0.1") -> str:
    return f"rerun+http://{host}:{port}/proxy"


def open_recording(application_id: str, recording_id: str | None, sinks: SinkOptions,
                   blueprint=None, batcher_config: rr.ChunkBatcherConfig | None = None) -> rr.RecordingStream:
    """A recording stream with the requested sinks (file, spawned/remote viewer, web), with
    ``blueprint`` (default: :func:`rg_recorder.scene.blueprint`) sent first, so a recording
    opens laid out. ``batcher_config``: Rerun's micro-batching (default: its own, or the
    ``RERUN_FLUSH_*`` variables)."""
    rec = rr.RecordingStream(application_id, recording_id=recording_id, batcher_config=batcher_config)
    targets: list = []
    if sinks.out:
        targets.append(rr.FileSink(sinks.out, write_footer=sinks.write_footer))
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
    rec.send_blueprint(blueprint if blueprint is not None else scene.blueprint(), make_active=True, make_default=True)
    if sinks.serve_web:
        rr.serve_web_viewer(web_port=sinks.web_port, open_browser=sinks.open_browser, connect_to=proxy_url(sinks.grpc_port))
        log.info("web viewer on http://127.0.0.1:%d (data at %s)", sinks.web_port, proxy_url(sinks.grpc_port))
    return rec


class RerunWriter:
    """Writes :class:`~rg_recorder.core.Mapped` batches into one recording stream."""

    def __init__(self, rec: rr.RecordingStream):
        self.rec = rec
        self.rows = 0
        """Log calls made (one row each)."""

    def write(self, batch: Iterable[Mapped]) -> None:
        last_times: tuple[float, float] | None = None
        for m in batch:
            for op in m.ops:
                if op.static:
                    self.rec.log(op.path, *op.archetypes, static=True)
                else:
                    if last_times != (m.stamp_s, m.arrival_s):
                        self.rec.set_time(STAMP_TIMELINE, timestamp=m.stamp_s)
                        self.rec.set_time(ARRIVAL_TIMELINE, timestamp=m.arrival_s)
                        last_times = (m.stamp_s, m.arrival_s)
                    self.rec.log(op.path, *op.archetypes)
                self.rows += 1

    def flush(self, timeout_s: float = FLUSH_TIMEOUT_S) -> None:
        self.rec.flush(timeout_sec=timeout_s)

    def close(self) -> None:
        """Flush everything and close all sinks (writes the .rrd footer if asked for).

        A sink that cannot take the data (a viewer that never answered) is reported, not
        raised: the file sink is complete either way.
        """
        try:
            self.flush()
        except Exception as e:  # rerun raises RuntimeError when a gRPC sink never connected
            log.warning("flush incomplete: %s", e)
        finally:
            self.rec.disconnect()
