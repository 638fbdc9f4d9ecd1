"""Rewrite tests/golden/*.msgpack from the examples. Run only when the wire format changes
on purpose (and bump messages.SCHEMA_VERSION): `uv run python -m tests.common.make_golden`."""

from pathlib import Path

from tests.common.examples import EXAMPLES

from rg_common import codec

GOLDEN = Path(__file__).resolve().parent.parent / "golden"

if __name__ == "__main__":
    GOLDEN.mkdir(exist_ok=True)
    for kind, (msg, _) in EXAMPLES.items():
        (GOLDEN / f"{kind}.msgpack").write_bytes(codec.encode(msg))
        print("wrote", kind)
