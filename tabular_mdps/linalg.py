"""Factor-once linear solves, dense or sparse (the project's only way to apply a resolvent).

Every exact quantity in upg-theory is a solution of ``(I - c K) x = b`` for a stochastic (or
sub-stochastic) kernel ``K`` and ``0 <= c < 1``. :func:`resolvent` prepares ``M = I - c K`` once and
the returned object solves for any number of right-hand sides, with or without transposition.
Matrices are never inverted.

Three back ends:

* dense ``K``: LU factorisation (LAPACK ``getrf``), exact to rounding;
* sparse ``K`` whose LU fill-in is affordable: SuperLU, exact to rounding;
* sparse ``K`` whose LU would be (nearly) dense — e.g. a random Garnet kernel with tens of
  thousands of states, an expander graph without small separators — a Krylov solver
  (BiCGSTAB, GMRES as fallback) run until the *true* residual satisfies
  ``||M x - b|| <= KRYLOV_RTOL ||b||``; since ``||M^{-1}||_inf <= 1/(1-c)`` for a stochastic
  ``K``, the solution's relative error is then at most ``KRYLOV_RTOL (1+c)/(1-c)``.

``method="auto"`` takes LU for dense kernels, for sparse kernels up to :data:`LU_DIRECT_MAX` rows and
for sparse kernels whose reverse Cuthill-McKee bandwidth ``b`` has ``n b^2 <= LU_FLOP_BUDGET``
(chains, grids) or whose strongly connected components have at most :data:`LU_DIRECT_MAX` states
(block-triangular kernels such as time-augmented MDPs), and the Krylov solver otherwise.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.linalg.lapack import get_lapack_funcs
from scipy.sparse.csgraph import connected_components, reverse_cuthill_mckee

__all__ = ["Resolvent", "resolvent", "LU_DIRECT_MAX", "LU_FLOP_BUDGET", "KRYLOV_RTOL"]

#: Sparse systems with at most this many unknowns are always factored (SuperLU takes ~1 s at
#: n = 2000 even when the factors fill in completely).
LU_DIRECT_MAX = 2000
#: Above LU_DIRECT_MAX, factor only if ``n * bandwidth**2`` (the banded-LU flop count after reverse
#: Cuthill-McKee reordering) is at most this (~1 s of work).
LU_FLOP_BUDGET = 1e9
#: Relative true-residual tolerance of the Krylov back end.
KRYLOV_RTOL = 1e-12
#: Iteration cap per Krylov solve (each iteration is one or two sparse mat-vecs).
KRYLOV_MAXITER = 20000
_METHODS = ("auto", "lu", "krylov")


def _rcm_bandwidth(M: sp.spmatrix) -> int:
    """Bandwidth of ``M`` after reverse Cuthill-McKee reordering of ``M + M^T`` (cost O(nnz))."""
    A = sp.csr_matrix(M)
    perm = reverse_cuthill_mckee(A, symmetric_mode=False)
    inv = np.empty_like(perm)
    inv[perm] = np.arange(perm.size)
    coo = A.tocoo()
    if coo.nnz == 0:
        return 0
    return int(np.max(np.abs(inv[coo.row] - inv[coo.col])))


def _largest_strong_component(M: sp.spmatrix) -> int:
    """Size of the largest strongly connected component of the graph of ``M`` (cost O(nnz))."""
    _, labels = connected_components(M, directed=True, connection="strong")
    return int(np.bincount(labels).max())


def _choose_sparse_method(M: sp.spmatrix) -> str:
    n = M.shape[0]
    if n <= LU_DIRECT_MAX:
        return "lu"
    bw = _rcm_bandwidth(M)
    if n * float(bw) ** 2 <= LU_FLOP_BUDGET:
        return "lu"
    # block-triangular systems (time-augmented MDPs: (s, t) -> (s', t + 1)) factor with fill only
    # inside their strongly connected blocks, however large the bandwidth
    return "lu" if _largest_strong_component(M) <= LU_DIRECT_MAX else "krylov"


def _krylov_real(M: sp.csr_matrix, b: np.ndarray) -> np.ndarray:
    """Solve ``M x = b`` for real CSR ``M`` and real vector ``b`` to ``KRYLOV_RTOL`` true residual."""
    nb = np.linalg.norm(b)
    if nb == 0.0:
        return np.zeros_like(b)
    target = KRYLOV_RTOL * nb
    x, _ = spla.bicgstab(M, b, rtol=0.1 * KRYLOV_RTOL, atol=0.0, maxiter=KRYLOV_MAXITER)
    if np.all(np.isfinite(x)) and np.linalg.norm(M @ x - b) <= target:
        return x
    # BiCGSTAB can stagnate or break down; restarted GMRES from its iterate (or from zero)
    x0 = x if np.all(np.isfinite(x)) else None
    x, _ = spla.gmres(M, b, x0=x0, rtol=0.1 * KRYLOV_RTOL, atol=0.0,
                      restart=min(M.shape[0], 100), maxiter=KRYLOV_MAXITER)
    res = np.linalg.norm(M @ x - b)
    if not res <= target:
        raise np.linalg.LinAlgError(
            f"Krylov solve of (I - cK) x = b stopped at relative residual {res / nb:.3g} > "
            f"{KRYLOV_RTOL:g}; use method='lu'")
    return x


def _dense_lu(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """LU factors ``(lu, piv)`` of a dense matrix by LAPACK ``getrf``.

    The routine ``scipy.linalg.lu_factor`` calls, without its argument checks and dispatch
    (tens of microseconds per call, which dominate for the small matrices of a PG run): results
    are bitwise those of ``lu_factor(M, check_finite=False)``.
    """
    getrf, = get_lapack_funcs(("getrf",), (M,))
    lu, piv, info = getrf(M, overwrite_a=True)
    if info < 0:
        raise ValueError(f"illegal value in argument {-info} of LAPACK getrf")
    if info > 0:
        raise np.linalg.LinAlgError(f"I - cK is singular (zero pivot {info}): is c < 1?")
    return lu, piv


def _dense_lu_solve(lu: np.ndarray, piv: np.ndarray, b: np.ndarray, trans: int) -> np.ndarray:
    """``M^{-1} b`` (``trans=0``) or ``M^{-T} b`` (``trans=1``) from :func:`_dense_lu` by ``getrs``
    (bitwise ``scipy.linalg.lu_solve(..., check_finite=False)``)."""
    if b.size == 0:
        return np.zeros(b.shape, dtype=np.result_type(lu, b))
    getrs, = get_lapack_funcs(("getrs",), (lu, b))
    x, info = getrs(lu, piv, b, trans=trans)
    if info != 0:
        raise ValueError(f"illegal value in argument {-info} of LAPACK getrs")
    return x


class Resolvent:
    """A prepared ``M = I - c K``; ``solve(b)`` returns ``M^{-1} b`` without forming the inverse.

    Parameters
    ----------
    K : ndarray or scipy.sparse matrix, shape (n, n)
        Real or complex (complex for complex-step differentiation).
    c : float
        Scale, ``0 <= c < 1`` for a (sub-)stochastic ``K`` (then ``M`` is non-singular).
    method : {"auto", "lu", "krylov"}
        Back end, see the module docstring. ``"krylov"`` applies to sparse ``K`` only (dense ``K``
        is always factored).

    Attributes
    ----------
    method : str
        The back end in use, ``"lu"`` or ``"krylov"``.
    """

    def __init__(self, K, c: float, method: str = "auto"):
        if method not in _METHODS:
            raise ValueError(f"method is {method!r}, expected one of {_METHODS}")
        n = K.shape[0]
        self.n = n
        self.sparse = sp.issparse(K)
        if self.sparse:
            M = (sp.identity(n, dtype=K.dtype, format="csr") - c * K).tocsr()
            self.complex = np.iscomplexobj(M.data)
            self.method = _choose_sparse_method(M) if method == "auto" else method
            if self.method == "lu":
                self._lu = spla.splu(M.tocsc())
            else:
                self._M = {False: M, True: M.T.tocsr()}
        else:
            M = np.eye(n, dtype=np.result_type(K, np.float64)) - c * np.asarray(K)
            self.complex = np.iscomplexobj(M)
            self.method = "lu"
            self._lu = _dense_lu(M)

    # ------------------------------------------------------------------ back ends
    def _solve_lu_sparse(self, b: np.ndarray, transpose: bool) -> np.ndarray:
        trans = "T" if transpose else "N"
        if np.iscomplexobj(b) and not self.complex:
            return (self._lu.solve(np.ascontiguousarray(b.real), trans=trans)
                    + 1j * self._lu.solve(np.ascontiguousarray(b.imag), trans=trans))
        return self._lu.solve(np.ascontiguousarray(b), trans=trans)

    def _solve_krylov_vec(self, b: np.ndarray, transpose: bool) -> np.ndarray:
        M = self._M[transpose]
        if not self.complex:
            if np.iscomplexobj(b):
                return _krylov_real(M, b.real) + 1j * _krylov_real(M, b.imag)
            return _krylov_real(M, b)
        # complex M = Mr + i Mi (complex-step): block Gauss-Seidel on the real and imaginary parts,
        #   Mr xr = br + Mi xi,  Mr xi = bi - Mi xr,
        # each real solve to its own relative tolerance, so the O(h) imaginary part is resolved to
        # full relative precision. Converges at rate rho((Mr^-1 Mi)^2) = O(h^2) for a complex step.
        Mr, Mi = M.real.tocsr(), M.imag.tocsr()
        b = b.astype(np.complex128)
        br, bi = b.real.copy(), b.imag.copy()
        xr = _krylov_real(Mr, br)
        xi = _krylov_real(Mr, bi - Mi @ xr)
        for _ in range(50):
            xr_new = _krylov_real(Mr, br + Mi @ xi)
            xi_new = _krylov_real(Mr, bi - Mi @ xr_new)
            done = (np.linalg.norm(xr_new - xr) <= KRYLOV_RTOL * max(np.linalg.norm(xr_new), 1e-300)
                    and np.linalg.norm(xi_new - xi)
                    <= KRYLOV_RTOL * max(np.linalg.norm(xi_new), 1e-300))
            xr, xi = xr_new, xi_new
            if done:
                return xr + 1j * xi
        raise np.linalg.LinAlgError("complex Krylov solve did not converge: the imaginary part of "
                                    "I - cK is not small; use method='lu'")

    # ------------------------------------------------------------------ public
    @property
    def factor_nnz(self) -> int:
        """Stored entries of the LU factors (``n^2`` when dense; 0 for the Krylov back end)."""
        if not self.sparse:
            return self.n * self.n
        return int(self._lu.nnz) if self.method == "lu" else 0

    def solve(self, b, transpose: bool = False) -> np.ndarray:
        """``M^{-1} b`` (or ``M^{-T} b``, plain transpose, no conjugation); ``b`` of shape (n,) or (n, k)."""
        b = np.asarray(b)
        if b.shape[0] != self.n:
            raise ValueError(f"b has {b.shape[0]} rows, expected n = {self.n}")
        if not self.sparse:
            return _dense_lu_solve(*self._lu, b, 1 if transpose else 0)
        if self.method == "lu":
            return self._solve_lu_sparse(b, transpose)
        if b.ndim == 1:
            return self._solve_krylov_vec(b, transpose)
        cols = [self._solve_krylov_vec(np.ascontiguousarray(b[:, j]), transpose)
                for j in range(b.shape[1])]
        return np.stack(cols, axis=1) if cols else np.zeros(b.shape, dtype=np.result_type(b, float))


def resolvent(K, c: float, method: str = "auto") -> Resolvent:
    """Prepare ``I - c K`` once for repeated solves; see :class:`Resolvent`."""
    return Resolvent(K, c, method=method)

