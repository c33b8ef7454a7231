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

Reading is bounded: a ``.json`` file is read up to :data:`MAX_JSON_BYTES` (a larger file, or an
endless one such as ``/dev/zero``, is refused), an ``.npz`` archive whose members would inflate
beyond :data:`MAX_NPZ_BYTES` is refused before anything is decompressed, an integer literal beyond
the float64 range and JSON nested deeper than Python's parser allows are errors, not tracebacks.

Loading always validates through :class:`~tabular_mdps.model.FiniteMDP`. Every problem raises
:class:`MDPFileError` (a ``ValueError``) with one line naming the file and the problem. Writes go to
a temporary file in the target directory followed by ``os.replace`` (atomic on POSIX and Windows):
an interrupted write never leaves a half-written file under the target name.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from .model import FiniteMDP, MDPValidationError

__all__ = ["MDPFileError", "save_mdp", "load_mdp", "load_theta", "save_theta", "atomic_write",
           "MAX_JSON_BYTES", "MAX_NPZ_BYTES"]

#: Largest ``.json`` MDP file read (a dense 100 x 10 x 100 kernel written by :func:`save_mdp` is
#: about 2 MB; larger MDPs belong in ``.npz``).
MAX_JSON_BYTES = 64 << 20

#: Largest total uncompressed size of the members of an ``.npz`` MDP or parameter archive.
MAX_NPZ_BYTES = 8 << 30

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
    if arr.dtype == object or arr.dtype.kind not in "biuf":
        raise ValueError(f"{name} is not an array of integers (dtype {arr.dtype})")
    if arr.dtype.kind == "f":
        bad = np.flatnonzero(~np.isfinite(arr) | (arr != np.round(arr)))
        if bad.size:
            k = int(bad[0])
            raise ValueError(f"{name}[{k}] is {arr.ravel()[k].item()!r}, expected an integer")
        if arr.size and np.max(np.abs(arr)) >= 2.0 ** 63:
            raise ValueError(f"{name} has entries beyond the int64 range")
    return arr.astype(np.int64)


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


def _check_archive(path, suffix: str) -> None:
    """Refuse a file that is not a zip (``.npz``) / npy file, or whose members inflate too much.

    ``np.load`` treats any unrecognised file as a pickle, so random bytes would be reported as
    "pickled data"; the signature check names the real problem instead.
    """
    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
    except FileNotFoundError:
        raise _err(path, "no such file") from None
    except OSError as exc:
        raise _err(path, f"cannot be read: {exc.strerror or exc}") from None
    if suffix == ".npy":
        if not head.startswith(_NPY_MAGIC):
            raise _err(path, "not a readable .npy file (it does not start with the NumPy signature)")
        return
    if not head.startswith(_ZIP_MAGIC):
        raise _err(path, "not a readable .npz archive (it does not start with the zip signature)")
    try:
        with zipfile.ZipFile(path) as zf:
            total = sum(info.file_size for info in zf.infolist())
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        raise _err(path, f"not a readable .npz archive (truncated or corrupt?): {exc}") from None
    if total > MAX_NPZ_BYTES:
        raise _err(path, f"members inflate to {total / 1e9:.3g} GB, more than the "
                         f"{MAX_NPZ_BYTES / 1e9:.3g} GB accepted")


