"""Inverse design's scenes at 3000 vertices (docs/report/design.md): each a design file under
cases/designs/, run as a ``photoshell design`` subprocess at ``nice -n 10``.

1. ``recover_director``: the shape of the disc whose director is uniform at 45 degrees
   (cases/designs/known_director.toml, run first) as the target, from the director uniform at
   20 degrees, an angle per face: the rms angle error and the shape's distance per iteration;
2. ``saddle``: cases/designs/saddle.toml at 3000 vertices, a director per face for
   ``z = 0.025 (x^2 - y^2)``: how far a director pattern gets, and the quadratic the designed
   shape fits (its mean curvature is what a director cannot change: the page's argument);
3. ``elliptic_bowl``: a light mask per face on the isotropic disc for an elliptic bowl of
   aspect ratio 1.25 along 30 degrees: the fitted curvatures and axis against the target's;
4. ``tracking`` and ``tracking_mask``: the keyframe intensities, and a projector's mask that
   turns with the lamp, of the sunflower's kinetic run while the lamp turns at omega tau = 0.3:
   the axis's tracking error per iteration, and the summary's ``tracking_error_deg`` of the
   base case (constant light, both designs' start) and of each designed case.

Designs go to ``results/design/SCENE``; a complete design of the same source digest is reused
(``--rerun`` runs again). ``--report`` only measures and writes: ``studies/results/design.json``,
the blocks of docs/report/design.md between its ``design:*`` markers and
docs/report/img/design_*.png.

    python -m studies.design                 # run what is missing, then report
    python -m studies.design --only saddle
    python -m studies.design --report
"""

from __future__ import annotations

import argparse
import json
import math
import tomllib
from pathlib import Path

import numpy as np

from studies import lab as C

ROOT = C.ROOT
RUNS = ROOT / "results" / "design"
IMG = C.REPORT / "img"
PAGE = C.REPORT / "design.md"
RESULTS = C.RESULTS / "design.json"
SOURCE = "studies/design.py"
NICE = 10
NODES = 3000
#: the known design of scene 1: its case (run before the design) and its director (degrees)
KNOWN_CASE, KNOWN_ANGLE = "cases/designs/known_director.toml", 45.0
#: name -> (design file, overrides of its base case)
SCENES = {
    "recover_director": ("cases/designs/recover_director.toml", ()),
    "saddle": ("cases/designs/saddle.toml", (f"mesh.nodes={NODES}",)),
    "elliptic_bowl": ("cases/designs/elliptic_bowl.toml", ()),
    "tracking": ("cases/designs/tracking.toml", ()),
    "tracking_mask": ("cases/designs/tracking_mask.toml", ()),
}
#: scene 4's designs, and its runs: under constant light (their base case) and under each
#: designed case
TRACKING = ("tracking", "tracking_mask")
TRACKING_RUNS = {"constant": RUNS / "tracking_constant", **{name: RUNS / f"{name}_designed" for name in TRACKING}}
#: scene 4's target: the designed tracking error at most this fraction of constant light's
TRACKING_FRACTION = 0.5
#: the issue's targets: the objective's fall (first over best) and iterations at most, the
#: rms director error of scene 1 (degrees)
FALL, ITERATIONS, ANGLE_RMS = 100.0, 50, 2.0


def folder(name: str) -> Path:
    return RUNS / name


def design_args(name: str) -> list[str]:
    path, sets = SCENES[name]
    return ["design", path, "-o", C.rel(folder(name)), "-q", "--overwrite", *[x for s in sets for x in ("--set", s)]]


def command(name: str) -> str:
    return C.shown(["photoshell", *[a for a in design_args(name) if a not in ("-q", "--overwrite")]])


def opened(name: str):
    """The design folder of scene ``name`` (:class:`~photoshell_cli.output.design_reader.Design`),
    or None when it has none."""
    from photoshell_cli.errors import OutputError
    from photoshell_cli.output.design_reader import Design

    try:
        return Design(folder(name))
    except OutputError:
        return None


def fresh(name: str, rerun: bool) -> bool:
    d = opened(name)
    return (not rerun and d is not None and d.status == "complete"
            and (d.record.get("environment") or {}).get("source_digest") == C.source_digest())


