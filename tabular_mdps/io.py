"""Reading and writing finite MDPs and policy logits (``.npz`` and ``.json``).

File formats
------------
``.npz`` (``numpy.savez_compressed``; always read with ``allow_pickle=False``)
    ``P`` (S, A, S), ``r`` (S, A), ``rho`` (S,), ``gamma`` (scalar). A sparse kernel is stored
    instead as CSR arrays ``P_data``, ``P_indices``, ``P_indptr`` and ``P_shape = (S*A, S)``.
    Rewards on transitions: ``r`` of shape (S, A, S), or, with a sparse kernel, ``r_data`` in place
    of ``r``: ``R(s, a, s')`` at the nonzeros of P, aligned with ``P_data`` (canonical CSR).
``.json``
    An object with keys ``"P"`` (nested lists S x A x S), ``"r"``, ``"rho"``, ``"gamma"``; instead
    of ``"P"`` a sparse kernel may be given as ``"P_sparse": {"shape": [S*A, S], "data": [...],
    "indices": [...], "indptr": [...]}`` (CSR, row ``s*A + a`` holds ``P(.|s, a)``). Rewards on
    transitions: ``"r"`` nested S x A x S, or with ``"P_sparse"`` a list ``"r_data"`` (in place of
    ``"r"``) aligned with ``"P_sparse"["data"]``. Floats are written with 17 significant digits
    (``repr``), so a round trip is exact.

Reading is bounded and never blocks: only regular files are read (a FIFO, a device such as
``/dev/zero`` or a folder is refused before it is read, without waiting for a writer); a ``.json``
file is read up to :data:`MAX_JSON_BYTES`; an ``.npz`` archive is refused before anything is
decompressed when its members would inflate beyond :data:`MAX_NPZ_BYTES`, or when loading them
would need more than :func:`tabular_mdps.memory.memory_budget` (a fraction of the memory available
now; the estimate, :func:`load_peak_bytes`, is read from the arrays' headers). Dense arrays read
from an ``.npz`` are handed to :class:`~tabular_mdps.model.FiniteMDP` without a second copy. An
integer literal beyond the float64 range, JSON nested deeper than Python's parser allows, and JSON
strings, booleans or nulls where numbers belong (``"0.5"``, ``true``) are errors, not tracebacks
or silent conversions.

Loading always validates through :class:`~tabular_mdps.model.FiniteMDP`. Every problem raises
:class:`MDPFileError` (a ``ValueError``) with one line naming the file and the problem. Writes go to
a temporary file in the target directory followed by ``os.replace`` (atomic on POSIX and Windows):
an interrupted write never leaves a half-written file under the target name.
"""

from __future__ import annotations

import json
import math
import os
import stat
import tempfile
import weakref
import zipfile
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from . import memory
from .model import FiniteMDP, MDPValidationError

__all__ = ["MDPFileError", "save_mdp", "load_mdp", "load_theta", "save_theta", "atomic_write",
           "load_peak_bytes", "peek_mdp", "MAX_JSON_BYTES", "MAX_NPZ_BYTES", "MAX_ABS_LOGIT"]

#: Largest ``.json`` MDP file read (a dense 100 x 10 x 100 kernel written by :func:`save_mdp` is
#: about 2 MB; larger MDPs belong in ``.npz``).
MAX_JSON_BYTES = 64 << 20

#: Largest total uncompressed size of the members of an ``.npz`` MDP or parameter archive (a
#: fixed ceiling; the memory available now usually sets a lower one, see :func:`load_peak_bytes`).
MAX_NPZ_BYTES = 8 << 30

#: Largest accepted ``|theta|`` of a parameter file: a quarter of the float64 maximum, so that
#: differences of two logits (the softmax subtracts the largest of a state) stay finite with a
#: factor 2 to spare. Logits a few thousand apart already give probabilities of exactly 0.
MAX_ABS_LOGIT = float(np.finfo(np.float64).max) / 4

_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")   # a zip file's first record, or an empty archive
_NPY_MAGIC = b"\x93NUMPY"

