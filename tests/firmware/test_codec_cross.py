"""The firmware's C++ frame codec (compiled here with g++) against rg_common.teensy_protocol:
golden frames in both directions, bad frames rejected the same way, and the board logic's own
g++ test (bad frames never move a motor, watchdog, hold, limits)."""

from __future__ import annotations

import random
import shutil
import subprocess
from pathlib import Path

import pytest

from rg_common import teensy_protocol as tp

from .teensy_golden import GOLDEN, MESSAGES, describe, encode_command, golden_lines

ROOT = Path(__file__).resolve().parents[2]
FW = ROOT / "firmware" / "teensy"
GXX = shutil.which("g++")
FLAGS = ["-std=c++11", "-O2", "-Wall", "-Wextra", "-Werror"]


def _build(tmp: Path, name: str, *sources: str) -> Path:
    assert GXX, "g++ is required (apt-get install g++)"
    exe = tmp / name
    subprocess.run([GXX, *FLAGS, "-o", str(exe), *(str(FW / s) for s in sources)], check=True)
    return exe


@pytest.fixture(scope="module")
def cli(tmp_path_factory):
    exe = _build(tmp_path_factory.mktemp("fw"), "codec_cli", "host_test/codec_cli.cpp", "roller_board/frame_codec.cpp")

    def run(lines: list[str]) -> list[str]:
        out = subprocess.run([str(exe)], input="\n".join(lines) + "\n", capture_output=True, text=True, check=True)
        return out.stdout.splitlines()
    return run


def test_golden_file_is_current():
    assert GOLDEN.read_text().splitlines() == golden_lines()


def test_python_and_cpp_encode_the_golden_bytes(cli):
    want = [line.split("\t")[0] for line in GOLDEN.read_text().splitlines()]
    assert [tp.encode(m, s).hex() for m, s in MESSAGES] == want
    assert cli([encode_command(m, s) for m, s in MESSAGES]) == want


def test_cpp_decodes_python_frames_and_python_decodes_cpp_frames(cli):
    rows = [line.split("\t") for line in GOLDEN.read_text().splitlines()]
    assert cli([f"decode {h[:-2]}" for h, _ in rows]) == [text for _, text in rows]
    for (h, text), (m, s) in zip(rows, MESSAGES):
        frame = tp.decode_frame(bytes.fromhex(h)[:-1])
        assert frame.seq == s and describe(tp.parse(frame), s) == text


def _py_verdict(wire: bytes) -> str:
    try:
        f = tp.decode_frame(wire)
        return describe(tp.parse(f), f.seq)
    except tp.FrameError as e:
        return f"error {int(e.kind)}"


def test_bad_frames_are_rejected_alike(cli):
    rng = random.Random(14)
    cases = []
    for _ in range(400):
        m, s = rng.choice(MESSAGES)
        w = bytearray(tp.encode(m, s)[:-1])
        how = rng.randrange(4)
        if how == 0:  # flip a bit
            i = rng.randrange(len(w))
            w[i] ^= 1 << rng.randrange(8)
            if w[i] == 0:
                w[i] = 1
        elif how == 1:  # truncate
            w = w[:rng.randrange(1, len(w))]
        elif how == 2:  # unknown type, valid CRC
            w = bytearray(tp.encode_frame(rng.choice([0x00, 0x05, 0x7F, 0x84, 0xFF]), s, b"\x01\x02")[:-1])
        else:  # a known type with a wrong body length, valid CRC
            w = bytearray(tp.encode_frame(m.TYPE, s, m.pack() + b"\x00")[:-1])
        if 0 in w:
            continue
        cases.append(bytes(w))
    got = cli([f"decode {w.hex()}" for w in cases])
    want = [_py_verdict(w) for w in cases]
    assert got == want
    assert sum(g.startswith("error") for g in got) > 300


def test_stream_splitting_and_garbage(cli):
    good = [tp.encode(m, s) for m, s in MESSAGES[:3]]
    stream = b"\x00\x00" + good[0] + b"\x13\x37\x00" + good[1] + b"\xff" * 600 + b"\x00" + good[2]
    got = cli([f"split {stream.hex()}"])
    reader = tp.FrameReader()
    py = [describe(tp.parse(x), x.seq) if isinstance(x, tp.Frame) else f"error {int(x.kind)}" for x in reader.feed(stream)]
    assert got[-1] == "end" and got[:-1] == py
    assert py[0].startswith("HELLO ") and py[-1].startswith("TARGETS ") and len(py) == 5


def test_sequence_arithmetic_agrees(cli):
    pairs = [(1, 0), (0, 1), (0, 65535), (65535, 0), (32768, 0), (32767, 0), (5, 5)]
    assert cli([f"seq_newer {a} {b}" for a, b in pairs]) == [str(int(tp.seq_newer(a, b))) for a, b in pairs]


def test_board_logic(tmp_path):
    exe = _build(tmp_path, "board_test", "host_test/board_test.cpp", "roller_board/board.cpp", "roller_board/frame_codec.cpp")
    out = subprocess.run([str(exe)], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout
