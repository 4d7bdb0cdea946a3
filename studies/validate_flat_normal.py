"""Validate a run of cases/flat_normal.toml against the paper; write docs/report/validation.md.

    photoshell run cases/flat_normal.toml -o results/flat_normal
    python -m studies.validate_flat_normal results/flat_normal

Checks (paper section 3.2, Figure "flat_normal", section 3.2.1): a bowl at
I = 0.025 (equal principal curvatures), a cylinder at I = 1 (one principal
curvature near the analytic cylinder, the other near zero), the analytic
cylinder's energy and cross-sections at I = 0.5, and that every written state
is an equilibrium. Writes the block of docs/report/validation.md between the
``flat_normal`` markers; pictures go to docs/report/img/. Needs matplotlib.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from studies import lab as C

#: The paper's gap between the simulated energy at I = 0.5 and the analytic cylinder's (section 3.2.1).
PAPER_ENERGY_GAP = 0.081


def axis_frame(points, ref):
    """Rotation (about z) taking the cylinder axis of a deformed disc to x.

    The axis is the eigenvector of the smallest curvature of a quadratic fit
    z ~ a x^2 + b x y + c y^2 + d x + e y + f over the reference coordinates."""
    x, y = ref[:, 0], ref[:, 1]
    A = np.stack([x * x, x * y, y * y, x, y, np.ones_like(x)], axis=1)
    a, b, c, *_ = np.linalg.lstsq(A, points[:, 2], rcond=None)[0]
    w, V = np.linalg.eigh(np.array([[a, b / 2], [b / 2, c]]))
    axis = V[:, np.argmin(np.abs(w))]
    ang = np.arctan2(axis[1], axis[0])
    return ang


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="output folder of photoshell run cases/flat_normal.toml")
    ap.add_argument("--docs", type=Path, default=C.REPORT, help="the report's folder (validation.md, img/)")
    args = ap.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from photoshell_cli.output.reader import read_series
    from photoshell_cli.shell.analytic import cylinder_ansatz, cylinder_shape

    summary = C.read_summary(args.run)
    if summary is None:
        raise SystemExit(f"{args.run}: no summary.json")
    series = read_series(args.run)
    case = summary["case"]
    t, nu = case["material"]["thickness"], case["material"]["poisson"]
    by_time = {round(g["time"], 9): g for g in series}

    def grid_at(intensity):
        s = min(summary["steps"], key=lambda r: abs(r["intensity"] - intensity))
        return s, by_time[round(s["time"], 9)]

    ref = series[0]["points"]
    tri = series[0]["triangles"]
    rows = []

    # 1. the bowl at I = 0.025
    s_b, g_b = grid_at(0.025)
    k1, k2 = s_b["mean_principal_curvatures"]
    rows.append(("bowl at I = 0.025", f"mean principal curvatures {k1:.4f}, {k2:.4f} (ratio {k1 / k2:.2f})",
                 "edges curve up, bowl (Fig. flat_normal b)"))
    # 2. the cylinder at I = 1
    s_c, g_c = grid_at(1.0)
    k1c, k2c = s_c["mean_principal_curvatures"]
    ana1 = cylinder_ansatz(1.0, thickness=t, poisson=nu)
    rows.append(("cylinder at I = 1", f"mean principal curvatures {k1c:.4f}, {k2c:.4f}; analytic cylinder "
                 f"{ana1['curvature']:.4f} ({100 * (k1c / ana1['curvature'] - 1):+.1f} %)",
                 "cylindrical shell (Fig. flat_normal d)"))
    # 3. analytic cylinder at I = 0.5
    s_h, g_h = grid_at(0.5)
    ana = cylinder_ansatz(0.5, thickness=t, poisson=nu)
    de = (ana["energy"] - s_h["energy"]) / s_h["energy"]
    rows.append(("energy at I = 0.5", f"simulation {s_h['energy']:.4e}, analytic cylinder {ana['energy']:.4e} "
                 f"({100 * de:+.1f} %)", f"the paper: {100 * PAPER_ENERGY_GAP:.1f} % apart"))
    # 4. first visibly split state
    split = next((s for s in summary["steps"] if s["mean_principal_curvatures"][1] > 0
                  and (s["mean_principal_curvatures"][0] - s["mean_principal_curvatures"][1])
                  / (s["mean_principal_curvatures"][0] + s["mean_principal_curvatures"][1]) > 0.1
                  and s["intensity"] > 0.02), None)
    # anisotropy (k1 - k2)/(k1 + k2) along the path
    I = np.array([s["intensity"] for s in summary["steps"]])
    K = np.array([s["mean_principal_curvatures"] for s in summary["steps"]])
    res = max(s["residual"] for s in summary["steps"])
    rows.append(("equilibria", f"largest relative residual of a written state {res:.2e} "
                 f"(tolerance {case['solver']['tolerance']:g})", ""))

    img = args.docs / "img"
    img.mkdir(parents=True, exist_ok=True)
    # figure: shapes at I = 0.025, 0.0375, 1
    fig = plt.figure(figsize=(12, 4))
    for i, target in enumerate((0.025, 0.0375, 1.0)):
        s, g = grid_at(target)
        ax = fig.add_subplot(1, 3, i + 1, projection="3d")
        p = g["points"]
        col = p[tri, 2].mean(axis=1)
        surf = ax.plot_trisurf(p[:, 0], p[:, 1], p[:, 2], triangles=tri, cmap="viridis", linewidth=0,
                               antialiased=False, shade=True)
        surf.set_array(col)
        surf.set_clim(0.0, max(float(col.max()), 1e-12))
        ax.set_title(f"I = {s['intensity']:.4g} (height up to {p[:, 2].max():.3g})")
        ax.set_box_aspect((np.ptp(p[:, 0]), np.ptp(p[:, 1]), max(np.ptp(p[:, 2]), 0.3)))
        ax.view_init(28, -50)
        ax.set_axis_off()
    fig.tight_layout()
    fig.savefig(img / "flat_normal_shapes.png", dpi=110)
    plt.close(fig)

    # figure: path
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(I, K[:, 0], "o-", ms=3, label="larger principal curvature (mean)")
    ax.plot(I, K[:, 1], "s-", ms=3, label="smaller principal curvature (mean)")
    ax.plot(I, I, "k:", lw=1, label="free bowl H = I")
    ax.plot(I, [cylinder_ansatz(i, thickness=t, poisson=nu)["curvature"] if i > 0 else 0 for i in I], "r--",
            lw=1, label="analytic cylinder")
    ax.set_xscale("log")
    ax.set_xlim(I[I > 0].min(), 1.05)
    ax.set_xlabel("intensity I")
    ax.set_ylabel("curvature")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(img / "flat_normal_path.png", dpi=110)
    plt.close(fig)

    # figure: cross-sections at I = 0.5 against the analytic cylinder
    p = g_h["points"]
    ang = axis_frame(p, ref)
    c, s_ = np.cos(-ang), np.sin(-ang)
    Rz = np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1]])
    pr = p @ Rz.T
    rr = ref @ Rz.T
    ana_pts = cylinder_shape(rr[:, :2], ana["curvature"])
    fig, axs = plt.subplots(1, 4, figsize=(14, 3.0), sharey=True)
    h = np.median(np.linalg.norm(ref[tri[:, 1]] - ref[tri[:, 0]], axis=1))
    for ax, (coord, val) in zip(axs, (("x", 0.0), ("x", 0.25), ("y", 0.0), ("y", 0.25))):
        j = 0 if coord == "x" else 1
        sel = np.abs(rr[:, j] - val) < 0.6 * h
        other = 1 - j
        o = np.argsort(rr[sel, other])
        ax.plot(pr[sel][o, other], pr[sel][o, 2], "b.-", ms=3, label="simulation")
        ax.plot(ana_pts[sel][o, other], ana_pts[sel][o, 2], "r-", lw=1, label="analytic")
        ax.set_title(f"{coord} = {val}")
        ax.set_ylim(-0.05, 0.4)
        ax.set_xlabel("y" if coord == "x" else "x")
    axs[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(img / "flat_normal_sections.png", dpi=110)
    plt.close(fig)

    clamped = len(summary["model"]["clamped_vertices"])
    top = max(k["intensity"] for k in case["light"]["keyframes"])
    loss = C.first(summary)
    lines = [
        "## The flat disc under normal light",
        "",
        "The paper's section 3.2 (Figure \"flat_normal\") and the analytic cylinder of",
        f"section 3.2.1, from one run of `cases/{Path(summary['case_file']).name}` ({summary['mesh']['vertices']} vertices, "
        f"t = {t:g},",
        f"nu = {nu:g}, {clamped} centre vertices clamped, normal light I = 0 -> {top:g}).",
        "",
        "Regenerate:",
        "",
        "```bash",
        f"photoshell run cases/flat_normal.toml -o {C.rel(args.run)} --overwrite",
        f"python -m studies.validate_flat_normal {C.rel(args.run)}",
        "```",
        "",
        f"Measured on: {C.machine_line(C.machine_info())}; photoshell {summary['photoshell_version']} "
        f"(source digest `{summary['environment'].get('source_digest')}`), "
        f"linear solver {summary['solver']['backend']}; the run took {summary['wall_time']:.0f} s "
        f"for {len(summary['steps'])} steps.",
        "",
        "| check | measured | paper |",
        "|---|---|---|",
    ]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    if split is not None:
        a = split["mean_principal_curvatures"]
        lines += ["", "The first step whose shape anisotropy (k1 - k2)/(k1 + k2) of the mean principal",
                  f"curvatures exceeds 10 % after I = 0.02 is at I = {split['intensity']:.4g} "
                  f"(curvatures {a[0]:.4f}, {a[1]:.4f}); the paper shows the cylinder at I = 0.0375 and",
                  "reports the critical intensity 0.0325 (Table 1)."]
        lines += (["The stability analysis puts the loss of stability of the symmetric branch at",
                   f"I = {loss['intensity']:.6f} (+-{loss['tolerance']:.1e}; summary.json `bifurcations`)."]
                  if loss is not None else ["The run recorded no loss of stability (summary.json `bifurcations`)."])
    gap = ("by less than" if abs(de) < PAPER_ENERGY_GAP else "by more than")
    lines += [
        "",
        f"The simulated energy at I = 0.5 lies {'below' if de > 0 else 'above'} the ansatz's "
        + ("as it must (the ansatz is a constrained shape), " if de > 0 else "")
        + f"{gap} the paper's {100 * PAPER_ENERGY_GAP:.1f} %.",
        "The paper does not state nu, nor which energies it compared; the table compares the total energy",
        f"of both at nu = {nu:g}.",
        "",
        "![shapes](img/flat_normal_shapes.png)",
        "",
        "*Deformed disc at I = 0.025 (bowl), 0.0375 and 1 (cylinder), true scale, coloured by height.*",
        "",
        "![path](img/flat_normal_path.png)",
        "",
        "*Mean principal curvatures along the path: equal on the bowl branch, then one grows",
        "like the analytic cylinder's curvature and the other falls toward zero.*",
        "",
        "![sections](img/flat_normal_sections.png)",
        "",
        "*Cross-sections at I = 0.5 (reference x = 0, 0.25 and y = 0, 0.25, after rotating the",
        "simulated cylinder's axis onto x), simulation against the analytic cylinder.*",
    ]
    text = "\n".join(lines)
    C.splice(args.docs / "validation.md", "flat_normal", text, source="studies/validate_flat_normal.py")
    print(text)


if __name__ == "__main__":
    sys.exit(main())
