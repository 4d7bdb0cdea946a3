"""Sparse direct solvers for the Newton Hessian (symmetric, possibly indefinite).

The Newton solver is written against :class:`LinearSolver`::

    solver = make_solver("auto", pattern)      # pattern: full symmetric CSR
    solver.factorize(H.data)                   # numeric factorisation, every iteration
    dx = solver.solve(-g)
    pos, neg, zero = solver.inertia() or (None, None, None)

``pattern`` is the *full* symmetric sparsity pattern (both triangles, sorted
indices, canonical CSR, no explicit duplicates). It is fixed for the life of the
solver: every ``factorize(data)`` gets a ``data`` array with the same length and
order as ``pattern.data``, and the values are assumed symmetric (only one
triangle is actually read by the symmetric backends).

Backends
--------
``pardiso``  Intel MKL PARDISO through ``pypardiso`` (driven directly via
             ctypes; pypardiso's own wrapper re-checks and copies the matrix on
             every call). Symmetric indefinite (``mtype=-2``), Bunch-Kaufman
             pivoting; symbolic analysis once, numeric factorisation per call;
             reports the inertia.
``superlu``  SciPy's SuperLU (``splu``) in symmetric mode. Always available.
             SciPy exposes no way to reuse SuperLU's symbolic analysis, so every
             ``factorize`` redoes the ordering and the symbolic factorisation.
``kvxopt``   CHOLMOD's supernodal Cholesky through ``kvxopt`` (wheels for Linux
             x86-64 and aarch64 and macOS arm64: the fast path without MKL).
             Symbolic analysis once; a positive definite matrix is factorised
             by CHOLMOD (inertia ``(n, 0, 0)``, certified by the Cholesky
             itself), one that is not by SuperLU as the ``superlu`` backend
             does (inertia from its diagonal pivots).
``cholmod``  CHOLMOD via scikit-sparse, if importable. SPD only: raises
             :class:`NotPositiveDefinite` when the matrix is not positive
             definite (useful as a cheap definiteness test, useless as a
             Newton solver on an indefinite Hessian).

``"auto"`` is ``pardiso`` when pypardiso imports and MKL loads, else ``kvxopt``
when kvxopt imports, else ``superlu``. CHOLMOD via scikit-sparse is never picked
automatically because it cannot factorise the indefinite Hessians Newton meets
near buckling.

Heavy modules (scipy.sparse.linalg, pypardiso/MKL, sksparse, kvxopt) are
imported only when a solver is built, never at import of this module.
"""

from __future__ import annotations

import ctypes
import functools
import math
import time

import numpy as np

from .names import LINEAR_BACKENDS

__all__ = [
    "BackendError",
    "LinearSolver",
    "NotPositiveDefinite",
    "PardisoSolver",
    "SuperLUSolver",
    "CholmodSolver",
    "KvxoptSolver",
    "available_backends",
    "make_solver",
    "Factor",
    "bordered_solve",
]

# Order of preference for "auto". cholmod is deliberately absent (SPD only).
_AUTO_ORDER = ("pardiso", "kvxopt", "superlu")


class BackendError(ValueError):
    """The requested backend is unknown or not installed here (the message lists the others)."""


class NotPositiveDefinite(Exception):
    """The matrix handed to an SPD-only backend (cholmod) is not positive definite."""


class LinearSolver:
    """Protocol (and base class) of the sparse symmetric direct solvers.

    Subclasses set ``name`` and implement ``_factorize``/``solve``/``inertia``.
    """

    name: str = "?"

    def __init__(self, pattern):
        import scipy.sparse as sp

        if not sp.issparse(pattern):
            raise TypeError("pattern must be a scipy.sparse matrix")
        pattern = sp.csr_matrix(pattern)
        n, m = pattern.shape
        if n != m:
            raise ValueError(f"pattern must be square, got shape {pattern.shape}")
        if not pattern.has_canonical_format:
            raise ValueError("pattern must be canonical CSR (sorted indices, no duplicates)")
        self.n = int(n)
        self.nnz = int(pattern.nnz)
        self.indptr = np.ascontiguousarray(pattern.indptr)
        self.indices = np.ascontiguousarray(pattern.indices)
        self.n_factorizations = 0

    # -- interface ---------------------------------------------------------------
    def factorize(self, data: np.ndarray) -> None:
        data = np.asarray(data, dtype=np.float64)
        if data.shape != (self.nnz,):
            raise ValueError(f"data has shape {data.shape}, the pattern has {self.nnz} entries")
        self._factorize(data)
        self.n_factorizations += 1

    def solve(self, rhs: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def inertia(self) -> tuple[int, int, int] | None:
        return None

    def close(self) -> None:
        """Release the factor's memory (the solver may not be used afterwards)."""

    def _factorize(self, data: np.ndarray) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _check_rhs(self, rhs) -> np.ndarray:
        b = np.asarray(rhs, dtype=np.float64)
        if b.shape[0] != self.n or b.ndim > 2:
            raise ValueError(f"rhs has shape {b.shape}, the matrix is {self.n}x{self.n}")
        return b

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name} n={self.n} nnz={self.nnz}>"