def run(name: str, rerun: bool) -> None:
    if name == "recover_director" and (rerun or C.complete_summary(ROOT / "results/design/known_director") is None):
        wall, p = C.photoshell(C.run_args(KNOWN_CASE, ROOT / "results/design/known_director"), nice=NICE)
        print(f"  known director: exit {p.returncode} in {wall:.0f} s", flush=True)
    if fresh(name, rerun):
        print(f"  reuse {C.rel(folder(name))}", flush=True)
        if name in TRACKING:
            run_tracking(name)
        return
    wall, p = C.photoshell(design_args(name), nice=NICE)
    print(f"  {C.rel(folder(name))}: exit {p.returncode} in {wall:.0f} s", flush=True)
    if p.returncode != 0:
        print("   ", (p.stderr.strip().splitlines() or ["?"])[-1], flush=True)
    if name in TRACKING and p.returncode == 0:
        run_tracking(name, again=True)


def tracking_run_args(which: str) -> list[str]:
    """``photoshell run`` of scene 4's base case (the intensity design's file's overrides:
    constant light) or of a design's designed case."""
    if which != "constant":
        return C.run_args(C.rel(folder(which) / "designed_case.toml"), C.rel(TRACKING_RUNS[which]))
    with open(ROOT / SCENES["tracking"][0], "rb") as f:
        raw = tomllib.load(f)["design"]
    base = C.rel((ROOT / SCENES["tracking"][0]).parent / raw["base"])
    return C.run_args(base, C.rel(TRACKING_RUNS[which]), raw.get("set", []))


def run_tracking(name: str, again: bool = False) -> None:
    """The constant-light run (when missing) and design ``name``'s designed case (when missing,
    or ``again``: its design ran anew)."""
    for which in ("constant", name):
        if C.complete_summary(TRACKING_RUNS[which]) is not None and not (again and which == name):
            continue
        wall, p = C.photoshell(tracking_run_args(which), nice=NICE)
        print(f"  {C.rel(TRACKING_RUNS[which])}: exit {p.returncode} in {wall:.0f} s", flush=True)


# --------------------------------------------------------------------------- measure
def angle_error(deg: np.ndarray, truth: float) -> np.ndarray:
    """Each face's director angle less ``truth``, in (-90, 90] degrees (a director and its
    reverse are one)."""
    return (np.asarray(deg, float) - truth + 90.0) % 180.0 - 90.0


def quadratic_fit(reference: np.ndarray, positions: np.ndarray, centre=(0.0, 0.0)) -> dict:
    """The least-squares quadric ``z = c + g.x + 1/2 x.K x`` of the heights over the reference
    plane about ``centre``: its curvature matrix ``K``, principal curvatures (larger first), the
    angle of the first (degrees from x, in [0, 180)), and the rms residual."""
    x, y = reference[:, 0] - centre[0], reference[:, 1] - centre[1]
    z = positions[:, 2] - reference[:, 2]
    A = np.column_stack([np.ones_like(x), x, y, 0.5 * x * x, x * y, 0.5 * y * y])
    c, *_ = np.linalg.lstsq(A, z, rcond=None)
    K = np.array([[c[3], c[4]], [c[4], c[5]]])
    vals, vecs = np.linalg.eigh(K)
    k1, k2 = vals[1], vals[0]
    angle = math.degrees(math.atan2(vecs[1, 1], vecs[0, 1])) % 180.0
    return {"K": K.tolist(), "k1": float(k1), "k2": float(k2), "mean": float(0.5 * (k1 + k2)),
            "angle": angle, "residual": float(np.sqrt(np.mean((A @ c - z) ** 2)))}


