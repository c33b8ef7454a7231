"""``verify``'s output folder: the files it writes, and their ownership.

``verify --out DIR`` writes ``mdps/``, ``figures/``, ``cases/`` and four report files into
``DIR``, under the rules of :mod:`upg_theory.ownership` (a manifest of its own files, a lock;
re-exported here). This module adds what is particular to ``verify``: its sub-folders are refused
when they are links or not folders (so nothing is written or removed outside ``DIR``), and the
files a run would replace are checked before any work (:func:`check_targets`).
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import UserInputError
from ..ownership import (LOCK_NAME, MANIFEST_NAME, lock_output, read_manifest, refuse_strangers,
                         sweep_stale, write_manifest)

__all__ = ["MANIFEST_NAME", "LOCK_NAME", "OUTPUT_FOLDERS", "REPORT_FILES", "check_output_folders",
           "lock_output", "read_manifest", "write_manifest", "sweep_stale", "planned_targets",
           "check_targets", "refuse_strangers"]

#: The sub-folders ``verify`` writes into.
OUTPUT_FOLDERS = ("cases", "mdps", "figures", "counterexamples")

#: The report files ``verify`` writes at the top of ``--out``.
REPORT_FILES = ("results.json", "findings.json", "timings.json", "REPORT.md")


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
    refuse_strangers(out, previous, planned_targets(out, mdp_names, figure_names))