# ----------------------------------------------------------------------------- PARDISO
class PardisoSolver(LinearSolver):
    """MKL PARDISO, real symmetric indefinite (mtype = -2).

    * The upper triangle (with every diagonal entry, PARDISO requires them even
      when zero) is extracted from the full pattern once, in ``__init__``; each
      ``factorize`` is a single gather ``data[upper_src]`` into a fixed buffer.
    * Phase 11 (reordering + symbolic factorisation) runs once, at the first
      ``factorize`` (it needs values because of the scaling/matching below);
      later calls run phase 22 (numeric) only, and ``solve`` runs phase 33.
    * iparm (0-based) choices:

      - ``iparm[1] = 2``  METIS nested dissection ordering.
      - ``iparm[9] = 8``  pivot perturbation 1e-8 (the -2 default): a pivot smaller
        than 1e-8*||A|| is replaced by sign(pivot)*1e-8*||A||, which keeps the
        factorisation going on singular matrices; ``iparm[13]`` (exposed as
        :attr:`n_perturbed_pivots`) counts them. The perturbation keeps the
        pivot's sign, and the inertia stayed exact in our tests for matrices with
        an eigenvalue as close as 1e-12*||A|| to zero (with perturbed pivots).
        PARDISO cannot report zero eigenvalues: ``n_zero`` is always
        ``n - pos - neg`` = 0, and the zero eigenvalues of an *exactly* singular
        matrix (e.g. free rigid-body modes) come out as positive or negative
        by rounding noise; ``n_perturbed_pivots > 0`` flags that case.
      - ``iparm[10] = 1, iparm[12] = 1``  symmetric scaling and weighted matching
        (MKL's recommendation for indefinite matrices, helps saddle-point-like
        blocks with zero diagonal). Both are computed from the values at the
        *first* factorisation and reused with later values (inertia and solves
        checked with values that change definiteness). Matching is switched
        off automatically if MKL's analysis fails with it (seen on
        block-diagonal [[0, 1], [1, 0]] patterns).
      - ``iparm[7] = 0``  no iterative refinement in ``solve``: two steps of it
        doubled the cost of a solve of the shell's Hessian (12417 vertices) for a
        residual only 1.6 times smaller; Newton, the tangent and the eigensolver's
        preconditioner do not need it.
      - ``iparm[20] = 1``  Bunch-Kaufman 1x1 and 2x2 pivoting (the -2 default);
        the inertia ``iparm[21]`` (positive) / ``iparm[22]`` (negative) counts
        the 2x2 blocks correctly.
      - ``iparm[34] = 1``  zero-based indices: no +1 copies of indptr/indices.

    The number of MKL threads is MKL's global setting (``MKL_NUM_THREADS`` or
    :func:`set_mkl_threads`); see ``benchmarks/bench_linear.py`` for 1 vs 2.
    """

    name = "pardiso"
    MTYPE = -2

    def __init__(self, pattern, *, matching: bool = True, iparm: dict | None = None, msglvl: int = 0):
        super().__init__(pattern)
        lib = _mkl_pardiso_function()
        self._pardiso = lib
        n, indptr, indices = self.n, self.indptr, self.indices

        # --- upper-triangle gather map (with every diagonal present) -----------
        rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))
        upper = indices >= rows
        has_diag = np.zeros(n, dtype=bool)
        has_diag[rows[indices == rows]] = True
        src = np.flatnonzero(upper)
        counts = np.bincount(rows[src], minlength=n)
        self._full_diag = bool(has_diag.all())
        if self._full_diag:
            u_indices = indices[src]
            self._src, self._dst = src, None
        else:
            # insert the missing diagonals (value 0) in front of their row's upper part
            counts = counts + (~has_diag)
            u_rows = np.concatenate([rows[src], np.flatnonzero(~has_diag)])
            u_cols = np.concatenate([indices[src].astype(np.int64), np.flatnonzero(~has_diag)])
            order = np.lexsort((u_cols, u_rows))
            u_indices = u_cols[order]
            is_orig = order < src.size
            self._dst = np.flatnonzero(is_orig)
            self._src = src[order[is_orig]]
        self._ia = np.zeros(n + 1, dtype=np.int32)
        np.cumsum(counts, out=self._ia[1:])
        self._ja = np.ascontiguousarray(u_indices, dtype=np.int32)
        self._a = np.zeros(self._ja.size, dtype=np.float64)

        # --- PARDISO state ---------------------------------------------------------
        self._pt = np.zeros(64, dtype=np.int64)
        self._iparm = np.zeros(64, dtype=np.int32)
        ip = self._iparm
        ip[0] = 1     # no solver defaults: use the values below
        ip[1] = 2     # METIS nested dissection
        ip[7] = 0     # no iterative refinement (it doubled the cost of a solve for a residual
                      # 1.6 times smaller; Newton and the eigensolver do not need it)
        ip[9] = 8     # pivot perturbation eps = 1e-8
        ip[10] = 1 if matching else 0   # scaling
        ip[12] = 1 if matching else 0   # weighted matching
        ip[17] = -1   # report nnz(L) in iparm[17]
        ip[18] = 0    # no Mflop count (costs time)
        ip[20] = 1    # Bunch-Kaufman 1x1 + 2x2 pivoting
        ip[26] = 0    # no matrix checker
        ip[34] = 1    # zero-based indexing
        for k, v in (iparm or {}).items():   # expert overrides, 0-based positions
            ip[int(k)] = int(v)
        self._msglvl = int(msglvl)
        self._perm = np.zeros(n, dtype=np.int32)
        self._analysed = False
        self._factorized = False
        self._inertia: tuple[int, int, int] | None = None
        self._closed = False
        i32p = ctypes.POINTER(ctypes.c_int32)
        self._p_ia = self._ia.ctypes.data_as(i32p)
        self._p_ja = self._ja.ctypes.data_as(i32p)
        self._p_a = self._a.ctypes.data_as(ctypes.c_void_p)

    def _call(self, phase: int, b: np.ndarray | None = None, x: np.ndarray | None = None, nrhs: int = 1):
        i32p = ctypes.POINTER(ctypes.c_int32)
        err = ctypes.c_int32(0)
        dummy = np.zeros(1)
        b = dummy if b is None else b
        x = dummy if x is None else x
        self._pardiso(
            self._pt.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)),
            ctypes.byref(ctypes.c_int32(1)),             # maxfct
            ctypes.byref(ctypes.c_int32(1)),             # mnum
            ctypes.byref(ctypes.c_int32(self.MTYPE)),
            ctypes.byref(ctypes.c_int32(phase)),
            ctypes.byref(ctypes.c_int32(self.n)),
            self._p_a, self._p_ia, self._p_ja,
            self._perm.ctypes.data_as(i32p),
            ctypes.byref(ctypes.c_int32(nrhs)),
            self._iparm.ctypes.data_as(i32p),
            ctypes.byref(ctypes.c_int32(self._msglvl)),
            b.ctypes.data_as(ctypes.c_void_p),
            x.ctypes.data_as(ctypes.c_void_p),
            ctypes.byref(err),
        )
        if err.value != 0:
            raise RuntimeError(f"PARDISO phase {phase} failed with error {err.value} "
                               f"({_PARDISO_ERRORS.get(err.value, 'see the MKL documentation')})")

    def _factorize(self, data):
        if self._closed:
            raise RuntimeError("solver was closed")
        if self._dst is None:
            np.take(data, self._src, out=self._a)
        else:
            self._a[self._dst] = data[self._src]
        self._factorized = False
        self._inertia = None
        if not self._analysed:
            self._analyse()
        self._call(22)
        self._factorized = True
        pos, neg = int(self._iparm[21]), int(self._iparm[22])
        self._inertia = (pos, neg, self.n - pos - neg)

    def _analyse(self):
        try:
            self._call(11)
        except RuntimeError:
            if not self._iparm[12]:
                raise
            # MKL's weighted matching fails (error -2) on some degenerate
            # patterns, e.g. block-diagonal [[0, 1], [1, 0]] blocks: retry without.
            self._call(-1)
            self._pt[:] = 0
            self._iparm[12] = 0
            self._call(11)
        self._analysed = True

    def solve(self, rhs):
        if not self._factorized:
            raise RuntimeError("factorize() must succeed before solve()")
        b = self._check_rhs(rhs)
        nrhs = 1 if b.ndim == 1 else b.shape[1]
        b = np.asfortranarray(b, dtype=np.float64)   # iparm[5] = 0: b is not overwritten
        x = np.empty_like(b, order="F")
        self._call(33, b, x, nrhs)
        return np.ascontiguousarray(x)

    def inertia(self):
        return self._inertia

    @property
    def n_perturbed_pivots(self) -> int:
        return int(self._iparm[13]) if self._factorized else 0

    @property
    def nnz_factor(self) -> int:
        return int(self._iparm[17])

    @property
    def matching(self) -> bool:
        """Whether PARDISO's weighted matching is on (``iparm[12]``; off after a fallback)."""
        return bool(self._iparm[12])

    def close(self):
        if not self._closed and self._analysed:
            try:
                self._call(-1)
            except Exception:   # pragma: no cover - best effort at teardown
                pass
        self._closed = True
        self._factorized = False

    def __del__(self):
        try:
            self.close()
        except Exception:   # pragma: no cover
            pass