def mean_curvature_average(reference: np.ndarray, positions: np.ndarray, triangles: np.ndarray) -> float:
    """The mean curvature averaged over the sheet in the small-slope reading,
    ``1/(2A) int tr grad grad z dA = 1/(2A) oint grad z . n ds``: the heights' gradient on each
    face along the rim (the linear interpolant over the reference triangle) against the rim's
    outward normal, summed over the rim's edges. It weighs the whole sheet, rim layers too,
    where a fitted quadric sees only the bulk."""
    T = np.asarray(triangles)
    P, z = reference[:, :2], positions[:, 2] - reference[:, 2]
    a, b, c = P[T[:, 0]], P[T[:, 1]], P[T[:, 2]]
    area2 = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    za, zb, zc = z[T[:, 0]], z[T[:, 1]], z[T[:, 2]]
    grad = np.column_stack([((zb - za) * (c[:, 1] - a[:, 1]) - (zc - za) * (b[:, 1] - a[:, 1])) / area2,
                            ((zc - za) * (b[:, 0] - a[:, 0]) - (zb - za) * (c[:, 0] - a[:, 0])) / area2])
    edges = np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]])
    face = np.tile(np.arange(len(T)), 3)
    key = np.sort(edges, axis=1) @ np.array([len(P) + 1, 1])
    _, inverse, count = np.unique(key, return_inverse=True, return_counts=True)
    rim = count[inverse] == 1
    i, j, f = edges[rim, 0], edges[rim, 1], face[rim]
    t = P[j] - P[i]
    n = np.column_stack([t[:, 1], -t[:, 0]])                      # |n| = the edge's length
    outward = np.einsum("ij,ij->i", n, 0.5 * (P[i] + P[j]) - P[T[f]].mean(axis=1))
    n *= np.sign(outward)[:, None]
    return float(np.einsum("ij,ij->i", grad[f], n).sum() / np.abs(area2).sum())


def designed(variable: dict) -> str:
    """A design.json variable in words: its kind and basis."""
    kind = variable["kind"].replace("_", " ")
    if "keyframes" in variable:
        return f"{kind} at keyframes {variable['keyframes'][0]} to {variable['keyframes'][-1]}"
    return f"{kind} per face" if variable["basis"] == "face" else f"{kind} on a polynomial of degree {variable['degree']}"


def final_intensity(name: str, final_load) -> float | None:
    """The intensity of scene ``name``'s light at the design's final load, from its design file
    and overrides (the one place that says it); None when the file does not load here."""
    from photoshell_cli.design.spec import load_design
    from photoshell_cli.errors import CaseError
    from photoshell_cli.shell.light import Schedule

    path, sets = SCENES[name]
    try:
        keyframes = load_design(ROOT / path, sets).case.data["light"]["keyframes"]
    except CaseError:
        return None
    return None if final_load is None else Schedule.from_keyframes(keyframes).at(final_load)[0]


def target_quadric(target: dict) -> dict:
    """The quadric of an analytic target surface as :func:`quadratic_fit` gives a shape's (its
    residual 0): a saddle ``z = a (x'^2 - y'^2)`` has curvatures ``2a`` and ``-2a``, a
    paraboloid its ``k1`` and ``k2``, both along ``angle``."""
    if target["surface"] == "saddle":
        k1, k2 = 2.0 * target["a"], -2.0 * target["a"]
    else:
        k1, k2 = target["k1"], target["k2"]
    return {"k1": k1, "k2": k2, "mean": 0.5 * (k1 + k2), "angle": target.get("angle", 0.0), "residual": 0.0}


def shown_target(target: dict | None) -> dict | None:
    """A shape term's target as the record keeps it: a run's or a file's path relative to the
    repository (design.json holds it absolute)."""
    if target is None or "surface" in target:
        return target
    return {form: C.rel(path) for form, path in target.items()}


