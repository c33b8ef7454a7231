"""Ownership of ``verify``'s output folder: a manifest of the files a run wrote, and a lock.

``verify --out DIR`` writes ``mdps/``, ``figures/``, ``cases/`` and four report files into
``DIR``. A user may keep files of their own there (a plot, an MDP), so a later run removes
**only** a file that an earlier run recorded in :data:`MANIFEST_NAME` as its own, and only while
that file is still a regular file inside ``DIR`` with the content the run wrote (its SHA-256).
Anything else -- a file no run wrote, one the user has since edited or replaced by a link -- is
named in a note and left alone. No path is followed through a symbolic link: an output
sub-folder that is a link (or not a folder) is refused before any work, so a run can neither
write nor delete outside ``DIR``.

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

from ..errors import UserInputError
from ..jsonio import dumps, write_text_atomic

__all__ = ["MANIFEST_NAME", "LOCK_NAME", "OUTPUT_FOLDERS", "REPORT_FILES", "check_output_folders",
           "lock_output", "read_manifest", "write_manifest", "sweep_stale", "planned_targets",
           "check_targets"]

#: The manifest of the files the last run wrote (relative paths and their SHA-256).
MANIFEST_NAME = ".upg-theory-manifest.json"

#: The lock file of a running ``verify``.
LOCK_NAME = ".upg-theory.lock"

#: The sub-folders ``verify`` writes into.
OUTPUT_FOLDERS = ("cases", "mdps", "figures", "counterexamples")

#: The report files ``verify`` writes at the top of ``--out``.
REPORT_FILES = ("results.json", "findings.json", "timings.json", "REPORT.md")

_MANIFEST_MAX_BYTES = 16 << 20   # a manifest lists a few hundred names: anything larger is not ours


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def check_output_folders(out: Path) -> None:
    """Refuse an output sub-folder that is a symbolic link or not a folder, before any work.

    Raises
    ------
    UserInputError
        Naming the sub-folder: ``verify`` writes and removes files only inside ``out``.
    """
    for sub in OUTPUT_FOLDERS:
        p = Path(out) / sub
        if p.is_symlink():
            raise UserInputError(
                f"{p} is a symbolic link (to {os.readlink(p)}); verify writes only inside --out, "
                "so remove the link or choose another --out")
        if p.exists() and not p.is_dir():
            raise UserInputError(f"{p} exists and is not a folder; verify writes its "
                                 f"{sub} there, so move it or choose another --out")


@contextlib.contextmanager
def lock_output(out: Path):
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
                raise UserInputError(f"another upg-theory verify is writing to {out} (it holds "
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


def planned_targets(out: Path, mdp_names, figure_names) -> list[Path]:
    """The existing paths of ``out`` that this run's outputs would replace.

    The report files (:data:`REPORT_FILES`), ``mdps/<name>.npz`` and ``mdps/<name>.theta.npy``
    of every MDP, and every file of ``figures/`` named ``<figure>.<ext>`` for a figure the run
    draws. Paths that do not exist are left out: writing them loses nothing.
    """
    out = Path(out)
    paths = [out / n for n in REPORT_FILES]
    paths += [out / "mdps" / f"{n}{ext}" for n in mdp_names for ext in (".npz", ".theta.npy")]
    folder = out / "figures"
    if folder.is_dir() and not folder.is_symlink():
        names = set(figure_names)
        paths += sorted(p for p in folder.iterdir() if p.name.split(".", 1)[0] in names)
    return [p for p in paths if p.exists() or p.is_symlink()]


def check_targets(out: Path, previous: dict[str, str], mdp_names, figure_names) -> None:
    """Refuse, before any work, to replace a file of ``out`` that no earlier run wrote.

    A path this run would write is free when it does not exist, or when the earlier run's
    manifest (``previous``) records it and it is still that run's unchanged regular file.

    Raises
    ------
    UserInputError
        Naming the first few such files (a user's own, an edited report, a link).
    """
    out = Path(out)
    strangers = []
    for path in planned_targets(out, mdp_names, figure_names):
        rel = path.relative_to(out).as_posix()
        if rel not in previous or _removable(out, rel, previous[rel]) is None:
            strangers.append(rel)
    if strangers:
        shown = ", ".join(strangers[:5]) + (", ..." if len(strangers) > 5 else "")
        raise UserInputError(
            f"verify would overwrite {len(strangers)} file(s) in {out} that no earlier verify "
            f"recorded as its own, or that changed since: {shown}; move them or choose another --out")
