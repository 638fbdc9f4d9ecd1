"""Recorder wiring: raw Zenoh subscribers on ``rg/<hand>/**`` and ``rg/<hand>/alive/*``, a
queue, and one worker thread that maps samples (core) and writes them (writer).

Zenoh callbacks only enqueue ``(kind, key, bytes, arrival time)``. The queue is bounded; a
sample that does not fit is counted and reported in the recording, never dropped silently.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import zenoh
from rg_common import keys

from .core import Mapped, Mapper
from .writer import RerunWriter

log = logging.getLogger("rg.recorder")

QUEUE_MAX = 200_000
"""Samples waiting for the worker; beyond this they are counted as dropped."""
BATCH_WINDOW_S = 0.0
"""Optional wait after the first sample of a batch (0: write what is queued at once; Rerun's
own batcher packs rows into chunks, so waiting buys nothing but latency)."""
BATCH_MAX = 1000
"""Samples per write at most (~0.2 s of work), so the stop deadline is kept closely."""
POLL_S = 0.1
STOP_DRAIN_S = 1.5
"""At stop, queued samples are written for at most this long; the rest is counted as dropped
(the launcher SIGKILLs after 2.5 s, and a killed recorder leaves an .rrd without footer)."""
JOIN_TIMEOUT_S = 10.0

PUT, DELETE, ALIVE, GONE = "put", "delete", "alive", "gone"


@dataclass
class Item:
    kind: str
    key: str
    payload: bytes
    arrival_s: float


class Recorder:
    """Subscribes, queues and writes; ``start()`` then ``stop()`` (idempotent)."""

    def __init__(self, session: zenoh.Session, hand: str, writer: RerunWriter, mapper: Mapper | None = None,
                 clock: Callable[[], float] = time.time, queue_max: int = QUEUE_MAX, batch_window_s: float = BATCH_WINDOW_S):
        self.session = session
        self.hand = hand
        self.writer = writer
        self.mapper = mapper or Mapper(hand)
        self.clock = clock
        self.batch_window_s = batch_window_s
        self.queue: queue.Queue[Item] = queue.Queue(maxsize=queue_max)
        self.dropped = 0
        self._dropped_reported = 0
        self.received = 0
        self._stop = threading.Event()
        self._drain_deadline = float("inf")
        self.dropped_at_stop = 0
        self._subs: list = []
        self._worker: threading.Thread | None = None
        self.write_errors = 0
        self._lock = threading.Lock()

    # ------------------------------------------------------------ zenoh side
    def _enqueue(self, item: Item) -> None:
        try:
            self.queue.put_nowait(item)
            self.received += 1
        except queue.Full:
            self.dropped += 1

    def _on_sample(self, sample: zenoh.Sample) -> None:
        kind = DELETE if sample.kind == zenoh.SampleKind.DELETE else PUT
        self._enqueue(Item(kind, str(sample.key_expr), sample.payload.to_bytes(), self.clock()))

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        kind = GONE if sample.kind == zenoh.SampleKind.DELETE else ALIVE
        self._enqueue(Item(kind, str(sample.key_expr), b"", self.clock()))

    def start(self) -> Recorder:
        self._worker = threading.Thread(target=self._run, name="recorder-writer", daemon=True)
        self._worker.start()
        self._write([self.mapper.note("info", f"recording {keys.all_keys(self.hand)} and {keys.alive_all(self.hand)}", self.clock())])
        self._subs.append(self.session.declare_subscriber(keys.all_keys(self.hand), self._on_sample))
        self._subs.append(self.session.liveliness().declare_subscriber(keys.alive_all(self.hand), self._on_liveliness, history=True))
        log.info("recording %s", keys.all_keys(self.hand))
        return self

    def stop(self, drain_timeout_s: float = STOP_DRAIN_S) -> None:
        """Undeclare the subscribers, write what is queued (for at most ``drain_timeout_s``),
        then leave the writer open for the caller to close."""
        self._drain_deadline = time.monotonic() + drain_timeout_s
        for sub in reversed(self._subs):
            try:
                sub.undeclare()
            except Exception:  # the session may already be closed
                pass
        self._subs.clear()
        self._stop.set()
        if self._worker is not None:
            self._worker.join(JOIN_TIMEOUT_S)
            if self._worker.is_alive():
                log.error("writer thread did not finish within %.0f s", JOIN_TIMEOUT_S)
            self._worker = None
        if self.dropped_at_stop:
            log.warning("%d queued samples not written: stop deadline of %.1f s", self.dropped_at_stop, drain_timeout_s)
            self._write([self.mapper.note("warning", f"{self.dropped_at_stop} queued samples not written: stop deadline {drain_timeout_s:.1f} s", self.clock())])
        self._report_drops()
        lost = self.dropped + self.dropped_at_stop
        self._write([self.mapper.note("info", f"stopped: {self.mapper.summary()}; {lost} dropped", self.clock())])
        log.info("recorded %s; %d dropped", self.mapper.summary(), lost)

    # ------------------------------------------------------------ worker side
    def _write(self, batch: list[Mapped]) -> None:
        with self._lock:
            self.writer.write(batch)

    def _map(self, item: Item) -> Mapped:
        if item.kind in (ALIVE, GONE):
            return self.mapper.map_liveliness(item.key, item.kind == ALIVE, item.arrival_s)
        return self.mapper.map_sample(item.key, item.payload, item.arrival_s, delete=item.kind == DELETE)

    def _report_drops(self) -> None:
        if self.dropped != self._dropped_reported:
            n = self.dropped - self._dropped_reported
            self._dropped_reported = self.dropped
            log.warning("dropped %d samples (queue full)", n)
            self._write([self.mapper.note("warning", f"dropped {n} samples: recorder queue full ({self.queue.maxsize})", self.clock())])

    def _drain(self, first: Item) -> list[Item]:
        items = [first]
        if self.batch_window_s > 0 and not self._stop.is_set():
            self._stop.wait(self.batch_window_s)
        while len(items) < BATCH_MAX:
            try:
                items.append(self.queue.get_nowait())
            except queue.Empty:
                break
        return items

    def _run(self) -> None:
        while True:
            try:
                first = self.queue.get(timeout=POLL_S)
            except queue.Empty:
                if self._stop.is_set():
                    return
                continue
            items = self._drain(first)
            batch = []
            for it in items:
                try:
                    batch.append(self._map(it))
                except Exception as e:  # a mapper bug must not lose the rest of the batch
                    log.exception("mapping %s failed", it.key)
                    batch.append(self.mapper.note("error", f"recorder failed to map a sample of {it.key}: {type(e).__name__}: {e}", it.arrival_s))
            try:
                self._write(batch)
                self._report_drops()
            except Exception:  # keep recording whatever comes next
                self.write_errors += 1
                log.exception("writing %d samples to Rerun failed", len(batch))
            if self._stop.is_set() and time.monotonic() > self._drain_deadline:
                while True:
                    try:
                        self.queue.get_nowait()
                    except queue.Empty:
                        return
                    self.dropped_at_stop += 1
