"""Fuzz: 1000 hostile requests through Zenoh never stop the planner, every one is answered, and
afterwards a valid query is still answered correctly."""

from __future__ import annotations

import json
import math
import random
import string

import msgpack
import pytest
import zenoh
from rg_common.messages import PLAN_POINTS_MAX

from tests.planner_service._support import (
    IDENTITY,
    KEY,
    QUARTER_TURN_Z,
    answers,
    ask,
    cube_request,
    planner_service,
)
from tests.planner_service.test_service import assert_valid_path

N_REQUESTS = 1000
BATCH = 50
"""Queries in flight at once; then every answer of the batch is collected."""
QUERY_TIMEOUT_S = 10.0
BIG_QUERY_TIMEOUT_S = 30.0
FIELDS = ("object", "points", "start", "goal", "seed", "max_iterations", "timeout_s", "schema")
SMALL_BUDGET = {"max_iterations": 30, "timeout_s": 0.3}
"""Mutated requests change one field, so those that stay valid plan within this budget."""
MB = 1024 * 1024


def junk(rng: random.Random, depth: int = 0, binary: bool = True):
    kinds = ["none", "bool", "int", "bigint", "float", "special", "str", "list", "dict", "numbers", "pose"]
    if binary:
        kinds.append("bytes")
    k = rng.choice(kinds if depth < 3 else kinds[:7])
    if k == "none":
        return None
    if k == "bool":
        return rng.random() < 0.5
    if k == "int":
        return rng.randint(-1000, 100_000)
    if k == "bigint":
        return rng.choice([2**63 - 1, -(2**63), 2**64 - 1, 2**31, -1])
    if k == "float":
        return rng.uniform(-1e3, 1e3) * 10 ** rng.randint(-12, 12)
    if k == "special":
        return rng.choice([math.nan, math.inf, -math.inf, -0.0, 1e308, 5e-324])
    if k == "str":
        return "".join(rng.choice(string.printable + "é漢\u0000") for _ in range(rng.randint(0, 40)))
    if k == "bytes":
        return rng.randbytes(rng.randint(0, 40))
    if k == "list":
        return [junk(rng, depth + 1, binary) for _ in range(rng.randint(0, 5))]
    if k == "dict":
        return {rng.choice(FIELDS + ("pos_m", "quat_wxyz", "x")): junk(rng, depth + 1, binary) for _ in range(rng.randint(0, 5))}
    if k == "numbers":
        return [rng.uniform(-0.05, 0.05) for _ in range(rng.choice([0, 1, 2, 3, 4, 7, 64, 100]))]
    return {"pos_m": [rng.uniform(-0.03, 0.03) for _ in range(3)], "quat_wxyz": [rng.uniform(-1, 1) for _ in range(4)]}


def random_map(rng: random.Random, binary: bool = True) -> dict:
    fields = [f for f in FIELDS if f != "schema"]  # a wrong schema ends validation at once: rarely
    keys = rng.sample(fields, rng.randint(0, len(fields)))
    if rng.random() < 0.2:
        keys.append("".join(rng.choice(string.ascii_letters) for _ in range(6)))
    out = {k: junk(rng, binary=binary) for k in keys}
    if rng.random() < 0.1:
        out["schema"] = rng.choice([1, 2, junk(rng, binary=binary)])
    return out


def mutated(rng: random.Random) -> dict:
    req = cube_request(**SMALL_BUDGET)
    field = rng.choice(list(req) + ["points", "schema", "seed"])
    if rng.random() < 0.2:
        req.pop(field, None)
    elif field in ("start", "goal") and rng.random() < 0.5:
        pose = {"pos_m": list(req[field]["pos_m"]), "quat_wxyz": list(req[field]["quat_wxyz"])}
        part = rng.choice(["pos_m", "quat_wxyz"])
        pose[part][rng.randrange(len(pose[part]))] = junk(rng)
        req[field] = pose
    else:
        req[field] = junk(rng)
    return req


def deep_list(depth: int):
    v: list = []
    for _ in range(depth):
        v = [v]
    return v


