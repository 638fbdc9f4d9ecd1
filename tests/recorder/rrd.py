"""Read an .rrd back through Rerun's own reader (``rerun.chunk.RrdReader``) for the tests."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa
from rerun.chunk import RrdReader

NS_PER_S = 1_000_000_000


@dataclass
class Entity:
    rows: int = 0
    static_rows: int = 0
    components: set[str] = field(default_factory=set)
    stamps_ns: list[int] = field(default_factory=list)
    arrivals_ns: list[int] = field(default_factory=list)
    texts: list[str] = field(default_factory=list)
    scalars: list[float] = field(default_factory=list)
    series_names: list[str] = field(default_factory=list)


def _ns(col: pa.Array) -> list[int]:
    return col.cast(pa.int64()).to_pylist()


def read_rrd(path: str | Path, content: str = "/rg/**") -> tuple[list, dict[str, Entity]]:
    """(recordings, entity path -> Entity) of the first recording in ``path``."""
    reader = RrdReader(path)
    entities: dict[str, Entity] = defaultdict(Entity)
    for chunk in reader.stream().filter(content=content).to_chunks():
        ent = entities[chunk.entity_path]
        rb = chunk.to_record_batch()
        names = rb.schema.names
        ent.components.update(n for n in names if ":" in n)
        if chunk.is_static:
            ent.static_rows += chunk.num_rows
            if "SeriesLines:names" in names:
                ent.series_names = rb.column("SeriesLines:names").to_pylist()[-1]
            continue
        ent.rows += chunk.num_rows
        if "stamp" in names:
            ent.stamps_ns += _ns(rb.column("stamp"))
        if "arrival" in names:
            ent.arrivals_ns += _ns(rb.column("arrival"))
        if "TextLog:text" in names:
            ent.texts += [t for row in rb.column("TextLog:text").to_pylist() for t in (row or [])]
        if "Scalars:scalars" in names:
            ent.scalars += [v for row in rb.column("Scalars:scalars").to_pylist() for v in (row or [])]
    return reader.recordings(), dict(entities)