_DENSE_KEYS = ("P", "r", "rho", "gamma")
_SPARSE_NPZ_KEYS = ("P_data", "P_indices", "P_indptr", "P_shape")
_CSR_JSON_KEYS = ("shape", "data", "indices", "indptr")


class MDPFileError(ValueError):
    """An MDP or parameter file cannot be read or does not hold a valid MDP / parameter array."""


def _err(path, msg: str) -> MDPFileError:
    return MDPFileError(f"{os.fspath(path)}: {msg}")


def _suffix(path, allowed: tuple[str, ...], what: str) -> str:
    suf = Path(path).suffix.lower()
    if suf not in allowed:
        raise _err(path, f"unsupported {what} file type {suf!r}, expected one of {', '.join(allowed)}")
    return suf


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write(path, write) -> None:
    """Call ``write(fileobj)`` on a temporary file next to ``path``, then ``os.replace`` it onto ``path``.

    On any exception the temporary file is removed and ``path`` is left as it was. The file gets
    the permissions a plain ``open`` would give it (``mkstemp`` creates it 0600).
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    except OSError as exc:
        raise OSError(exc.errno, f"cannot write {os.fspath(path)}: {exc.strerror or exc}") from exc
    try:
        os.chmod(tmp, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        if isinstance(exc, OSError) and exc.errno is not None:
            # e.g. ENOSPC from write/fsync carries no file name: name the target
            raise OSError(exc.errno, f"cannot write {os.fspath(path)}: {exc.strerror or exc}") from exc
        raise


# ---------------------------------------------------------------------- saving
def save_mdp(mdp: FiniteMDP, path) -> None:
    """Write ``mdp`` to ``path`` (``.npz`` or ``.json``, by suffix), atomically.

    Sparse MDPs are written in CSR form (``P_data``... in ``.npz``, ``"P_sparse"`` in ``.json``).
    """
    suf = _suffix(path, (".npz", ".json"), "MDP")
    if suf == ".npz":
        if mdp.is_sparse:
            Pm = mdp.P_matrix
            arrays = {"P_data": Pm.data, "P_indices": Pm.indices, "P_indptr": Pm.indptr,
                      "P_shape": np.array(Pm.shape, dtype=np.int64)}
        else:
            arrays = {"P": mdp.P}
        arrays.update(_reward_fields(mdp, tolist=False), rho=mdp.rho, gamma=np.array(mdp.gamma))
        atomic_write(path, lambda fh: np.savez_compressed(fh, **arrays))
        return
    doc: dict = {}
    if mdp.is_sparse:
        Pm = mdp.P_matrix
        doc["P_sparse"] = {"shape": [int(x) for x in Pm.shape], "data": Pm.data.tolist(),
                           "indices": Pm.indices.tolist(), "indptr": Pm.indptr.tolist()}
    else:
        doc["P"] = mdp.P.tolist()
    doc.update(_reward_fields(mdp, tolist=True), rho=mdp.rho.tolist(), gamma=mdp.gamma)
    text = json.dumps(doc, allow_nan=False)
    atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))


def _reward_fields(mdp: FiniteMDP, tolist: bool) -> dict:
    """``{"r": ...}`` (S, A) or (S, A, S), or ``{"r_data": ...}`` aligned with a sparse P's data."""
    if mdp.R is None:
        value, key = mdp.r, "r"
    elif sp.issparse(mdp.R):
        value, key = mdp.R.data, "r_data"
    else:
        value, key = mdp.R, "r"
    return {key: value.tolist() if tolist else value}


# ---------------------------------------------------------------------- loading
def _reward_key(path, keys, sparse: bool) -> str:
    """``"r_data"`` (transition rewards on a sparse P's pattern) or ``"r"``; never both."""
    if "r_data" not in keys:
        return "r"
    if "r" in keys:
        raise _err(path, "has both 'r' and 'r_data', expected one of them")
    if not sparse:
        raise _err(path, "'r_data' (rewards aligned with P_data) needs a sparse P, found a dense P")
    return "r_data"