_PARDISO_ERRORS = {
    -1: "input inconsistent", -2: "not enough memory", -3: "reordering problem",
    -4: "zero pivot, numerical factorization or iterative refinement problem",
    -5: "unclassified (internal) error", -6: "reordering failed",
    -7: "diagonal matrix is singular", -8: "32-bit integer overflow problem",
    -9: "not enough memory for OOC", -10: "error opening OOC files",
    -11: "read/write error with OOC files", -12: "pardiso_64 called from 32-bit library",
}


#: MKL's conditional numerical reproducibility branch, unless the user chose one
#: (``MKL_CBWR``): with it, PARDISO's factorisation is bitwise the same from run to
#: run on a fixed thread count (without it, two threads disagree in the last bits,
#: and the adaptive steps of two runs of one case drift apart). docs/report/performance.md
#: measures what it costs.
MKL_REPRODUCIBLE = "AUTO"


@functools.lru_cache(maxsize=1)
def _mkl_library():
    """The loaded mkl_rt (found the way pypardiso finds it), in reproducible mode."""
    import os

    os.environ.setdefault("MKL_CBWR", MKL_REPRODUCIBLE)  # read by MKL when it loads
    import pypardiso

    return pypardiso.ps.libmkl


@functools.lru_cache(maxsize=1)
def _mkl_pardiso_function():
    lib = _mkl_library()
    f = lib.pardiso
    i32p = ctypes.POINTER(ctypes.c_int32)
    f.argtypes = [ctypes.POINTER(ctypes.c_int64), i32p, i32p, i32p, i32p, i32p,
                  ctypes.c_void_p, i32p, i32p, i32p, i32p, i32p, i32p,
                  ctypes.c_void_p, ctypes.c_void_p, i32p]
    f.restype = None
    return f


