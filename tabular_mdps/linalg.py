"""Factor-once linear solves, dense or sparse (the project's only way to apply a resolvent).

Every exact quantity in upg-theory is a solution of ``(I - c K) x = b`` for a stochastic (or
sub-stochastic) kernel ``K`` and ``0 <= c < 1``. :func:`resolvent` factors ``I - c K`` once (LU for
dense, SuperLU for sparse) and the returned object solves for any number of right-hand sides, with
or without transposition. Matrices are never inverted.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["Resolvent", "resolvent"]


class Resolvent:
    """A factorisation of ``M = I - c K``; ``solve(b)`` returns ``M^{-1} b`` without forming it.

    Parameters
    ----------
    K : ndarray or scipy.sparse matrix, shape (n, n)
    c : float
        Scale, ``0 <= c < 1`` for a (sub-)stochastic ``K`` (then ``M`` is non-singular).
    """

    def __init__(self, K, c: float):
        n = K.shape[0]
        self.n = n
        self.sparse = sp.issparse(K)
        if self.sparse:
            M = (sp.identity(n, dtype=K.dtype, format="csc") - c * K).tocsc()
            self._lu = spla.splu(M)
        else:
            M = np.eye(n, dtype=np.result_type(K, np.float64)) - c * np.asarray(K)
            self._lu = sla.lu_factor(M, check_finite=False)

    def solve(self, b, transpose: bool = False) -> np.ndarray:
        """``M^{-1} b`` (or ``M^{-T} b``); ``b`` of shape (n,) or (n, k)."""
        b = np.asarray(b)
        if self.sparse:
            if np.iscomplexobj(b) and not np.iscomplexobj(self._lu.L.data):
                return (self._lu.solve(np.ascontiguousarray(b.real), trans="T" if transpose else "N")
                        + 1j * self._lu.solve(np.ascontiguousarray(b.imag),
                                              trans="T" if transpose else "N"))
            return self._lu.solve(np.ascontiguousarray(b), trans="T" if transpose else "N")
        return sla.lu_solve(self._lu, b, trans=1 if transpose else 0, check_finite=False)


def resolvent(K, c: float) -> Resolvent:
    """Factor ``I - c K`` once; see :class:`Resolvent`."""
    return Resolvent(K, c)