def _aligned_rewards(path, r_data, P: sp.csr_matrix) -> sp.csr_matrix:
    """Transition rewards ``r_data`` on the pattern of the file's CSR ``P`` (same order)."""
    try:
        data = np.asarray(r_data, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise _err(path, f"'r_data' is not a numeric array ({exc})") from None
    if data.shape != P.data.shape:
        raise _err(path, f"'r_data' has shape {data.shape}, expected {P.data.shape} (one reward "
                         "per stored entry of P)")
    if not P.has_canonical_format:
        raise _err(path, "'r_data' needs P in canonical CSR form (sorted indices, no duplicates)")
    return sp.csr_matrix((data, P.indices, P.indptr), shape=P.shape)


def _build(path, P, r, rho, gamma) -> FiniteMDP:
    try:
        return FiniteMDP(P, r, rho, gamma)
    except MDPValidationError as exc:
        raise _err(path, f"invalid MDP: {exc}") from None


def _integers(name: str, value) -> np.ndarray:
    """``value`` as int64, refusing non-integers (``0.7`` is not silently truncated to 0)."""
    arr = np.asarray(value)
    if arr.dtype == object or arr.dtype.kind not in "iuf":
        raise ValueError(f"{name} is not an array of integers (dtype {arr.dtype})")
    if arr.dtype.kind == "f":
        bad = np.flatnonzero(~np.isfinite(arr) | (arr != np.round(arr)))
        if bad.size:
            k = int(bad[0])
            raise ValueError(f"{name}[{k}] is {arr.ravel()[k].item()!r}, expected an integer")
        if arr.size and np.max(np.abs(arr)) >= 2.0 ** 63:
            raise ValueError(f"{name} has entries beyond the int64 range")
    return arr.astype(np.int64, copy=False)


def _csr(path, data, indices, indptr, shape) -> sp.csr_matrix:
    try:
        shape = tuple(int(x) for x in _integers("shape", shape).ravel())
        if len(shape) != 2:
            raise ValueError(f"shape has {len(shape)} entries, expected 2")
        m = sp.csr_matrix((np.asarray(data, dtype=np.float64),
                           _integers("indices", indices),
                           _integers("indptr", indptr)), shape=shape)
        m.check_format(full_check=True)
        return m
    except (TypeError, ValueError, OverflowError) as exc:
        raise _err(path, f"malformed sparse P (CSR data/indices/indptr/shape): {exc}") from None


# ---------------------------------------------------------------------- opening files
def _file_kind(mode: int) -> str:
    kinds = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
             (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
             (stat.S_ISSOCK, "a socket"))
    return next((name for test, name in kinds if test(mode)), "not a regular file")


def _open_regular(path):
    """A binary file object on ``path``, which must be a regular file (checked without blocking).

    ``open`` on a FIFO waits for a writer and a device can be endless, so the file is opened
    with ``O_NONBLOCK`` (returns at once, also for a FIFO) and its type read with ``fstat`` on the
    opened descriptor (no race with a file swapped in after a check by name).
    """
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0) | \
        getattr(os, "O_BINARY", 0)
    try:
        mode = os.stat(path).st_mode
        if not stat.S_ISREG(mode):
            raise _err(path, f"is {_file_kind(mode)}, not a regular file; only regular files are read")
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise _err(path, "no such file") from None
    except OSError as exc:
        raise _err(path, f"cannot be read: {exc.strerror or exc}") from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise _err(path, f"is {_file_kind(mode)}, not a regular file; only regular files are read")
        if getattr(os, "O_NONBLOCK", 0):
            os.set_blocking(fd, True)            # reads of the regular file block as usual
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


# ---------------------------------------------------------------------- memory of a load
def _member_shape(zf: zipfile.ZipFile, info: zipfile.ZipInfo):
    """``(count, itemsize, is float64)`` from an ``.npy`` member's header, or None if unreadable.

    Only the header is decompressed (a few hundred bytes), not the data.
    """
    try:
        with zf.open(info) as fh:
            found = _npy_header(fh)
    except Exception:  # noqa: BLE001 -- a damaged member: np.load names the problem later
        return None
    if found is None:
        return None
    shape, dtype = found
    return math.prod(shape), max(dtype.itemsize, 1), dtype == np.float64