def measure(name: str) -> dict:
    """A design's record in numbers: per iteration its objective, and (scene 1) the rms angle
    error (area-weighted) and the shape's rms distance to the target; its totals; the best
    shape's fitted quadric; a designed mask's range."""
    d = opened(name)
    if d is None or not d.iterations:
        return {"status": "not run"}
    rec, its = d.record, d.iterations
    objective = d.objectives()
    out = {"status": d.status, "stop_reason": rec.get("stop_reason"), "iterations": len(its),
           "evaluations": rec.get("evaluations"), "wall_time": rec.get("wall_time"),
           "unknowns": int(rec.get("coefficients") or 0), "mesh": rec.get("mesh"),
           "objective": objective.tolist(), "best": d.best, "fall": float(objective[0] / max(objective.min(), 1e-300)),
           "factorizations": int(sum(it["cost"]["factorizations"] for it in its)),
           "adjoint_solves": int(sum(it["cost"]["adjoint_solves"] for it in its)),
           "later_iteration": {k: float(np.mean([it["cost"][k] for it in its[1:]])) if len(its) > 1 else None
                               for k in ("newton_iterations", "factorizations", "adjoint_solves", "wall_time")},
           "first_iteration": its[0]["cost"], "bifurcations": rec.get("bifurcations", []),
           "source_digest": (rec.get("environment") or {}).get("source_digest"),
           "designed": ", ".join(designed(v) for v in rec.get("variables") or []),
           "target": shown_target(next((t["target"] for t in d.terms if t["kind"] == "shape"), None)),
           "intensity": final_intensity(name, rec.get("final_load"))}
    best = d.iterate()
    area = C.triangle_areas(best.reference, best.triangles)
    out["fit"] = quadratic_fit(best.reference, best.points)
    first = d.iterate(0)
    out["first_fit"] = quadratic_fit(first.reference, first.points)
    out["mean_curvature"] = {"first": mean_curvature_average(first.reference, first.points, first.triangles),
                             "best": mean_curvature_average(best.reference, best.points, best.triangles)}
    target = next(iter(d.targets().values()), None)
    if target is not None:
        out["mean_curvature"]["target"] = mean_curvature_average(best.reference, target, best.triangles)
    if name == "recover_director":
        shape = next(t for t in d.terms if t["kind"] == "shape")
        rms, worst = [], []
        for k in range(len(its)):
            e = angle_error(d.iterate(k).fields["director_angle_deg"], KNOWN_ANGLE)
            rms.append(float(np.sqrt(np.sum(area * e**2) / area.sum())))
            worst.append(float(np.max(np.abs(e))))
        out["angle_rms"], out["angle_max"] = rms, worst
        # the shape term is w/2 sum_v A_v |x_v - x*_v|^2: its rms distance over the sheet
        parts = d.parts()
        label = next(k for k in parts if k.startswith("shape"))
        out["distance_rms"] = [math.sqrt(2.0 * v / (shape["weight"] * area.sum())) for v in parts[label]]
    if name in TRACKING:
        out["tracking"] = tracking_measure(name, d)
    if "light_weight" in best.fields:
        w = np.asarray(best.fields["light_weight"], float)
        out["mask"] = {"min": float(w.min()), "max": float(w.max()), "mean": float(np.sum(area * w) / area.sum()),
                       "at_bounds": float(np.mean((w < 1e-6) | (w > 1 - 1e-6)))}
    return out


def run_tracking_error(folder_: Path, window) -> dict | None:
    """A kinetic run's summary over the steps ending in ``window``: the rms of
    ``tracking_error_deg`` (and how many steps had none: no axis), the lamp's turn and the
    axis's (``axis_direction_deg`` unwrapped as a line, mod 180)."""
    s = C.complete_summary(folder_)
    if s is None:
        return None
    t0, t1 = window
    steps = [x for x in s["steps"] if t0 < x["time"] <= t1 + 1e-9]
    errors = np.array([x["tracking_error_deg"] for x in steps if x.get("tracking_error_deg") is not None], float)
    axis = np.degrees(np.unwrap(np.radians(2.0 * np.array([x["axis_direction_deg"] for x in steps])))) / 2.0
    start = min(s["steps"], key=lambda x: abs(x["time"] - t0)) if math.isfinite(t0) else s["steps"][0]
    return {"steps": len(steps), "without_axis": len(steps) - len(errors),
            "start_error_deg": start.get("tracking_error_deg"),
            "rms_deg": float(np.sqrt(np.mean(errors**2))) if len(errors) else None,
            "final_error_deg": steps[-1].get("tracking_error_deg") if steps else None,
            "axis_turn_deg": float(axis[-1] - axis[0]) if len(axis) else None,
            "snaps": sum(1 for e in s.get("bifurcations", []) if e.get("kind") == "snap" and e.get("energy_released", 0.0) > 0.0),
            "wall_time": s.get("wall_time")}


