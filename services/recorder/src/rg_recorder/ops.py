"""The recorder's unit of output: one Rerun log call, as data (the pure modules return these;
:mod:`rg_recorder.writer` performs them)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class LogOp:
    """One ``rec.log(path, *archetypes, static=static)``."""

    path: str
    archetypes: tuple[Any, ...]
    static: bool = False