def _npy_header(fh):
    """``(shape, dtype)`` of the ``.npy`` stream ``fh`` (format 1.0 or 2.0), or None."""
    version = np.lib.format.read_magic(fh)
    reader = {(1, 0): np.lib.format.read_array_header_1_0,
              (2, 0): np.lib.format.read_array_header_2_0}.get(version)
    if reader is None:
        return None
    shape, _, dtype = reader(fh)
    return shape, dtype


#: Bytes per entry that validating an array allocates besides the arrays kept, by key (measured
#: with ``tracemalloc``: boolean masks of 1-2 bytes per entry for any array; the masked copy of
#: dense rewards ``r``; the CSR checks and the rewards gathered on P's pattern, for ``P_data``).
_TRANSIENT_BYTES = {"r": 10.0, "P_data": 80.0}
_DEFAULT_TRANSIENT_BYTES = 2.0
#: Buffers of any read, whatever its size: numpy reads a zip member in 256 KiB chunks, zipfile
#: and zlib keep their own (measured 0.4-0.6 MB above the per-entry terms on MB-sized files).
_READ_BUFFER_BYTES = 1 << 20


def load_peak_bytes(members) -> float:
    """Estimated peak memory of loading and validating the arrays of a file.

    Parameters
    ----------
    members : iterable of (name, count, itemsize, is_float64)
        One entry per array read: its key, number of entries, bytes per entry, and whether it is
        float64 already.

    Returns
    -------
    float
        ``sum(8 n) + max(transient) + 1 MiB``: every array once in 8-byte form (dense float64
        arrays are handed to the model without a copy, :class:`_Handover`), plus the largest
        transient of one array: its original when it must be converted (``itemsize * n``) and
        the validation's temporaries (:data:`_TRANSIENT_BYTES` per entry), plus read buffers.
        Measured with ``tracemalloc`` on MDPs of 2-15 MB: a dense float64 kernel peaks at 1.13
        times its size (estimate 1.25; 2.13 when the model copied it), dense rewards on
        transitions at 1.56 times the two arrays (estimate 1.63), a sparse kernel with
        ``r_data`` at 95 bytes per stored entry (estimate 107).
    """
    stored, transient = 0.0, 0.0
    for name, n, size, f64 in members:
        stored += 8.0 * n
        extra = (0.0 if f64 else float(size) * n) + \
            _TRANSIENT_BYTES.get(name, _DEFAULT_TRANSIENT_BYTES) * n
        transient = max(transient, extra)
    return stored + transient + _READ_BUFFER_BYTES


def _check_archive(fh, path, suffix: str) -> None:
    """Refuse a file that is not a zip (``.npz``) / npy file, or whose members inflate too much.

    ``np.load`` treats any unrecognised file as a pickle, so random bytes would be reported as
    "pickled data"; the signature check names the real problem instead. The members' sizes come
    from the zip directory and their ``.npy`` headers, before any data is decompressed.
    """
    try:
        head = fh.read(8)
        fh.seek(0)
    except OSError as exc:
        raise _err(path, f"cannot be read: {exc.strerror or exc}") from None
    if suffix == ".npy":
        if not head.startswith(_NPY_MAGIC):
            raise _err(path, "not a readable .npy file (it does not start with the NumPy signature)")
        return
    if not head.startswith(_ZIP_MAGIC):
        raise _err(path, "not a readable .npz archive (it does not start with the zip signature)")
    try:
        with zipfile.ZipFile(fh) as zf:
            infos = zf.infolist()
            total = sum(info.file_size for info in infos)
            if total > MAX_NPZ_BYTES:
                raise _err(path, f"members inflate to {total / 1e9:.3g} GB, more than the "
                                 f"{MAX_NPZ_BYTES / 1e9:.3g} GB accepted")
            members = [(_key(info), *(_member_shape(zf, info) or (info.file_size / 8.0, 8, True)))
                       for info in infos]
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        if isinstance(exc, MDPFileError):
            raise
        raise _err(path, f"not a readable .npz archive (truncated or corrupt?): {exc}") from None
    finally:
        fh.seek(0)
    try:
        memory.check_memory(load_peak_bytes(members), f"loading its arrays ({total / 1e9:.3g} GB "
                                                      "uncompressed)")
    except memory.MemoryBudgetError as exc:
        raise _err(path, str(exc)) from None