def set_mkl_threads(n: int) -> int:
    """Set MKL's (process-global) thread count; returns the previous maximum."""
    lib = _mkl_library()
    prev = int(lib.MKL_Get_Max_Threads())
    lib.MKL_Set_Num_Threads(ctypes.c_int(int(n)))
    return prev


def get_mkl_threads() -> int:
    return int(_mkl_library().MKL_Get_Max_Threads())


# ----------------------------------------------------------------------------- SuperLU
class SuperLUSolver(LinearSolver):
    """SciPy's SuperLU in symmetric mode.

    ``splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0,
    options={"SymmetricMode": True})``: a minimum-degree ordering of A+A^T and
    diagonal pivots (about 2.5x faster than splu's defaults on shell Hessians).
    SciPy gives no access to SuperLU's ``SamePattern`` reuse, so each
    ``factorize`` repeats the ordering and symbolic analysis.

    Since the values are symmetric, the CSR arrays of the full pattern *are* the
    CSC arrays of the same matrix: no conversion per call.

    Inertia: with diagonal pivoting, if ``perm_r == perm_c`` (= p) then
    P A P^T = L U with L unit lower triangular and U = D L^T, so by Sylvester's
    law the signs of diag(U) give the inertia. If SuperLU had to pivot off the
    diagonal (perm_r != perm_c; e.g. an exactly zero diagonal pivot) the inertia
    is unknown and ``inertia()`` returns None. Computed lazily (it extracts U).
    """

    name = "superlu"

    def __init__(self, pattern, *, refine: int = 2):
        super().__init__(pattern)
        import scipy.sparse as sp
        import scipy.sparse.linalg as spla

        self._sp, self._spla = sp, spla
        self.refine = int(refine)
        self._lu = None
        self._A = None
        self._norm_inf = 0.0
        self._inertia_cache: tuple[int, int, int] | None | bool = False

    @property
    def nnz_factor(self) -> int:
        """Nonzeros of the factors L and U, the unit diagonal counted once (0 before a factorisation)."""
        return 0 if self._lu is None else int(self._lu.L.nnz + self._lu.U.nnz - self.n)

    def _factorize(self, data):
        self._lu = None
        self._inertia_cache = False
        A = self._sp.csc_matrix((data.copy(), self.indices, self.indptr), shape=(self.n, self.n))
        try:
            self._lu = self._spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                                       options={"SymmetricMode": True})
        except RuntimeError as exc:   # "Factor is exactly singular"
            raise np.linalg.LinAlgError(f"SuperLU: {exc}") from exc
        self._A = A
        self._norm_inf = float(np.abs(A).sum(axis=0).max()) if self.nnz else 0.0  # = ||A||_inf (symmetric)

    def solve(self, rhs):
        """Solve, with up to ``refine`` steps of iterative refinement.

        Diagonal pivoting (``diag_pivot_thresh=0``) is not backward stable on
        indefinite matrices (element growth: residuals ~1e-10 seen on random
        indefinite matrices of condition ~5e3); one refinement step (a
        mat-vec and a triangular solve, ~15% of a solve) restores ~1e-15.
        Refinement stops once the backward error is at rounding level.
        """
        if self._lu is None:
            raise RuntimeError("factorize() must succeed before solve()")
        b = self._check_rhs(rhs)
        x = self._lu.solve(b)
        if self.refine <= 0:
            return x
        eps = np.finfo(np.float64).eps
        b_norm = np.abs(b).max(axis=0)
        best_x, best = x, np.inf
        for step in range(self.refine + 1):
            r = b - self._A @ x
            r_norm = np.abs(r).max(axis=0)
            if np.max(r_norm) >= 0.5 * best:   # stagnation: keep the better iterate
                break
            best_x, best = x, np.max(r_norm)
            # normwise backward error at rounding level (LAPACK-style test)
            tol = 8 * eps * (self._norm_inf * np.abs(x).max(axis=0) + b_norm)
            if step == self.refine or np.all(r_norm <= tol):
                break
            x = x + self._lu.solve(r)
        return best_x

    def inertia(self):
        if self._lu is None:
            return None
        if self._inertia_cache is False:
            lu = self._lu
            if np.array_equal(lu.perm_r, lu.perm_c):
                d = lu.U.diagonal()
                pos = int(np.count_nonzero(d > 0))
                neg = int(np.count_nonzero(d < 0))
                self._inertia_cache = (pos, neg, self.n - pos - neg)
            else:
                self._inertia_cache = None
        return self._inertia_cache

    def close(self):
        self._lu = None
        self._A = None


# ----------------------------------------------------------------------------- CHOLMOD
class CholmodSolver(LinearSolver):
    """CHOLMOD (scikit-sparse) supernodal Cholesky, SPD matrices only.

    ``analyze`` (ordering + symbolic factorisation) once at the first
    ``factorize``; ``cholesky_inplace`` afterwards. A matrix that is not
    positive definite raises :class:`NotPositiveDefinite`. ``inertia()`` is
    ``(n, 0, 0)`` after a successful factorisation.
    """

    name = "cholmod"

    def __init__(self, pattern):
        super().__init__(pattern)
        import scipy.sparse as sp
        from sksparse import cholmod

        self._sp, self._cholmod = sp, cholmod
        self._factor = None
        self._ok = False

    def _factorize(self, data):
        self._ok = False
        A = self._sp.csc_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))
        try:
            if self._factor is None:
                self._factor = self._cholmod.analyze(A, mode="supernodal")
            self._factor.cholesky_inplace(A)
        except self._cholmod.CholmodNotPositiveDefiniteError as exc:
            raise NotPositiveDefinite(str(exc)) from exc
        self._ok = True

    def solve(self, rhs):
        if not self._ok:
            raise RuntimeError("factorize() must succeed before solve()")
        return self._factor(self._check_rhs(rhs))

    def inertia(self):
        return (self.n, 0, 0) if self._ok else None

    def close(self):
        self._factor = None
        self._ok = False