def tracking_measure(name: str, d) -> dict:
    """Scene 4 in numbers: per iteration the axis's rms misalignment over the window (degrees),
    the designed intensities (the case's), the snaps, and the two runs' summaries."""
    import tomllib

    its = d.iterations
    term = next(t for t in d.terms if t["kind"] == "tracking")
    window = term.get("window") or [-math.inf, math.inf]
    label = f"tracking:{term['name']}"
    out = {"rms_deg": [it["parts"].get(f"{label}_rms_deg") for it in its], "window": window,
           "snaps": [it["cost"].get("snaps") for it in its],
           "steps": its[0]["cost"].get("steps"), "variable": d.record["variables"][0]}
    case = folder(name) / "designed_case.toml"
    if case.exists() and "keyframes" in out["variable"]:
        with open(case, "rb") as f:
            keyframes = tomllib.load(f)["light"]["keyframes"]
        out["intensities"] = [keyframes[i]["intensity"] for i in out["variable"]["keyframes"]]
    if "light_weight" in d.iterate().fields:
        best = d.iterate()
        w = np.asarray(best.fields["light_weight"], float)
        area = C.triangle_areas(best.reference, best.triangles)
        out["mask"] = {"mean": float(np.sum(area * w) / area.sum()), "dark": float(np.sum(area * (w < 0.05)) / area.sum()),
                       "lit": float(np.sum(area * (w > 0.95)) / area.sum())}
    out["runs"] = {which: run_tracking_error(TRACKING_RUNS[which], window) for which in ("constant", name)}
    # a gradient against a forward run: the design's own split of its first evaluation's time
    # (a design run before the split was recorded has none)
    first = its[0]["cost"]
    if first.get("forward_time"):
        out["gradient_over_forward"] = first["gradient_time"] / first["forward_time"]
        out["gradient_cost_from"] = "the design's split of its first evaluation"
    return out


# --------------------------------------------------------------------------- draw
def draw_objectives(res: dict) -> Path | None:
    """The objective (over its first value) against the iteration, every scene; scene 1's rms
    director error beside it."""
    try:
        from matplotlib.figure import Figure
    except ImportError:
        return None
    done = {k: r for k, r in res.items() if r.get("objective")}
    if not done:
        return None
    fig = Figure(figsize=(9.0, 3.4), layout="constrained")
    a, b = fig.subplots(1, 2)
    for name, r in done.items():
        y = np.asarray(r["objective"])
        a.semilogy(np.arange(len(y)), y / y[0], label=name)
    a.axhline(1.0 / FALL, color="0.5", lw=0.8, ls="--", label=f"1/{FALL:g}")
    a.set(xlabel="iteration", ylabel="objective / its first value")
    a.legend(fontsize=8)
    r = done.get("recover_director")
    if r and r.get("angle_rms"):
        b.semilogy(r["angle_rms"], label="rms (area-weighted)")
        b.semilogy(r["angle_max"], label="largest")
        b.axhline(ANGLE_RMS, color="0.5", lw=0.8, ls="--", label=f"{ANGLE_RMS:g} degrees")
        b.set(xlabel="iteration", ylabel="director error (degrees)", title="scene 1: the director recovered")
        b.legend(fontsize=8)
    out = IMG / "design_objectives.png"
    fig.savefig(out, dpi=110)
    return out


def render(res: dict) -> dict:
    """``photoshell render`` of each design folder (its best iteration): {name: (path, command)}."""
    return C.render_pictures([(name, ["render", folder(name), "--dpi", "80"], IMG / f"design_{name}.png")
                              for name, r in res.items() if r.get("status") not in (None, "not run")])


# --------------------------------------------------------------------------- write
table = C.markdown_table


g = C.g


