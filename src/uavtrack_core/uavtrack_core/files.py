"""Writing files so that a reader never sees half of one: a temporary file in the same directory, then a rename."""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path


def write_atomic(path, write, mode: str = "w") -> Path:
    """Create ``path`` by calling ``write(stream)`` on a temporary file (opened with ``mode``: ``"wb"`` for
    bytes), then renaming it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, mode) as stream:
            write(stream)
        os.replace(temporary, path)
    except BaseException:
        if os.path.exists(temporary):
            os.unlink(temporary)
        raise
    return path


def finite_or_none(value):
    """``value`` with every non-finite float (NaN, inf) replaced by None, recursively: strict JSON."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_or_none(v) for v in value]
    return value


def write_json_atomic(path, document: dict) -> Path:
    """Strict JSON (non-finite numbers as null), indented, written atomically."""
    text = json.dumps(finite_or_none(document), indent=2, allow_nan=False) + "\n"
    return write_atomic(path, lambda stream: stream.write(text))