# ----------------------------------------------------------------------------- kvxopt
#: The ``kvxopt.cholmod.options`` this backend factorises with: CHOLMOD's supernodal
#: LL^T (BLAS-3 on dense supernodes; its simplicial LDL^T is ~15 times slower on the
#: shell's Hessian, benchmarks/bench_linear.py), the fill-reducing ordering CHOLMOD
#: picks at the analysis, and no printing.
KVXOPT_CHOLMOD_OPTIONS = {"supernodal": 2, "postorder": True, "print": 0}


class KvxoptSolver(LinearSolver):
    """CHOLMOD's supernodal Cholesky through ``kvxopt``, SuperLU where it fails.

    kvxopt ships CHOLMOD (with OpenBLAS) as wheels for Linux x86-64, Linux
    aarch64 and macOS arm64: the fast path where MKL (pypardiso) does not exist.

    * ``cholmod.symbolic`` (ordering + symbolic factorisation) once, at the
      first ``factorize``; later calls run ``cholmod.numeric`` only. The lower
      triangle is gathered from the full pattern by one precomputed index
      (``data[gather]`` is kvxopt's column-compressed value order).
    * **Positive definite** ``H``: the Cholesky succeeds and the inertia is
      ``(n, 0, 0)``, certified by the factorisation itself (every pivot positive).
    * **Not positive definite** (the Cholesky breaks down at some column): the
      same values are factorised by :class:`SuperLUSolver` (diagonal pivots),
      which solves with the indefinite matrix and gives the inertia from the
      signs of its pivots by Sylvester's law, or None when SuperLU had to pivot
      off the diagonal (as the ``superlu`` backend). :attr:`n_fallbacks` counts
      these factorisations. Newton meets indefinite Hessians only near and
      past an instability (the bisection of a critical point, a shifted
      minimisation), so most factorisations of a path take the fast branch.

    kvxopt's ``cholmod.numeric`` reports the status of the *previous* CHOLMOD
    call rather than its own (kvxopt 1.3.3), so its exceptions are ignored and
    success is read from ``cholmod.diag``, which raises ValueError unless the
    factor is a complete supernodal Cholesky factor (``L->minor == n``).
    """

    name = "kvxopt"

    def __init__(self, pattern):
        super().__init__(pattern)
        import kvxopt
        from kvxopt import cholmod

        self._kvx, self._cholmod = kvxopt, cholmod
        n, indptr, indices = self.n, self.indptr, self.indices
        # full symmetric CSR == CSC of the same matrix: row ``rows[k]`` of the CSR
        # is column ``rows[k]`` of the CSC, so the lower triangle is indices >= rows
        rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))
        src = np.flatnonzero(indices >= rows)
        # kvxopt sorts triplets into its own column-compressed order: build the
        # matrix once with the triplets' positions as values to learn that order
        # (1-based, so that no position is an explicit zero)
        pos = kvxopt.matrix(np.arange(1, src.size + 1, dtype=np.float64))
        self._A = kvxopt.spmatrix(pos, kvxopt.matrix(indices[src].astype(np.int64)),
                                  kvxopt.matrix(rows[src]), (n, n))
        order = np.asarray(self._A.V, dtype=np.float64).ravel().astype(np.int64) - 1
        if order.size != src.size or not np.array_equal(np.sort(order), np.arange(src.size)):
            raise RuntimeError("kvxopt changed the lower triangle's pattern")   # pragma: no cover
        self._gather = src[order]
        self._F = None
        self._chol_ok = False
        self._fallback: SuperLUSolver | None = None
        self._use_fallback = False
        self.n_fallbacks = 0

    def _options(self):
        opts = self._cholmod.options
        saved = dict(opts)
        opts.update(KVXOPT_CHOLMOD_OPTIONS)
        return saved

    def _restore(self, saved):
        opts = self._cholmod.options
        opts.clear()
        opts.update(saved)

    def _factorize(self, data):
        self._chol_ok = False
        self._use_fallback = False
        self._A.V = self._kvx.matrix(data[self._gather])
        saved = self._options()
        try:
            if self._F is None:
                self._F = self._cholmod.symbolic(self._A, uplo="L")
            try:
                self._cholmod.numeric(self._A, self._F)
            except (ArithmeticError, ValueError):
                pass    # possibly a stale status (class docstring): checked below
            try:
                self._cholmod.diag(self._F)
                self._chol_ok = True
            except ValueError:   # the Cholesky broke down: not positive definite
                self._chol_ok = False
        finally:
            self._restore(saved)
        if not self._chol_ok:
            if self._fallback is None:
                self._fallback = SuperLUSolver(_csr_pattern(self))
            self._fallback._factorize(data)
            self._use_fallback = True
            self.n_fallbacks += 1

    def solve(self, rhs):
        if self._use_fallback:
            return self._fallback.solve(rhs)
        if not self._chol_ok:
            raise RuntimeError("factorize() must succeed before solve()")
        b = self._check_rhs(rhs)
        B = self._kvx.matrix(np.asfortranarray(b.reshape(self.n, -1), dtype=np.float64))
        saved = self._options()
        try:
            self._cholmod.solve(self._F, B)
        finally:
            self._restore(saved)
        return np.array(B, dtype=np.float64).reshape(b.shape)

    def inertia(self):
        if self._use_fallback:
            return self._fallback.inertia()
        return (self.n, 0, 0) if self._chol_ok else None

    @property
    def positive_definite(self) -> bool | None:
        """Whether the last factorised matrix was positive definite (None before any)."""
        if not (self._chol_ok or self._use_fallback):
            return None
        return self._chol_ok

    def close(self):
        self._F = None
        self._chol_ok = False
        self._use_fallback = False
        if self._fallback is not None:
            self._fallback.close()
            self._fallback = None


