"""Recorder throughput and file size: `uv run python benchmarks/bench_recorder.py` (see rg_recorder.bench)."""

from rg_recorder.bench import main

if __name__ == "__main__":
    raise SystemExit(main())
