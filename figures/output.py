"""Atomic writing of figures (PNG/PDF) and data (NPZ/CSV).

Every file is first written to a temporary file in the destination directory and then moved
into place with :func:`os.replace`, so an interrupted run never leaves a half-written file
under the final name.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

from .layout import SAVE_DPI, freeze_layout

__all__ = ["OutputDirectoryError", "write_figure", "write_data", "write_csv"]


class OutputDirectoryError(ValueError):
    """The output directory cannot be created or written to."""


def _prepare_dir(out_dir) -> Path:
    path = Path(out_dir)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputDirectoryError(f"cannot create output directory {str(path)!r}: {exc.strerror or exc}") from None
    if not path.is_dir():
        raise OutputDirectoryError(f"output directory {str(path)!r} is not a directory")
    if not os.access(path, os.W_OK | os.X_OK):
        raise OutputDirectoryError(f"output directory {str(path)!r} is not writable")
    return path


def _check_name(name) -> str:
    if not isinstance(name, str) or not name or name in (".", "..") or "/" in name or os.sep in name:
        raise ValueError(f"name must be a non-empty file stem without path separators; got {name!r}")
    return name


def _atomic_write(target: Path, writer: Callable[[object], None]) -> Path:
    """Write ``target`` by calling ``writer(binary_file)`` on a temp file, then ``os.replace``."""
    from tabular_mdps.io import atomic_write

    try:
        atomic_write(target, writer)
    except OSError as exc:
        raise OutputDirectoryError(
            f"cannot write to output directory {str(target.parent)!r}: {exc.strerror or exc}") from None
    return target


def write_figure(fig, out_dir, name, formats: Sequence[str] = ("png", "pdf"), dpi: int = SAVE_DPI) -> list[Path]:
    """Save a Matplotlib ``Figure`` as ``<out_dir>/<name>.<fmt>`` for each format, atomically.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure (no pyplot state is used).
    out_dir : str or os.PathLike
        Destination directory; created if missing.
    name : str
        File stem.
    formats : sequence of str, default ("png", "pdf")
        Any format the figure's canvas supports.
    dpi : int, default :data:`figures.layout.SAVE_DPI` (150)
        Resolution of raster formats.

    The layout of ``fig`` is fixed on the first call (:func:`figures.layout.freeze_layout`), so
    every format shows the same layout and none of them re-runs it.

    Returns
    -------
    list of pathlib.Path
        The files written, in the order of ``formats``.

    Raises
    ------
    OutputDirectoryError
        If ``out_dir`` cannot be created or written to (a ``ValueError``).
    ValueError
        If a format is not supported or ``name`` is not a plain file stem.
    """
    _check_name(name)
    formats = tuple(formats)
    if not formats:
        raise ValueError("formats must name at least one file format")
    supported = fig.canvas.get_supported_filetypes()
    for fmt in formats:
        if not isinstance(fmt, str) or fmt.lower() not in supported:
            raise ValueError(f"format {fmt!r} is not supported; choose from {', '.join(sorted(supported))}")
    path = _prepare_dir(out_dir)
    # one layout for every format, measured on the renderer the PNG is then drawn with
    freeze_layout(fig, dpi)
    written = []
    for fmt in formats:
        fmt = fmt.lower()
        written.append(_atomic_write(path / f"{name}.{fmt}",
                                     lambda fh, fmt=fmt: fig.savefig(fh, format=fmt, dpi=dpi)))
    return written


def write_data(out_dir, name, **arrays) -> list[Path]:
    """Save numeric arrays to ``<out_dir>/<name>.npz`` atomically (loadable with ``allow_pickle=False``).

    Parameters
    ----------
    out_dir : str or os.PathLike
        Destination directory; created if missing.
    name : str
        File stem.
    **arrays : array_like
        Arrays to store under their keyword names (numeric or string dtypes, not objects).

    Returns
    -------
    list of pathlib.Path
        ``[<out_dir>/<name>.npz]``.

    Raises
    ------
    OutputDirectoryError
        If ``out_dir`` cannot be created or written to.
    ValueError
        If no array is given or an array has object dtype.
    """
    _check_name(name)
    if not arrays:
        raise ValueError("write_data needs at least one array")
    clean = {}
    for key, value in arrays.items():
        arr = np.asarray(value)
        if arr.dtype == object:
            raise ValueError(f"array {key!r} has object dtype; only numeric/string arrays can be stored")
        clean[key] = arr
    path = _prepare_dir(out_dir)
    return [_atomic_write(path / f"{name}.npz", lambda fh: np.savez(fh, **clean))]


def write_csv(out_dir, name, table, header: Iterable[str] | None = None,
              fmt: str | None = None) -> list[Path]:
    """Save a 1-D or 2-D numeric table to ``<out_dir>/<name>.csv`` atomically.

    Parameters
    ----------
    out_dir : str or os.PathLike
        Destination directory; created if missing.
    name : str
        File stem.
    table : array_like
        1-D (written as one column) or 2-D (rows x columns) numeric array.
    header : iterable of str, optional
        Column names, written as the first line (no comment character).
    fmt : str, optional
        A ``%``-format for every number. Default: the shortest text that reads back as the same
        float64 (Python's ``repr``: ``0.03``, not ``0.029999999999999999``).

    Returns
    -------
    list of pathlib.Path
        ``[<out_dir>/<name>.csv]``.

    Raises
    ------
    OutputDirectoryError
        If ``out_dir`` cannot be created or written to.
    ValueError
        If the table is not 1-D/2-D numeric or the header length does not match.
    """
    _check_name(name)
    arr = np.asarray(table)
    if arr.ndim not in (1, 2) or not np.issubdtype(arr.dtype, np.number):
        raise ValueError(f"table must be a 1-D or 2-D numeric array; got shape {arr.shape}, dtype {arr.dtype}")
    if arr.ndim == 1:
        arr = arr[:, None]
    head = ""
    if header is not None:
        names = [str(h) for h in header]
        if len(names) != arr.shape[1]:
            raise ValueError(f"header has {len(names)} names for {arr.shape[1]} columns")
        head = ",".join(names)
    path = _prepare_dir(out_dir)
    return [_atomic_write(path / f"{name}.csv", lambda fh: _write_rows(fh, arr, fmt, head))]


#: Rows formatted per string operation by :func:`_write_rows` (bounds the temporary text).
CSV_BLOCK_ROWS = 8192


def _write_rows(fh, arr: np.ndarray, fmt: str, head: str) -> None:
    """The bytes of ``np.savetxt(fh, arr, delimiter=",", fmt=fmt, header=head, comments="")``, or
    with ``fmt=None`` the shortest round-trip ``repr`` of every number.

    One ``%`` operation formats a block of rows instead of one per row (half the time for the
    40 000-row tables of the heat maps). Complex tables and multi-field formats go to
    ``np.savetxt`` itself.
    """
    if np.iscomplexobj(arr) or (fmt is not None and fmt.count("%") != 1):
        np.savetxt(fh, arr, delimiter=",", fmt=fmt or "%.17g", header=head, comments="")
        return
    fmt = "%r" if fmt is None else fmt   # repr of the Python floats/ints of tolist(): shortest
    if head:
        fh.write((head + "\n").encode("latin1"))
    row = ",".join([fmt] * arr.shape[1]) + "\n"
    for start in range(0, arr.shape[0], CSV_BLOCK_ROWS):
        block = arr[start:start + CSV_BLOCK_ROWS]
        fh.write(((row * block.shape[0]) % tuple(block.ravel().tolist())).encode("latin1"))