def met(r: dict, name: str = "") -> str:
    """Whether a scene met the issue's target: a fall of FALL within ITERATIONS iterations
    (scene 4: constant light's error at least halved, 1 / TRACKING_FRACTION)."""
    y = np.asarray(r["objective"])
    within = y[: ITERATIONS + 1]
    fall = y[0] / within.min()
    aim = 1.0 / TRACKING_FRACTION if name in TRACKING else FALL
    return f"{'yes' if fall >= aim else 'no'} ({g(fall, 3)} of {g(aim)} within {min(len(y) - 1, ITERATIONS)})"


def scenes_block(res: dict) -> str:
    rows = []
    for name, r in res.items():
        if r.get("status") in (None, "not run"):
            rows.append((name, "not run", *[""] * 9))
            continue
        later = r["later_iteration"]
        rows.append((name, f"{r['designed']} ({r['unknowns']})", r["mesh"]["vertices"], r["iterations"] - 1,
                     g(r["objective"][0]), g(min(r["objective"])), met(r, name), r["factorizations"], r["adjoint_solves"],
                     g(r["wall_time"], 3),
                     f"{g(later['newton_iterations'], 2)} / {g(later['factorizations'], 2)} / {g(later['wall_time'], 2)}"))
    return "\n".join(table(("scene", "designed (unknowns)", "vertices", "iterations", "objective: first", "best",
                            f"fell as far as asked (first / best, of what is asked) in at most {ITERATIONS} iterations",
                            "factorisations", "adjoint solves", "wall (s)",
                            "a later iteration: Newton iterations / factorisations / wall (s)"), rows))


def recover_block(res: dict) -> str:
    r = res.get("recover_director") or {}
    if not r.get("angle_rms"):
        return "\n".join(table(("scene 1", "status"), [("recover_director", "not run")]))
    rows = [(k, g(r["objective"][k]), g(r["distance_rms"][k], 3), g(r["angle_rms"][k], 3), g(r["angle_max"][k], 3))
            for k in C.sampled(len(r["objective"]), 5)]
    best = r["best"]
    L = table(("iteration", "objective", "shape: rms distance", "director: rms error (deg)", "largest (deg)"), rows)
    L += ["", *table(("the best iteration", "value"), [
        ("iteration", best), ("director: rms error (deg)", g(r["angle_rms"][best], 3)),
        (f"within {ANGLE_RMS:g} degrees rms", "yes" if r["angle_rms"][best] <= ANGLE_RMS else "no"),
        ("shape: rms distance", g(r["distance_rms"][best], 3))])]
    return "\n".join(L)


def tracking_block(res: dict) -> str:
    done = {name: res[name] for name in TRACKING if (res.get(name) or {}).get("tracking")}
    if not done:
        return "\n".join(table(("scene 4", "status"), [(name, "not run") for name in TRACKING]))
    first = next(iter(done.values()))
    k0 = first["tracking"]
    rows = [("constant light (both designs' iteration 0)", g(first["objective"][0], 4), g(k0["rms_deg"][0], 3),
             k0["snaps"][0], "", "")]
    for name, r in done.items():
        k, best = r["tracking"], r["best"]
        low = r["objective"][best]
        rows.append((f"{name} (iteration {best} of {r['iterations'] - 1})", g(low, 4), g(k["rms_deg"][best], 3),
                     k["snaps"][best], g(low / r["objective"][0], 3),
                     "yes" if low / r["objective"][0] <= TRACKING_FRACTION else "no"))
    L = table(("schedule", "tracking error: sum dt sin^2 over the turn", "its rms angle (deg)", "snaps",
               "over constant light's", f"at most {TRACKING_FRACTION:g} (the target)"), rows)
    facts = [("window (s)", f"{g(k0['window'][0])} to {g(k0['window'][1])}"), ("steps of the run", k0["steps"])]
    for name, r in done.items():
        k = r["tracking"]
        if k.get("intensities"):
            facts.append((f"{name}: designed intensities, keyframes " + ", ".join(map(str, k["variable"]["keyframes"])),
                          ", ".join(g(x, 3) for x in k["intensities"])))
        if k.get("mask"):
            m = k["mask"]
            facts.append((f"{name}: the mask's mean weight; area dark (< 0.05), lit (> 0.95)",
                          f"{g(m['mean'], 3)}; {g(100 * m['dark'], 3)} %, {g(100 * m['lit'], 3)} %"))
        if k.get("gradient_over_forward") is not None:
            facts.append((f"{name}: a gradient, in forward runs ({k['gradient_cost_from']})",
                          g(k["gradient_over_forward"], 2)))
    L += ["", *table(("scene 4", "value"), facts)]
    runs = {"constant": k0["runs"].get("constant")} | {name: r["tracking"]["runs"].get(name) for name, r in done.items()}
    rows = []
    for which, x in runs.items():
        label = "constant light" if which == "constant" else f"{which}: designed case"
        rows.append((label, *(("not run",) + ("",) * 6 if x is None else
                              (g(x["rms_deg"], 3), g(x.get("start_error_deg"), 3), g(x["final_error_deg"], 3),
                               g(x["axis_turn_deg"], 3), x["without_axis"], x["snaps"], g(x["wall_time"], 3)))))
    L += ["", *table(("`photoshell run` (summary.json)", "rms tracking_error_deg over the turn",
                      "when the lamp starts turning (deg)", "at the end (deg)", "axis turn (deg)",
                      "steps without an axis", "snaps", "wall (s)"), rows)]
    return "\n".join(L)


