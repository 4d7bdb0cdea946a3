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

Writes ``studies/results/cylinder_gap.json`` and, from it, the ``cylinder_gap`` block of
docs/report/validation.md (tables and numbers) and its ``cylinder_gap:provenance`` block at the
page's foot; ``--report`` rewrites the blocks from the JSON alone.

    photoshell run cases/flat_normal.toml -o results/flat_normal
    python -m studies.cylinder_gap results/flat_normal [--angle-run DIR]
    python -m studies.cylinder_gap --report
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


def sides(pair: str) -> tuple[str, str]:
    """A row's pair, ``"simulation WHAT / ansatz WHERE"``, as its two short labels ``(WHAT, WHERE)``."""
    sim, _, ans = pair.partition(" / ")
    return sim.removeprefix("simulation").strip(), ans.removeprefix("ansatz").lstrip(", ").strip()


def nearest(rows, target=PAPER_GAP) -> dict:
    """The row whose gap comes nearest ``target``."""
    return min(rows, key=lambda r: abs(r["gap"] - target))


def table(header, rows) -> str:
    return "\n".join(["| " + " | ".join(header) + " |", "|" + "---|" * len(header),
                      *("| " + " | ".join(map(str, r)) + " |" for r in rows)])


def block(data) -> str:
    """The ``cylinder_gap`` block from the results file: every pair, then the nearest to the paper's gap."""
    rows = [[*sides(r["pair"]), f"{r['simulation']:.5e}", f"{r['ansatz']:.5e}", f"{100 * r['gap']:+.2f}"]
            for r in data["rows"]]
    near = nearest(data["rows"])
    d = data["discrete_ansatz"]
    what, where = sides(near["pair"])
    items = [("the paper's gap (%)", f"{100 * PAPER_GAP:.1f}"), ("nearest: simulation", what),
             ("nearest: ansatz", where), ("nearest: gap (%)", f"{100 * near['gap']:.2f}"),
             ("nearest: from the paper's (points)", f"{100 * abs(near['gap'] - PAPER_GAP):.2f}"),
             ("ansatz curvature, continuum optimum", f"{d['continuum_curvature']:.6f}"),
             ("ansatz curvature, optimum on the mesh", f"{d['optimal_curvature']:.6f}"),
             ("Poisson's ratio; thickness", f"{data['poisson']:g}; {data['thickness']:g}")]
    return "\n\n".join([table(["simulation", "ansatz", "simulation energy", "ansatz energy",
                                "ansatz / simulation - 1 (%)"], rows), table(["item", "value"], items)])


def provenance(data) -> str:
    """The ``cylinder_gap:provenance`` block: the commands, the runs' code, the machine."""
    items = [("regenerate (seconds; reads the runs)", f"`{data['command']}`"),
             ("rewrite the block from the results file", "`python -m studies.cylinder_gap --report`"),
             ("results file", f"`{C.rel(OUT)}`"),
             ("the run", f"`photoshell run cases/flat_normal.toml -o {data['run']}`"),
             ("the run's source digest", f"`{data['run_digest']}`")]
    if data.get("angle_run"):
        a = data["angle_run"]
        items += [("the mid-edge-angle run's source digest", f"`{a['digest']}`"),
                  ("the mid-edge-angle run's wall time (s)", f"{a['wall_time']:.0f}")]
        if a.get("imperfection"):
            items.append(("the mid-edge-angle run's `stability.imperfection`", f"{a['imperfection']:g}"))
    ext = data.get("extrapolated")
    if ext:
        items.append(("extrapolated energy", f"`{ext['source']}`, {ext['how']}, to {ext['finest']:,} vertices"))
    items.append(("machine", C.machine_line(data["machine"])))
    return table(["item", "value"], items)


def compute(run: Path, angle_run: Path | None) -> dict:
    """Every pair from the runs (and the discrete ansatz, seconds): the results file's content."""
    s = C.read_summary(run)
    case = s["case"]
    nu, t = case["material"]["poisson"], case["material"]["thickness"]
    if abs(nu - NU) > 1e-12:
        raise SystemExit(f"{run}: material.poisson is {nu}, not the schema's {NU}")
    sim = step_at(s, INTENSITY)
    d = discrete_ansatz(s["mesh"]["vertices"], t, nu)
    ext = extrapolated(nu)
    rows = []

    def pair(name, e_sim, e_ans):
        rows.append({"pair": name, "simulation": e_sim, "ansatz": e_ans, "gap": e_ans / e_sim - 1.0})

    n = s["mesh"]["vertices"]
    pair(f"simulation total ({n}) / ansatz, continuum", sim["energy"], d["continuum"])
    pair(f"simulation bending only ({n}) / ansatz, continuum", sim["bending_energy"], d["continuum"])
    pair(f"simulation total ({n}) / ansatz on the same mesh", sim["energy"], d["at_continuum_curvature"])
    pair(f"simulation bending only ({n}) / ansatz on the same mesh", sim["bending_energy"],
         d["at_continuum_curvature"])
    pair(f"simulation total ({n}) / ansatz on the same mesh, curvature re-optimised", sim["energy"], d["optimal"])
    if ext is not None:
        pair("simulation extrapolated / ansatz, continuum", ext["energy"], d["continuum"])
    angle = None
    if angle_run is not None:
        sa = C.read_summary(angle_run)
        if sa is not None and sa.get("status") == "complete":
            angle = {"digest": sa["environment"].get("source_digest"), "wall_time": sa["wall_time"],
                     "imperfection": sa["case"]["stability"].get("imperfection", 0.0)}
            pair(f"simulation with mid-edge angles ({sa['mesh']['vertices']}) / ansatz, continuum",
                 step_at(sa, INTENSITY)["energy"], d["continuum"])
    return C.record("cylinder_gap") | {"poisson": nu, "thickness": t, "run": C.rel(run),
                                       "run_digest": s["environment"].get("source_digest"), "discrete_ansatz": d,
                                       "extrapolated": ext, "rows": rows, "nearest": nearest(rows)["pair"],
                                       "angle_run": angle}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run", type=Path, nargs="?", help="output folder of photoshell run cases/flat_normal.toml")
    ap.add_argument("--angle-run", type=Path, help="the same case with --set model.bending=midedge_angle")
    ap.add_argument("--report", action="store_true",
                    help="read nothing but the results file: rewrite the page's blocks from it")
    a = ap.parse_args(argv)
    if a.report:
        data = json.loads(OUT.read_text())
    elif a.run is None:
        ap.error("a run folder, or --report")
    else:
        data = compute(a.run, a.angle_run)
        C.save(OUT, data)
    text = block(data)
    C.splice(PAGE, "cylinder_gap", text, "studies/cylinder_gap.py")
    C.splice(PAGE, "cylinder_gap:provenance", provenance(data), "studies/cylinder_gap.py")
    print(text)


if __name__ == "__main__":
    main()