def specials() -> list[tuple[str, bytes, str]]:
    """(name, payload, selector parameters): the big and the deep."""
    base = cube_request(**SMALL_BUDGET)
    pts = [[0.01, 0.0, 0.0]] * 30000
    return [
        ("30000 points", msgpack.packb({**base, "object": None, "points": pts}), ""),
        ("30000 points as JSON", json.dumps({**base, "object": None, "points": pts}).encode(), ""),
        ("max points plus one", msgpack.packb({**base, "object": None, "points": [[0.01, 0, 0]] * (PLAN_POINTS_MAX + 1)}), ""),
        ("5 MB object name", msgpack.packb({**base, "object": "x" * (5 * MB)}), ""),
        ("5 MB key", msgpack.packb({**base, "k" * (5 * MB): 1}), ""),
        ("5 MB JSON string", json.dumps({**base, "object": "é" * (2 * MB)}).encode(), "fmt=json"),
        ("5 MB of bytes", b"\x00" * (5 * MB), ""),
        ("17 MB payload", b"{" + b" " * (17 * MB), ""),
        ("deep msgpack list", msgpack.packb({**base, "points": deep_list(500)}), ""),
        ("deep msgpack bytes", b"\x91" * 200_000, ""),
        ("deep JSON list", b'{"points":' + b"[" * 100_000 + b"]" * 100_000 + b"}", ""),
        ("deep JSON unclosed", b"{" + b'"a":{' * 50_000, ""),
        ("huge msgpack array header", b"\xdd\xff\xff\xff\xff", ""),
        ("huge msgpack map header", b"\xdf\xff\xff\xff\xff", ""),
        ("huge str header", b"\xdb\xff\xff\xff\xff", ""),
        ("non-str keys", msgpack.packb({1: 2, b"object": "cube"}), ""),
        ("ext type", msgpack.packb(msgpack.ExtType(5, b"xyz")), ""),
        ("msgpack then garbage", msgpack.packb(base) + b"\xc1", ""),
        ("odd selector", msgpack.packb(base), "fmt=garbage;x=;;=="),
        ("NaN JSON", b'{"object":"cube","start":{"pos_m":[NaN,0,0],"quat_wxyz":[1,0,0,0]},"goal":1}', ""),
    ]


def corpus(count: int, seed: int = 1234) -> list[tuple[str, bytes, str, str | None]]:
    """(name, payload, parameters, encoding) x count small random requests, deterministic."""
    rng = random.Random(seed)
    out: list[tuple[str, bytes, str, str | None]] = []
    encodings = [None, "application/msgpack", "application/json", "text/plain", "zenoh/bytes"]
    while len(out) < count:
        r = rng.random()
        if r < 0.25:
            n = rng.choice([0, 1, 2, 8, 100, 3000])
            payload = rng.randbytes(n)
            if rng.random() < 0.3:
                payload = b"{" + payload
            name = "random bytes"
        elif r < 0.5:
            payload = msgpack.packb(random_map(rng), use_bin_type=True)
            name = "random msgpack map"
        elif r < 0.7:
            text = json.dumps(random_map(rng, binary=False))
            if rng.random() < 0.3:
                text = text[: rng.randint(0, len(text))]
            payload = text.encode()
            name = "random JSON"
        else:
            payload = msgpack.packb(mutated(rng), use_bin_type=True)
            name = "mutated request"
        params = rng.choice(["", "", "fmt=json", "fmt=msgpack", "a=b"])
        out.append((name, payload, params, rng.choice(encodings)))
    return out


@pytest.fixture(scope="module")
def svc():
    with planner_service() as s:
        yield s


class Tally:
    def __init__(self):
        self.ok = 0
        self.codes: dict[str, int] = {}
        self.internal: list[str] = []
        self.unanswered: list[str] = []

    def add(self, name: str, got) -> None:
        if len(got) != 1:
            self.unanswered.append(f"{name}: {len(got)} answers")
            return
        a = got[0]
        if a.ok:
            self.ok += 1
            return
        try:
            err = a.data
        except Exception:  # e.g. Zenoh's own "Timeout" error reply
            self.unanswered.append(f"{name}: {a.payload[:60]!r}")
            return
        assert isinstance(err, dict) and set(err) >= {"error", "detail"}, (name, err)
        self.codes[err["error"]] = self.codes.get(err["error"], 0) + 1
        if err["error"] == "internal_error":
            self.internal.append(f"{name}: {err['detail'][:120]}")


@pytest.mark.slow
def test_fuzz_never_stops_the_service(svc):
    tally = Tally()
    # the big and the deep one at a time (megabytes in flight at once congest a loaded machine's
    # loopback and get dropped in transit, which says nothing about the service)
    big = specials()
    for name, payload, params in big:
        sel = f"{KEY}?{params}" if params else KEY
        tally.add(name, answers(svc.session.get(sel, payload=payload, timeout=BIG_QUERY_TIMEOUT_S)))
    # the small random ones BATCH at a time
    items = corpus(N_REQUESTS - len(big))
    for start in range(0, len(items), BATCH):
        pending = []
        for name, payload, params, enc in items[start:start + BATCH]:
            sel = f"{KEY}?{params}" if params else KEY
            kw = {"encoding": zenoh.Encoding(enc)} if enc else {}
            pending.append((name, svc.session.get(sel, payload=payload, timeout=QUERY_TIMEOUT_S, **kw)))
        for name, handler in pending:
            tally.add(name, answers(handler))
    print(f"fuzz: {tally.ok} ok, codes {tally.codes}, internal {tally.internal}")
    assert not tally.unanswered, tally.unanswered
    assert tally.ok + sum(tally.codes.values()) == N_REQUESTS
    # "internal_error" means an exception escaped validation. Known: the common codec lets
    # json's RecursionError through for very deep JSON (reported; the service survives it).
    assert all(i.startswith("deep JSON") for i in tally.internal), tally.internal
    assert tally.codes.get("too_large") == 1 and tally.ok < N_REQUESTS and len(tally.codes) >= 5, tally.codes

    # still serving, and correctly
    a = ask(svc.session, cube_request(seed=11))
    assert a.ok
    assert_valid_path(a.data, IDENTITY, QUARTER_TURN_Z)
    assert not svc.node.stopping
