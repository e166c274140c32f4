"""The sim's checkpoint (ROS-free): what a restarted sim needs to go on from the last step it published,
written atomically after every step: the step, the target's truth at it and the truth stream's state
(numpy's bit-generator state: the next draws are the ones the dead process would have made, so the run
goes on with the fault-free run's truth). Realtime runs also keep the wall time of step 0 and the rate,
so a restarted sim knows which steps it missed.

Many targets: every target's truth (present or not: one waiting for its appear step rests at its initial
state, one gone keeps its last) and every target's stream state, in ``targets``, plus the ids whose
markers the last published step showed (``shown``: the next step's markers delete the gone ones). Births
and deaths are the scenario's appear and disappear steps, so the step gives which targets are present.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

from uavtrack_core.files import write_atomic

VERSION = 1


@dataclass
class SimCheckpoint:
    """The truth after step ``step`` was published."""

    step: int
    state: list[float]
    stream: dict                    # ``Generator.bit_generator.state``
    started_unix_s: float | None = None   # realtime: when step 0's timer started (wall clock)
    version: int = VERSION
    #: many targets: per target ``{"state": [4 floats], "stream": bit-generator state}`` (then ``state`` and
    #: ``stream`` are empty), and the ids the markers of the step before ``step`` showed
    targets: list[dict] | None = None
    shown: list[int] | None = None


class SimCheckpointError(ValueError):
    """The file is not a checkpoint this sim can resume from."""


def write_sim_checkpoint(path: Path, checkpoint: SimCheckpoint) -> Path:
    """Write ``checkpoint`` to ``path`` atomically: a reader sees the previous one or this one, whole."""
    text = json.dumps(asdict(checkpoint))
    return write_atomic(Path(path), lambda stream: stream.write(text))


def read_sim_checkpoint(path: Path) -> SimCheckpoint | None:
    """The checkpoint at ``path``, None if there is none yet; SimCheckpointError naming what is wrong."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        checkpoint = SimCheckpoint(**json.loads(path.read_text()))
    except (OSError, ValueError, TypeError) as exc:
        raise SimCheckpointError(f"checkpoint {path} is unreadable: {exc}") from exc
    if checkpoint.version != VERSION:
        raise SimCheckpointError(f"checkpoint {path} is version {checkpoint.version}, not {VERSION}")
    if checkpoint.step < 0 or not (valid_target(checkpoint.state, checkpoint.stream) if checkpoint.targets is None
                                   else all(valid_target(t.get("state"), t.get("stream")) for t in checkpoint.targets)):
        raise SimCheckpointError(f"checkpoint {path}: a step >= 0 and, for each target, a 4-state truth and a stream "
                                 f"state expected")
    return checkpoint


def valid_target(state, stream) -> bool:
    """Whether ``state`` is a 4-state truth and ``stream`` a bit generator's state."""
    return isinstance(state, list) and len(state) == 4 and isinstance(stream, dict) and "state" in stream
