"""Smooth self-shadowing of the state-coupled shell: the visibility at the state itself.

Each face's photo-curvature factor is ``c_f = w_f I v_f(r) (m . n_f)`` (``w_f`` the light's
own per-face weight: 1, or a kinetic step's ``B``), with the visibility ``v_f(r)`` of
:func:`..kernels.shadow.smooth_visibility` at the current positions: a smooth step, over
``width``, of the depth by which the face's centroid lies inside the sheet's shade along
``-m``. So the force ``F(r) = dE/dr (r; c(r))`` has, besides the local Jacobian that the
kernels assemble at ``v`` held, a part through ``v``:

    ``dF/dr += sum_f (dF/dc_f) (w_f I (m . n_f)) (dv_f/dr)^T``,

one term per face in the penumbra (``0 < v_f < 1``, the only faces whose ``v`` moves), whose
``dv_f/dr`` reaches the vertices of the faces that shade it: unknowns no stencil couples.
It is the low-rank part ``U V^T`` of the Jacobian (:class:`~..solvers.problem.Evaluation`
``low_rank``), ``U`` the columns ``dF/dc_f`` (:meth:`~.model.ShellModel.photo_force`) scaled
by ``w_f I (m . n_f)``, ``V`` the rows ``dv_f/dr``; the solvers factorise the pattern's part
and apply it by the Woodbury identity. Its rank is the penumbra's size: 0 for a sheet that
shades nothing, which then costs one visibility query per evaluation.

The load derivative gains ``U (dv/dm . dm/dt + dv/dx_clamped . dx_clamped/dt)``: the light
turning and the clamps moving move the shade too.

A lone layer's free edge (a flap over the face) fades over the same width toward the edge
(the vertices' fixed distance to the sheet's boundary, interpolated where the ray meets the
layer), so that edge's shadow is a smooth step too, with its derivatives.

The width is ``shadow_width`` element sizes (:attr:`~.model.ShellModel.edge_length`): the
case's ``light.shadow_width`` (docs/guide/cases.md).
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
import scipy.sparse as sp

from .light import Light


class SmoothShadows:
    """The smooth shade of ``model`` over a step ``width`` of ``elements`` element sizes."""

    def __init__(self, model, elements: float):
        if not elements > 0.0:
            raise ValueError(f"the shadow width must be > 0 element sizes, got {elements!r}")
        self.model = model
        self.elements = float(elements)
        self.width = self.elements * model.edge_length
        clamped = np.flatnonzero(model.clamped)
        #: each vertex's row in a clamp displacement array (-1: free)
        self._clamp_row = np.full(len(model.vertices), -1, np.int64)
        self._clamp_row[clamped] = np.arange(len(clamped))

    @cached_property
    def edge_distance(self) -> np.ndarray:
        """Each vertex's distance to the sheet's boundary in the reference (a fixed field): a
        flap's shade fades over the width toward its free edge (kernels/shadow.py)."""
        from ..kernels.shadow import boundary_distance

        return boundary_distance(self.model.vertices, self.model.triangles)

    def visibility(self, u, light: Light, boundary=None):
        """The :class:`~..kernels.shadow.Visibility` of the faces in state ``u``."""
        from ..kernels.shadow import smooth_visibility

        m = self.model
        return smooth_visibility(m.positions(u, boundary), m.triangles, light.direction, self.width,
                                 edge_distance=self.edge_distance)

    @staticmethod
    def shaded(light: Light, vis) -> Light:
        """``light`` with each face's weight times its visibility."""
        w = vis.v if light.weight is None else np.asarray(light.weight) * vis.v
        return light._replace(weight=w)

    def _columns(self, u, light: Light, vis, faces, boundary):
        """``U``: ``dF/dc_f`` of the ``faces`` times ``w_f I (m . n_f)`` (n, k)."""
        m = self.model
        mn = m.face_normals(u, boundary)[faces] @ light.direction
        w = 1.0 if light.weight is None else np.asarray(light.weight)[faces]
        return m.photo_force(u, faces, boundary) @ sp.diags(light.intensity * w * mn)

    def _rows(self, vis, faces):
        """``V``: ``dv_f/du`` of the ``faces`` on the free unknowns (n, k), and the part on
        the clamped vertices ``(k, n_clamped, 3)`` as a list of (face, clamp row, gradient)."""
        m = self.model
        free = m.pattern.free
        verts = vis.vertices[faces]                     # (k, 9)
        grad = vis.gradient[faces]                      # (k, 9, 3)
        f_of = np.repeat(np.arange(len(faces)), 9)
        fv = free[verts.ravel()]
        ok = fv >= 0
        rows = (3 * fv[ok, None] + np.arange(3)).ravel()
        cols = np.repeat(f_of[ok], 3)
        vals = grad.reshape(-1, 3)[ok].ravel()
        V = sp.csc_matrix((vals, (rows, cols)), shape=(m.n_dofs, len(faces)))
        held = ~ok & (self._clamp_row[verts.ravel()] >= 0)
        return V, (f_of[held], self._clamp_row[verts.ravel()][held], grad.reshape(-1, 3)[held])

    def coupling(self, u, light: Light, vis, boundary=None):
        """The Jacobian's low-rank part ``(U, V)`` (module doc), dense (n, k), or None when no
        face is in the penumbra. ``light`` is the light before shading."""
        faces = vis.penumbra
        if not len(faces):
            return None
        U = self._columns(u, light, vis, faces, boundary)
        V, _ = self._rows(vis, faces)
        return np.asarray(U.toarray()), np.asarray(V.toarray())

    def factor_derivative(self, u, light: Light, vis, boundary=None):
        """The part of ``dc/du`` through the visibility, ``w_f I (m . n_f) dv_f/du`` (sparse
        (F, n)), ``light`` before shading."""
        m = self.model
        faces = vis.penumbra
        V, _ = self._rows(vis, faces)
        mn = m.face_normals(u, boundary)[faces] @ light.direction if len(faces) else np.empty(0)
        w = 1.0 if light.weight is None else np.asarray(light.weight)[faces]
        scaled = (V @ sp.diags(light.intensity * w * mn)).T.tocoo()
        return sp.csr_matrix((scaled.data, (faces[scaled.row], scaled.col)), shape=(len(m.triangles), m.n_dofs))

    def load(self, u, light: Light, vis, boundary, direction_rate, boundary_rate):
        """The load derivative's part through the shade (module doc): (n,), or None."""
        faces = vis.penumbra
        if not len(faces):
            return None
        rate = vis.direction_gradient[faces] @ np.asarray(direction_rate, float)
        if boundary_rate is not None:
            _, (f, row, g) = self._rows(vis, faces)
            np.add.at(rate, f, np.einsum("iq,iq->i", g, np.asarray(boundary_rate)[row]))
        if not np.any(rate):
            return None
        return self._columns(u, light, vis, faces, boundary) @ rate
