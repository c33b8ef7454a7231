"""Ownership of an output folder: a manifest of the files a run wrote, and a lock.

A command that writes into a user's ``--out`` (``verify``, ``experiments``) may find files of the
user's own there (a plot, an MDP, notes). A later run therefore removes or replaces **only** a
file that an earlier run recorded in :data:`MANIFEST_NAME` as its own, and only while that file is
still a regular file inside the folder with the content the run wrote (its SHA-256). Anything
else -- a file no run wrote, one the user has since edited or replaced by a link -- is named and
left alone (:func:`sweep_stale`), or refused before any work when a run would overwrite it
(:func:`refuse_strangers`). No path is followed through a symbolic link.

Two runs on one folder would interleave their files; :func:`lock_output` takes an exclusive,
non-blocking ``flock`` on ``DIR/.upg-theory.lock`` for the whole run and refuses a second run with
one line. The lock is released by the kernel when the process ends, however it ends.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
from pathlib import Path

from .errors import UserInputError
from .jsonio import dumps, write_text_atomic

__all__ = ["MANIFEST_NAME", "LOCK_NAME", "lock_output", "read_manifest", "write_manifest",
           "sweep_stale", "refuse_strangers"]

#: The manifest of the files the last run wrote (relative paths and their SHA-256).
MANIFEST_NAME = ".upg-theory-manifest.json"

#: The lock file of a running command.
LOCK_NAME = ".upg-theory.lock"

_MANIFEST_MAX_BYTES = 16 << 20   # a manifest lists a few hundred names: anything larger is not ours


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@contextlib.contextmanager
def lock_output(out: Path, command: str = "verify"):
    """Hold an exclusive lock on ``out`` for the duration of the ``with`` block.

    Raises
    ------
    UserInputError
        When another process holds the lock (two runs on one ``--out``).
    """
    import fcntl

    path = Path(out) / LOCK_NAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise UserInputError(f"another upg-theory {command} is writing to {out} (it holds "
                                     f"{path}); wait for it or choose another --out") from None
            raise
        yield path
    finally:
        os.close(fd)


def read_manifest(out: Path) -> dict[str, str]:
    """``{relative path: sha256}`` of the files the last run recorded; empty if none or unreadable."""
    path = Path(out) / MANIFEST_NAME
    try:
        if path.is_symlink() or not path.is_file() or path.stat().st_size > _MANIFEST_MAX_BYTES:
            return {}
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return {}
    files = doc.get("files") if isinstance(doc, dict) else None
    if not isinstance(files, dict):
        return {}
    return {k: v for k, v in files.items() if isinstance(k, str) and isinstance(v, str)}


def write_manifest(out: Path, written, keep: dict[str, str] | None = None) -> Path:
    """Record ``written`` (paths inside ``out``) with their SHA-256 in the manifest, atomically.

    ``keep`` -- entries of an earlier manifest to carry over (a run records what it has written
    so far after each stage, so a run stopped half-way still owns the files it wrote).
    """
    out = Path(out)
    files = dict(keep or {})
    files.update({Path(p).relative_to(out).as_posix(): _sha256(Path(p)) for p in written})
    return write_text_atomic(out / MANIFEST_NAME, dumps({"files": dict(sorted(files.items()))}))


def _inside(out: Path, rel: str) -> Path | None:
    """``out/rel`` if ``rel`` names a path under ``out`` reached through real folders only."""
    parts = Path(rel).parts
    if not parts or Path(rel).is_absolute() or ".." in parts:
        return None
    path = out
    for part in parts[:-1]:
        path = path / part
        if path.is_symlink() or not path.is_dir():
            return None
    return path / parts[-1]


def _removable(out: Path, rel: str, digest: str) -> Path | None:
    path = _inside(out, rel)
    if path is None or path.is_symlink() or not path.is_file():
        return None
    try:
        return path if _sha256(path) == digest else None
    except OSError:
        return None


def sweep_stale(out: Path, previous: dict[str, str], written, folders=("mdps", "figures")):
    """Remove the earlier run's own files this run did not rewrite; list every other stranger.

    Parameters
    ----------
    out : Path
        The output folder.
    previous : dict
        The earlier run's manifest (:func:`read_manifest`, read before this run wrote anything).
    written : iterable of Path
        The files this run wrote.
    folders : tuple of str
        The sub-folders whose unknown files are listed.

    Returns
    -------
    removed, kept : list of str
        Relative paths removed (recorded by an earlier run, unchanged since) and relative paths
        left in place (never recorded, changed since, or now a link).
    """
    out = Path(out)
    now = {Path(p).relative_to(out).as_posix() for p in written}
    removed, kept = [], []
    for rel, digest in sorted(previous.items()):
        if rel in now:
            continue
        path = _removable(out, rel, digest)
        if path is not None:
            path.unlink()
            removed.append(rel)
        elif (out / rel).exists() or (out / rel).is_symlink():
            kept.append(rel)
    for sub in folders:
        folder = out / sub
        if folder.is_symlink() or not folder.is_dir():
            continue
        for path in sorted(folder.iterdir()):
            rel = path.relative_to(out).as_posix()
            if rel not in now and rel not in previous and not path.name.startswith("."):
                kept.append(rel)
    return removed, sorted(set(kept))


def refuse_strangers(out: Path, previous: dict[str, str], paths, command: str = "verify") -> None:
    """Refuse to replace any existing path of ``paths`` that ``previous`` does not own.

    A path is owned when the earlier run's manifest records it and it is still that run's
    unchanged regular file, reached through real folders of ``out``.

    Raises
    ------
    UserInputError
        Naming the first few paths a run of ``command`` would overwrite.
    """
    out = Path(out)
    strangers = []
    for path in paths:
        path = Path(path)
        if not (path.exists() or path.is_symlink()):
            continue
        rel = path.relative_to(out).as_posix()
        if rel not in previous or _removable(out, rel, previous[rel]) is None:
            strangers.append(rel)
    if strangers:
        shown = ", ".join(strangers[:5]) + (", ..." if len(strangers) > 5 else "")
        raise UserInputError(
            f"{command} would overwrite {len(strangers)} file(s) in {out} that no earlier "
            f"{command} recorded as its own, or that changed since: {shown}; move them or "
            "choose another --out")
