"""Shared pieces of the planner service tests: requests, an in-process service on real Zenoh,
query helpers."""

from __future__ import annotations

import contextlib
import json
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass

import msgpack
import numpy as np
import zenoh
from rg_common import keys
from rg_common.runtime import ServiceNode
from rg_common.zconfig import make_config
from rg_planner.app import PlannerApp, ServiceConfig
from rg_planner.scoring import ScorerProvider

from tests.zenoh_helpers import client, router

HAND = "rg3"
KEY = keys.srv_plan(HAND)
QUERY_TIMEOUT_S = 20.0
IDENTITY = {"pos_m": [0.0, 0.0, 0.0], "quat_wxyz": [1.0, 0.0, 0.0, 0.0]}
QUARTER_TURN_Z = {"pos_m": [0.005, 0.0, 0.0], "quat_wxyz": [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]}
HALF_TURN_X = {"pos_m": [0.0, 0.0, 0.0], "quat_wxyz": [0.0, 1.0, 0.0, 0.0]}


def cube_request(**extra) -> dict:
    """The cube turned 90 degrees about z (and moved 5 mm along x): a plain wire map."""
    return {"object": "cube", "start": IDENTITY, "goal": QUARTER_TURN_Z, **extra}


def ellipsoid_cloud(n: int, semi_axes_m=(0.03, 0.04, 0.025), seed: int = 0) -> list[list[float]]:
    """Points on an ellipsoid's surface: an object that is none of the six known ones."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return (d * np.asarray(semi_axes_m)).tolist()


@dataclass
class Answer:
    ok: bool
    payload: bytes
    encoding: str

    @property
    def data(self) -> dict:
        if self.payload.lstrip()[:1] == b"{":
            return json.loads(self.payload)
        return msgpack.unpackb(self.payload, raw=False)

    @property
    def is_json(self) -> bool:
        return self.payload[:1] == b"{"


def answers(replies) -> list[Answer]:
    out = []
    for r in replies:
        s = r.ok if r.ok is not None else r.err
        out.append(Answer(r.ok is not None, s.payload.to_bytes(), str(s.encoding)))
    return out


def ask(session: zenoh.Session, payload: bytes | dict, params: str = "", encoding: str | None = None,
        timeout_s: float = QUERY_TIMEOUT_S, key: str = KEY) -> Answer:
    """One query; exactly one answer expected."""
    if isinstance(payload, dict):
        payload = msgpack.packb(payload, use_bin_type=True)
        encoding = encoding or "application/msgpack"
    kw = {"encoding": encoding} if encoding else {}
    got = answers(session.get(f"{key}?{params}" if params else key, payload=payload, timeout=timeout_s, **kw))
    assert len(got) == 1, f"expected one answer, got {got}"
    return got[0]


def wait_serving(session: zenoh.Session, timeout_s: float = 20.0, key: str = KEY) -> None:
    """Until the queryable answers (declarations take a moment to reach the router)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if list(session.get(key, payload=b"\xc1", timeout=1.0)):
            return
        time.sleep(0.05)
    raise AssertionError(f"nothing answers {key}")


@dataclass
class Service:
    endpoint: str
    node: ServiceNode
    app: PlannerApp
    session: zenoh.Session


@contextlib.contextmanager
def planner_service(provider: ScorerProvider | None = None, config: ServiceConfig | None = None) -> Iterator[Service]:
    """A router, the planner app in-process on its own session, and a client session."""
    provider = provider or ScorerProvider.synthetic()
    with router() as ep:
        node = ServiceNode("planner", HAND, make_config(connect=[ep]))
        with node:
            app = PlannerApp(node, provider, config or ServiceConfig())
            with client(ep) as s:
                wait_serving(s)
                yield Service(ep, node, app, s)


class StubPublisher:
    def __init__(self):
        self.sent: list = []

    def put(self, msg) -> None:
        self.sent.append(msg)


class StubNode:
    """Stands in for a ServiceNode where a test calls the handler directly (no Zenoh)."""

    def __init__(self, hand: str = HAND):
        self.hand = hand
        self.stopping = False
        self.served: dict = {}
        self.publishers: dict[str, StubPublisher] = {}
        self.logged: list[tuple[str, str]] = []

    def publisher(self, key: str) -> StubPublisher:
        return self.publishers.setdefault(key, StubPublisher())

    def serve(self, key, request_cls, handler, workers: int = 1) -> None:
        self.served[key] = (request_cls, handler, workers)

    def log_event(self, level: str, text: str) -> None:
        self.logged.append((level, text))

    def subscribe_latest(self, key: str, cls):
        """A holder nothing is ever put into (no hand state: events fall back to wall time)."""
        from rg_common.latest import Latest

        self.subscribed = getattr(self, "subscribed", []) + [(key, cls)]
        return Latest()
