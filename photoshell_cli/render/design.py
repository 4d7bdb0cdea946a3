"""One picture of a design folder: what was designed, what it made, and how the optimiser got there.

The top row shows one iteration (the best by default): each designed field per face on the
flat reference sheet seen from +z (the director's angle from x on a cyclic map, with the
director as short segments, since angles a half turn apart are one director; the light's
weight in grey from 0, no light, to 1), then the iteration's shape in the isometric view of
:mod:`.surface`. With a shape term the shape is coloured by each vertex's distance to the
term's target ``x*`` (a triangle's colour the mean of its vertices'), and the target is drawn
over it as a wireframe (points on a large mesh); a design of observables only colours the
shape by its height above the reference sheet. The bottom row is the objective (and its
terms, when there are several) against the iteration on a log scale.

The folder is read through :class:`~photoshell_cli.output.design_reader.Design`; the panels are
drawn with the pieces of :mod:`.surface`.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from ..errors import OutputError
from ..output.design_reader import Design, Iterate, is_term
from ..output.layout import DESIGN, RUNNING
from .files import atomic_output, require_matplotlib
from .surface import (
    COLOUR_PERCENTILES,
    DEFAULT_DPI,
    Frame,
    director_lines,
    setup_iso,
    setup_top,
    shaded_surface,
    top_surface,
)

#: The picture's size in inches: 1560 x 960 pixels at the default 120 dpi.
FIGSIZE = (13.0, 8.0)
#: The designed fields, in the order drawn: (cell field of iterates.xdmf, colour bar label).
FIELDS = (("director_angle_deg", "director angle from x (deg)"), ("light_weight", "light weight"),
          ("photo_curvature", "photo-curvature at the run's end"))
#: A target with more edges than this is drawn as points, at most this many.
WIREFRAME_EDGES = 4000
TARGET_POINTS = 2000
#: The shape panel's height at least this fraction of its width (:func:`z_exaggeration`).
MIN_HEIGHT = 0.25
#: The shape panel's z limits: the shapes' height padded by this fraction of it.
Z_PAD = 0.05
#: How much of design.json's stop reason the title shows.
REASON_CHARS = 80


def open_design(directory) -> Design:
    """The design folder ``directory`` with something to draw: ended, with an iteration;
    else a one-line OutputError naming the folder and its status."""
    design = Design(directory)
    if design.status == RUNNING:
        raise OutputError(f"{design.dir}: the design is still running ({DESIGN} status {RUNNING!r}); "
                          "draw it once it has ended")
    if not design.iterations:
        raise OutputError(f"{design.dir}: the design has no iteration ({DESIGN} status {design.status!r}); "
                          "nothing to draw")
    return design


def render_design(design: Design, out, *, iteration: int | None = None, dpi: int = DEFAULT_DPI) -> Path:
    """Write the PNG of ``design`` at ``iteration`` (default: the best) to ``out``
    (atomically); return its path."""
    require_matplotlib()
    import matplotlib.pyplot as plt

    it = design.iterate(iteration)
    fields = [(name, label) for name, label in FIELDS if name in it.fields]
    fig = plt.figure(figsize=FIGSIZE, dpi=dpi)
    try:
        grid = fig.add_gridspec(2, len(fields) + 1, width_ratios=[1.0] * len(fields) + [1.5],
                                height_ratios=[2.4, 1.0], left=0.06, right=0.96, bottom=0.07,
                                top=0.86, wspace=0.45, hspace=0.25)
        for column, (name, label) in enumerate(fields):
            _field_panel(fig, fig.add_subplot(grid[0, column]), it, name, label)
        _shape_panel(fig, fig.add_subplot(grid[0, -1], projection="3d", proj_type="ortho",
                                          computed_zorder=False), design, it)
        _objective_panel(fig.add_subplot(grid[1, :]), design, it.index)
        fig.suptitle(_title(design), fontsize=12, y=0.985)
        with atomic_output(out) as tmp:
            fig.savefig(tmp, dpi=fig.dpi, format="png")
    finally:
        plt.close(fig)
    return Path(out)


# ---------------------------------------------------------------------- the designed fields
def _field_panel(fig, ax, it: Iterate, name: str, label: str) -> None:
    """One designed field per face on the reference sheet seen from +z, with its colour bar."""
    from matplotlib import colormaps
    from matplotlib.colors import Normalize

    values = np.asarray(it.fields[name], np.float64)
    ref, tri = it.reference, it.triangles
    if name == "director_angle_deg":
        values = values % 180.0
        cmap, norm = colormaps["twilight"], Normalize(0.0, 180.0)
    elif name == "light_weight":
        cmap, norm = colormaps["gray"], Normalize(0.0, 1.0)
    else:   # a kinetic design's photo-curvature: signed, about 0
        top = float(np.max(np.abs(values))) or 1.0
        cmap, norm = colormaps["RdBu_r"], Normalize(-top, top)
    lo, hi = ref[:, :2].min(axis=0), ref[:, :2].max(axis=0)
    pad = 0.03 * float(np.max(hi - lo) or 1.0)
    setup_top(ax, lo - pad, hi + pad, f"{name.replace('_deg', '')} (reference sheet)")
    top_surface(ax, ref, tri, values, cmap, norm)
    if name == "director_angle_deg":
        angle = np.radians(values)
        director_lines(ax, ref, tri, np.stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)], axis=1))
    _outline(ax, ref, tri)
    _colour_bar(fig, ax, cmap, norm, label)


def _outline(ax, points: np.ndarray, triangles: np.ndarray) -> None:
    """The sheet's boundary (the edges of one triangle only) as a thin line, so a field's
    colours near white or black still show where the sheet ends."""
    from matplotlib.collections import LineCollection

    edges = np.sort(triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    ax.add_collection(LineCollection(points[unique[counts == 1]][:, :, :2], colors="0.3", linewidths=0.6))


def _colour_bar(fig, ax, cmap, norm, label: str) -> None:
    from matplotlib.cm import ScalarMappable
    from mpl_toolkits.axes_grid1 import make_axes_locatable

    cax = make_axes_locatable(ax).append_axes("right", size="5%", pad=0.08)
    fig.colorbar(ScalarMappable(norm, cmap), cax=cax).set_label(label)


# ---------------------------------------------------------------------- the shape
def _shape_panel(fig, ax, design: Design, it: Iterate) -> None:
    """The iteration's shape in the isometric view, against the first shape term's target."""
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.ticker import MaxNLocator

    targets = design.targets()
    target = next(iter(targets.values()), None)
    p, tri = it.points, it.triangles
    if target is not None:
        values = np.linalg.norm(p - target, axis=1)[tri].mean(axis=1)
        top = float(np.percentile(values, COLOUR_PERCENTILES[1]))
        cmap, norm = colormaps["viridis"], Normalize(0.0, top if top > 0 else 1.0)
        label = "distance to the target |x - x*| (vertex mean)"
        boxes = [(p.min(axis=0), p.max(axis=0)), (target.min(axis=0), target.max(axis=0))]
    else:
        values = (p[:, 2] - it.reference[:, 2])[tri].mean(axis=1)
        reach = float(np.max(np.abs(values))) or 1.0
        cmap, norm = colormaps["RdBu_r"], Normalize(-reach, reach)
        label = "height above the reference sheet (vertex mean)"
        boxes = [(p.min(axis=0), p.max(axis=0))]
    frame = _shape_frame(boxes)
    stretch = z_exaggeration(frame)
    setup_iso(ax, frame, _shape_title(design, it, target is not None, stretch))
    span = frame.hi - frame.lo
    ax.set_box_aspect((span[0], span[1], stretch * span[2]), zoom=1.1)
    ax.zaxis.set_major_locator(MaxNLocator(3))
    ax.tick_params(axis="z", labelsize=7)
    shaded_surface(ax, p, tri, cmap(norm(values)))
    if target is not None:
        _target(ax, target, tri)
    fig.colorbar(ScalarMappable(norm, cmap), ax=ax, shrink=0.7, pad=0.12).set_label(label)


def _shape_frame(boxes) -> Frame:
    """:meth:`Frame.around` the boxes, its z limits padded by a fraction of the boxes' height
    rather than of their width, so a shallow shape fills the panel once z is stretched."""
    frame = Frame.around(boxes, [])
    lo = min(float(b[0][2]) for b in boxes)
    hi = max(float(b[1][2]) for b in boxes)
    if not hi > lo:
        return frame
    pad = Z_PAD * (hi - lo)
    return dataclasses.replace(frame, lo=np.array([*frame.lo[:2], lo - pad]), hi=np.array([*frame.hi[:2], hi + pad]))


def z_exaggeration(frame: Frame) -> float:
    """How much the shape panel stretches z: 1 when the frame's height is at least
    MIN_HEIGHT of its width, else the largest of 2, 5, 10, 20, ... that keeps it below it
    (a design's shapes are often shallow: a saddle of 0.025 on a disc of radius 1 looks flat)."""
    span = frame.hi - frame.lo
    height, width = float(span[2]), float(max(span[0], span[1]))
    if not height > 0 or height >= MIN_HEIGHT * width:
        return 1.0
    ratio = MIN_HEIGHT * width / height
    decade = 10.0 ** np.floor(np.log10(ratio))
    return float(max(m * decade for m in (1.0, 2.0, 5.0) if m * decade <= ratio))


def _target(ax, target: np.ndarray, triangles: np.ndarray) -> None:
    """The target over the shape: its mesh's edges, or a subset of its vertices when the
    edges would be too many to tell apart."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    edges = np.unique(np.sort(triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
    if len(edges) <= WIREFRAME_EDGES:
        ax.add_collection3d(Line3DCollection(target[edges], colors="k", linewidths=0.5, alpha=0.6))
        return
    step = int(np.ceil(len(target) / TARGET_POINTS))
    shown = target[::step]
    ax.scatter(shown[:, 0], shown[:, 1], shown[:, 2], s=1.5, c="k", alpha=0.5, depthshade=False)


def _shape_title(design: Design, it: Iterate, with_target: bool, stretch: float) -> str:
    """The iteration, its objective and what each term measured there (and z's stretch)."""
    head = f"iteration {it.index}{' (the best)' if it.index == design.best else ''}: objective {it.objective:.4g}"
    parts = it.entry.get("parts") or {}
    terms = []
    for term in design.terms:
        name = str(term.get("label", ""))
        if term.get("kind") == "observable" and f"{name}_value" in parts:
            aim = term.get("value")
            terms.append(f"{name} = {parts[f'{name}_value']:.4g}"
                         + (f" (aim {aim:.4g})" if isinstance(aim, (int, float)) else ""))
        elif name in parts:
            rms = parts.get(f"{name}_rms_deg")
            terms.append(f"{name} {parts[name]:.3g}" + ("" if rms is None else f" (rms {rms:.3g} deg)"))
    if with_target:
        terms.append("the target x* in black")
    if stretch != 1.0:
        terms.append(f"z stretched {stretch:g}x")
    return head + ("\n" + ", ".join(terms) if terms else "")


# ---------------------------------------------------------------------- the objective
def _objective_panel(ax, design: Design, chosen: int) -> None:
    """The objective (and each term, with more than one part) against the iteration, log scale."""
    from matplotlib.ticker import MaxNLocator

    values = design.objectives()
    k = np.arange(len(values))
    ax.plot(k, values, "o-", color="k", markersize=3.5, linewidth=1.4, label="objective")
    parts = {name: v for name, v in design.parts().items() if is_term(name)}
    if len(parts) > 1:
        for name, v in parts.items():
            ax.plot(k, v, "-", linewidth=1.0, alpha=0.8, label=name)
    ax.plot([chosen], [values[chosen]], "o", color="crimson", markersize=8, fillstyle="none",
            markeredgewidth=1.6, label=f"iteration {chosen}")
    if np.any(values > 0):
        ax.set_yscale("log")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("iteration")
    ax.set_ylabel("objective")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8, loc="best")


def _title(design: Design) -> str:
    reason = str(design.record.get("stop_reason", ""))
    if len(reason) > REASON_CHARS:
        reason = reason[: REASON_CHARS - 3] + "..."
    n = len(design.iterations)
    return f"design {design.dir.resolve().name}: {design.status}, {n} iteration{'s' if n != 1 else ''}" + \
        (f"; {reason}" if reason else "")
