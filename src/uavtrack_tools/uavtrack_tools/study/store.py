"""The study directory: what a study keeps, written so that a reader never sees half of a file.

* ``study.json``: the spec as checked (``Spec.document``: every point's full scenario), the chunk the tasks
  were cut with and each session's wall time; ``--resume`` refuses a directory whose study differs.
* ``results/<task>.parquet``: one part per finished task, written by the client as the task's result arrives
  (a temporary file, then a rename), so an interrupted study loses at most the tasks in flight. Together the
  parts are one table (``read_results``), one row per (point, controller, seed): ``point``, a column per grid
  key, ``controller``, ``seed``, the figures of ``fly`` and its per-step arrays as fixed-size list columns
  (with points of many targets: their figures and per-step GOSPA too, null in the other rows).

Why Parquet through pyarrow: columnar, so the figure columns read without the per-step arrays
(``pandas.read_parquet(DIR / "results", columns=[...])``); typed (the grid's values keep their type); each
per-step array stays in its row (a long per-step table would repeat the row's keys T+1 times) and stacks
straight into a (seeds, T+1) array for time curves; and a part file is a whole file or absent.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from uavtrack_core.files import write_atomic, write_json_atomic

from .errors import StudyError
from .fly import MULTI_FIGURES

STUDY_FILE = "study.json"
RESULTS = "results"
FIGURES = ("rmse", "final_error", "nees_mean", "pcrlb_mean")

CURVES = ("squared_error", "nees", "pcrlb")


def _axis_type(values: list) -> pa.DataType:
    """A grid axis's column type: bool, int64, float64, string, or JSON text for anything else."""
    if all(isinstance(v, bool) for v in values):
        return pa.bool_()
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return pa.int64()
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return pa.float64()
    return pa.string()


def _axis_value(value, kind: pa.DataType):
    if kind == pa.string() and not isinstance(value, str):
        return json.dumps(value)
    return float(value) if kind == pa.float64() else value


def schema(spec) -> pa.Schema:
    """The results table's columns for ``spec``'s grid, steps and shadows."""
    steps = spec.steps + 1
    fields = [pa.field("point", pa.int32())]
    fields += [pa.field(key, _axis_type(values)) for key, values in spec.grid.items()]
    fields += [pa.field("controller", pa.string()), pa.field("seed", pa.int64())]
    fields += [pa.field(name, pa.float64()) for name in FIGURES] + [pa.field("diverged", pa.bool_())]
    fields += [pa.field(name, pa.list_(pa.float64(), steps)) for name in CURVES]
    fields.append(pa.field("step_ms", pa.list_(pa.float32(), steps)))
    if spec.multi_target:
        fields += [pa.field(name, pa.float64()) for name in MULTI_FIGURES]
        fields.append(pa.field("gospa", pa.list_(pa.float64(), steps)))
    if spec.shadows:
        fields += [pa.field(name, pa.list_(pa.float64(), spec.steps)) for name in ("cost", "shadow_cost")]
    return pa.schema(fields)


def _fixed_list(rows: list, kind: pa.DataType, size: int) -> pa.Array:
    """Rows of equal-length arrays (None: a null row) as a fixed-size list column."""
    mask = np.array([r is None for r in rows])
    flat = np.concatenate([np.full(size, np.nan) if r is None else np.asarray(r) for r in rows]) if rows else []
    values = pa.array(np.asarray(flat, dtype=kind.to_pandas_dtype()), type=kind)
    return pa.FixedSizeListArray.from_arrays(values, size, mask=pa.array(mask) if mask.any() else None)


def task_table(spec, task, result: dict) -> pa.Table:
    """A finished task's rows as a table of ``schema(spec)``, its task metadata in the schema's metadata."""
    columns = result["columns"]
    rows = len(columns["seed"])
    point = spec.points[task.point]
    target = schema(spec)
    arrays = []
    for field in target:
        name, kind = field.name, field.type
        if name == "point":
            arrays.append(pa.array([task.point] * rows, type=kind))
        elif name in spec.grid:
            arrays.append(pa.array([_axis_value(point.values[name], kind)] * rows, type=kind))
        elif pa.types.is_fixed_size_list(kind):
            arrays.append(_fixed_list(columns.get(name, [None] * rows), kind.value_type, kind.list_size))
        else:
            arrays.append(pa.array(columns.get(name, [None] * rows), type=kind))
    metadata = {"task": task.key, "controllers": "+".join(task.controllers), "cpu_s": repr(result["cpu_s"]),
                "wall_s": repr(result["wall_s"])}
    return pa.Table.from_arrays(arrays, schema=target.with_metadata(metadata))