def _key(info: zipfile.ZipInfo) -> str:
    """The key ``np.load`` gives a member (its name without ``.npy``)."""
    return info.filename[:-4] if info.filename.endswith(".npy") else info.filename


def _check_npy_memory(fh, path) -> None:
    """Refuse an ``.npy`` file whose array would not fit in :func:`memory.memory_budget`."""
    try:
        found = _npy_header(fh)
    except Exception:  # noqa: BLE001 -- np.load names a damaged header
        found = None
    finally:
        fh.seek(0)
    if found is None:
        return
    shape, dtype = found
    need = load_peak_bytes([("theta", math.prod(shape), max(dtype.itemsize, 1),
                             dtype == np.float64)])
    try:
        memory.check_memory(need, f"loading its array of shape {shape}")
    except memory.MemoryBudgetError as exc:
        raise _err(path, str(exc)) from None


class _Handover:
    """An array handed to :class:`FiniteMDP` without a copy (numpy's ``__array__`` protocol).

    The model stores float64 copies of what it is given (``np.array(value, dtype=np.float64)``).
    An array just decoded from a file is referenced by nothing else, so copying it would only
    double the peak memory of a load. When numpy asks this wrapper for a copy it returns the
    array itself, once, and keeps only a weak reference: the model's array is then the only copy
    (and is freed with it). Other requests (``np.asarray``, ``np.ndim``) see the array as is.
    """

    def __init__(self, arr: np.ndarray):
        self._arr = np.asarray(arr, dtype=np.float64)   # converted here: the original can go
        self._ref = weakref.ref(self._arr)
        self.ndim, self.shape = self._arr.ndim, self._arr.shape

    def __array__(self, dtype=None, copy=None):
        arr = self._ref()
        if arr is None:
            raise RuntimeError("an array read from the file was handed over and released")
        if dtype is not None and np.dtype(dtype) != arr.dtype:
            return arr.astype(dtype)
        if copy:
            self._arr = None              # handed over: keep no strong reference
        return arr


# ---------------------------------------------------------------------- .npz
def _npz_keys(path, keys) -> tuple[bool, str, tuple[str, ...]]:
    """``(sparse, reward key, keys to read)``, refusing a dense and a sparse P in one archive."""
    sparse_keys = [k for k in _SPARSE_NPZ_KEYS if k in keys]
    if "P" in keys and sparse_keys:
        raise _err(path, f"has both 'P' and the sparse {', '.join(repr(k) for k in sparse_keys)}, "
                         "expected one form of the kernel")
    sparse = bool(sparse_keys)
    r_key = _reward_key(path, keys, sparse)
    needed = (_SPARSE_NPZ_KEYS if sparse else ("P",)) + (r_key, "rho", "gamma")
    missing = [k for k in needed if k not in keys]
    if missing:
        raise _err(path, f"missing key(s) {', '.join(missing)} (found: "
                         f"{', '.join(sorted(keys)) or 'none'})")
    return sparse, r_key, needed


def _read_member(archive, path, k: str) -> np.ndarray:
    """One numeric array of an open ``.npz``; every failure is one line naming the key."""
    try:
        arr = archive[k]
    except ValueError as exc:
        if "pickle" in str(exc).lower() or "object" in str(exc).lower():
            raise _err(path, f"key {k!r} is an object (pickled) array; only numeric arrays "
                             "are accepted (allow_pickle=False)") from None
        raise _err(path, f"key {k!r} cannot be read: {exc}") from None
    except (zipfile.BadZipFile, OSError, EOFError, KeyError) as exc:
        raise _err(path, f"key {k!r} cannot be read (truncated or corrupt?): {exc}") from None
    except Exception as exc:  # zlib.error and friends from a damaged member
        raise _err(path, f"key {k!r} cannot be read (corrupt?): {type(exc).__name__}: "
                         f"{exc}") from None
    if arr.dtype.kind not in "iuf":
        raise _err(path, f"key {k!r} has dtype {arr.dtype}, expected a real number array "
                         "(integers or floats; booleans are not numbers)")
    return arr


