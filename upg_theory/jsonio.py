"""JSON serialisation of numpy-bearing results and atomic file writing."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["to_jsonable", "dumps", "write_text_atomic", "ensure_writable_dir"]


def to_jsonable(obj):
    """Convert dataclasses, numpy arrays/scalars, tuples and paths into JSON-ready values.

    Non-finite floats become the strings ``"inf"``, ``"-inf"`` and ``"nan"`` so that the output is
    strict JSON.
    """
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        x = float(obj)
        if math.isfinite(x):
            return x
        return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if isinstance(obj, complex):
        return {"real": obj.real, "imag": obj.imag}
    if isinstance(obj, Path):
        return str(obj)
    return obj


def dumps(obj, indent: int | None = 2) -> str:
    """``json.dumps(to_jsonable(obj))`` with sorted keys (deterministic output)."""
    return json.dumps(to_jsonable(obj), indent=indent, sort_keys=True)


def ensure_writable_dir(path) -> Path:
    """Create ``path`` if needed and check that files can be created in it.

    Raises
    ------
    UserInputError
        One line naming the directory when it cannot be created or written.
    """
    from .errors import UserInputError

    if not str(path).strip():
        raise UserInputError("the output folder is an empty path, expected a folder name")
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=p, prefix=".write-test-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise UserInputError(f"output folder {str(p)!r} is not writable ({exc.strerror or exc})") from None
    return p


def write_text_atomic(path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` via a temporary file in the same folder and ``os.replace``."""
    from tabular_mdps.io import atomic_write

    atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))
    return Path(path)