def _load_npz(path) -> FiniteMDP:
    _check_archive(path, ".npz")
    try:
        archive = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise _err(path, "no such file") from None
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        raise _err(path, f"not a readable .npz archive (truncated or corrupt?): {exc}") from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise _err(path, "holds a single array, expected an .npz archive with keys P, r, rho, gamma")
    with archive:
        keys = set(archive.files)
        sparse = "P" not in keys and any(k in keys for k in _SPARSE_NPZ_KEYS)
        r_key = _reward_key(path, keys, sparse)
        needed = (_SPARSE_NPZ_KEYS if sparse else ("P",)) + (r_key, "rho", "gamma")
        missing = [k for k in needed if k not in keys]
        if missing:
            raise _err(path, f"missing key(s) {', '.join(missing)} (found: "
                             f"{', '.join(sorted(keys)) or 'none'})")
        arrays = {}
        for k in needed:
            try:
                arrays[k] = archive[k]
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
            if arrays[k].dtype.kind not in "biuf":
                raise _err(path, f"key {k!r} has dtype {arrays[k].dtype}, expected a real number "
                                 "array")
    gamma = arrays["gamma"]
    if gamma.size != 1:
        raise _err(path, f"gamma has shape {gamma.shape}, expected a scalar")
    P = (_csr(path, arrays["P_data"], arrays["P_indices"], arrays["P_indptr"], arrays["P_shape"])
         if sparse else arrays["P"])
    r = arrays["r"] if r_key == "r" else _aligned_rewards(path, arrays["r_data"], P)
    return _build(path, P, r, arrays["rho"], float(gamma.ravel()[0]))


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
    """The bytes of ``path``, refusing more than ``limit`` (also for endless files: /dev/zero)."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read(limit + 1)
    except FileNotFoundError:
        raise _err(path, "no such file") from None
    except OSError as exc:
        raise _err(path, f"cannot be read: {exc.strerror or exc}") from None
    if len(raw) > limit:
        raise _err(path, f"is larger than {limit >> 20} MiB, the most read from a .json MDP "
                         "(use .npz for large MDPs)")
    return raw


def _load_json(path) -> FiniteMDP:
    raw = _read_bounded(path, MAX_JSON_BYTES)
    try:
        doc = json.loads(raw.decode("utf-8"), parse_int=_parse_int)
    except UnicodeDecodeError as exc:
        raise _err(path, f"is not UTF-8 text: {exc}") from None
    except json.JSONDecodeError as exc:
        raise _err(path, f"invalid JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}") from None
    except RecursionError:
        raise _err(path, "JSON is nested too deeply (an MDP needs 3 levels)") from None
    except ValueError as exc:   # _NumberError; int() beyond sys.get_int_max_str_digits
        raise _err(path, f"invalid JSON number: {exc}") from None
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
    if sparse:
        csr = doc["P_sparse"]
        if not isinstance(csr, dict):
            raise _err(path, "'P_sparse' must be an object with keys shape, data, indices, indptr")
        miss = [k for k in _CSR_JSON_KEYS if k not in csr]
        if miss:
            raise _err(path, f"'P_sparse' is missing key(s) {', '.join(miss)}")
        P = _csr(path, csr["data"], csr["indices"], csr["indptr"], csr["shape"])
    else:
        P = doc["P"]
    gamma = doc["gamma"]
    if isinstance(gamma, bool) or not isinstance(gamma, (int, float)):
        raise _err(path, f"gamma is {gamma!r}, expected a number")
    r = doc["r"] if r_key == "r" else _aligned_rewards(path, doc["r_data"], P)
    return _build(path, P, r, doc["rho"], gamma)


def load_mdp(path) -> FiniteMDP:
    """Read an MDP written by :func:`save_mdp` (or by hand) from ``.npz`` or ``.json``.

    Raises
    ------
    MDPFileError
        One line naming the file and the problem: unknown suffix, missing file, truncated or corrupt
        archive, pickled/object arrays, invalid JSON, missing keys (named), or a validation error of
        :class:`FiniteMDP` (e.g. ``P[3, 1, :] sums to 0.97, expected 1``).
    """
    suf = _suffix(path, (".npz", ".json"), "MDP")
    return _load_npz(path) if suf == ".npz" else _load_json(path)


def load_theta(path, n_states: int, n_actions: int) -> np.ndarray:
    """Read softmax logits ``theta`` (S, A) from ``.npy`` or ``.npz`` (``allow_pickle=False``).

    An ``.npz`` must hold a key ``theta`` or exactly one array. Shape (S, A) or flat (S*A,) (C order)
    is accepted; the result is a float64 (S, A) array with finite entries.
    """
    suf = _suffix(path, (".npy", ".npz"), "parameter")
    _check_archive(path, suf)
    try:
        obj = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise _err(path, "no such file") from None
    except ValueError as exc:
        if "pickle" in str(exc).lower() or "object" in str(exc).lower():
            raise _err(path, "holds an object (pickled) array; only numeric arrays are accepted "
                             "(allow_pickle=False)") from None
        raise _err(path, f"not a readable {suf} file (truncated or corrupt?): {exc}") from None
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise _err(path, f"not a readable {suf} file (truncated or corrupt?): {exc}") from None
    if isinstance(obj, np.lib.npyio.NpzFile):
        with obj:
            names = obj.files
            key = "theta" if "theta" in names else (names[0] if len(names) == 1 else None)
            if key is None:
                raise _err(path, f"has keys {', '.join(names) or 'none'}, expected 'theta' or a "
                                 "single array")
            try:
                arr = obj[key]
            except ValueError as exc:
                if "pickle" in str(exc).lower() or "object" in str(exc).lower():
                    raise _err(path, f"key {key!r} is an object (pickled) array; only numeric "
                                     "arrays are accepted (allow_pickle=False)") from None
                raise _err(path, f"key {key!r} cannot be read: {exc}") from None
            except Exception as exc:
                raise _err(path, f"key {key!r} cannot be read (truncated or corrupt?): "
                                 f"{type(exc).__name__}: {exc}") from None
    else:
        arr = obj
    if arr.dtype.kind not in "biuf":
        raise _err(path, f"theta has dtype {arr.dtype}, expected real numbers")
    S, A = int(n_states), int(n_actions)
    if arr.shape not in ((S, A), (S * A,)):
        raise _err(path, f"theta has shape {arr.shape}, expected ({S}, {A}) or ({S * A},)")
    theta = arr.astype(np.float64).reshape(S, A)
    bad = np.argwhere(~np.isfinite(theta))
    if bad.size:
        i, j = bad[0]
        raise _err(path, f"theta[{i}, {j}] is {theta[i, j]}, expected a finite number")
    return theta


def save_theta(theta, path) -> None:
    """Write logits ``theta`` to ``.npy`` or ``.npz`` (key ``theta``), atomically."""
    suf = _suffix(path, (".npy", ".npz"), "parameter")
    arr = np.asarray(theta, dtype=np.float64)
    if suf == ".npy":
        atomic_write(path, lambda fh: np.save(fh, arr, allow_pickle=False))
    else:
        atomic_write(path, lambda fh: np.savez_compressed(fh, theta=arr))
