"""Sparse direct solvers for a non-symmetric Jacobian (a non-potential problem's ``dF/du``).

The state coupling's force ``F(u)`` is no energy's gradient: its Jacobian
``J`` lives in the symmetric problem's *pattern* (the same stencils couple the
same unknowns) but its values are not symmetric. These solvers take the full
pattern's CSR data, as :mod:`.linear`'s do, read every entry, and solve with
``J`` or with its transpose (the adjoint of a design problem)::

    solver = make_unsymmetric_solver("auto", pattern)
    solver.factorize(data)          # data in pattern.data order
    x = solver.solve(b)             # J x = b
    y = solver.solve(b, transpose=True)   # J^T y = b

Backends:

``pardiso``  MKL PARDISO, real unsymmetric (``mtype = 11``): METIS ordering,
             the non-symmetric scaling and matching (``iparm[10] = iparm[12] =
             1``, MKL's defaults for this type), pivot perturbation 1e-13, two
             steps of iterative refinement; a transposed solve is ``iparm[11] =
             2``. The ordering is computed once, at the first ``factorize``.
``superlu``  SciPy's SuperLU (``splu``, COLAMD ordering, partial pivoting): always
             available.

Neither has an inertia (the eigenvalues of ``J`` are complex in general);
:meth:`UnsymmetricSolver.determinant_sign` gives the sign of ``det J``, which
changes where one real eigenvalue crosses zero (a fold or a branch point of
the steady states).
"""

from __future__ import annotations

import ctypes

import numpy as np

from .linear import BackendError, LinearSolver, PardisoSolver, _backend_works, pick_backend


class UnsymmetricSolver(LinearSolver):
    """Protocol of the non-symmetric solvers: :meth:`solve` takes ``transpose``."""

    def solve(self, rhs, transpose: bool = False):  # pragma: no cover - abstract
        raise NotImplementedError

    def determinant_sign(self) -> int | None:
        """The sign of ``det J`` of the last factorisation (None if unknown)."""
        return None


class UnsymmetricSuperLU(UnsymmetricSolver):
    """SciPy's SuperLU with its defaults (COLAMD, threshold partial pivoting)."""

    name = "superlu"

    def __init__(self, pattern):
        super().__init__(pattern)
        import scipy.sparse as sp
        import scipy.sparse.linalg as spla

        self._sp, self._spla = sp, spla
        self._lu = None

    def _factorize(self, data):
        self._lu = None
        A = self._sp.csr_matrix((data.copy(), self.indices, self.indptr), shape=(self.n, self.n)).tocsc()
        try:
            self._lu = self._spla.splu(A)
        except RuntimeError as exc:   # "Factor is exactly singular"
            raise np.linalg.LinAlgError(f"SuperLU: {exc}") from exc

    def solve(self, rhs, transpose: bool = False):
        if self._lu is None:
            raise RuntimeError("factorize() must succeed before solve()")
        return self._lu.solve(self._check_rhs(rhs), trans="T" if transpose else "N")

    def determinant_sign(self):
        if self._lu is None:
            return None
        lu = self._lu
        d = lu.U.diagonal()
        sign = int(np.prod(np.sign(d)))
        return sign * _permutation_sign(lu.perm_r) * _permutation_sign(lu.perm_c)

    def close(self):
        self._lu = None


def _permutation_sign(p) -> int:
    """+1 or -1: the parity of the permutation ``p`` (by its cycles)."""
    p = np.asarray(p)
    seen = np.zeros(len(p), bool)
    sign = 1
    for i in range(len(p)):
        if seen[i]:
            continue
        j, length = i, 0
        while not seen[j]:
            seen[j] = True
            j = p[j]
            length += 1
        if length % 2 == 0:
            sign = -sign
    return sign


class UnsymmetricPardiso(PardisoSolver, UnsymmetricSolver):
    """MKL PARDISO, real unsymmetric (``mtype = 11``; module doc)."""

    name = "pardiso"
    MTYPE = 11

    def __init__(self, pattern, *, msglvl: int = 0):
        super().__init__(pattern, matching=True, iparm={7: 2, 9: 13, 20: 0}, msglvl=msglvl)
        # every entry, not the upper triangle: the full pattern is the matrix's
        n, indptr, indices = self.n, self.indptr, self.indices
        self._src, self._dst = np.arange(len(indices)), None
        self._ia = np.ascontiguousarray(indptr, dtype=np.int32)
        self._ja = np.ascontiguousarray(indices, dtype=np.int32)
        self._a = np.zeros(self._ja.size, dtype=np.float64)
        i32p = ctypes.POINTER(ctypes.c_int32)
        self._p_ia = self._ia.ctypes.data_as(i32p)
        self._p_ja = self._ja.ctypes.data_as(i32p)
        self._p_a = self._a.ctypes.data_as(ctypes.c_void_p)
        self._perm = np.zeros(n, dtype=np.int32)

    def _factorize(self, data):
        super()._factorize(data)
        self._inertia = None   # iparm[21], [22] mean nothing for this type

    def solve(self, rhs, transpose: bool = False):
        # PARDISO reads the CSR arrays as rows: iparm[11] = 2 solves with the transpose
        self._iparm[11] = 2 if transpose else 0
        try:
            return PardisoSolver.solve(self, rhs)
        finally:
            self._iparm[11] = 0

    def inertia(self):
        return None


_BACKENDS = {"pardiso": UnsymmetricPardiso, "superlu": UnsymmetricSuperLU}
#: "auto": the fastest that works here.
_AUTO_ORDER = ("pardiso", "superlu")


def make_unsymmetric_solver(name: str, pattern) -> UnsymmetricSolver:
    """The non-symmetric solver ``name`` ("pardiso", "superlu" or "auto") for ``pattern``
    (a backend of :mod:`.linear` without a non-symmetric mode, such as "kvxopt", gives
    SuperLU's)."""
    key = str(name).lower()
    cls = pick_backend("superlu" if key in ("kvxopt", "cholmod") else key, _BACKENDS, _AUTO_ORDER)
    if cls is not None:
        return cls(pattern)
    raise BackendError(f"{name!r} has no non-symmetric solver here; available: auto, "
                       + ", ".join(k for k in _AUTO_ORDER if _backend_works(k)))
