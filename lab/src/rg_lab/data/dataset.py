"""Reachability datasets: labelled pose pairs in Parquet shards.

Layout: a dataset is a folder of shards ``<object>-<shard:05d>.parquet``; each shard holds pairs
of one object. A shard is written to ``<name>.tmp`` and renamed into place (atomic on POSIX), so
a folder only ever holds complete shards, and a generator that is stopped and restarted skips the
shard indices already present (:func:`completed_shards`) and redraws nothing else.

Columns (one row per pose pair, one simulated episode):

==================  ========================  ================================================
column              Arrow type                meaning
==================  ========================  ================================================
object              string                    object name (``rg_common.objects``)
start               fixed_size_list<f64>[7]   start pose ``[x, y, z, w, qx, qy, qz]`` (m, wxyz,
                                              grasp frame)
goal                fixed_size_list<f64>[7]   goal pose, same layout
label               int8                      1: the controller reached the goal (e_p < 5 mm,
                                              eq. 5 e_q < 0.05) in time without slipping
seed                int64                     the episode's seed (sim reset / noise)
episode_id          int64                     unique per (object, dataset)
parent_episode      int64                     for ``rebalanced`` rows, the episode_id of the
                                              positive it was sampled near; -1 otherwise
source              string                    ``sampled`` or ``rebalanced``
steps               int32 (nullable)          control steps the episode ran (optional)
pos_error_m         f64 (nullable)            final position error (optional)
orientation_error   f64 (nullable)            final eq. 5 error (optional)
slipped             bool (nullable)           the slip test fired (optional)
reason              string (nullable)         why the episode ended (optional)
requested_start     fixed_size_list<f64>[7]   the start the reset was asked for, when ``start``
                    (nullable)                is the pose as settled (optional)
==================  ========================  ================================================

File-level metadata: the Parquet schema metadata key ``rg_pairs`` holds a JSON object
(:class:`ShardMeta`): ``format`` ("rg-reach-pairs"), ``format_version``, ``object``,
``shard_index``, ``generator_seed``, ``controller_version``, ``physics`` (``timestep_s``,
``substeps``, and anything else the generator records), ``code_version``, ``created_utc``
(ISO 8601), ``sampling`` (the pair-sampling settings) and ``extra`` (free form).

Splits must not leak: a rebalanced pair is a near-copy of its parent, and symmetry-augmented
copies are copies, so :meth:`PairTable.group_keys` groups a row with its parent episode and the
train/validation split is drawn over those groups (``train.split_by_group``), before augmentation.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

FORMAT = "rg-reach-pairs"
FORMAT_VERSION = 1
META_KEY = b"rg_pairs"
SOURCE_SAMPLED = "sampled"
SOURCE_REBALANCED = "rebalanced"
SOURCES = (SOURCE_SAMPLED, SOURCE_REBALANCED)
NO_PARENT = -1
POSE_DIM = 7
SHARD_GLOB = "*.parquet"
EPISODE_ID_STRIDE = 1_000_000
"""Generators number episodes ``shard_index * EPISODE_ID_STRIDE + row`` (:func:`episode_ids`),
unique across the shards of an object without coordination."""
_SHARD_RE = re.compile(r"^(?P<object>[A-Za-z0-9_]+)-(?P<index>\d{5,})\.parquet$")

_POSE_TYPE = pa.list_(pa.float64(), POSE_DIM)
SCHEMA = pa.schema(
    [
        pa.field("object", pa.string(), nullable=False),
        pa.field("start", _POSE_TYPE, nullable=False),
        pa.field("goal", _POSE_TYPE, nullable=False),
        pa.field("label", pa.int8(), nullable=False),
        pa.field("seed", pa.int64(), nullable=False),
        pa.field("episode_id", pa.int64(), nullable=False),
        pa.field("parent_episode", pa.int64(), nullable=False),
        pa.field("source", pa.string(), nullable=False),
        pa.field("steps", pa.int32()),
        pa.field("pos_error_m", pa.float64()),
        pa.field("orientation_error", pa.float64()),
        pa.field("slipped", pa.bool_()),
        pa.field("reason", pa.string()),
        pa.field("requested_start", _POSE_TYPE),
    ]
)
OPTIONAL = ("steps", "pos_error_m", "orientation_error", "slipped", "reason", "requested_start")


class DatasetError(ValueError):
    """A shard or folder that is not a valid reachability dataset."""


def code_version() -> str:
    """``rg-planner <version>`` plus the git commit (``+dirty`` when the tree has changes) when
    the code runs from a checkout; best effort, never raises."""
    try:
        from importlib.metadata import version

        v = f"rg-planner {version('rg-planner')}"
    except Exception:  # noqa: BLE001 - metadata missing in odd installs
        v = "rg-planner unknown"
    here = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=here, capture_output=True,
                                text=True, timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=5, check=True).stdout.strip()
        if commit:
            v += f" git {commit}{'+dirty' if dirty else ''}"
    except Exception:  # noqa: BLE001 - no git, not a checkout: the version alone
        return v
    return v


@dataclass(frozen=True)
class ShardMeta:
    """File-level metadata of one shard (stored as JSON in the Parquet schema metadata)."""

    object: str
    generator_seed: int
    controller_version: str
    physics: dict[str, Any]
    """At least ``timestep_s`` and ``substeps`` (physics steps per control step)."""
    shard_index: int = 0
    code_version: str = ""
    created_utc: str = ""
    sampling: dict[str, Any] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)
    format: str = FORMAT
    format_version: int = FORMAT_VERSION

    def __post_init__(self) -> None:
        for key in ("timestep_s", "substeps"):
            if key not in self.physics:
                raise DatasetError(f"physics settings must include {key!r}, got {sorted(self.physics)}")

    def stamped(self) -> ShardMeta:
        """A copy with ``created_utc`` (now) and ``code_version`` filled in where empty."""
        d = asdict(self)
        if not d["created_utc"]:
            d["created_utc"] = datetime.now(UTC).isoformat(timespec="seconds")
        if not d["code_version"]:
            d["code_version"] = code_version()
        return ShardMeta(**d)

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @staticmethod
    def from_json(text: str | bytes) -> ShardMeta:
        d = json.loads(text)
        if d.get("format") != FORMAT:
            raise DatasetError(f"not a {FORMAT} shard (format {d.get('format')!r})")
        if int(d.get("format_version", -1)) > FORMAT_VERSION:
            raise DatasetError(f"shard format version {d.get('format_version')} is newer than this reader ({FORMAT_VERSION})")
        known = set(ShardMeta.__dataclass_fields__)
        extra = {k: v for k, v in d.items() if k not in known}
        d = {k: v for k, v in d.items() if k in known}
        if extra:
            d.setdefault("extra", {}).update(extra)
        return ShardMeta(**d)


@dataclass
class PairTable:
    """Columns as numpy arrays (one row per pair). Optional outcome columns may be None."""

    object: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    label: np.ndarray
    seed: np.ndarray
    episode_id: np.ndarray
    parent_episode: np.ndarray
    source: np.ndarray
    steps: np.ndarray | None = None
    pos_error_m: np.ndarray | None = None
    orientation_error: np.ndarray | None = None
    slipped: np.ndarray | None = None
    reason: np.ndarray | None = None
    requested_start: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.object = np.asarray(self.object, dtype=object)
        self.start = np.asarray(self.start, dtype=float).reshape(-1, POSE_DIM)
        self.goal = np.asarray(self.goal, dtype=float).reshape(-1, POSE_DIM)
        self.label = np.asarray(self.label, dtype=np.int8)
        self.seed = np.asarray(self.seed, dtype=np.int64)
        self.episode_id = np.asarray(self.episode_id, dtype=np.int64)
        self.parent_episode = np.asarray(self.parent_episode, dtype=np.int64)
        self.source = np.asarray(self.source, dtype=object)
        if self.requested_start is not None:
            self.requested_start = np.asarray(self.requested_start, dtype=float).reshape(-1, POSE_DIM)
        n = self.start.shape[0]
        for name in ("object", "goal", "label", "seed", "episode_id", "parent_episode", "source"):
            if len(getattr(self, name)) != n:
                raise DatasetError(f"column {name!r} has {len(getattr(self, name))} rows, expected {n}")
        for name in OPTIONAL:
            v = getattr(self, name)
            if v is not None and len(v) != n:
                raise DatasetError(f"column {name!r} has {len(v)} rows, expected {n}")
        if not (np.all(np.isfinite(self.start)) and np.all(np.isfinite(self.goal))):
            raise DatasetError("poses must be finite")
        if n and not np.all(np.isin(self.label, (0, 1))):
            raise DatasetError("labels must be 0 or 1")
        bad = set(self.source.tolist()) - set(SOURCES)
        if bad:
            raise DatasetError(f"unknown source values {sorted(bad)}; expected {SOURCES}")

    @staticmethod
    def build(object_name: str, starts, goals, labels, *, seeds=None, episode_ids=None, parent_episode=None,
              source=SOURCE_SAMPLED, **optional) -> PairTable:
        """A one-object table; scalars broadcast (``source``), missing ids are 0..n-1."""
        starts = np.asarray(starts, dtype=float)
        n = starts.shape[0]
        return PairTable(
            object=np.full(n, object_name, dtype=object),
            start=starts,
            goal=goals,
            label=labels,
            seed=np.zeros(n, np.int64) if seeds is None else seeds,
            episode_id=np.arange(n) if episode_ids is None else episode_ids,
            parent_episode=np.full(n, NO_PARENT) if parent_episode is None else parent_episode,
            source=np.full(n, source, dtype=object) if isinstance(source, str) else source,
            **optional,
        )

    def __len__(self) -> int:
        return int(self.start.shape[0])

    def select(self, index) -> PairTable:
        d = {}
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            d[name] = None if v is None else v[index]
        return PairTable(**d)

    def group_keys(self) -> np.ndarray:
        """``"<object>/<root episode>"`` per row: a rebalanced row belongs to its parent's group."""
        root = np.where(self.parent_episode >= 0, self.parent_episode, self.episode_id)
        return np.array([f"{o}/{r}" for o, r in zip(self.object, root)], dtype=object)

    @staticmethod
    def concat(tables: Iterable[PairTable]) -> PairTable:
        tables = list(tables)
        if not tables:
            return PairTable.build("none", np.zeros((0, POSE_DIM)), np.zeros((0, POSE_DIM)), np.zeros(0))
        d = {}
        n_rows = [len(t) for t in tables]
        for name in PairTable.__dataclass_fields__:
            vals = [getattr(t, name) for t in tables]
            if name in OPTIONAL:
                if all(v is None for v in vals):
                    d[name] = None
                    continue
                dtype = object if name in ("reason", "slipped") else float
                shape = (lambda k: (k, POSE_DIM)) if name == "requested_start" else (lambda k: k)
                vals = [np.full(shape(k), None if dtype is object else np.nan, dtype=dtype) if v is None else v
                        for v, k in zip(vals, n_rows)]
            d[name] = np.concatenate(vals)
        return PairTable(**d)

    def to_arrow(self) -> pa.Table:
        cols = {
            "object": pa.array(self.object.tolist(), pa.string()),
            "start": pa.FixedSizeListArray.from_arrays(pa.array(self.start.ravel(), pa.float64()), POSE_DIM),
            "goal": pa.FixedSizeListArray.from_arrays(pa.array(self.goal.ravel(), pa.float64()), POSE_DIM),
            "label": pa.array(self.label, pa.int8()),
            "seed": pa.array(self.seed, pa.int64()),
            "episode_id": pa.array(self.episode_id, pa.int64()),
            "parent_episode": pa.array(self.parent_episode, pa.int64()),
            "source": pa.array(self.source.tolist(), pa.string()),
        }
        n = len(self)
        for f in SCHEMA:
            if f.name in cols:
                continue
            v = getattr(self, f.name)
            if v is None:
                cols[f.name] = pa.nulls(n, f.type)
            elif f.name == "requested_start":
                rows = [None if not np.all(np.isfinite(r)) else r.tolist() for r in v]
                cols[f.name] = pa.array(rows, f.type)
            else:
                cols[f.name] = pa.array(_nullable(v), f.type)
        return pa.Table.from_pydict(cols, schema=SCHEMA)

    @staticmethod
    def from_arrow(t: pa.Table) -> PairTable:
        missing = [f.name for f in SCHEMA if f.name not in t.column_names and f.name not in OPTIONAL]
        if missing:
            raise DatasetError(f"missing columns {missing}")

        def poses(name: str) -> np.ndarray:
            col = t.column(name).combine_chunks()
            if not pa.types.is_fixed_size_list(col.type) or col.type.list_size != POSE_DIM:
                raise DatasetError(f"column {name!r} must be fixed_size_list<double>[{POSE_DIM}], got {col.type}")
            return col.flatten().to_numpy(zero_copy_only=False).reshape(-1, POSE_DIM).astype(float)

        d: dict[str, Any] = {
            "object": np.asarray(t.column("object").to_pylist(), dtype=object),
            "start": poses("start"),
            "goal": poses("goal"),
            "label": t.column("label").to_numpy(),
            "seed": t.column("seed").to_numpy(),
            "episode_id": t.column("episode_id").to_numpy(),
            "parent_episode": t.column("parent_episode").to_numpy(),
            "source": np.asarray(t.column("source").to_pylist(), dtype=object),
        }
        for name in OPTIONAL:
            if name not in t.column_names or t.column(name).null_count == len(t):
                d[name] = None
            elif name == "requested_start":
                d[name] = np.array([[np.nan] * POSE_DIM if r is None else r for r in t.column(name).to_pylist()], dtype=float)
            elif name in ("reason", "slipped"):
                d[name] = np.asarray(t.column(name).to_pylist(), dtype=object)
            else:
                d[name] = np.asarray([np.nan if x is None else x for x in t.column(name).to_pylist()], dtype=float)
        return PairTable(**d)


