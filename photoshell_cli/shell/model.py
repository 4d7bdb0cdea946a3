"""The discrete shell: rest data and boundary conditions, evaluated under a light.

:class:`ShellModel` owns everything that is fixed for a run (mesh, rest data,
sparsity pattern and face colouring) and is immutable: the light is an
argument of every evaluation, never state. Terms a case does not use are
not built: without springs the spring kernel is never called (so never
compiled); a flat reference passes ``bbar=None`` and zero intensity passes
``Im=None``, which numba compiles as specialisations with those terms
pruned.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from ..mesh.topology import bending_stencils, unique_edges
from ..solvers.problem import Evaluation
from . import assembly
from .light import DARK, Light
from .names import BENDING_SCHEMES

#: A reference second fundamental form below this (relative to 1 / edge length)
#: is treated as exactly flat, and the reference-curvature term is dropped.
FLAT_REFERENCE_TOLERANCE = 1e-12
MIDEDGE_AVERAGE, MIDEDGE_ANGLE = BENDING_SCHEMES


def material_constants(young: float, poisson: float) -> assembly.Material:
    """The three moduli of the energy (docs/report/derivation.md)."""
    return assembly.Material(
        shear=young / (4.0 * (1.0 + poisson)),
        lame=young * poisson / (2.0 * (1.0 - poisson**2)),
        bending=young / (2.0 * (1.0 + poisson)),
    )


def unit_spontaneous_curvature(E1, E2, P, director):
    """``K0 = abar^-1 [E_i . kappa0 E_j]`` per face (F, 2, 2).

    ``director`` is ``None`` (isotropic: ``K0 = Id``) or (F, 3) unit vectors in
    each reference triangle's plane; ``kappa0 = d d - 1/2 dperp dperp``.
    """
    n_faces = len(E1)
    if director is None:
        return np.broadcast_to(np.eye(2), (n_faces, 2, 2)).copy()
    Ed, Ep = _director_components(E1, E2, director)
    M = np.einsum("fi,fj->fij", Ed, Ed) - 0.5 * np.einsum("fi,fj->fij", Ep, Ep)
    return np.einsum("fij,fjk->fik", P, M)


def _director_components(E1, E2, director):
    """``(E_i . d, E_i . dperp)`` per face (F, 2) each: the reference edges against the
    director projected on each face's plane and its perpendicular there."""
    normal = np.cross(E1, E2)
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    d = director - np.sum(director * normal, axis=1)[:, None] * normal
    d /= np.linalg.norm(d, axis=1)[:, None]
    dperp = np.cross(normal, d)
    E = np.stack([E1, E2], axis=1)  # (F, 2, 3)
    return np.einsum("fik,fk->fi", E, d), np.einsum("fik,fk->fi", E, dperp)


def unit_spontaneous_curvature_derivative(E1, E2, P, director):
    """``dK0/dphi`` per face (F, 2, 2): the derivative of :func:`unit_spontaneous_curvature`
    as each face's director turns by ``phi`` about the reference normal ``n``.

    ``d' = n x d = dperp`` and ``dperp' = n x dperp = -d``, so ``kappa0' = d dperp + dperp d
    - 1/2 (-d dperp - dperp d) = 3/2 (d dperp + dperp d)`` and
    ``dK0/dphi = 3/2 abar^-1 ([E_i . d][E_j . dperp] + [E_i . dperp][E_j . d])``."""
    Ed, Ep = _director_components(E1, E2, director)
    M = 1.5 * (np.einsum("fi,fj->fij", Ed, Ep) + np.einsum("fi,fj->fij", Ep, Ed))
    return np.einsum("fij,fjk->fik", P, M)


def _photo_factor(m_dot_n: np.ndarray, light: Light) -> np.ndarray:
    c = light.intensity * m_dot_n
    if light.weight is not None:
        c = c * light.weight
    if light.offset is not None:
        c = c + light.offset
    return c


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.flags.writeable = False
    return a


def energy_terms(*, curved: bool, director: bool, springs: bool) -> list[str]:
    """The energy terms of a model with a curved reference, a director field and springs
    (or not): what its kernels are compiled for."""
    return (["stretching", "bending", "light"] + ["reference_curvature"] * curved + ["director"] * director
            + ["springs"] * springs)