def write_part(directory: Path, table: pa.Table) -> Path:
    """``results/<task>.parquet``, whole or not at all (a temporary file in the same directory, then a rename)."""
    path = Path(directory) / RESULTS / f"{table.schema.metadata[b'task'].decode()}.parquet"
    return write_atomic(path, lambda stream: pq.write_table(table, stream), mode="wb")


def done_tasks(directory: Path) -> set:
    """The keys of the tasks whose part is in ``results/`` (a leftover temporary file is removed)."""
    folder = Path(directory) / RESULTS
    if not folder.is_dir():
        return set()
    for stale in folder.glob(".*.tmp"):
        stale.unlink(missing_ok=True)
    return {p.stem for p in folder.glob("*.parquet")}


def part_paths(directory: Path, point: int | None = None) -> list:
    """The parts of the study (of one point only if given), in name order."""
    pattern = "*.parquet" if point is None else f"p{point:04d}-*.parquet"
    return sorted((Path(directory) / RESULTS).glob(pattern))


def read_results(directory: Path, point: int | None = None, columns: list | None = None) -> pa.Table:
    """The results table (one point's rows only if given), sorted by point, controller and seed."""
    paths = part_paths(directory, point)
    if not paths:
        raise StudyError(f"{directory}: no results yet (no {RESULTS}/*.parquet)", str(directory))
    table = pa.concat_tables([pq.read_table(p, columns=columns) for p in paths])
    keys = [k for k in ("point", "controller", "seed") if k in table.column_names]
    return table.sort_by([(k, "ascending") for k in keys])


def task_metadata(directory: Path) -> list:
    """Each part's task metadata: ``{"task", "controllers", "cpu_s", "wall_s", "rows"}``."""
    out = []
    for path in part_paths(directory):
        meta = pq.read_metadata(path)
        fields = {k.decode(): v.decode() for k, v in (meta.schema.to_arrow_schema().metadata or {}).items()}
        out.append({"task": fields.get("task"), "controllers": fields.get("controllers"),
                    "cpu_s": float(fields.get("cpu_s", "nan")), "wall_s": float(fields.get("wall_s", "nan")),
                    "rows": meta.num_rows})
    return out


def curves(table: pa.Table, name: str) -> np.ndarray:
    """A fixed-size list column as a (rows, length) array (a null row: as written, NaN)."""
    column = table.column(name).combine_chunks()
    size = column.type.list_size
    values = column.values.slice(column.offset * size, len(column) * size)   # null rows' slots included
    return values.to_numpy(zero_copy_only=False).reshape(len(column), size)


def read_study(directory: Path) -> dict | None:
    """``study.json`` of ``directory``, or None if there is none."""
    path = Path(directory) / STUDY_FILE
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise StudyError(f"{path} cannot be read: {exc}", str(path)) from exc


def check_directory(directory: Path, spec, resume: bool) -> dict | None:
    """Before anything is written: the stored study to resume (None: a new one). A directory that holds another
    study, a study without ``--resume`` or files that are not a study's is refused, naming it."""
    directory = Path(directory)
    stored = read_study(directory)
    if stored is None:
        if directory.exists() and (not directory.is_dir() or any(directory.iterdir())):
            raise StudyError(f"{directory} exists and is not a study directory (no {STUDY_FILE}): give another --out",
                             str(directory))
        return None
    if not resume:
        raise StudyError(f"{directory} holds a study already: --resume to finish it, or give another --out",
                         str(directory))
    document = json.loads(json.dumps(spec.document()))
    differs = [k for k in document if stored.get("spec", {}).get(k) != document[k]]
    if differs:
        raise StudyError(f"{directory} holds another study (its '{differs[0]}' differs from the spec's): --resume "
                         f"needs the same spec and scenario", str(directory))
    return stored


def write_study(directory: Path, spec, chunk: int, sessions: list) -> Path:
    """``study.json``: the checked spec, the chunk and the sessions so far (atomically)."""
    return write_json_atomic(Path(directory) / STUDY_FILE,
                             {"format": 1, "spec": spec.document(), "chunk": chunk, "sessions": sessions})
