"""A case of ``upg-theory verify`` and the key that decides whether a stored result is still valid.

A case is a pure function of ``(kind, params, MDP payload, seed)`` *and of the code that computes
it*. The key of a stored case (:func:`spec_hash`) therefore covers the specification, the MDP
content, the seed, the package version and a fingerprint of the source files of every package the
cases run (:func:`code_fingerprint`): ``--resume`` reuses a case file only when all of them match.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["Case", "spec_hash", "mdp_digest", "code_fingerprint", "source_fingerprint",
           "package_version", "CODE_PACKAGES"]

#: The packages whose source the case functions execute (the fingerprint covers all of them).
CODE_PACKAGES = ("tabular_mdps", "upg_theory", "proofs_check", "figures")


@dataclass(frozen=True)
class Case:
    """One independent unit of work of the audit.

    Attributes
    ----------
    id : str
        Stable, unique, file-name safe (``kind.mdp.detail``).
    kind : str
        Key of :data:`upg_theory.verify.cases.CASE_KINDS`.
    params : dict
        JSON-ready parameters.
    mdp : str or None
        Name of the suite MDP the case runs on.
    """

    id: str
    kind: str
    params: dict = field(default_factory=dict)
    mdp: str | None = None


def source_fingerprint(folders) -> str:
    """SHA-256 (16 hex digits) of every ``*.py`` file under ``folders``, by relative path and bytes.

    Any edit of a source file, an added or a removed file changes the fingerprint; byte-compiled
    caches and data files do not enter it.
    """
    h = hashlib.sha256()
    for folder in folders:
        root = Path(folder)
        for path in sorted(root.rglob("*.py")):
            if "__pycache__" in path.parts:
                continue
            h.update(f"{root.name}/{path.relative_to(root).as_posix()}\0".encode())
            h.update(hashlib.sha256(path.read_bytes()).digest())
    return h.hexdigest()[:16]


def _package_folders(names) -> list[Path]:
    out = []
    for name in names:
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.submodule_search_locations:
            out.extend(Path(p) for p in spec.submodule_search_locations)
    return out


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """Fingerprint of the source of :data:`CODE_PACKAGES` as installed (cached per process)."""
    return source_fingerprint(_package_folders(CODE_PACKAGES))


@functools.lru_cache(maxsize=1)
def package_version() -> str:
    """The installed version of ``upg-theory`` (``"unknown"`` when run from an uninstalled tree)."""
    import importlib.metadata as md

    try:
        return md.version("upg-theory")
    except md.PackageNotFoundError:
        return "unknown"


def spec_hash(case: Case, mdp_digest: str | None, seed_state) -> str:
    """The key of a stored case: specification, MDP content, seed, version and code fingerprint."""
    blob = json.dumps({"id": case.id, "kind": case.kind, "params": case.params, "mdp": mdp_digest,
                       "seed": seed_state, "version": package_version(),
                       "code": code_fingerprint()}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def mdp_digest(payload: dict) -> str:
    """A content hash of an MDP payload (P, r, rho, gamma, theta)."""
    h = hashlib.sha256()
    for key in sorted(payload):
        v = payload[key]
        arr = np.asarray(v, dtype=np.float64)
        h.update(f"{key}{arr.shape}".encode())
        h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()[:16]