def _open_npz(fh, path):
    try:
        archive = np.load(fh, allow_pickle=False)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        raise _err(path, f"not a readable .npz archive (truncated or corrupt?): {exc}") from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise _err(path, "holds a single array, expected an .npz archive with keys P, r, rho, gamma")
    return archive


def _load_npz(path) -> FiniteMDP:
    with _open_regular(path) as fh:
        _check_archive(fh, path, ".npz")
        with _open_npz(fh, path) as archive:
            sparse, r_key, needed = _npz_keys(path, set(archive.files))
            arrays = {k: _read_member(archive, path, k) for k in needed}
    gamma = arrays.pop("gamma")
    if gamma.size != 1:
        raise _err(path, f"gamma has shape {gamma.shape}, expected a scalar")
    if sparse:
        P = _csr(path, *(arrays.pop(k) for k in _SPARSE_NPZ_KEYS))
    else:
        P = _Handover(arrays.pop("P"))
    r = _aligned_rewards(path, arrays.pop("r_data"), P) if r_key == "r_data" else \
        _Handover(arrays.pop("r"))
    return _build(path, P, r, _Handover(arrays.pop("rho")), float(gamma.ravel()[0]))


# ---------------------------------------------------------------------- .json
class _NumberError(ValueError):
    pass


def _parse_int(text: str):
    """JSON integers: exact when short, refused when beyond the float64 range (400 digits...)."""
    if len(text) <= 18:
        return int(text)
    x = float(text)
    if not math.isfinite(x):
        digits = len(text.lstrip("-"))
        raise _NumberError(f"an integer with {digits} digits is beyond the float64 range")
    return int(text)


def _read_bounded(path, limit: int) -> bytes:
    """The bytes of regular file ``path``, refusing more than ``limit``."""
    with _open_regular(path) as fh:
        try:
            raw = fh.read(limit + 1)
        except OSError as exc:
            raise _err(path, f"cannot be read: {exc.strerror or exc}") from None
    if len(raw) > limit:
        raise _err(path, f"is larger than {limit >> 20} MiB, the most read from a .json MDP "
                         "(use .npz for large MDPs)")
    return raw


#: The Python types of JSON numbers (exact types: ``bool`` is a subclass of ``int``).
_NUMBER_TYPES = frozenset((int, float))
_ARRAY_TYPES = _NUMBER_TYPES | {list}


def _first_non_number(value, index=()):
    """``(index, value)`` of the first entry of nested lists ``value`` that is not a number."""
    if type(value) is list:
        for i, item in enumerate(value):
            found = _first_non_number(item, index + (i,))
            if found is not None:
                return found
        return None
    return None if type(value) in _NUMBER_TYPES else (index, value)


def _json_numbers(path, name: str, value) -> None:
    """Refuse a JSON array field with anything but numbers in it (strings, booleans, null...).

    ``np.asarray(["0.5", True], dtype=float)`` converts both silently; a JSON MDP must spell its
    numbers as numbers. Checked list by list at C speed (``set(map(type, ...))``).
    """
    stack = [value]
    while stack:
        item = stack.pop()
        kinds = set(map(type, item)) if type(item) is list else {type(item)}
        if kinds <= _NUMBER_TYPES:
            continue
        if not kinds <= _ARRAY_TYPES:
            index, bad = _first_non_number(value)
            where = name + (f"[{', '.join(map(str, index))}]" if index else "")
            text = json.dumps(bad)
            text = text if len(text) <= 40 else text[:37] + "..."
            raise _err(path, f"{where} is the JSON value {text}, expected a number")
        stack.extend(x for x in item if type(x) is list)


def _json_kernel(path, doc: dict, sparse: bool):
    """The JSON document's P: nested lists (dense) or a CSR matrix from ``"P_sparse"``."""
    if not sparse:
        _json_numbers(path, "P", doc["P"])
        return doc["P"]
    csr = doc["P_sparse"]
    if not isinstance(csr, dict):
        raise _err(path, "'P_sparse' must be an object with keys shape, data, indices, indptr")
    miss = [k for k in _CSR_JSON_KEYS if k not in csr]
    if miss:
        raise _err(path, f"'P_sparse' is missing key(s) {', '.join(miss)}")
    for k in _CSR_JSON_KEYS:
        _json_numbers(path, f"P_sparse.{k}", csr[k])
    return _csr(path, csr["data"], csr["indices"], csr["indptr"], csr["shape"])


