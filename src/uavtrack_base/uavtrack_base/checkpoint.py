"""The base station's checkpoint (ROS-free): what a restarted base needs to go on from the last step it
closed, written atomically (a temporary file renamed) after every step.

A file rather than the transient-local ``/target/estimate``: the estimate message holds x and P, but
not the filter's step, its counters, its NIS window or which UAVs it marked stale, and what a late
subscriber gets of it depends on the history depth and on discovery; the file holds all of it, floats
as ``repr`` (JSON round-trips them exactly), and is read at configure without waiting for the graph.

Many targets: the track table in place of the one filter (``tracks``: each track's id, state, covariance,
status, birth step, hit history and misses; ``next_id``), so a restarted base goes on with the same ids
and the same confirmations. The tracker draws no random numbers (its priors come from the seed alone).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from uavtrack_core.files import write_atomic

VERSION = 1


@dataclass
class Checkpoint:
    """The filter after step ``step``'s update (before the prediction to ``step + 1``)."""

    step: int
    state: list[float]
    covariance: list[list[float]]
    counts: dict[str, int] = field(default_factory=dict)         # missing, late, timeouts
    rejected: dict[str, int] = field(default_factory=dict)       # boundary drops per reason
    gated_total: int = 0
    covariance_repairs: int = 0
    nis_window: list[tuple[float, int]] = field(default_factory=list)
    diverging: bool = False
    stale: list[bool] = field(default_factory=list)
    tracks: list[dict] | None = None      # many targets: the track table (``table_document``)
    next_id: int = 0
    version: int = VERSION

    @property
    def state_array(self) -> np.ndarray:
        return np.array(self.state, dtype=float)

    @property
    def covariance_array(self) -> np.ndarray:
        return np.array(self.covariance, dtype=float)


def write_checkpoint(path: Path, checkpoint: Checkpoint) -> Path:
    """Write ``checkpoint`` to ``path`` atomically: a reader sees the previous one or this one, whole."""
    text = json.dumps(asdict(checkpoint))
    return write_atomic(Path(path), lambda stream: stream.write(text))


class CheckpointError(ValueError):
    """The file is not a checkpoint this base can resume from."""


def read_checkpoint(path: Path) -> Checkpoint | None:
    """The checkpoint at ``path``, None if there is none yet; CheckpointError naming what is wrong."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        document = json.loads(path.read_text())
        checkpoint = Checkpoint(**{k: v for k, v in document.items()})
    except (OSError, ValueError, TypeError) as exc:
        raise CheckpointError(f"checkpoint {path} is unreadable: {exc}") from exc
    if checkpoint.version != VERSION:
        raise CheckpointError(f"checkpoint {path} is version {checkpoint.version}, not {VERSION}")
    if checkpoint.step < 0 or (checkpoint.tracks is None and (
            len(checkpoint.state) != 4 or np.array(checkpoint.covariance).shape != (4, 4))):
        raise CheckpointError(f"checkpoint {path}: a 4-state estimate, a 4x4 covariance (or a track table) and a "
                              f"step >= 0 expected")
    return checkpoint


def table_document(table) -> list[dict]:
    """The track table (``multitarget.tracks.TrackTable``) as JSON-ready dicts, floats exact."""
    return [{"id": t.id, "state": t.state.tolist(), "covariance": t.covariance.tolist(), "confirmed": t.confirmed,
             "born": t.born, "hits": list(t.hits), "misses": t.misses} for t in table.tracks]


def restore_table(table, tracks: list[dict], next_id: int) -> None:
    """Put the tracks of ``table_document`` back into ``table``."""
    from uavtrack_core.multitarget.tracks import Track

    table.tracks = [Track(int(t["id"]), np.array(t["state"], dtype=float), np.array(t["covariance"], dtype=float),
                          bool(t["confirmed"]), int(t["born"]), [bool(h) for h in t["hits"]], int(t["misses"]))
                    for t in tracks]
    table.next_id = int(next_id)
