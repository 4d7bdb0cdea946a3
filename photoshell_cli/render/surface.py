"""The deformed surface of one step: an isometric view and a top view, like the paper's figures.

:class:`SurfaceFigure` builds the figure once (axes, fixed limits, colour
bar) and :meth:`SurfaceFigure.draw` puts one step into it, so a movie redraws
only the surface, the arrow and the title. Both panels have equal aspect
ratio. The colours are one value per triangle; the isometric view is lightly
shaded for relief (its colours are darker than the colour bar on faces turned
away from the viewer), the top view is not.

The top view is a 2D ``tripcolor`` of the projected triangles drawn lowest
first, which is what a camera looking down the -z axis sees and much faster
than a second 3D axes. The light arrow comes from the lamp toward the sheet
along the propagation direction m = (sin psi cos theta, sin psi sin theta,
-cos psi) (docs/guide/model.md); the top view shows its horizontal part.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .files import atomic_output, require_matplotlib
from ..output.reader import Run, WrittenStep
from .folder import FieldSpec, StepData, read_step

#: Percentiles that bound the colour range: per-triangle curvatures of the
#: mid-edge scheme scatter at the rim, and a few outliers would wash out the rest.
COLOUR_PERCENTILES = (1.0, 99.0)
#: Isometric camera: elevation arctan(1/sqrt 2), azimuth -45 degrees.
ISO_ELEVATION_DEG = math.degrees(math.atan(1.0 / math.sqrt(2.0)))
ISO_AZIMUTH_DEG = -45.0
#: Directors shorter than this in the plane of the picture (seen end-on) are not drawn.
END_ON_DIRECTOR = 1e-12
#: Direction the isometric view is shaded from, and how dark a face turned away gets.
SHADE_FROM = np.array([-1.0, -2.0, 3.0]) / math.sqrt(14.0)
SHADE_AMBIENT = 0.55
#: Light arrow length as a fraction of the sheet's largest in-plane extent.
ARROW_FRACTION = 0.45
#: At most about this many director segments per side of the top view.
DIRECTOR_GRID = 28
FIGSIZE = (12.0, 5.4)
DEFAULT_DPI = 120


# ---------------------------------------------------------------------- light
@dataclass(frozen=True)
class Light:
    intensity: float | None
    psi_deg: float
    theta_deg: float

    @classmethod
    def of(cls, entry: dict) -> Light | None:
        try:
            psi, theta = float(entry["psi"]), float(entry["theta"])
        except (KeyError, TypeError, ValueError):
            return None
        intensity = entry.get("intensity")
        return cls(float(intensity) if isinstance(intensity, (int, float)) else None, psi, theta)

    @property
    def direction(self) -> np.ndarray:
        """Propagation direction m (unit vector), from the lamp toward the sheet."""
        p, t = math.radians(self.psi_deg), math.radians(self.theta_deg)
        return np.array([math.sin(p) * math.cos(t), math.sin(p) * math.sin(t), -math.cos(p)])


@dataclass(frozen=True)
class Arrow:
    tail: np.ndarray  # (3,) the lamp
    tip: np.ndarray  # (3,) just above the sheet
    top_tail: np.ndarray | None  # (2,) horizontal part on the top view, None for light from straight above
    top_tip: np.ndarray | None


def light_arrow(points: np.ndarray, light: Light | None, size: float) -> Arrow | None:
    """The arrow from the lamp to the top of the sheet (``size``: the sheet's in-plane extent)."""
    if light is None:
        return None
    m = light.direction
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre = 0.5 * (lo + hi)
    length = ARROW_FRACTION * size
    tip = np.array([centre[0], centre[1], hi[2] + 0.08 * length])
    tail = tip - length * m
    horizontal = math.hypot(m[0], m[1])
    if horizontal < math.sin(math.radians(0.5)):
        return Arrow(tail, tip, None, None)
    u = m[:2] / horizontal
    reach = float(np.max(np.hypot(points[:, 0] - centre[0], points[:, 1] - centre[1])))
    top_tip = centre[:2] - u * 1.04 * reach
    return Arrow(tail, tip, top_tip - u * length * horizontal, top_tip)


# ---------------------------------------------------------------------- fixed frame
@dataclass(frozen=True)
class Frame:
    """Axis limits of both panels: (lo, hi) in 3D, (lo, hi) in the top view."""

    lo: np.ndarray
    hi: np.ndarray
    top_lo: np.ndarray
    top_hi: np.ndarray

    @classmethod
    def around(cls, boxes: list[tuple[np.ndarray, np.ndarray]], arrows: list[Arrow | None]) -> Frame:
        lo = np.min([b[0] for b in boxes], axis=0)
        hi = np.max([b[1] for b in boxes], axis=0)
        top_lo, top_hi = lo[:2].copy(), hi[:2].copy()
        for a in arrows:
            if a is None:
                continue
            lo, hi = np.minimum(lo, np.minimum(a.tail, a.tip)), np.maximum(hi, np.maximum(a.tail, a.tip))
            if a.top_tail is not None:
                top_lo = np.minimum(top_lo, np.minimum(a.top_tail, a.top_tip))
                top_hi = np.maximum(top_hi, np.maximum(a.top_tail, a.top_tip))
        span = float(np.max(hi - lo)) or 1.0
        pad = 0.03 * span
        return cls(lo - pad, hi + pad, top_lo - pad, top_hi + pad)


@dataclass(frozen=True)
class ColourRange:
    vmin: float
    vmax: float
    cmap: str
    extend: str  # what the colour bar's ends show: "neither", "min", "max", "both"

    @classmethod
    def of(cls, spec: FieldSpec, stats: list[tuple[float, float, float, float]]) -> ColourRange:
        """One range for every frame from each frame's :func:`colour_stats`, widened over the frames.

        A range that straddles zero is made symmetric with a diverging map;
        the director's angle uses a cyclic map over [0, 180).
        """
        if spec.cyclic:
            return cls(0.0, 180.0, "twilight", "neither")
        lo = min(s[0] for s in stats)
        hi = max(s[1] for s in stats)
        data_lo = min(s[2] for s in stats)
        data_hi = max(s[3] for s in stats)
        cmap = "viridis"
        if lo < 0.0 < hi:
            lo, hi, cmap = -max(-lo, hi), max(-lo, hi), "RdBu_r"
        if not hi > lo:
            pad = 0.01 * abs(lo) if lo != 0.0 else 1.0
            lo, hi = lo - pad, hi + pad
        extend = {(False, False): "neither", (True, False): "min", (False, True): "max",
                  (True, True): "both"}[(data_lo < lo, data_hi > hi)]
        return cls(lo, hi, cmap, extend)


def colour_stats(values: np.ndarray) -> tuple[float, float, float, float]:
    """(low percentile, high percentile, min, max) of one frame's values."""
    p_lo, p_hi = np.percentile(values, COLOUR_PERCENTILES)
    return float(p_lo), float(p_hi), float(values.min()), float(values.max())


def sheet_size(points: np.ndarray) -> float:
    """Largest in-plane extent of a configuration (sets the arrow length)."""
    return float(np.max(np.ptp(points[:, :2], axis=0))) or 1.0


# ---------------------------------------------------------------------- the figure
class SurfaceFigure:
    """Two panels (isometric, top view) with fixed limits and colour range; :meth:`draw` one step."""

    def __init__(self, spec: FieldSpec, frame: Frame, colours: ColourRange, *, dpi: int = DEFAULT_DPI):
        require_matplotlib()
        import matplotlib.pyplot as plt
        from matplotlib import colormaps
        from matplotlib.cm import ScalarMappable
        from matplotlib.colors import Normalize
        from mpl_toolkits.axes_grid1 import make_axes_locatable

        self.spec = spec
        self.frame = frame
        self.cmap = colormaps[colours.cmap]
        self.norm = Normalize(colours.vmin, colours.vmax, clip=False)
        self.fig = plt.figure(figsize=FIGSIZE, dpi=dpi)
        grid = self.fig.add_gridspec(1, 2, width_ratios=[1.1, 1.0], wspace=0.2,
                                     left=0.0, right=0.9, bottom=0.08, top=0.88)
        # Artists in the order drawn (the lamp's arrow over the surface), not by mean depth.
        self.iso = self.fig.add_subplot(grid[0, 0], projection="3d", proj_type="ortho",
                                        computed_zorder=False)
        self.top = self.fig.add_subplot(grid[0, 1])
        # A colour bar beside the top view's box as drawn (equal aspect), not its grid cell.
        cax = make_axes_locatable(self.top).append_axes("right", size="4%", pad=0.12)

        setup_iso(self.iso, frame, "isometric view (z up)")
        setup_top(self.top, frame.top_lo, frame.top_hi, "top view (from +z)")

        bar = self.fig.colorbar(ScalarMappable(self.norm, self.cmap), cax=cax, extend=colours.extend)
        bar.set_label(spec.label)
        self._artists: list = []

    def draw(self, data: StepData, light: Light | None, arrow: Arrow | None) -> None:
        """Replace the surface, the arrow and the title by those of ``data``."""
        for artist in self._artists:
            artist.remove()
        p, tri = data.points, data.triangles
        self._artists = [shaded_surface(self.iso, p, tri, self.cmap(self.norm(data.values))),
                         top_surface(self.top, p, tri, data.values, self.cmap, self.norm)]
        if data.director is not None:
            self._artists.append(director_lines(self.top, p, tri, data.director))

        if arrow is not None:
            d = arrow.tip - arrow.tail
            self._artists.append(self.iso.quiver(*arrow.tail, *d, color="darkorange", linewidth=2.0,
                                                 arrow_length_ratio=0.18))
            self._artists.append(self.iso.scatter(*arrow.tail, marker="*", s=160, color="gold",
                                                  edgecolors="k", linewidths=0.5, depthshade=False))
            self._artists.append(self.iso.text(*arrow.tail, "  lamp", fontsize=8))
            if arrow.top_tail is not None:
                self._artists.append(self.top.annotate(
                    "", xy=tuple(arrow.top_tip), xytext=tuple(arrow.top_tail),
                    arrowprops={"arrowstyle": "-|>", "color": "darkorange", "lw": 2.0}))
        self._artists.append(self.fig.suptitle(_title(data.step, light), fontsize=12))

    def save(self, target, **kwargs) -> None:
        self.fig.savefig(target, dpi=self.fig.dpi, **kwargs)

    def close(self) -> None:
        import matplotlib.pyplot as plt

        plt.close(self.fig)


# ---------------------------------------------------------------------- the pieces
# Each panel of a picture is made of these; the design's picture (render/design.py) uses them too.
def setup_iso(ax, frame: Frame, title: str) -> None:
    """The isometric camera on the 3D axes ``ax``, its limits and equal aspect from ``frame``."""
    ax.view_init(elev=ISO_ELEVATION_DEG, azim=ISO_AZIMUTH_DEG)
    ax.set_xlim(frame.lo[0], frame.hi[0])
    ax.set_ylim(frame.lo[1], frame.hi[1])
    ax.set_zlim(frame.lo[2], frame.hi[2])
    ax.set_box_aspect(tuple(frame.hi - frame.lo), zoom=1.1)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_title(title, fontsize=10)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.pane.set_alpha(0.15)


def setup_top(ax, lo: np.ndarray, hi: np.ndarray, title: str) -> None:
    """A top view on the 2D axes ``ax``: limits ``lo``..``hi`` (x, y), equal aspect."""
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_title(title, fontsize=10)


def shaded_surface(ax, points: np.ndarray, triangles: np.ndarray, rgba: np.ndarray):
    """The triangles in the colours ``rgba`` (F, 4) on the 3D axes ``ax``, each darkened by
    how far it turns away from SHADE_FROM (relief); returns the artist."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    corners = points[triangles]  # (F, 3, 3)
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    shade = SHADE_AMBIENT + (1.0 - SHADE_AMBIENT) * np.abs(normals @ SHADE_FROM)
    shaded = np.array(rgba, dtype=np.float64)
    shaded[:, :3] *= shade[:, None]
    surface = Poly3DCollection(corners, facecolors=shaded, edgecolors="none", linewidths=0.0,
                               antialiaseds=False)
    ax.add_collection3d(surface)
    return surface


def top_surface(ax, points: np.ndarray, triangles: np.ndarray, values: np.ndarray, cmap, norm):
    """The triangles seen from +z on the 2D axes ``ax``, one colour per value, drawn lowest
    first (what a camera looking down sees where the sheet overlaps itself); returns the artist."""
    order = np.argsort(points[triangles][:, :, 2].mean(axis=1), kind="stable")  # lowest first
    return ax.tripcolor(points[:, 0], points[:, 1], triangles[order], facecolors=values[order],
                        cmap=cmap, norm=norm, shading="flat", edgecolors="none", antialiased=False)


def director_lines(ax, points: np.ndarray, triangles: np.ndarray, director: np.ndarray):
    """The director (F, 3) as short black segments on the top view ``ax`` (at most one per
    cell of a DIRECTOR_GRID square grid); returns the artist."""
    from matplotlib.collections import LineCollection

    lines = LineCollection(_director_segments(points, triangles, director), colors="k", linewidths=0.8)
    ax.add_collection(lines)
    return lines


def _director_segments(points, triangles, director) -> np.ndarray:
    """Short segments along the director's in-plane part at about DIRECTOR_GRID^2 centroids."""
    c = points[triangles].mean(axis=1)
    lo, hi = c[:, :2].min(axis=0), c[:, :2].max(axis=0)
    cell = float(np.max(hi - lo)) / DIRECTOR_GRID or 1.0
    bins = np.floor((c[:, :2] - lo) / cell).astype(np.int64)
    _, first = np.unique(bins[:, 0] * (DIRECTOR_GRID + 2) + bins[:, 1], return_index=True)
    d = director[first, :2]
    norm = np.linalg.norm(d, axis=1)
    keep = norm > END_ON_DIRECTOR
    d = 0.4 * cell * d[keep] / norm[keep, None]
    mid = c[first[keep], :2]
    return np.stack([mid - d, mid + d], axis=1)


def _title(step: WrittenStep, light: Light | None) -> str:
    parts = [f"step {step.index}", f"t = {step.time:.4g}"]
    if light is not None:
        if light.intensity is not None:
            parts.append(f"I = {light.intensity:.4g}")
        parts += [f"psi = {light.psi_deg:g}°", f"theta = {light.theta_deg:g}°"]
    extra = []
    if step.entry.get("branch") == "secondary":
        extra.append("secondary branch")
    if step.entry.get("stable") is False:
        extra.append("unstable")
    return "    ".join(parts) + (f"    ({', '.join(extra)})" if extra else "")


# ---------------------------------------------------------------------- one picture
def render_step(run: Run, step: WrittenStep, spec: FieldSpec, out, *, dpi: int = DEFAULT_DPI):
    """Write a PNG of ``step`` coloured by ``spec`` to ``out`` (atomically); return its path."""
    data = read_step(run, step, spec)
    light = Light.of(step.entry)
    arrow = light_arrow(data.points, light, sheet_size(data.points))
    frame = Frame.around([(data.points.min(axis=0), data.points.max(axis=0))], [arrow])
    fig = SurfaceFigure(spec, frame, ColourRange.of(spec, [colour_stats(data.values)]), dpi=dpi)
    try:
        fig.draw(data, light, arrow)
        with atomic_output(out) as tmp:
            fig.save(tmp, format="png")
    finally:
        fig.close()
    return out