def _parse_json(path, raw: bytes):
    try:
        return json.loads(raw.decode("utf-8"), parse_int=_parse_int)
    except UnicodeDecodeError as exc:
        raise _err(path, f"is not UTF-8 text: {exc}") from None
    except json.JSONDecodeError as exc:
        raise _err(path, f"invalid JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}") from None
    except RecursionError:
        raise _err(path, "JSON is nested too deeply (an MDP needs 3 levels)") from None
    except ValueError as exc:   # _NumberError; int() beyond sys.get_int_max_str_digits
        raise _err(path, f"invalid JSON number: {exc}") from None


def _load_json(path) -> FiniteMDP:
    doc = _parse_json(path, _read_bounded(path, MAX_JSON_BYTES))
    if not isinstance(doc, dict):
        raise _err(path, f"top-level JSON value is a {type(doc).__name__}, expected an object with "
                         "keys P, r, rho, gamma")
    if "P" in doc and "P_sparse" in doc:
        raise _err(path, "has both 'P' and 'P_sparse', expected one of them")
    sparse = "P_sparse" in doc
    r_key = _reward_key(path, doc, sparse)
    needed = ("P_sparse" if sparse else "P", r_key, "rho", "gamma")
    missing = [k for k in needed if k not in doc]
    if missing:
        raise _err(path, f"missing key(s) {', '.join(missing)} (found: "
                         f"{', '.join(sorted(doc)) or 'none'})")
    P = _json_kernel(path, doc, sparse)
    gamma = doc["gamma"]
    if type(gamma) not in _NUMBER_TYPES:
        raise _err(path, f"gamma is {gamma!r}, expected a number")
    for k in (r_key, "rho"):
        _json_numbers(path, k, doc[k])
    r = doc["r"] if r_key == "r" else _aligned_rewards(path, doc["r_data"], P)
    return _build(path, P, r, doc["rho"], gamma)


def load_mdp(path) -> FiniteMDP:
    """Read an MDP written by :func:`save_mdp` (or by hand) from ``.npz`` or ``.json``.

    Raises
    ------
    MDPFileError
        One line naming the file and the problem: unknown suffix, missing file, a path that is not
        a regular file (FIFO, device, folder), truncated or corrupt archive, an archive too large
        for the memory available, pickled/object arrays, invalid JSON, strings or booleans where
        numbers belong, missing keys (named), a dense and a sparse kernel in one file, or a
        validation error of :class:`FiniteMDP` (e.g. ``P[3, 1, :] sums to 0.97, expected 1``).
    """
    suf = _suffix(path, (".npz", ".json"), "MDP")
    return _load_npz(path) if suf == ".npz" else _load_json(path)


def _peek_npz(path):
    with _open_regular(path) as fh:
        _check_archive(fh, path, ".npz")
        with _open_npz(fh, path) as archive:
            keys = set(archive.files)
            gamma = float(_read_member(archive, path, "gamma").ravel()[0])
            with zipfile.ZipFile(fh) as zf:
                rho = _member_shape(zf, zf.getinfo("rho.npy"))
                if "P" in keys:
                    with zf.open("P.npy") as member:
                        shape = _npy_header(member)[0]
                    rows = shape[0] * shape[1]
                else:
                    rows = int(_read_member(archive, path, "P_shape").ravel()[0])
    S = int(rho[0])
    return S, rows // S, gamma