def fit_rows(fit: dict, label: str) -> tuple:
    aspect = math.sqrt(fit["k1"] / fit["k2"]) if fit["k1"] * fit["k2"] > 0 else None
    return (label, g(fit["k1"], 3), g(fit["k2"], 3), g(fit["mean"], 3), g(fit["angle"], 3), g(aspect, 3),
            g(fit.get("residual"), 2))


FIT_HEAD = ("shape", "k1", "k2", "mean curvature", "k1 along (deg from x)", "aspect sqrt(k1/k2)", "rms off the quadric")


def saddle_block(res: dict) -> str:
    r = res.get("saddle") or {}
    if not r.get("fit"):
        return "\n".join(table(("scene 2", "status"), [("saddle", "not run")]))
    intensity = r["intensity"]
    L = table(FIT_HEAD, [fit_rows(target_quadric(r["target"]), f"target z = {r['target']['a']:g} (x^2 - y^2)"),
                         fit_rows(r["first_fit"], "the start (iteration 0)"),
                         fit_rows(r["fit"], f"designed (iteration {r['best']})")])
    m = r["mean_curvature"]
    L += ["", *table(("mean curvature averaged over the sheet, 1/(2A) oint grad z . n ds", "value"), [
        ("target", g(m.get("target"), 3)), ("the start (iteration 0)", g(m["first"], 3)),
        (f"designed (iteration {r['best']})", g(m["best"], 3)),
        (f"every director pattern, in the linear theory: I / 4 at I = {intensity:g}", g(intensity / 4, 3))])]
    return "\n".join(L)


def bowl_block(res: dict) -> str:
    r = res.get("elliptic_bowl") or {}
    if not r.get("fit"):
        return "\n".join(table(("scene 3", "status"), [("elliptic_bowl", "not run")]))
    L = table(FIT_HEAD, [fit_rows(target_quadric(r["target"]), "target"),
                         fit_rows(r["fit"], f"designed (iteration {r['best']})")])
    m = r.get("mask") or {}
    L += ["", *table(("the designed mask", "value"), [
        ("weight: least, largest", f"{g(m.get('min'), 3)}, {g(m.get('max'), 3)}"),
        ("weight: mean (area-weighted)", g(m.get("mean"), 3)),
        ("faces at a bound (0 or 1)", f"{g(100 * m.get('at_bounds', math.nan), 3)} %")])]
    return "\n".join(L)


#: the adjoint gradient's cost against a forward solve (python -m benchmarks.adjoint) and the target
ADJOINT = ROOT / "benchmarks" / "results" / "adjoint.json"
GRADIENT_TARGET = 1.5