class ShellModel:
    """A shell on a triangle mesh with its boundary conditions (immutable).

    ``vertices`` (N, 3) reference positions, ``triangles`` (F, 3) int64,
    ``clamped`` (N,) bool; optional ``director`` (F, 3) and springs of
    ``spring_stiffness`` on ``spring_vertices``. ``threads`` assemble in
    parallel (0: one per core); the numbers do not depend on it.
    """

    __slots__ = ("vertices", "triangles", "thickness", "young", "poisson", "clamped", "director",
                 "spring_vertices", "spring_stiffness", "stencil", "area", "rest", "material",
                 "free_vertices", "pattern", "bbar", "threads", "bending", "__dict__")

    def __init__(self, vertices, triangles, thickness: float, young: float, poisson: float, clamped,
                 *, director=None, spring_vertices=(), spring_stiffness: float = 0.0, threads: int = 0,
                 bending: str = MIDEDGE_AVERAGE):
        X = _frozen(np.asarray(vertices, dtype=np.float64))
        tri = _frozen(np.asarray(triangles, dtype=np.int64))
        set_ = object.__setattr__
        set_(self, "vertices", X)
        set_(self, "triangles", tri)
        set_(self, "thickness", float(thickness))
        set_(self, "young", float(young))
        set_(self, "poisson", float(poisson))
        set_(self, "threads", assembly.thread_count(threads))
        set_(self, "director", None if director is None else _frozen(np.asarray(director, float)))
        if bending not in BENDING_SCHEMES:
            raise ValueError(f"bending must be one of {BENDING_SCHEMES}, not {bending!r}")
        set_(self, "bending", bending)
        stencil = bending_stencils(tri)
        E1 = X[tri[:, 1]] - X[tri[:, 0]]
        E2 = X[tri[:, 2]] - X[tri[:, 0]]
        abar = np.empty((len(tri), 2, 2))
        abar[:, 0, 0] = np.sum(E1 * E1, axis=1)
        abar[:, 1, 1] = np.sum(E2 * E2, axis=1)
        abar[:, 0, 1] = abar[:, 1, 0] = np.sum(E1 * E2, axis=1)
        det_abar = abar[:, 0, 0] * abar[:, 1, 1] - abar[:, 0, 1] ** 2
        P = np.empty_like(abar)
        P[:, 0, 0] = abar[:, 1, 1] / det_abar
        P[:, 1, 1] = abar[:, 0, 0] / det_abar
        P[:, 0, 1] = P[:, 1, 0] = -abar[:, 0, 1] / det_abar
        area = 0.5 * np.sqrt(det_abar)
        t = float(thickness)
        rest = assembly.Rest(
            E1=E1, E2=E2, P=P, det_abar=det_abar,
            K0=unit_spontaneous_curvature(E1, E2, P, self.director),
            stretch_coef=area * t / 4.0,
            bend_coef=area * t**3 / 12.0,
            interior=(stencil[:, 3:] >= 0).astype(np.uint8),
        )
        for a in rest:
            a.flags.writeable = False
        mask = _frozen(np.asarray(clamped, dtype=bool))
        free = np.full(len(X), -1, dtype=np.int64)
        free[~mask] = np.arange(int((~mask).sum()))
        springs = np.asarray(spring_vertices, dtype=np.int64)
        if spring_stiffness == 0.0:
            springs = np.empty(0, np.int64)
        set_(self, "stencil", _frozen(stencil))
        set_(self, "area", _frozen(area))
        set_(self, "rest", rest)
        set_(self, "material", material_constants(self.young, self.poisson))
        set_(self, "clamped", mask)
        set_(self, "free_vertices", _frozen(np.flatnonzero(~mask)))
        set_(self, "spring_vertices", _frozen(springs))
        set_(self, "spring_stiffness", float(spring_stiffness))
        centroids = X[tri].mean(axis=1)
        face_edges = unique_edges(tri)[1] if bending == MIDEDGE_ANGLE else None
        set_(self, "pattern", assembly.build_pattern(stencil, free, springs, centroids, face_edges))
        set_(self, "bbar", None)
        B = self._assemble(np.zeros(self.n_dofs), DARK, 0, curvature=True)[1]
        h = float(np.median(np.sqrt(det_abar)) ** 0.5)  # typical edge length
        set_(self, "bbar", None if np.max(np.abs(B), initial=0.0) <= FLAT_REFERENCE_TOLERANCE * h
             else _frozen(B))

    def with_director(self, director) -> "ShellModel":
        """This model with another ``director`` (F, 3) (None: isotropic): only ``K0`` is
        computed again; the mesh, the pattern and the colouring are shared (a design's
        iterates change the director and nothing else)."""
        new = object.__new__(ShellModel)
        for name in self.__slots__:
            if name != "__dict__":
                object.__setattr__(new, name, getattr(self, name))
        director = None if director is None else _frozen(np.asarray(director, dtype=np.float64))
        rest = self.rest
        K0 = _frozen(unit_spontaneous_curvature(rest.E1, rest.E2, rest.P, director))
        object.__setattr__(new, "director", director)
        object.__setattr__(new, "rest", rest._replace(K0=K0))
        return new

    def __setattr__(self, name, value):
        raise AttributeError(f"ShellModel is immutable (tried to set {name!r})")

    # -- description -------------------------------------------------------------
    def terms(self) -> list[str]:
        """The energy terms this model assembles (:func:`energy_terms`)."""
        return energy_terms(curved=self.bbar is not None, director=self.director is not None,
                            springs=len(self.spring_vertices) > 0)

    def describe(self) -> dict:
        """The model as summary.json records it (``model``)."""
        return {
            "thickness": self.thickness, "young": self.young, "poisson": self.poisson,
            "shear_modulus": self.material.shear, "lame_modulus": self.material.lame,
            "bending_modulus": self.material.bending,
            "clamped_vertices": [int(v) for v in np.flatnonzero(self.clamped)],
            "spring_vertices": [int(v) for v in self.spring_vertices],
            "spring_stiffness": self.spring_stiffness,
            "terms": self.terms(),
            "bending": self.bending,
            "free_unknowns": self.n_dofs,
            "threads": self.threads,
        }

    @property
    def n_dofs(self) -> int:
        return self.pattern.n_dofs

    @cached_property
    def size(self) -> float:
        """The largest extent of the reference shape (the sheet's diameter for a disc)."""
        return float(np.ptp(self.vertices, axis=0).max()) or 1.0

    @cached_property
    def edge_length(self) -> float:
        """A typical edge length (the median of sqrt(2 A) over the faces)."""
        return float(np.median(np.sqrt(self.rest.det_abar))) ** 0.5 or self.size

    @cached_property
    def vertex_area(self) -> np.ndarray:
        """Lumped area per vertex (N,): a third of the area of each triangle around it."""
        va = np.zeros(len(self.vertices))
        np.add.at(va, self.triangles.ravel(), np.repeat(self.area / 3.0, 3))
        return _frozen(va)

    @cached_property
    def edge_inertia(self) -> np.ndarray:
        """Rotary inertia of each edge angle (mid-edge angle bending; empty otherwise):
        ``t^2 / 12`` times a third of the reference areas of the faces on the edge."""
        if self.bending != MIDEDGE_ANGLE:
            return _frozen(np.empty(0))
        edge = self.pattern.edge - self.n_position_dofs
        w = np.bincount(edge.ravel(), np.repeat(self.area / 3.0, 3), self.n_dofs - self.n_position_dofs)
        return _frozen(self.thickness**2 / 12.0 * w)

    @cached_property
    def boundary_vertices(self) -> np.ndarray:
        """The vertices on the mesh's boundary (sorted)."""
        from ..mesh.quality import boundary_edges

        return _frozen(np.unique(boundary_edges(self.triangles)))

    @property
    def n_position_dofs(self) -> int:
        """The unknowns that are vertex coordinates (the first ones); the rest are edge
        angles (mid-edge angle bending)."""
        return 3 * len(self.free_vertices)

    def displacement(self, u_free: np.ndarray, boundary: np.ndarray | None = None) -> np.ndarray:
        """Full (N, 3) displacement from the free unknowns; the clamped vertices' is
        ``boundary`` (n_clamped, 3), in the order of ``np.flatnonzero(clamped)``, or 0
        (None: at rest). ``boundary`` is part of the load, like the light: every
        evaluation takes it as an argument (docs/guide/cases.md, "Clamp motion")."""
        U = np.zeros_like(self.vertices)
        U[self.free_vertices] = u_free[:self.n_position_dofs].reshape(-1, 3)
        if boundary is not None:
            U[self.clamped] = boundary
        return U

    def edge_angles(self, u_free: np.ndarray):
        """The edge angles in ``u_free`` (mid-edge angle bending), or None."""
        return u_free[self.n_position_dofs:] if self.bending == MIDEDGE_ANGLE else None

    def positions(self, u_free: np.ndarray, boundary: np.ndarray | None = None) -> np.ndarray:
        return self.vertices + self.displacement(u_free, boundary)

    # -- evaluation --------------------------------------------------------------
    def _assemble(self, u_free, light: Light, order: int, *, curvature=False, vector=None,
                  terms=assembly.ALL_TERMS, boundary=None):
        U = self.displacement(u_free, boundary)
        n = self.n_dofs
        F = len(self.triangles)
        out = assembly.Output(
            gradient=np.zeros(n if order >= 1 else 0),
            force_scale=np.zeros(n if order >= 1 else 0),
            hessian=np.zeros(len(self.pattern.indices) if order >= 2 else 0),
            stretch_density=np.empty(F),
            bend_density=np.empty(F),
            curvature=np.empty((F if curvature else 0, 2, 2)),
        )
        Im = light.vector if vector is None else vector
        theta = self.edge_angles(u_free)
        if theta is not None:
            theta = np.ascontiguousarray(theta, dtype=np.float64)
        rest, bbar = self._photo_rest(light)
        assembly.assemble(self.vertices, U, self.stencil, rest, self.material, bbar, Im,
                          self.pattern, order, out, self.threads, terms, theta)
        Es, Eb = assembly.face_energy(rest, out)
        Ek = 0.0
        if len(self.spring_vertices) and (terms & assembly.ALL_TERMS) == assembly.ALL_TERMS:
            pat = self.pattern
            Ek = assembly.assemble_springs(U, self.spring_vertices, self.spring_stiffness, pat.free,
                                           pat.spring_block, pat.indptr, order, out)
        return out, (out.curvature if curvature else None), (Es, Eb, Ek)

    def _photo_rest(self, light: Light):
        """``(rest, bbar)`` under ``light``: the model's own for a static light; for a
        kinetic step's light (per-face ``weight`` and ``offset``) ``K0`` scaled by the
        weight and the offset ``c K0`` folded into the reference curvature,
        ``P (b - bbar) + c K0 = P (b - (bbar - c abar K0))``."""
        rest, bbar = self.rest, self.bbar
        if light.weight is not None:
            rest = rest._replace(K0=_frozen(rest.K0 * np.asarray(light.weight, float)[:, None, None]))
        if light.offset is not None:
            shift = np.asarray(light.offset, float)[:, None, None] * self._abar_K0
            bbar = _frozen(-shift if bbar is None else bbar - shift)
        return rest, bbar

    @cached_property
    def _abar_K0(self) -> np.ndarray:
        """``abar K0 = [E_i . kappa0 E_j]`` per face (F, 2, 2)."""
        E1, E2 = self.rest.E1, self.rest.E2
        abar = np.empty((len(E1), 2, 2))
        abar[:, 0, 0] = np.sum(E1 * E1, axis=1)
        abar[:, 1, 1] = np.sum(E2 * E2, axis=1)
        abar[:, 0, 1] = abar[:, 1, 0] = np.sum(E1 * E2, axis=1)
        return _frozen(np.matmul(abar, self.rest.K0))

    def photo_factor(self, u_free: np.ndarray, light: Light, boundary=None) -> np.ndarray:
        """The factor ``c`` of each face's spontaneous curvature ``c K0`` under ``light``
        (F,): ``I (m . n_f)``, or ``offset + weight I (m . n_f)`` for a kinetic step."""
        return _photo_factor(self.face_normals(u_free, boundary) @ light.direction, light)

    def photo_factor_derivative(self, u_free: np.ndarray, light: Light, boundary=None):
        """``dc/du`` of :meth:`photo_factor` at its weights held (a sparse (F, n) CSR matrix):
        ``c_f = offset_f + w_f I (m . n_f)`` moves with the face's normal only,
        ``d(m . n) = P . (de1 x e2 + e1 x de2)``, ``P = (m - (m . n) n) / |e1 x e2|``."""
        import scipy.sparse as sp

        r = self.positions(u_free, boundary)
        tri = self.triangles
        e1, e2 = r[tri[:, 1]] - r[tri[:, 0]], r[tri[:, 2]] - r[tri[:, 0]]
        N = np.cross(e1, e2)
        length = np.linalg.norm(N, axis=1)
        n = N / length[:, None]
        m = np.asarray(light.direction, float)
        P = (m[None, :] - (n @ m)[:, None] * n) / length[:, None]
        scale = light.intensity * (1.0 if light.weight is None else np.asarray(light.weight, float))
        g1 = np.cross(e2, P) * np.broadcast_to(scale, len(tri))[:, None]    # d/dx_1
        g2 = np.cross(P, e1) * np.broadcast_to(scale, len(tri))[:, None]    # d/dx_2
        grad = np.stack([-(g1 + g2), g1, g2], axis=1)                        # (F, 3 corners, 3)
        fv = self.pattern.free[tri]                                          # (F, 3)
        ok = fv >= 0
        rows = np.repeat(np.repeat(np.arange(len(tri))[:, None], 3, axis=1)[ok], 3)
        cols = (3 * fv[ok][:, None] + np.arange(3)).ravel()
        return sp.csr_matrix((grad[ok].ravel(), (rows, cols)), shape=(len(tri), self.n_dofs))

    def face_normals(self, u_free: np.ndarray, boundary=None) -> np.ndarray:
        """Unit normals ``n_f`` (F, 3) of the current faces."""
        r = self.positions(u_free, boundary)
        tri = self.triangles
        normal = np.cross(r[tri[:, 1]] - r[tri[:, 0]], r[tri[:, 2]] - r[tri[:, 0]])
        return normal / np.linalg.norm(normal, axis=1)[:, None]

    def evaluate(self, u_free: np.ndarray, light: Light = DARK, order: int = 2, *,
                 frozen: bool = False, boundary: np.ndarray | None = None) -> Evaluation:
        """Energy (and gradient for ``order >= 1``, Hessian data for ``order == 2``).

        ``frozen`` (the state coupling, docs/guide/coupling.md): the gradient is the force
        ``F = dE/dr`` at the photo-curvature fixed at its value ``kappa(r)``, and the
        "Hessian" the exact Jacobian ``dF/dr`` with ``kappa`` following ``r``: the energy's
        Hessian at fixed kappa plus ``(d^2E/dr dkappa)(dkappa/dr)``, not symmetric (data in
        the same pattern). Without light it is the energy's. ``boundary``: the clamped
        vertices' displacement (:meth:`displacement`)."""
        terms = assembly.ALL_TERMS | (assembly.FROZEN_LIGHT if frozen else 0)
        out, _, (Es, Eb, Ek) = self._assemble(u_free, light, order, terms=terms, boundary=boundary)
        return Evaluation(
            energy=Es + Eb + Ek,
            gradient=out.gradient if order >= 1 else None,
            force_scale=out.force_scale if order >= 1 else None,
            hessian=out.hessian if order >= 2 else None,
            parts={"stretching": Es, "bending": Eb, "springs": Ek},
        )

    def element_dofs(self, faces=None) -> np.ndarray:
        """The unknowns of each face's bending element (k, 18), or (k, 21) with the edge
        angles of mid-edge angle bending, in the kernels' order (stencil slot by slot, three
        coordinates each, then the angles); -1 where a slot is empty or clamped. ``faces``:
        all (None) or those listed."""
        pat = self.pattern
        stencil = self.stencil if faces is None else self.stencil[np.asarray(faces, dtype=np.int64)]
        fv = np.where(stencil >= 0, pat.free[np.maximum(stencil, 0)], -1)
        dofs = np.where(fv[:, :, None] >= 0, 3 * fv[:, :, None] + np.arange(3), -1).reshape(len(stencil), -1)
        if len(pat.edge):
            dofs = np.concatenate([dofs, pat.edge if faces is None else pat.edge[faces]], axis=1)
        return np.ascontiguousarray(dofs)

    def spontaneous_force(self, u_free: np.ndarray, light: Light, directions, *, frozen: bool = False,
                          boundary=None) -> tuple[np.ndarray, np.ndarray]:
        """``(values, dofs)``: the derivative of the force (the gradient; the state coupling's
        force with ``frozen``) at the state ``u_free`` by each face's unit spontaneous
        curvature ``K0`` along ``directions`` (F, k, 2, 2) (k directions per face), the state
        and the light held. ``values`` (F, k, m) on the face's element unknowns ``dofs`` (F, m)
        (:meth:`element_dofs`; -1: none). ``K0`` is the model's as ``light`` scales it (its
        per-face ``weight``); a kinetic step's ``offset`` is refused (it folds ``K0`` into
        the reference curvature too).

        Only the bending of a face depends on its ``K0``, so a column is the face's own: one
        pass of the bending kernels, exact
        (:func:`~photoshell_cli.kernels.bending.spontaneous_curvature_derivative`). No light:
        ``K0`` does not enter, every value is 0."""
        if light.offset is not None:
            raise ValueError("spontaneous_force takes a static light (no offset)")
        dK = np.ascontiguousarray(directions, dtype=np.float64)
        F = len(self.triangles)
        if dK.ndim != 4 or dK.shape[0] != F or dK.shape[2:] != (2, 2):
            raise ValueError(f"directions must be (F, k, 2, 2) with F = {F}, got {dK.shape}")
        dofs = self.element_dofs()
        values = np.zeros((F, dK.shape[1], dofs.shape[1]))
        Im = light.vector
        if Im is None or dK.shape[1] == 0:
            return values, dofs
        rest, bbar = self._photo_rest(light)
        U = self.displacement(u_free, boundary)
        theta = self.edge_angles(u_free)
        if theta is not None:
            theta = np.ascontiguousarray(theta, dtype=np.float64)
        assembly.face_spontaneous_derivatives(self.vertices, U, theta, self.stencil, rest, self.material, bbar,
                                              np.ascontiguousarray(Im, dtype=np.float64), self.pattern,
                                              bool(frozen), dK, values)
        return values, dofs

    def photo_force(self, u_free: np.ndarray, faces, boundary=None):
        """``dF/dc_f`` for the ``faces`` (a sparse (n, len(faces)) CSC matrix): the force's
        derivative by each face's photo-curvature factor ``c_f`` (its spontaneous curvature
        ``c_f K0``) at the state ``u_free``, ``c`` held.

        The force is affine in ``c`` (the bending energy is quadratic in the curvature), so a
        column is exact as a difference: each face's own bending gradient (on its stencil's
        unknowns and, for mid-edge angle bending, its edges' angles) at ``c_f = 1`` less at
        ``c_f = 0`` (:func:`.assembly.face_gradients`: O(len(faces)), not a whole assembly)."""
        import scipy.sparse as sp

        faces = np.ascontiguousarray(faces, dtype=np.int64)
        n, F = self.n_dofs, len(self.triangles)
        if not len(faces):
            return sp.csc_matrix((n, 0))
        pat = self.pattern
        dofs = self.element_dofs(faces)
        U = self.displacement(u_free, boundary)
        theta = self.edge_angles(u_free)
        if theta is not None:
            theta = np.ascontiguousarray(theta, dtype=np.float64)
        out = assembly.Output(gradient=np.zeros(n), force_scale=np.zeros(n), hessian=np.zeros(0),
                              stretch_density=np.empty(F), bend_density=np.empty(F),
                              curvature=np.empty((0, 2, 2)))
        direction = np.array([0.0, 0.0, -1.0])
        zero = np.zeros(F)
        parts = []
        for c in (1.0, 0.0):
            light = Light(1.0, direction, weight=zero, offset=np.full(F, c))
            rest, bbar = self._photo_rest(light)
            result = np.zeros(dofs.shape)
            assembly.face_gradients(self.vertices, U, theta, self.stencil, rest, self.material, bbar,
                                    light.vector, pat, faces, dofs, result, out)
            parts.append(result)
        vals = parts[0] - parts[1]
        keep = dofs >= 0
        cols = np.broadcast_to(np.arange(len(faces))[:, None], dofs.shape)
        return sp.csc_matrix((vals[keep], (dofs[keep], cols[keep])), shape=(n, len(faces)))

    def energy(self, u_free: np.ndarray, light: Light = DARK, boundary=None) -> float:
        return self.evaluate(u_free, light, order=0, boundary=boundary).energy

    def light_derivative(self, u_free: np.ndarray, light: Light, rate: np.ndarray, *,
                         frozen: bool = False, boundary=None) -> np.ndarray:
        """``dg/ds`` of the gradient as ``I m`` moves along ``rate`` (3,): ``d(I m)/ds = rate``.

        The energy is quadratic in ``I m`` (it enters through ``s = I m . n_f``
        only, and the bending density is quadratic in ``s``), so the gradient is
        quadratic in it and the central difference over ``+-rate`` is exact
        (docs/report/derivation.md, "The load derivative"); only round-off remains. Only
        the bending term depends on the light, so only it is assembled. ``frozen``: of
        the state coupling's force (:meth:`evaluate`), which is linear in ``I m``."""
        rate = np.asarray(rate, dtype=float)
        if not np.any(rate):
            return np.zeros(self.n_dofs)
        base = light.intensity * light.direction
        terms = assembly.BENDING | (assembly.FROZEN_LIGHT if frozen else 0)
        gp = self._assemble(u_free, light, 1, vector=base + rate, terms=terms, boundary=boundary)[0].gradient
        gm = self._assemble(u_free, light, 1, vector=base - rate, terms=terms, boundary=boundary)[0].gradient
        return 0.5 * (gp - gm)

    def boundary_derivative(self, u_free: np.ndarray, light: Light, boundary: np.ndarray,
                            rate: np.ndarray, *, frozen: bool = False) -> np.ndarray:
        """``dg/ds`` (n_dofs,) of the gradient (of the state coupling's force with
        ``frozen``) as the clamped vertices move at ``rate`` (n_clamped, 3) from
        ``boundary``: ``H[free, clamped] rate``, the block of the Hessian (the Jacobian)
        that couples the free unknowns to the clamped vertices' coordinates. Exact: it is
        read from the Hessian of the same energy with every vertex free
        (:attr:`_unclamped`, built at the first call), at the same positions."""
        rate = np.asarray(rate, dtype=float)
        if not np.any(rate):
            return np.zeros(self.n_dofs)
        whole = self._unclamped
        U = self.displacement(u_free, boundary)
        theta = self.edge_angles(u_free)
        u_all = U.ravel() if theta is None else np.concatenate([U.ravel(), theta])
        H = whole.hessian_matrix(whole.evaluate(u_all, light, 2, frozen=frozen).hessian)
        v = np.zeros(whole.n_dofs)
        v[:whole.n_position_dofs].reshape(-1, 3)[self.clamped] = rate
        Hv = H @ v
        out = np.empty(self.n_dofs)
        out[:self.n_position_dofs] = Hv[:whole.n_position_dofs].reshape(-1, 3)[self.free_vertices].ravel()
        out[self.n_position_dofs:] = Hv[whole.n_position_dofs:]
        return out

    @cached_property
    def _unclamped(self) -> "ShellModel":
        """This model with no vertex clamped (its unknowns every vertex's coordinates, then
        the same edge angles): the owner of the Hessian block :meth:`boundary_derivative`
        reads."""
        return ShellModel(self.vertices, self.triangles, self.thickness, self.young, self.poisson,
                          np.zeros(len(self.vertices), bool), director=self.director,
                          spring_vertices=self.spring_vertices, spring_stiffness=self.spring_stiffness,
                          threads=self.threads, bending=self.bending)

    def hessian_matrix(self, data: np.ndarray):
        """The CSR matrix for Hessian ``data`` (scipy imported here only)."""
        import scipy.sparse as sp

        n = self.n_dofs
        return sp.csr_matrix((data, self.pattern.indices, self.pattern.indptr), shape=(n, n))

    @cached_property
    def hessian_pattern(self):
        """The Hessian's sparsity as a CSR matrix of ones (its ``data`` order is every Hessian's)."""
        return self.hessian_matrix(np.ones(len(self.pattern.indices)))

    # -- shape -------------------------------------------------------------------
    def curvature_tensor(self, u_free: np.ndarray, boundary=None) -> np.ndarray:
        """Per-face curvature ``H = abar^-1 b`` (F, 2, 2) in the covariant basis."""
        B = self._assemble(u_free, DARK, 0, curvature=True, boundary=boundary)[1]
        return np.matmul(self.rest.P, B)

    def mean_curvature_tensor(self, u_free: np.ndarray, boundary=None) -> np.ndarray:
        """Area-averaged curvature tensor (xx, yy, xy) in the reference x-y frame."""
        return self.area @ self.tensor_xy(self.curvature_tensor(u_free, boundary)) / self.area.sum()

    def fields(self, u_free: np.ndarray, light: Light = DARK, boundary=None) -> dict[str, np.ndarray]:
        """Per-face output fields at a state (see docs/guide/output.md)."""
        out, B, _ = self._assemble(u_free, light, 0, curvature=True, boundary=boundary)
        Hc = np.matmul(self.rest.P, B)
        # principal curvatures: eigenvalues of abar^-1 b (similar to a symmetric matrix)
        tr = Hc[:, 0, 0] + Hc[:, 1, 1]
        det = Hc[:, 0, 0] * Hc[:, 1, 1] - Hc[:, 0, 1] * Hc[:, 1, 0]
        disc = np.sqrt(np.maximum(0.25 * tr**2 - det, 0.0))
        m_dot_n = self.face_normals(u_free, boundary) @ light.direction
        kappa = self.tensor_xy(_photo_factor(m_dot_n, light)[:, None, None] * self.rest.K0)
        return {
            "mean_curvature": 0.5 * tr,
            "gaussian_curvature": det,
            "principal_curvatures": np.stack([0.5 * tr + disc, 0.5 * tr - disc], axis=1),
            "curvature_tensor": self.tensor_xy(Hc),
            "spontaneous_curvature": kappa,
            "m_dot_n": m_dot_n,
            "stretch_energy_density": self.thickness / 4.0 * out.stretch_density,
            "bending_energy_density": self.thickness**3 / 12.0 * out.bend_density,
        }

    #: The per-face fields :meth:`vertex_fields` averages onto the vertices.
    VERTEX_FIELDS = ("mean_curvature", "gaussian_curvature", "curvature_tensor")

    def vertex_fields(self, fields: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Smooth vertex versions of the curvature fields of :meth:`fields`: at each
        vertex, the reference-area-weighted mean over the triangles around it."""
        w, tri = self._vertex_weights, self.triangles
        out = {}
        for name in self.VERTEX_FIELDS:
            f = np.asarray(fields[name])
            cols = f.reshape(len(tri), -1)
            avg = np.stack([np.bincount(tri.ravel(), np.repeat(self.area * c, 3), len(w)) / w
                            for c in cols.T], axis=1)
            out[name] = avg.reshape((len(w),) + f.shape[1:])
        return out

    @cached_property
    def _vertex_weights(self) -> np.ndarray:
        return np.bincount(self.triangles.ravel(), np.repeat(self.area, 3), len(self.vertices))

    @cached_property
    def _xy_frame(self):
        """``(E_xy, (P E^T)_xy)``: the x-y rows of ``E = [E1 E2]`` (F, 2, 2) and the x-y
        columns of ``abar^-1 E^T`` (F, 2, 2), for :meth:`tensor_xy`."""
        E = np.stack([self.rest.E1, self.rest.E2], axis=2)[:, :2, :]  # (F, 2 xy, 2)
        PEt = np.matmul(self.rest.P, np.transpose(E, (0, 2, 1)))      # (F, 2, 2 xy)
        return E, PEt

    def tensor_xy(self, K):
        """Components (xx, yy, xy) in the reference x-y frame of per-face mixed
        tensors ``K`` (F, 2, 2) given in the covariant basis ``(E1, E2)``.

        The tensor is ``E K abar^-1 E^T`` with ``E = [E1 E2]`` (3 x 2); its x-y
        block is exact for a flat reference in the x-y plane and the projection
        onto that plane for a curved one."""
        E, PEt = self._xy_frame
        T = np.matmul(np.matmul(E, K), PEt)
        return np.stack([T[:, 0, 0], T[:, 1, 1], 0.5 * (T[:, 0, 1] + T[:, 1, 0])], axis=1)
