"""Per-run result files: deterministic ``.npz`` written atomically, reused when their spec matches.

Each finished run is written to ``<out>/runs/<instance>__<estimator>__r<i>.npz`` with a hash of
everything it depends on (MDP arrays, γ, estimator, θ0, η, K, m, seed, and -- as for verify's
cases -- the package version and :func:`upg_theory.verify.case.code_fingerprint`); a rerun in the same folder
reuses every file whose hash matches and recomputes the rest, so an interrupted experiment
resumes where it stopped. Files are written through :func:`tabular_mdps.io.atomic_write` with
fixed zip timestamps, so the same inputs give byte-identical files.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from pathlib import Path

import numpy as np

__all__ = ["FORMAT_VERSION", "npz_bytes", "write_npz", "read_npz", "spec_hash", "mdp_digest",
           "run_path", "load_run", "save_run"]

#: Bumped whenever the meaning of a run file changes (old files are then recomputed).
FORMAT_VERSION = 2

_EPOCH = (1980, 1, 1, 0, 0, 0)


def npz_bytes(arrays: dict) -> bytes:
    """An ``.npz`` archive (uncompressed, no pickles) with fixed timestamps: the same arrays give the
    same bytes."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for key in sorted(arrays):
            arr = np.asarray(arrays[key])
            if arr.dtype == object:
                raise ValueError(f"array {key!r} has object dtype")
            info = zipfile.ZipInfo(f"{key}.npy", date_time=_EPOCH)
            with zf.open(info, "w", force_zip64=True) as fh:
                # np.ascontiguousarray would turn 0-d arrays into 1-d ones
                np.lib.format.write_array(fh, np.array(arr, order="C"), allow_pickle=False)
    return buf.getvalue()


def write_npz(path, arrays: dict) -> Path:
    """Write :func:`npz_bytes` of ``arrays`` to ``path`` atomically."""
    from tabular_mdps.io import atomic_write

    data = npz_bytes(arrays)
    atomic_write(path, lambda fh: fh.write(data))
    return Path(path)


def read_npz(path) -> dict | None:
    """The arrays of an ``.npz`` file (never unpickled), or None if it cannot be read."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError):
        return None


def mdp_digest(mdp) -> str:
    """A content hash of an MDP (dense P, expected r, rho, gamma)."""
    h = hashlib.sha256()
    d = mdp.to_dense()
    for name, v in (("P", d.P), ("r", d.r), ("rho", d.rho), ("gamma", d.gamma)):
        h.update(name.encode())
        h.update(np.ascontiguousarray(np.asarray(v, dtype=np.float64)).tobytes())
    return h.hexdigest()[:16]


def spec_hash(spec: dict) -> str:
    """Hash of a JSON-ready run specification."""
    blob = json.dumps({"format": FORMAT_VERSION, **spec}, sort_keys=True, default=repr)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def run_path(folder: Path, instance_key: str, label: str, run: int) -> Path:
    safe = instance_key.replace("@", "__")
    return Path(folder) / f"{safe}__{label}__r{run:02d}.npz"


def load_run(path: Path, expected_hash: str):
    """``(J, interactions, theta_iterations, thetas)`` of a stored run whose spec hash matches,
    else None (format 2: the kept iterates θ are stored, see :class:`~.training.RunTrace`)."""
    if not Path(path).exists():
        return None
    z = read_npz(path)
    if z is None or "spec_hash" not in z or z["spec_hash"].shape != () \
            or str(z["spec_hash"].item()) != expected_hash:
        return None
    if any(k not in z for k in ("J", "interactions", "theta_iterations", "thetas")):
        return None
    return (z["J"].astype(np.float64), z["interactions"].astype(np.int64),
            z["theta_iterations"].astype(np.int64), z["thetas"].astype(np.float64))


def save_run(path: Path, h: str, J, interactions, theta_iterations=(), thetas=()) -> None:
    """Write one run: ``J``, ``interactions`` and the kept iterates ``thetas`` (n, S, A) with
    their indices ``theta_iterations`` (n,)."""
    write_npz(path, {"spec_hash": np.array(h), "J": np.asarray(J, dtype=np.float64),
                     "interactions": np.asarray(interactions, dtype=np.int64),
                     "theta_iterations": np.asarray(theta_iterations, dtype=np.int64),
                     "thetas": np.asarray(thetas, dtype=np.float64)})