def _nullable(v: np.ndarray) -> list:
    out = []
    for x in np.asarray(v, dtype=object).tolist():
        if x is None or (isinstance(x, float) and np.isnan(x)):
            out.append(None)
        else:
            out.append(x)
    return out


# ----------------------------------------------------------------------- shards on disk
def episode_ids(shard_index: int, n: int) -> np.ndarray:
    """Episode ids of a shard's ``n`` rows (unique per object across shards)."""
    if not 0 <= n <= EPISODE_ID_STRIDE:
        raise DatasetError(f"a shard holds at most {EPISODE_ID_STRIDE} rows")
    return shard_index * EPISODE_ID_STRIDE + np.arange(n, dtype=np.int64)


def shard_name(object_name: str, shard_index: int) -> str:
    if not re.fullmatch(r"[A-Za-z0-9_]+", object_name):
        raise DatasetError(f"object name {object_name!r} is not usable in a file name")
    if shard_index < 0:
        raise DatasetError("shard_index must be non-negative")
    return f"{object_name}-{shard_index:05d}.parquet"


def write_shard(folder: str | os.PathLike, table: PairTable, meta: ShardMeta) -> Path:
    """Write one shard atomically (temporary file, fsync, rename); returns its path.

    All rows must be of ``meta.object``. Refuses to overwrite an existing shard."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    objs = set(table.object.tolist())
    if objs - {meta.object}:
        raise DatasetError(f"shard for {meta.object!r} holds rows of {sorted(objs - {meta.object})}")
    meta = meta.stamped()
    path = folder / shard_name(meta.object, meta.shard_index)
    if path.exists():
        raise FileExistsError(f"{path} exists (shards are written once)")
    arrow = table.to_arrow().replace_schema_metadata({META_KEY: meta.to_json().encode()})
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        pq.write_table(arrow, tmp, compression="zstd")
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def read_shard(path: str | os.PathLike) -> tuple[PairTable, ShardMeta]:
    path = Path(path)
    try:
        t = pq.read_table(path)
    except Exception as exc:
        raise DatasetError(f"cannot read shard {path}: {exc}") from exc
    raw = (t.schema.metadata or {}).get(META_KEY)
    if raw is None:
        raise DatasetError(f"{path} has no {META_KEY.decode()!r} metadata")
    meta = ShardMeta.from_json(raw)
    table = PairTable.from_arrow(t)
    return table, meta


def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 of a file (shards, models), read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def shard_paths(folder: str | os.PathLike, objects: Iterable[str] | None = None) -> list[Path]:
    """Complete shards in ``folder`` (sorted), optionally only those of ``objects``."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DatasetError(f"{folder} is not a folder")
    want = None if objects is None else set(objects)
    out = []
    for p in sorted(folder.glob(SHARD_GLOB)):
        m = _SHARD_RE.match(p.name)
        if m and (want is None or m["object"] in want):
            out.append(p)
    return out