def peek_mdp(path):
    """``(n_states, n_actions, gamma)`` of an MDP file, read without loading or validating it.

    For an ``.npz`` only ``gamma`` and the arrays' headers are read; a ``.json`` is parsed (it is
    at most :data:`MAX_JSON_BYTES`). Commands use it to refuse work that cannot finish before
    they load anything.

    Returns
    -------
    tuple or None
        None when the file is not a readable MDP file of the expected layout: :func:`load_mdp`
        then names the problem.
    """
    try:
        if _suffix(path, (".npz", ".json"), "MDP") == ".npz":
            S, A, gamma = _peek_npz(path)
        else:
            doc = _parse_json(path, _read_bounded(path, MAX_JSON_BYTES))
            S, gamma = len(doc["rho"]), doc["gamma"]
            A = len(doc["P"][0]) if "P" in doc else int(doc["P_sparse"]["shape"][0]) // S
        if type(gamma) not in _NUMBER_TYPES:
            return None
        return (int(S), int(A), float(gamma)) if S > 0 and A > 0 else None
    except Exception:  # noqa: BLE001 -- any problem is named by load_mdp
        return None


# ---------------------------------------------------------------------- policy logits
def _read_theta_array(fh, path, suf: str) -> np.ndarray:
    """The one array of an ``.npy`` file, or key ``theta`` (or the only key) of an ``.npz``."""
    try:
        obj = np.load(fh, allow_pickle=False)
    except ValueError as exc:
        if "pickle" in str(exc).lower() or "object" in str(exc).lower():
            raise _err(path, "holds an object (pickled) array; only numeric arrays are accepted "
                             "(allow_pickle=False)") from None
        raise _err(path, f"not a readable {suf} file (truncated or corrupt?): {exc}") from None
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise _err(path, f"not a readable {suf} file (truncated or corrupt?): {exc}") from None
    if not isinstance(obj, np.lib.npyio.NpzFile):
        return obj
    with obj:
        names = obj.files
        key = "theta" if "theta" in names else (names[0] if len(names) == 1 else None)
        if key is None:
            raise _err(path, f"has keys {', '.join(names) or 'none'}, expected 'theta' or a "
                             "single array")
        return _read_member(obj, path, key)


def load_theta(path, n_states: int, n_actions: int) -> np.ndarray:
    """Read softmax logits ``theta`` (S, A) from ``.npy`` or ``.npz`` (``allow_pickle=False``).

    An ``.npz`` must hold a key ``theta`` or exactly one array. Shape (S, A) or flat (S*A,) (C order)
    is accepted; the result is a float64 (S, A) array with finite entries of magnitude at most
    :data:`MAX_ABS_LOGIT`.

    Raises
    ------
    MDPFileError
        One line naming the file: not a regular file, not an npy/npz file, an object array,
        booleans, a wrong shape, a non-finite entry or one beyond :data:`MAX_ABS_LOGIT`.
    """
    suf = _suffix(path, (".npy", ".npz"), "parameter")
    with _open_regular(path) as fh:
        _check_archive(fh, path, suf)
        if suf == ".npy":
            _check_npy_memory(fh, path)
        arr = _read_theta_array(fh, path, suf)
    if arr.dtype.kind not in "iuf":
        raise _err(path, f"theta has dtype {arr.dtype}, expected real numbers")
    S, A = int(n_states), int(n_actions)
    if arr.shape not in ((S, A), (S * A,)):
        raise _err(path, f"theta has shape {arr.shape}, expected ({S}, {A}) or ({S * A},)")
    theta = arr.astype(np.float64).reshape(S, A)
    bad = np.argwhere(~np.isfinite(theta) | (np.abs(theta) > MAX_ABS_LOGIT))
    if bad.size:
        i, j = bad[0]
        why = ("expected a finite number" if not np.isfinite(theta[i, j]) else
               f"beyond +-{MAX_ABS_LOGIT:.3g}, where differences of logits overflow float64")
        raise _err(path, f"theta[{i}, {j}] is {float(theta[i, j])!r}, {why}")
    return theta


def save_theta(theta, path) -> None:
    """Write logits ``theta`` to ``.npy`` or ``.npz`` (key ``theta``), atomically."""
    suf = _suffix(path, (".npy", ".npz"), "parameter")
    arr = np.asarray(theta, dtype=np.float64)
    if suf == ".npy":
        atomic_write(path, lambda fh: np.save(fh, arr, allow_pickle=False))
    else:
        atomic_write(path, lambda fh: np.savez_compressed(fh, theta=arr))
