"""The emulated roller board (pure: the clock comes in as ``now_s``): the firmware's logic
(``firmware/teensy/roller_board/board.cpp``) in Python, over rg_common.teensy_protocol.

Targets are in channel units (the firmware's calibrated radians). The motors themselves are
the MuJoCo position/velocity actuators of the pivots and rollers; the PD effort reported in
STATE is the firmware's formula on the measured state (what the real board would output).
"""

from __future__ import annotations

import math

from rg_common import teensy_protocol as tp

FW_VERSION = (1, 0)


class TeensyDevice:
    def __init__(self, limits: list[tuple[float, float]] | None = None):
        n = tp.N_CHANNELS
        self.target = [0.0] * n
        self.position = [0.0] * n
        self.velocity = [0.0] * n
        self.effort = [0.0] * n
        self.kp, self.kd, self.effort_limit = [2.0] * n, [0.02] * n, [0.8] * n
        self.limits = limits or [(-math.inf, math.inf)] * n
        self.configured = False
        self.hold = False
        self.watchdog_tripped = False
        self.watchdog_ms = 100
        self.last_seq: int | None = None
        self.last_rx_s: float | None = None
        self.tx_seq = 0
        self.limit_hit = False
        self.bad_frame_seen = False
        self.fault = False
        self.errors = {k: 0 for k in tp.ErrorCode}
        self.watchdog_trips: list[float] = []
        self.targets_received: list[tuple[float, ...]] = []
        self._reader = tp.FrameReader()

    # ------------------------------------------------------------ state
    def status(self) -> int:
        s = 0
        s |= tp.Status.WATCHDOG if self.watchdog_tripped else 0
        s |= tp.Status.HOLD if self.hold else 0
        s |= tp.Status.NOT_CONFIGURED if not self.configured else 0
        s |= tp.Status.FAULT if self.fault else 0
        s |= tp.Status.LIMIT if self.limit_hit else 0
        s |= tp.Status.BAD_FRAME if self.bad_frame_seen else 0
        return s

    @property
    def rx_errors(self) -> int:
        return sum(self.errors.values())

    def hold_here(self) -> None:
        self.target = list(self.position)

    def _send(self, msg: tp.Message) -> bytes:
        out = tp.encode(msg, self.tx_seq)
        self.tx_seq = (self.tx_seq + 1) % tp.SEQ_MODULUS
        return out

    def _error(self, code: tp.ErrorCode) -> bytes:
        self.errors[code] += 1
        self.bad_frame_seen = True
        e = self.errors
        return self._send(tp.Error(int(code), e[tp.ErrorCode.BAD_CRC], e[tp.ErrorCode.BAD_COBS], e[tp.ErrorCode.UNKNOWN_TYPE],
                                   e[tp.ErrorCode.BAD_LENGTH] + e[tp.ErrorCode.VERSION], e[tp.ErrorCode.OUT_OF_ORDER]))

    def _state(self, ack: int, now_s: float) -> bytes:
        msg = tp.State(ack, int(now_s * 1e6) & 0xFFFFFFFF, self.status(), self.rx_errors & 0xFFFF, tuple(self.position),
                       tuple(self.velocity), tuple(self.effort), tuple(self.target))
        self.bad_frame_seen = False
        self.limit_hit = False
        return self._send(msg)

    # ------------------------------------------------------------ input
    def receive(self, data: bytes, now_s: float) -> bytes:
        """Bytes from the host -> bytes to send back."""
        out = b""
        for item in self._reader.feed(data):
            if isinstance(item, tp.FrameError):
                out += self._error(item.kind)
                continue
            out += self._frame(item, now_s)
        return out

    def _frame(self, f: tp.Frame, now_s: float) -> bytes:
        try:
            msg = tp.parse(f)
        except tp.FrameError as e:
            return self._error(e.kind)
        if isinstance(msg, tp.Hello):
            if msg.version != tp.PROTOCOL_VERSION:
                return self._error(tp.ErrorCode.VERSION)
            self.configured, self.hold, self.watchdog_tripped = True, False, False
            self.last_seq, self.last_rx_s = f.seq, now_s
            self.watchdog_ms = msg.watchdog_ms or 100
            self.hold_here()
            return self._send(tp.HelloAck(tp.PROTOCOL_VERSION, *FW_VERSION, tp.N_CHANNELS, self.watchdog_ms))
        if not isinstance(msg, (tp.Targets, tp.Gains, tp.Heartbeat)):
            return self._error(tp.ErrorCode.UNKNOWN_TYPE)
        if not self.configured:
            return self._state(f.seq, now_s)
        if not tp.seq_newer(f.seq, self.last_seq):
            return self._error(tp.ErrorCode.OUT_OF_ORDER)
        if isinstance(msg, tp.Targets):
            if not all(math.isfinite(x) for x in msg.position):
                return self._error(tp.ErrorCode.BAD_LENGTH)
            hold = bool(msg.flags & tp.TARGETS_FLAG_HOLD)
            if hold and not self.hold:
                self.hold_here()
            self.hold = hold
            if not hold:
                for i, v in enumerate(msg.position):
                    lo, hi = self.limits[i]
                    if not lo <= v <= hi:
                        self.limit_hit = True
                        v = min(max(v, lo), hi)
                    self.target[i] = v
                self.targets_received.append(tuple(self.target))
        elif isinstance(msg, tp.Gains):
            vals = (*msg.kp, *msg.kd)
            if any(not v >= 0 for v in vals) or any(not 0 <= v <= 1 for v in msg.effort_limit):
                return self._error(tp.ErrorCode.BAD_LENGTH)
            self.kp, self.kd, self.effort_limit = list(msg.kp), list(msg.kd), list(msg.effort_limit)
        self.last_seq, self.last_rx_s = f.seq, now_s
        self.watchdog_tripped = False
        return self._state(f.seq, now_s)

    # ------------------------------------------------------------ control period
    def control(self, position, velocity, now_s: float) -> None:
        self.position = [float(x) for x in position]
        self.velocity = [float(x) for x in velocity]
        if (self.configured and not self.watchdog_tripped and self.last_rx_s is not None
                and now_s - self.last_rx_s > self.watchdog_ms * 1e-3):
            self.watchdog_tripped = True
            # the moment the board's timer expired: a hardware timer does not wait for this
            # emulator's loop, which on a loaded machine may check it some milliseconds late
            self.watchdog_trips.append(self.last_rx_s + self.watchdog_ms * 1e-3)
            self.hold_here()
        for i in range(tp.N_CHANNELS):
            u = 0.0
            if self.configured and not self.fault:
                u = self.kp[i] * (self.target[i] - self.position[i]) - self.kd[i] * self.velocity[i]
            lim = self.effort_limit[i]
            self.effort[i] = min(max(u, -lim), lim)
