"""The +1 azimuthal defect against the isotropic disc: in which measure is it "less curved"?

    photoshell run cases/azimuthal_defect.toml -o results/scenes/paper/azimuthal_defect
    photoshell run cases/flat_normal.toml -o results/scenes/paper/flat_normal
    python -m studies.azimuthal_defect          # the two folders above (studies/scenes.py --paper's)

The paper (section 4.1): at I = 2 the defect's cylinder is less curved than the
isotropic disc's at I = 1. For a +1 defect kappa0 = e_phi e_phi - 1/2 e_r e_r is a
saddle in polar coordinates: +I along the rings, -I/2 along the radii. Along the line
across the cylinder's axis the rings run along the axis near the centre and across it
far out, so the cross-section should be curved near the axis line and flatter (or
reversed) toward the rim. This script compares, for the defect at I = 1 and I = 2 and
the disc at I = 1:

* the cross-section across the axis (the vertices within 0.05 of the line through the
  centre perpendicular to the axis): height against distance from the axis line;
* the vertex mean curvature along the same line (the point field ``mean_curvature``),
  and its mean over the inner and the outer half;
* the rim height (mean z of the boundary vertices minus that of the clamped ones) and
  the largest rim height, and the mean principal curvatures of summary.json.

Writes the ``azimuthal_defect_comparison`` block of docs/report/scenes.md and
docs/report/img/azimuthal_defect_sections.png.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

import numpy as np

from studies import lab as C

ROOT = C.ROOT
DEFECT = ROOT / "results" / "scenes" / "paper" / "azimuthal_defect"
DISC = ROOT / "results" / "scenes" / "paper" / "flat_normal"
PAGE = C.REPORT / "scenes.md"
PICTURE = C.REPORT / "img" / "azimuthal_defect_sections.png"
#: Half-width (in L) of the band of vertices that makes a cross-section.
BAND = 0.05


def state(folder: Path, intensity: float) -> dict:
    """The written step at ``intensity`` and its summary entry."""
    from photoshell_cli.mesh.quality import boundary_edges
    from photoshell_cli.output.reader import read_series

    s = C.read_summary(folder)
    if s is None:
        raise SystemExit(f"{C.rel(folder)}: no summary.json (run the case first; see the module doc)")
    entries = [e for e in s["steps"] if e.get("written")]
    entry = min(entries, key=lambda e: abs(e["intensity"] - intensity))
    if abs(entry["intensity"] - intensity) > 1e-9:
        raise SystemExit(f"{C.rel(folder)}: no written step at I = {intensity:g}")
    g = next(g for g in read_series(folder) if abs(g["time"] - entry["path_time"]) < 1e-9)
    X = g["points"] - g["point_data"]["displacement"]
    rim = np.unique(boundary_edges(g["triangles"]))
    fixed = np.asarray(g["point_data"]["fixed"]).ravel().astype(bool)
    z = g["points"][:, 2] - g["points"][fixed, 2].mean()
    axis = math.radians(entry["axis_direction_deg"])
    across = -math.sin(axis) * X[:, 0] + math.cos(axis) * X[:, 1]
    along = math.cos(axis) * X[:, 0] + math.sin(axis) * X[:, 1]
    H = np.asarray(g["point_data"]["mean_curvature"]).ravel()
    band = np.abs(along) < BAND
    order = np.argsort(across[band])
    s_ = across[band][order]
    inner = np.abs(s_) < 0.5
    return {"intensity": entry["intensity"], "k": entry["mean_principal_curvatures"],
            "axis_deg": entry["axis_direction_deg"], "rim_mean": float(z[rim].mean()),
            "rim_max": float(z[rim].max()), "section_s": s_, "section_z": z[band][order],
            "section_H": H[band][order], "H_inner": float(H[band][order][inner].mean()),
            "H_outer": float(H[band][order][~inner].mean()),
            "H_centre": float(H[band][order][np.abs(s_) < 0.1].mean()),
            "H_edge": float(H[band][order][np.abs(s_) > 0.9].mean()),
            "digest": s["environment"].get("source_digest"), "vertices": s["mesh"]["vertices"]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--defect", type=Path, default=DEFECT)
    ap.add_argument("--disc", type=Path, default=DISC)
    ap.add_argument("--page", type=Path, default=PAGE)
    ap.add_argument("--picture", type=Path, default=PICTURE)
    args = ap.parse_args(argv)
    rows = [("defect, I = 1", state(args.defect, 1.0)), ("defect, I = 2", state(args.defect, 2.0)),
            ("isotropic disc, I = 1", state(args.disc, 1.0))]

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.8))
    for (label, r), colour in zip(rows, ("C1", "C3", "C0")):
        a1.plot(r["section_s"], r["section_z"], ".", ms=3, color=colour, label=label)
        a2.plot(r["section_s"], r["section_H"], ".", ms=3, color=colour, label=label)
    a1.set_xlabel("distance from the axis line (L)")
    a1.set_ylabel("height above the clamp (L)")
    a1.set_title("cross-section across the axis")
    a2.set_xlabel("distance from the axis line (L)")
    a2.set_ylabel("vertex mean curvature (1/L)")
    a2.set_title("mean curvature along the same line")
    a2.axhline(0.0, color="grey", lw=0.6)
    a1.legend(fontsize=8)
    fig.tight_layout()
    args.picture.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.picture, dpi=110)

    d1, d2, iso = (r for _, r in rows)
    lines = [f"Measured by `python -m studies.azimuthal_defect` on the runs of `cases/azimuthal_defect.toml` "
             f"and `cases/flat_normal.toml` ({d2['vertices']} vertices, source digest "
             + ", ".join(sorted({f'`{r["digest"]}`' for _, r in rows})) + f"; machine-independent numbers).", "",
             f"![cross-sections]({Path(os.path.relpath(args.picture.resolve(), args.page.resolve().parent)).as_posix()})", "",
             "| state | k1, k2 (area means) | H at the axis line (abs(s) < 0.1) | H, inner half | H, outer half | "
             "H at the rim (abs(s) > 0.9) | rim height, mean / largest |",
             "|---|---|---|---|---|---|---|"]
    for label, r in rows:
        lines.append(f"| {label} | {r['k'][0]:.4f}, {r['k'][1]:.4f} | {r['H_centre']:.4f} | {r['H_inner']:.4f} | "
                     f"{r['H_outer']:.4f} | {r['H_edge']:.4f} | {r['rim_mean']:.4f} / {r['rim_max']:.4f} |")
    less = [name for name, a, b in (("the area-mean k1", d2["k"][0], iso["k"][0]),
                                    ("the curvature at the axis line", d2["H_centre"], iso["H_centre"]),
                                    ("the curvature of the outer half", d2["H_outer"], iso["H_outer"]),
                                    ("the mean rim height", d2["rim_mean"], iso["rim_mean"]),
                                    ("the largest rim height", d2["rim_max"], iso["rim_max"])) if a < b]
    lines += ["", "The defect at I = 2 is less curved than the isotropic disc at I = 1 in "
              + (", ".join(less) if less else "none of these measures") + "."]
    C.splice(args.page, "azimuthal_defect_comparison", "\n".join(lines), "studies/azimuthal_defect.py")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
