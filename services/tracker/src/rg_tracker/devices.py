"""Where images and IMU samples come from: small injected sources (``Camera``, ``Imu``).

Each source calls ``sink(...)`` for every frame or sample until ``stop()``:

* ``ZenohCamera`` / ``ZenohImu``: the raw streams ``state/camera/image`` and ``state/imu``
  (published by the sim with ``--tracking tags-imu``, or by an external bridge, e.g. for the
  MetaMotion's Bluetooth link);
* ``VideoCaptureCamera``: a camera opened with ``cv2.VideoCapture`` (an index such as ``0`` or a
  device path such as ``/dev/video2``); stamped at arrival minus ``exposure_delay_s``;
* ``SerialImu``: an IMU on a serial port (pyserial), one ASCII line per sample,
  ``<stamp_s> <gx> <gy> <gz> [<qw> <qx> <qy> <qz>]`` (rad/s; ``stamp_s`` on the stack's clock,
  or ``-`` to stamp at arrival minus ``delay_s``); malformed lines are counted and skipped.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np
import serial

from rg_common.camera import Intrinsics
from rg_common.messages import CameraImage, ImuSample
from rg_common.runtime import ServiceNode

log = logging.getLogger("rg.tracker")


@dataclass(frozen=True)
class Frame:
    stamp_s: float
    """Exposure time."""
    data: bytes | None = None
    """Encoded image (JPEG/PNG), or None when ``gray`` is given."""
    gray: np.ndarray | None = None
    intrinsics: Intrinsics | None = None
    """As the frame states them (None: the tracker's calibration)."""


@dataclass(frozen=True)
class ImuReading:
    stamp_s: float
    gyro_rad_s: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float] | None = None


class Camera(Protocol):
    def start(self, sink: Callable[[Frame], None]) -> None: ...

    def stop(self) -> None: ...


class Imu(Protocol):
    def start(self, sink: Callable[[ImuReading], None]) -> None: ...

    def stop(self) -> None: ...


class ZenohCamera:
    def __init__(self, node: ServiceNode, key: str):
        self.node, self.key = node, key

    def start(self, sink: Callable[[Frame], None]) -> None:
        def on(msg: CameraImage, _k: str) -> None:
            k = Intrinsics(msg.width, msg.height, msg.fx, msg.fy, msg.cx, msg.cy, tuple(msg.dist))
            sink(Frame(msg.stamp_s, msg.data, None, k))

        self.node.subscribe(self.key, CameraImage, on)

    def stop(self) -> None:
        pass  # the node undeclares the subscriber


class ZenohImu:
    def __init__(self, node: ServiceNode, key: str):
        self.node, self.key = node, key

    def start(self, sink: Callable[[ImuReading], None]) -> None:
        self.node.subscribe(self.key, ImuSample, lambda m, _k: sink(ImuReading(m.stamp_s, m.gyro_rad_s, m.quat_wxyz)))

    def stop(self) -> None:
        pass


class _ThreadSource:
    def __init__(self):
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _run(self, sink) -> None:
        raise NotImplementedError

    def start(self, sink) -> None:
        self._thread = threading.Thread(target=self._run, args=(sink,), name=type(self).__name__, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)


class VideoCaptureCamera(_ThreadSource):
    def __init__(self, device: str, exposure_delay_s: float = 0.03, clock: Callable[[], float] = time.time):
        super().__init__()
        self.device = int(device) if device.isdigit() else device
        self.exposure_delay_s = exposure_delay_s
        self.clock = clock

    def _run(self, sink) -> None:
        cap = cv2.VideoCapture(self.device)
        if not cap.isOpened():
            log.error("camera %s: cannot open", self.device)
            return
        try:
            while not self._stop.is_set():
                ok, img = cap.read()
                if not ok:
                    log.warning("camera %s: no frame", self.device)
                    self._stop.wait(0.1)
                    continue
                gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.ndim == 3 else img
                sink(Frame(self.clock() - self.exposure_delay_s, None, gray, None))
        finally:
            cap.release()


def parse_imu_line(line: str, arrival_s: float, delay_s: float) -> ImuReading | None:
    parts = line.split()
    if len(parts) not in (4, 8):
        return None
    try:
        stamp = arrival_s - delay_s if parts[0] == "-" else float(parts[0])
        vals = [float(x) for x in parts[1:]]
    except ValueError:
        return None
    if not all(np.isfinite(vals)):
        return None
    q = tuple(vals[3:7]) if len(vals) == 7 else None
    return ImuReading(stamp, (vals[0], vals[1], vals[2]), q)  # type: ignore[arg-type]


class SerialImu(_ThreadSource):
    def __init__(self, port: str, baud: int = 115200, delay_s: float = 0.01, clock: Callable[[], float] = time.time):
        super().__init__()
        self.port, self.baud, self.delay_s, self.clock = port, baud, delay_s, clock
        self.bad_lines = 0

    def _run(self, sink) -> None:
        try:
            ser = serial.serial_for_url(self.port, baudrate=self.baud, timeout=0.1)
        except serial.SerialException as e:
            log.error("IMU %s: %s", self.port, e)
            return
        try:
            while not self._stop.is_set():
                raw = ser.readline()
                if not raw:
                    continue
                r = parse_imu_line(raw.decode("ascii", "replace"), self.clock(), self.delay_s)
                if r is None:
                    self.bad_lines += 1
                    continue
                sink(r)
        finally:
            ser.close()