def _csr_pattern(solver: LinearSolver):
    """The full symmetric pattern ``solver`` was built with (ones as values)."""
    import scipy.sparse as sp

    return sp.csr_matrix((np.ones(solver.nnz), solver.indices, solver.indptr),
                         shape=(solver.n, solver.n))


# ----------------------------------------------------------------------------- factory
_BACKENDS = dict(zip(LINEAR_BACKENDS, (PardisoSolver, KvxoptSolver, SuperLUSolver, CholmodSolver)))


@functools.lru_cache(maxsize=None)
def _backend_works(name: str) -> bool:
    try:
        if name == "pardiso":
            _mkl_pardiso_function()
        elif name == "superlu":
            import scipy.sparse.linalg  # noqa: F401
        elif name == "cholmod":
            import sksparse.cholmod  # noqa: F401
        elif name == "kvxopt":
            import kvxopt.cholmod  # noqa: F401
        else:
            return False
    except Exception:   # ImportError, OSError (MKL not loadable), ...
        return False
    return True


def available_backends() -> list[str]:
    """Backends usable in this environment, fastest first."""
    return [name for name in ("pardiso", "kvxopt", "cholmod", "superlu") if _backend_works(name)]


def pick_backend(name: str, backends: dict, order) -> type | None:
    """The class of backend ``name`` from ``backends`` if it works here ("auto": the first of
    ``order`` that works), or None."""
    key = str(name).lower()
    if key == "auto":
        return next((backends[c] for c in order if _backend_works(c)), None)
    return backends[key] if key in backends and _backend_works(key) else None


def make_solver(name: str, pattern) -> LinearSolver:
    """Build the solver ``name`` ("pardiso", "kvxopt", "superlu", "cholmod" or "auto") for ``pattern``.

    "auto" = pardiso if available, else kvxopt, else superlu (never cholmod: SPD only).
    """
    cls = pick_backend(name, _BACKENDS, _AUTO_ORDER)
    if cls is not None:
        return cls(pattern)
    avail = ", ".join(["auto", *available_backends()])
    raise BackendError(f"{name!r} is not available here; available: {avail}")


# ----------------------------------------------------------------------------- Factor
#: First Hessian shift of :meth:`Factor.definite`, relative to the mean |diagonal|.
SHIFT_START = 1e-6
#: Largest relative shift tried before giving up on a factorisation.
SHIFT_MAX = 1e6
#: Factor by which a shift grows until the shifted Hessian is positive definite.
SHIFT_GROWTH = 10.0