def gradient_block(bench: dict | None) -> str:
    """One row per mesh and coupling of the benchmark's medians: a forward solve (from the last
    iterate's equilibrium), the gradient on the equilibrium's factorisation and on Newton's."""
    if not bench:
        return "\n".join(table(("benchmark", "status"), [("`python -m benchmarks.adjoint`", "not run")]))
    rows = []
    for r in bench["results"]:
        sec = r["seconds"]
        rows.append((r["nodes"], r["coupling"], r["unknowns"], r["parameters"], g(sec["forward"]["median"], 3),
                     g(sec["gradient_equilibrium_factor"]["median"], 3), g(r["ratio_equilibrium_factor"], 2),
                     g(r["ratio_newton_factor"], 2),
                     "yes" if max(r["ratio_equilibrium_factor"], r["ratio_newton_factor"]) <= GRADIENT_TARGET else "no"))
    L = table(("vertices", "coupling", "unknowns", "design values", "forward solve (s)", "gradient (s)",
               "gradient / forward", "on Newton's factorisation: gradient / forward",
               f"at most {GRADIENT_TARGET:g} forward solves"), rows)
    L += ["", *table(("measured", "value"), [("command", f"`{bench.get('command', 'python -m benchmarks.adjoint')}`"),
                                             ("machine", C.machine_line(bench.get("machine", {}))),
                                             ("source digest", f"`{bench.get('source_digest', '-')}`"),
                                             ("when", bench.get("timestamp", "-"))])]
    return "\n".join(L)


def provenance_block(res: dict, pics: dict, machine: dict) -> str:
    L = table(("what", "value"), [
        ("regenerate (runs what is missing)", "`python -m studies.design`"),
        ("redraw from the design folders", "`python -m studies.design --report`"),
        ("machine", C.machine_line(machine)), ("niceness of the designs", f"`nice -n {NICE}`"),
        ("numbers", "`studies/results/design.json`")])
    rows = [("known_director", "-", f"`photoshell run {KNOWN_CASE}`")]
    rows += [(name, (r.get("source_digest") or "-")[:12], f"`{command(name)}`") for name, r in res.items()]
    rows += [("run: constant light" if which == "constant" else f"run: {which}'s designed case", "-",
              f"`{C.shown(['photoshell', *[a for a in tracking_run_args(which) if a not in ('-q', '--overwrite')]])}`")
             for which in TRACKING_RUNS]
    L += ["", *table(("design", "source digest", "command"), rows)]
    if pics:
        L += ["", *table(("picture", "command"), [(f"`img/{p.name}`", f"`{how}`") for p, how in pics.values()])]
    return "\n".join(L)


def report() -> None:
    res = {name: measure(name) for name in SCENES}
    made = draw_objectives(res)
    pics = render(res)
    C.save(RESULTS, C.record("design") | {"results": res})
    C.splice(PAGE, "design:scenes", scenes_block(res) + (f"\n\n![objectives](img/{made.name})" if made else ""),
             SOURCE)
    C.splice(PAGE, "design:recover", recover_block(res) + _picture(pics, "recover_director"), SOURCE)
    C.splice(PAGE, "design:saddle", saddle_block(res) + _picture(pics, "saddle"), SOURCE)
    C.splice(PAGE, "design:bowl", bowl_block(res) + _picture(pics, "elliptic_bowl"), SOURCE)
    C.splice(PAGE, "design:tracking", tracking_block(res) + _picture(pics, "tracking")
             + _picture(pics, "tracking_mask"), SOURCE)
    bench = json.loads(ADJOINT.read_text()) if ADJOINT.exists() else None
    C.splice(PAGE, "design:gradient", gradient_block(bench), SOURCE)
    C.splice(PAGE, "design:provenance", provenance_block(res, pics, C.machine_info()), SOURCE)


def _picture(pics: dict, name: str) -> str:
    return f"\n\n![{name}: the designed field, the shape against its target, the objective](img/{pics[name][0].name})" \
        if name in pics else ""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", help="scenes to run (prefixes of their names)")
    ap.add_argument("--rerun", action="store_true")
    ap.add_argument("--report", action="store_true", help="only measure, draw and write")
    args = ap.parse_args(argv)
    if not args.report:
        for name in SCENES:
            if not args.only or any(name.startswith(o) for o in args.only):
                run(name, args.rerun)
    report()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
