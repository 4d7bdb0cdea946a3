"""The load path from ``summary.json`` alone: rim height, mean principal curvatures, smallest eigenvalues.

Keys are read defensively: a panel is drawn only for a quantity some step has
(``rim_height``, ``mean_principal_curvatures``, ``smallest_eigenvalues``), a
step without it (or with ``null``) leaves a gap, and malformed values are
skipped. Unstable steps (``stable: false``) are marked with red crosses,
steps on the ``secondary`` branch are shaded, and each entry of the top-level
``bifurcations`` list is a vertical dashed line labelled with its ``kind``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import OutputError
from .files import atomic_output, require_matplotlib
from ..output.layout import SUMMARY
from ..output.reader import Run

VERSUS = ("auto", "intensity", "time")
FIGSIZE_PER_PANEL = (7.5, 2.6)
DEFAULT_DPI = 120
#: The eigenvalue panel is linear within this fraction of its largest |value|, logarithmic outside.
SYMLOG_DECADES = 1e-3


def _number(x) -> float:
    """``x`` as a finite float, or NaN (a gap in the plot) when it is missing or malformed."""
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        return math.nan
    return float(x)


def _column(steps: list[dict], key: str) -> np.ndarray:
    return np.array([_number(s.get(key)) for s in steps])


def _columns(steps: list[dict], key: str) -> np.ndarray:
    """A list-valued key as an (n_steps, width) array padded with NaN."""
    rows = [s.get(key) if isinstance(s.get(key), (list, tuple)) else [] for s in steps]
    width = max((len(r) for r in rows), default=0)
    out = np.full((len(steps), width), np.nan)
    for i, r in enumerate(rows):
        out[i, : len(r)] = [_number(v) for v in r]
    return out


def choose_versus(steps: list[dict], versus: str) -> str:
    """``intensity`` when it is given and never decreases (so it labels the states), else
    ``time``; always ``time`` for a kinetic run (its steps' ``path`` is ``time``: the state
    moves at constant light)."""
    if versus not in VERSUS:
        raise OutputError(f"--versus must be one of {', '.join(VERSUS)}, got {versus!r}")
    if versus != "auto":
        return versus
    if any(s.get("path") == "time" for s in steps):
        return "time"
    intensity = _column(steps, "intensity")
    if np.all(np.isfinite(intensity)) and np.all(np.diff(intensity) >= 0) and np.ptp(intensity) > 0:
        return "intensity"
    return "time"


def render_path(run: Run, out, *, versus: str = "auto", dpi: int = DEFAULT_DPI) -> Path:
    """Write the path plot of ``run``'s summary to ``out`` (atomically); return its path."""
    require_matplotlib()
    import matplotlib.pyplot as plt

    out = Path(out)
    steps = sorted(run.steps, key=lambda s: _number(s.get("index")))
    xkey = choose_versus(steps, versus)
    x = _column(steps, xkey)
    if not np.any(np.isfinite(x)):
        raise OutputError(f"{run.dir / SUMMARY}: no step has a numeric {xkey!r}; try --versus "
                          f"{'time' if xkey == 'intensity' else 'intensity'}")

    panels = []  # (y label, [(series label, values)], symlog)
    rim = _column(steps, "rim_height")
    if np.any(np.isfinite(rim)):
        panels.append(("rim height", [("rim height", rim)], False))
    k = _columns(steps, "mean_principal_curvatures")
    if k.shape[1] and np.any(np.isfinite(k)):
        names = ["larger (k1)", "smaller (k2)"]
        panels.append(("mean principal\ncurvatures",
                       [(names[j] if j < 2 else f"k{j + 1}", k[:, j]) for j in range(k.shape[1])], False))
    eig = _columns(steps, "smallest_eigenvalues")
    if eig.shape[1] and np.any(np.isfinite(eig)):
        panels.append(("smallest\neigenvalues",
                       [(rf"$\lambda_{{{j + 1}}}$", eig[:, j]) for j in range(eig.shape[1])], True))
    if not panels:
        raise OutputError(f"{run.dir / SUMMARY}: no step has rim_height, mean_principal_curvatures "
                          "or smallest_eigenvalues; nothing to plot")

    unstable = np.array([s.get("stable") is False for s in steps])
    secondary = np.array([s.get("branch") == "secondary" for s in steps])
    bifurcations = [b for b in run.summary.get("bifurcations") or [] if isinstance(b, dict)]

    w, h = FIGSIZE_PER_PANEL
    fig, axes = plt.subplots(len(panels), 1, figsize=(w, 0.9 + h * len(panels)), sharex=True,
                             squeeze=False, dpi=dpi)
    try:
        for ax, (ylabel, series, symlog) in zip(axes[:, 0], panels):
            for label, y in series:
                ok = np.isfinite(x) & np.isfinite(y)
                ax.plot(x, y, ".-", ms=4, lw=1.2, label=label)  # NaN (a step without it) is a gap
                bad = ok & unstable
                if bad.any():
                    ax.plot(x[bad], y[bad], "x", color="red", ms=6, mew=1.5,
                            label="unstable" if label == series[0][0] else None)
            if symlog:
                vals = np.abs(np.concatenate([y[np.isfinite(y)] for _, y in series]))
                top = float(vals.max()) if vals.size else 0.0
                ax.set_yscale("symlog", linthresh=SYMLOG_DECADES * top if top > 0 else 1.0)
                ax.axhline(0.0, color="k", lw=0.6)
            _shade_secondary(ax, x, secondary)
            _mark_bifurcations(ax, bifurcations, xkey, label_them=ax is axes[0, 0])
            ax.set_ylabel(ylabel)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8, loc="best")
        axes[-1, 0].set_xlabel(xkey)
        case = run.summary.get("case_file")
        name = Path(case).stem if isinstance(case, str) else run.dir.name
        status = run.summary.get("status")
        fig.suptitle(f"{name}: load path ({len(steps)} steps" + (f", {status})" if status else ")"))
        fig.tight_layout()
        with atomic_output(out) as tmp:
            fig.savefig(tmp, format="png")
    finally:
        plt.close(fig)
    return out


def _shade_secondary(ax, x, secondary) -> None:
    """Shade each run of consecutive secondary-branch steps (labelled once)."""
    labelled = False
    i = 0
    while i < len(x):
        if not secondary[i]:
            i += 1
            continue
        j = i
        while j + 1 < len(x) and secondary[j + 1]:
            j += 1
        lo, hi = x[max(i - 1, 0)], x[j]
        if np.isfinite(lo) and np.isfinite(hi):
            ax.axvspan(lo, hi, color="0.85", zorder=0, label=None if labelled else "secondary branch")
            labelled = True
        i = j + 1


def _mark_bifurcations(ax, bifurcations, xkey, *, label_them: bool) -> None:
    for b in bifurcations:
        xb = _number(b.get(xkey))
        if math.isnan(xb):
            continue
        ax.axvline(xb, color="k", ls="--", lw=0.9)
        if label_them:
            kind = b.get("kind")
            ax.annotate(str(kind) if kind else "bifurcation", xy=(xb, 1.0),
                        xycoords=("data", "axes fraction"), xytext=(2, 2), textcoords="offset points",
                        fontsize=8, va="bottom")