class Factor:
    """The one factorisation a path's Newton iterations, analysis and tangents share.

    It holds at most one factorised matrix, labelled by a ``key`` that whoever
    factorised it chose (the path follower: ``("state", t)`` for the Hessian
    of the equilibrium at ``t``). A caller that would reuse it asks
    :meth:`holds` with the key it expects; every new factorisation replaces
    the label (``None``: reusable by nobody), and a failed one leaves none. So
    nobody invalidates by hand: work that factorises other matrices (a
    shifted Hessian at another state, an eigen-solve's) simply leaves a label
    no caller asks for.

    ``shift`` is 0 when the factorisation is of the matrix itself (then
    ``negative`` is its count of negative eigenvalues, or None when the backend
    cannot tell), else the diagonal shift ``tau`` that made it positive definite.
    ``shift_hint`` is where the next shifted factorisation starts.

    A matrix with a part outside the pattern, ``J = A + U V^T`` (``low_rank = (U, V)``
    to :meth:`exact`, (n, k)), is factorised as ``A`` and solved with it
    (:class:`LowRank`: by GMRES preconditioned with ``A``, or by the Woodbury identity
    where that is cheaper). ``negative`` is then None (``A``'s inertia is not ``J``'s).
    """

    def __init__(self, solver, pattern):
        from .problem import diagonal_positions

        self.solver = solver
        self.diagonal = diagonal_positions(pattern)
        self.shift = 0.0
        self.negative = None
        self.shift_hint = 0.0
        self.count = 0
        self.seconds = 0.0
        self._key = None
        self._held = False
        self._low = None

    def holds(self, key) -> bool:
        """Does it hold the factorisation labelled ``key`` (never for ``key = None``)?"""
        return key is not None and self._held and self._key == key

    def _try(self, data):
        self.count += 1
        t0 = time.perf_counter()
        try:
            self.solver.factorize(data)
        except NotPositiveDefinite:
            return False, None
        except np.linalg.LinAlgError as exc:  # an exactly singular matrix (SuperLU)
            raise FloatingPointError(str(exc)) from None
        finally:
            self.seconds += time.perf_counter() - t0
        inertia = self.solver.inertia()
        if inertia is None:
            return True, None
        return inertia[1] == 0 and inertia[2] == 0, int(inertia[1])

    def _hold(self, shift, key):
        self._held, self.shift, self._key = True, shift, key

    def exact(self, data, key=None, low_rank=None) -> int | None:
        """Factorise the matrix itself (plus its ``low_rank`` part, class doc); returns its
        negative eigenvalue count (or None)."""
        self._held = False
        self._low = None
        ok, neg = self._try(data)
        if neg is None and not ok:
            raise FloatingPointError("the factorisation failed (the backend cannot factorise "
                                     "an indefinite matrix)")
        if low_rank is not None and np.shape(low_rank[0])[1] > 0:
            solver = self.solver
            self._low = LowRank(solver.solve, *low_rank, solve_h=lambda b: solver.solve(b, transpose=True))
            neg = None
        self.negative = neg
        self._hold(0.0, key)
        return neg

    def definite(self, data, key=None) -> None:
        """Factorise ``H``, or ``H + tau I`` with the smallest tried ``tau`` that makes it
        positive definite. Raises FloatingPointError when no shift does."""
        self._held = False
        self._low = None
        ok, neg = self._try(data)
        self.negative = neg
        if ok:
            self._hold(0.0, key)
            return
        idx = self.diagonal
        scale = float(np.mean(np.abs(data[idx]))) or 1.0
        tau = max(SHIFT_START * scale, self.shift_hint)
        shifted = data.copy()
        while tau <= SHIFT_MAX * scale:
            shifted[idx] = data[idx] + tau
            ok, _ = self._try(shifted)
            if ok:
                self._hold(tau, key)
                self.shift_hint = tau / SHIFT_GROWTH  # try a smaller shift first next time
                return
            tau *= SHIFT_GROWTH
        raise FloatingPointError("no shift made the Hessian positive definite")

    def hint_shift(self, tau: float) -> None:
        """Start the next shifted factorisation at ``tau`` at least."""
        self.shift_hint = max(self.shift_hint, tau)

    def solve(self, rhs, transpose: bool = False):
        """``J^-1 rhs`` (or ``J^-T rhs``) of the matrix held (a vector or an (n, m) block)."""
        if self._low is not None:
            return self._low.solve_h(rhs) if transpose else self._low.solve(rhs)
        if transpose:
            return self.solver.solve(rhs, transpose=True)
        return self.solver.solve(rhs)


#: A low-rank part of at most this many columns is applied by the Woodbury identity at once.
LOW_RANK_DIRECT = 8
#: GMRES on ``(A + U V^T) A^-1`` stops at this residual, relative to the right-hand side's.
GMRES_TOLERANCE = 1e-12


class LowRank:
    """Solves with ``J = A + U V^T`` (``U``, ``V`` real (n, k)) from solves with ``A`` (its
    factorisation), whichever way costs fewer of them.

    * **GMRES** on ``J A^-1 y = b``, ``x = A^-1 y`` (right preconditioning by ``A``'s
      factorisation: the residual GMRES minimises is ``J x``'s own). ``J A^-1 = I + U V^T A^-1``
      is the identity but for a rank-``k`` part, so GMRES ends within ``k + 1`` iterations,
      and much sooner when the part is small against ``A`` (a shade's is). Each iteration is
      one solve with ``A`` and ``O(n k)``: ``J A^-1 q = q + U (V^T A^-1 q)`` needs no product
      with ``A``. The directions ``A^-1 q`` are kept, so ``x`` costs no further solve.
    * **The Woodbury identity** ``J^-1 b = A^-1 b - W S^-1 V^T A^-1 b``, ``W = A^-1 U``, ``S = I +
      V^T W`` (Hager, SIAM Review 31, 1989): ``k`` solves and a ``k x k`` LU once, then one
      solve each. It is used from the start when ``k <=`` :data:`LOW_RANK_DIRECT`, and
      replaces GMRES once the solves GMRES has spent on this matrix reach ``k`` (what the
      identity would have cost), or when a GMRES does not converge in ``k + 1`` iterations.

    A Newton step solves once per factorisation: with a shade of ``k`` = 178 penumbra faces
    (the strip at 1500 vertices, docs/report/oscillation.md) the identity spent 178 solves on each
    one. ``solve_h`` is ``J^-T`` (``A^T + V U^T``, the same with ``U`` and ``V`` exchanged).
    ``solves`` counts the solves with ``A`` spent, ``iterations`` GMRES's."""

    def __init__(self, solve, U, V, solve_h=None):
        self._solve, self._solve_h = solve, solve_h
        self.U = np.asarray(U.toarray() if hasattr(U, "toarray") else U, float)
        self.V = np.asarray(V.toarray() if hasattr(V, "toarray") else V, float)
        self.k = self.U.shape[1]
        self.solves = 0
        self.iterations = 0
        self._woodbury = None
        if self.k <= LOW_RANK_DIRECT:
            self._direct()

    @property
    def identity_built(self) -> bool:
        """Whether this factor solves through the Woodbury identity (built up front for a small
        ``k``, or once GMRES needed ``k`` solves)."""
        return self._woodbury is not None

    def _direct(self) -> Woodbury:
        if self._woodbury is None:
            self._woodbury = Woodbury(self._solve, self.U, self.V, solve_h=self._solve_h)
            self.solves += self.k
        return self._woodbury

    def solve(self, rhs):
        return self._apply(rhs, False)

    def solve_h(self, rhs):
        return self._apply(rhs, True)

    def _apply(self, rhs, transpose):
        rhs = np.asarray(rhs, float)
        if rhs.ndim == 2:
            return np.column_stack([self._apply(rhs[:, j], transpose) for j in range(rhs.shape[1])])
        if self._woodbury is None and self.solves < self.k:
            x = self._gmres(rhs, transpose)
            if x is not None:
                return x
        w = self._direct()
        self.solves += 1
        return w.solve_h(rhs) if transpose else w.solve(rhs)

    def _gmres(self, b, transpose):
        """GMRES on ``J A^-1`` (class doc): ``x``, or None when it did not converge."""
        solve = self._solve_h if transpose else self._solve
        U, V = (self.V, self.U) if transpose else (self.U, self.V)
        beta = float(np.linalg.norm(b))
        if beta == 0.0:
            return np.zeros_like(b)
        m = self.k + 1
        # the basis grows with the iterations (a few, against the k + 1 it may need at most)
        Q, Z = [b / beta], []
        H = np.zeros((m + 1, m))
        e1 = np.zeros(m + 1)
        e1[0] = beta
        for j in range(m):
            z = np.asarray(solve(Q[j]), float).reshape(b.shape)
            self.solves += 1
            self.iterations += 1
            Z.append(z)
            w = Q[j] + U @ (V.T @ z)
            for i in range(j + 1):          # modified Gram-Schmidt, twice (reorthogonalised)
                h = Q[i] @ w
                H[i, j] += h
                w = w - h * Q[i]
            for i in range(j + 1):
                h = Q[i] @ w
                H[i, j] += h
                w = w - h * Q[i]
            H[j + 1, j] = float(np.linalg.norm(w))
            c, *_ = np.linalg.lstsq(H[: j + 2, : j + 1], e1[: j + 2], rcond=None)
            residual = float(np.linalg.norm(H[: j + 2, : j + 1] @ c - e1[: j + 2]))
            if residual <= GMRES_TOLERANCE * beta or H[j + 1, j] <= 1e-300:
                return np.asarray(Z).T @ c
            Q.append(w / H[j + 1, j])
        return None


