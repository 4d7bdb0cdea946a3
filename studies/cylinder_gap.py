"""The paper's analytic-cylinder gap, like for like: which energies come nearest its 8.1 %?

The paper (section 3.2.1) compares its simulated energy at I = 0.5 with the energy of
its analytic cylinder ansatz and finds them 8.1 % apart. The two are not on the same
footing: one is a discrete energy of a discrete equilibrium, the other the continuum
energy of a constrained smooth shape. This script puts every pair that can be formed
from what photoshell computes side by side, at the schema's Poisson ratio:

* the simulation at I = 0.5 (a ``photoshell run`` of cases/flat_normal.toml, 12417
  vertices; total, and its bending part alone: the ansatz has no stretching);
* the simulation extrapolated to the continuum (``studies/results/accuracy.json``,
  when it holds the I = 0.5 series at this nu);
* the same run with mid-edge angles (optional ``--angle-run``);
* the ansatz in the continuum (``analytic.cylinder_ansatz``, closed form);
* the ansatz rolled onto the same 12417-vertex mesh and evaluated by the same discrete
  energy, at the continuum optimum's curvature and re-optimised over its curvature.

Writes the ``cylinder_gap`` block of docs/report/validation.md and
``studies/results/cylinder_gap.json``.

    photoshell run cases/flat_normal.toml -o results/flat_normal
    python -m studies.cylinder_gap results/flat_normal [--angle-run DIR]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from studies import lab as C

from photoshell_cli.case.schema import KEYS_BY_PATH

PAPER_GAP = C.PAPER_ENERGY_GAP
INTENSITY = 0.5
NU = KEYS_BY_PATH["material.poisson"].default
PAGE = C.REPORT / "validation.md"
OUT = C.RESULTS / "cylinder_gap.json"


def step_at(summary, intensity):
    return next(s for s in summary["steps"] if abs(s["intensity"] - intensity) < 1e-12)


def discrete_ansatz(nodes, thickness, poisson, bending="midedge_average"):
    """The rolled ansatz's discrete energy on the built-in disc: at the continuum optimum's
    curvature, and minimised over the curvature (one energy evaluation per trial)."""
    from scipy.optimize import minimize_scalar

    from photoshell_cli.mesh.generate import disc
    from photoshell_cli.shell.analytic import cylinder_ansatz, cylinder_shape
    from photoshell_cli.shell.light import Light
    from photoshell_cli.shell.model import ShellModel

    X, T = disc(1.0, nodes)
    m = ShellModel(X, T, thickness, 1.0, poisson, np.zeros(len(X), bool), bending=bending)
    light = Light.of(INTENSITY)
    ans = cylinder_ansatz(INTENSITY, thickness=thickness, poisson=poisson)

    def energy(k):
        u = np.zeros(m.n_dofs)
        u[:m.n_position_dofs] = (cylinder_shape(X[:, :2], k) - X).ravel()
        return m.energy(u, light)

    at = energy(ans["curvature"])
    k0 = ans["curvature"]
    best = minimize_scalar(energy, bracket=(0.9 * k0, k0), tol=1e-10)
    return {"vertices": len(X), "at_continuum_curvature": float(at), "optimal": float(best.fun),
            "optimal_curvature": float(best.x), "continuum": ans["energy"], "continuum_curvature": k0}


def extrapolated(poisson):
    """The I = 0.5 energy's reference from studies/results/accuracy.json (docs/report/accuracy.md's
    main series), if its members are at ``poisson`` (None otherwise)."""
    path = C.RESULTS / "accuracy.json"
    if not path.exists():
        return None
    d = json.loads(path.read_text())
    members = d.get("i05", {})
    if not members or any(abs(float(m.get("poisson", -1.0)) - poisson) > 1e-12 for m in members.values()):
        return None
    fit = d.get("analysis", {}).get("energy") or {}
    if fit.get("reference") is None:
        return None
    return {"energy": float(fit["reference"]), "how": fit.get("reference_kind", ""), "source": C.rel(path),
            "finest": max(int(n) for n in members)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run", type=Path, help="output folder of photoshell run cases/flat_normal.toml")
    ap.add_argument("--angle-run", type=Path, help="the same case with --set model.bending=midedge_angle")
    a = ap.parse_args(argv)
    s = C.read_summary(a.run)
    case = s["case"]
    nu, t = case["material"]["poisson"], case["material"]["thickness"]
    if abs(nu - NU) > 1e-12:
        raise SystemExit(f"{a.run}: material.poisson is {nu}, not the schema's {NU}")
    sim = step_at(s, INTENSITY)
    d = discrete_ansatz(s["mesh"]["vertices"], t, nu)
    ext = extrapolated(nu)
    rows = []

    def pair(name, e_sim, e_ans, note):
        rows.append({"pair": name, "simulation": e_sim, "ansatz": e_ans, "gap": e_ans / e_sim - 1.0, "note": note})

    n = s["mesh"]["vertices"]
    pair(f"simulation total ({n}) / ansatz, continuum", sim["energy"], d["continuum"],
         "the comparison the paper's sentence reads as (and docs/report/validation.md's top table)")
    pair(f"simulation bending only ({n}) / ansatz, continuum", sim["bending_energy"], d["continuum"],
         "the ansatz is isometric: it has no stretching energy")
    pair(f"simulation total ({n}) / ansatz on the same mesh", sim["energy"], d["at_continuum_curvature"],
         "both discrete, on one mesh, with one energy: the mesh's error cancels to first order")
    pair(f"simulation bending only ({n}) / ansatz on the same mesh", sim["bending_energy"],
         d["at_continuum_curvature"], "bending against bending, both discrete on one mesh")
    pair(f"simulation total ({n}) / ansatz on the same mesh, curvature re-optimised", sim["energy"], d["optimal"],
         "the discrete ansatz's own best curvature")
    if ext is not None:
        pair("simulation extrapolated / ansatz, continuum", ext["energy"], d["continuum"],
             f"both continuum ({ext['how']} to {ext['finest']:,} vertices, {ext['source']}; not shown to be "
             "asymptotic, docs/report/accuracy.md)")
    angle = angle_run = None
    if a.angle_run is not None:
        sa = C.read_summary(a.angle_run)
        if sa is not None and sa.get("status") == "complete":
            angle = step_at(sa, INTENSITY)
            angle_run = {"digest": sa["environment"].get("source_digest"), "wall_time": sa["wall_time"]}
            imp = sa["case"]["stability"].get("imperfection", 0.0)
            pair(f"simulation with mid-edge angles ({sa['mesh']['vertices']}) / ansatz, continuum", angle["energy"],
                 d["continuum"], "the consistent scheme, about 0.2 % above its own limit here (docs/report/accuracy.md)"
                 + (f"; saddle imperfection {imp:g}, which moves it by 0.01 %" if imp else ""))
    nearest = min(rows, key=lambda r: abs(r["gap"] - PAPER_GAP))
    out = C.record("cylinder_gap") | {"poisson": nu, "thickness": t, "run": C.rel(a.run),
                                      "run_digest": s["environment"].get("source_digest"), "discrete_ansatz": d,
                                      "extrapolated": ext, "rows": rows, "nearest": nearest["pair"], "angle_run": angle_run}
    C.save(OUT, out)
    lines = ["## The analytic cylinder's gap, like for like", "",
             f"The paper finds its simulated energy at I = 0.5 and its analytic cylinder's {100 * PAPER_GAP:.1f} % "
             f"apart. At nu = {nu:g} (t = {t:g}), every pair of energies photoshell computes, as ansatz / "
             "simulation - 1 (how far the constrained shape's energy lies above the equilibrium's, the "
             "top table's convention):", "",
             "| pair | simulation | ansatz | gap | note |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['pair']} | {r['simulation']:.5e} | {r['ansatz']:.5e} | {100 * r['gap']:+.2f} % | "
                     f"{r['note']} |")
    lines += ["", f"Nearest the paper's {100 * PAPER_GAP:.1f} %: **{nearest['pair']}**, "
              f"{100 * nearest['gap']:.2f} % ({100 * abs(nearest['gap'] - PAPER_GAP):.2f} points away). "
              f"The discrete ansatz's best curvature is {d['optimal_curvature']:.6f} against the continuum's "
              f"{d['continuum_curvature']:.6f}. No pair reaches 8.1 % at this nu; the paper's value may hold "
              "another nu (it gives none) or another energy split.", "",
              f"Regenerate: `python -m studies.cylinder_gap {C.rel(a.run)}"
              + (f" --angle-run {C.rel(a.angle_run)}" if a.angle_run else "") + "` (seconds; the run is "
              f"`photoshell run cases/flat_normal.toml -o {C.rel(a.run)}`, source digest "
              f"`{out['run_digest']}`"
              + (f"; the mid-edge-angle run: source digest `{angle_run['digest']}`, "
                 f"{angle_run['wall_time']:.0f} s of run wall time" if angle is not None else "")
              + f"). Machine: {C.machine_line(out['machine'])}."]
    C.splice(PAGE, "cylinder_gap", "\n".join(lines), "studies/cylinder_gap.py")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