def completed_shards(folder: str | os.PathLike, object_name: str) -> set[int]:
    """Indices of the shards of ``object_name`` already written (for resuming)."""
    folder = Path(folder)
    if not folder.is_dir():
        return set()
    return {int(_SHARD_RE.match(p.name)["index"]) for p in shard_paths(folder, [object_name])}


@dataclass
class Dataset:
    table: PairTable
    metas: list[ShardMeta]
    paths: list[Path]
    shard_rows: list[int] = field(default_factory=list)
    """Rows each shard gave the table (after the object filter), in ``paths`` order."""

    def __len__(self) -> int:
        return len(self.table)

    def row_kinds(self) -> np.ndarray:
        """Each row's edge kind (``sampling.kinds`` of planner-edge shards), ``None`` for rows of
        shards that list none (uniform and rebalanced shards). Raises ``DatasetError`` when a
        shard's list does not match the rows it gave."""
        out = np.full(len(self.table), None, dtype=object)
        start = 0
        for path, meta, n in zip(self.paths, self.metas, self.shard_rows, strict=True):
            kinds = meta.sampling.get("kinds")
            if kinds and n:
                if len(kinds) != n:
                    raise DatasetError(f"{path}: {len(kinds)} kinds listed for {n} rows")
                out[start:start + n] = kinds
            start += n
        return out

    @property
    def objects(self) -> list[str]:
        return sorted(set(self.table.object.tolist()))


def read_dataset(source: str | os.PathLike | Iterable[str | os.PathLike], objects: Iterable[str] | None = None) -> Dataset:
    """Concatenate the shards of a folder (or of the given shard files), optionally only
    ``objects``. Episode ids must be unique per object across the shards."""
    if isinstance(source, (str, os.PathLike)) and Path(source).is_dir():
        paths = shard_paths(source, objects)
    else:
        paths = [Path(source)] if isinstance(source, (str, os.PathLike)) else [Path(p) for p in source]
    tables, metas = [], []
    want = None if objects is None else set(objects)
    for p in paths:
        t, m = read_shard(p)
        if want is not None:
            t = t.select(np.isin(t.object, list(want)))
        tables.append(t)
        metas.append(m)
    table = PairTable.concat(tables)
    rows = [len(t) for t in tables]
    keys = np.array([f"{o}/{e}" for o, e in zip(table.object, table.episode_id)], dtype=object)
    if len(np.unique(keys)) != len(keys):
        raise DatasetError("episode ids repeat within an object across shards")
    return Dataset(table, metas, paths, rows)