class Woodbury:
    """Solves with ``A + U V^T`` (``U``, ``V`` real (n, k)) from solves with ``A``: ``solve(b)``
    is ``A^-1 b``, ``solve_h(b)`` (for the adjoint, optional) ``A^-H b`` (``A^-T b`` for a real
    ``A``); ``dtype`` the solves' (complex for a shifted matrix). ``W = A^-1 U`` and the
    capacitance ``S = I + V^T W`` once; ``A^-H V`` when an adjoint solve is first asked for
    (``(A + U V^T)^-H`` has the capacitance ``S^H``)."""

    def __init__(self, solve, U, V, solve_h=None, dtype=float):
        import scipy.linalg as sla

        self._sla, self._solve, self._solve_h, self.dtype = sla, solve, solve_h, dtype
        self.U = np.asarray(U.toarray() if hasattr(U, "toarray") else U, float)
        self.V = np.asarray(V.toarray() if hasattr(V, "toarray") else V, float)
        self.W = np.asarray(solve(self.U.astype(dtype))).reshape(self.U.shape)
        self.capacitance = np.eye(self.U.shape[1]) + self.V.T @ self.W
        self.lu = sla.lu_factor(self.capacitance)
        self._Wh = None

    def solve(self, rhs):
        x = self._solve(rhs)
        return x - self.W @ self._sla.lu_solve(self.lu, self.V.T @ x)

    def solve_h(self, rhs):
        if self._Wh is None:
            self._Wh = np.asarray(self._solve_h(self.V.astype(self.dtype))).reshape(self.V.shape)
        x = self._solve_h(rhs)
        return x - self._Wh @ self._sla.lu_solve(self.lu, self.U.T @ x, trans=2)


#: Iterative-refinement sweeps of :func:`bordered_solve`, and the residual they aim at
#: (relative to the right-hand side's scale).
BORDER_REFINEMENTS = 3
BORDER_RESIDUAL = 1e-10


def bordered_solve(factor, matvec, b, c, d, rhs_u, rhs_t, *, scale, weight):
    """Solve ``[A b; c^T d] [x; y] = [rhs_u; rhs_t]`` on the factorisation of ``A`` held.

    Block elimination (Govaerts, *Numerical Methods for Bifurcations of Dynamical
    Equilibria*, SIAM 2000, ch. 3): two solves per sweep, ``A p = rhs_u`` and
    ``A q = b``, then ``y = (rhs_t - c.p) / (d - c.q)``. Where ``A`` is nearly
    singular (at a fold) one sweep is not accurate: the bordered residual is
    refined (``matvec(x) = A x``) while it is above ``BORDER_RESIDUAL * scale``,
    with the border's row weighed by ``weight``. Returns ``(x, y)``."""
    x = np.zeros_like(rhs_u)
    y = 0.0
    ru, rt = rhs_u, rhs_t
    for _ in range(BORDER_REFINEMENTS + 1):
        pq = factor.solve(np.column_stack([ru, b]))
        p, q = pq[:, 0], -pq[:, 1]
        den = float(c @ q) + d
        step = (rt - float(c @ p)) / den if den != 0.0 else 0.0
        x += p + q * step
        y += step
        ru = rhs_u - (matvec(x) + b * y)
        rt = rhs_t - (float(c @ x) + d * y)
        if math.hypot(float(np.linalg.norm(ru)), rt * weight) <= BORDER_RESIDUAL * scale:
            break
    return x, y
