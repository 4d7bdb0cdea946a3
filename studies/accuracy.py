"""Error against run time: the flat disc under normal light on a series of meshes.

For the built-in disc mesh (``cases/flat_normal.toml``) at ``mesh.nodes`` in a
geometric series (default (a) 1000 ... 50000, (b) 1000 ... 50000, (c) 500 ... 200000
vertices), at the case schema's default Poisson ratio and bending scheme, this script
measures

(a) the critical intensity (``bifurcations[0].intensity``; schedule I = 0 -> 0.15
    with ``light.max_step = 0.0025`` and ``stability.stop = "bifurcation"``, the
    members of ``studies/table1.py`` for psi = 0);
(b) the equilibrium at I = 0.5 (keyframes 0, 0.025, 0.0375, 0.5 like
    flat_normal): total energy, rim height (mean z of the boundary vertices
    minus mean z of the clamped ones) and the mean principal curvatures;
(c) the analytic cylinder: the discrete bending energy of the disc rolled onto
    the paper's cylinder ansatz at its analytic optimum (I = 0.5; no Newton, one
    energy evaluation), against the closed-form continuum energy
    (``photoshell_cli.analytic.cylinder_ansatz``), split into the rim triangles
    (those with a boundary edge) and the interior ones; and the same split for
    the unlit cylinder patch test of ``studies/cylinder_patch.py``;

and compares every quantity with a reference: the closed form for (c); for (a)
and (b) the Richardson extrapolation q(h) = q0 + C h^p through the three finest
meshes (h = sqrt(area / vertices)) when its order p is plausible, otherwise a
least-squares fit over all members (the page says which, and why). It writes

* ``studies/results/accuracy.json``: every member's numbers and the fits;
* the blocks ``accuracy:NAME`` of ``docs/report/accuracy.md`` (tables and numbers: :func:`blocks`;
  the prose around them is the page's own) and ``docs/report/img/accuracy.png``.

(a) and (b) are ``photoshell run`` subprocesses into ``results/accuracy_lattice/``
(run them niced on a shared machine: ``nice -n 19 python -m studies.accuracy
--threads 1``); before each one a tiny run fills the numba cache, so members run
warm. Each member's record keeps the source digest its summary.json records
(``environment.source_digest``). A member whose folder holds a complete summary is
reused when its resolved case has the member's keys (schedule, ``mesh.nodes``,
``material.poisson``, ``model.bending``), its model the series' Poisson ratio and
scheme, and its mesh today's disc at that ``mesh.nodes`` (vertices, triangles and
area: photoshell 0.1's ring meshes had the same vertex counts); for (a) the folders of
``studies/table1.py`` (``results/table1/flat_psi0_n{N}_nu{nu}``) are reused on the
same terms. Records of the JSON from another Poisson ratio, scheme or mesh are dropped
when it is loaded. ``--report`` rewrites the blocks and the picture from the JSON alone.

    nice -n 19 python -m studies.accuracy --threads 1     # run what is missing, then report
    python -m studies.accuracy --report                   # blocks and picture only
    nice -n 19 python -m studies.accuracy --critical-nodes 500,1000 --i05-nodes 500 --cylinder-nodes 500,1000
"""

from __future__ import annotations

import argparse
import functools
import itertools
import json
import math
import os
import time
from pathlib import Path

from studies import lab as C

from photoshell_cli.case.schema import KEYS_BY_PATH

ROOT = C.ROOT
CASE = ROOT / C.FLAT_NORMAL
#: Poisson's ratio of the series: the case schema's default (what flat_normal runs with)
POISSON = KEYS_BY_PATH["material.poisson"].default
#: the bending scheme of the series: the schema's default (the paper's)
BENDING = KEYS_BY_PATH["model.bending"].default
THICKNESS, INTENSITY, RADIUS = 0.003, 0.5, 1.0
CRITICAL_END = 0.15
CRITICAL_STEP = C.PAPER_STEP
PATCH_THICKNESS, PATCH_RHO = 0.01, 2.0  # studies/cylinder_patch.py
PAPER_CRITICAL = C.PAPER_TABLE1["flat"][0]
PAPER_ENERGY_GAP = C.PAPER_ENERGY_GAP
DEFAULT_CRITICAL = "1000,2000,3000,6000,12417,25000,50000"
DEFAULT_I05 = "1000,2000,4000,8000,12417,25000,50000"
DEFAULT_CYLINDER = "500,1000,2000,4000,8000,12417,25000,50000,100000,200000"
TOLERANCE_1PCT = 0.01
#: saddle imperfection (stability.imperfection, in L) of the axis check: a reference curvature of
#: +-4e-5, 0.1 % of I_c, enough to pick the cylinder's axis, too small to matter at I = 0.5
AXIS_IMPERFECTION = 2e-5
#: an extrapolation whose order falls outside this range is not trusted as the reference
SANE_ORDER = (0.5, 4.0)
#: ... and the sequence is taken to be in its asymptotic range when that order is also within this
#: fraction of the order through the three members before the finest (the triples one member coarser)
SETTLED = 0.25


# --------------------------------------------------------------------------- members
def critical_overrides(nodes):
    kf = (f"light.keyframes=[{{time=0,intensity=0,psi=0,theta=0}},"
          f"{{time={CRITICAL_END},intensity={CRITICAL_END},psi=0,theta=0}}]")
    return [kf, f"light.max_step={CRITICAL_STEP}", "stability.stop=bifurcation", f"mesh.nodes={nodes}",
            f"material.poisson={POISSON}"]


def i05_overrides(nodes, sign=1, imperfection=0.0, angle=0.0):
    kf = ("light.keyframes=[{time=0,intensity=0,psi=0,theta=0},{time=0.025,intensity=0.025,psi=0,theta=0},"
          "{time=0.0375,intensity=0.0375,psi=0,theta=0},"
          f"{{time={INTENSITY},intensity={INTENSITY},psi=0,theta=0}}]")
    out = [kf, "light.max_step=0.05", f"mesh.nodes={nodes}", f"material.poisson={POISSON}"]
    if sign != 1:
        out.append(f"stability.sign={sign}")
    if imperfection:
        out += [f"stability.imperfection={imperfection:g}", f"stability.imperfection_angle={angle:g}"]
    return out


def expected_case(kind, nodes, sign=1, imperfection=0.0, angle=0.0):
    """The keys a reusable summary's resolved case must have."""
    if kind == "critical":
        return {"mesh.nodes": nodes, "light.max_step": CRITICAL_STEP, "stability.stop": "bifurcation",
                "material.poisson": POISSON, "model.bending": BENDING, "mesh.file": "",
                "light.keyframes": [(0.0, 0.0), (CRITICAL_END, CRITICAL_END)]}
    out = {"mesh.nodes": nodes, "light.max_step": 0.05, "stability.sign": sign, "material.poisson": POISSON,
           "model.bending": BENDING, "mesh.file": "",
           "stability.imperfection": float(imperfection),
           "light.keyframes": [(0.0, 0.0), (0.025, 0.025), (0.0375, 0.0375), (INTENSITY, INTENSITY)]}
    if imperfection:
        out["stability.imperfection_angle"] = float(angle)
    return out


def case_matches(case, expected):
    for key, want in expected.items():
        section, name = key.split(".")
        got = case.get(section, {}).get(name)
        if name == "keyframes":
            got = [(k["time"], k["intensity"]) for k in got or []]
            if len(got) != len(want) or any(abs(a - b) > 1e-12 or abs(c - d) > 1e-12
                                            for (a, c), (b, d) in zip(got, want)):
                return False
        elif got != want:
            return False
    return True


@functools.cache
def mesh_fingerprint(nodes):
    """Vertices, triangles and area of today's built-in disc at ``mesh.nodes = nodes``: what a
    reused summary's or record's mesh must have (the generator has changed before: photoshell
    0.1's concentric rings gave the same vertex counts on other triangles)."""
    import numpy as np

    from photoshell_cli.mesh.generate import disc

    X, T = disc(RADIUS, nodes)
    e1, e2 = X[T[:, 1]] - X[T[:, 0]], X[T[:, 2]] - X[T[:, 0]]
    area = 0.5 * float(np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]).sum())
    return {"vertices": len(X), "triangles": len(T), "area": area}


def mesh_matches(mesh, nodes):
    """Whether ``mesh`` (a summary's ``mesh`` or a member record) is today's disc at ``nodes``."""
    want = mesh_fingerprint(int(nodes))
    return (mesh.get("vertices") == want["vertices"] and mesh.get("triangles") == want["triangles"]
            and mesh.get("area") is not None and abs(mesh["area"] / want["area"] - 1) < 1e-9)


def summary_matches(s, expected):
    """A summary is reusable when its resolved case has the expected keys, its model the series'
    Poisson ratio and bending scheme, and its mesh is today's disc at ``mesh.nodes``."""
    model = s.get("model", {})
    return (case_matches(s.get("case", {}), expected) and model.get("poisson") == POISSON
            and model.get("bending", BENDING) == BENDING and mesh_matches(s.get("mesh", {}), expected["mesh.nodes"]))


def stale_records(data, check_mesh=True):
    """Drop the member records of another Poisson ratio, scheme or mesh generator (an older
    results file: its records carry no ``poisson`` or ``triangles``); returns what was dropped."""
    dropped = []
    for kind in ("critical", "i05", "i05_other_branch", "i05_other_axis", "cylinder"):
        for n, rec in list(data.get(kind, {}).items()):
            ok = (rec.get("poisson") == POISSON and rec.get("bending", BENDING) == BENDING
                  and rec.get("triangles") is not None)
            if ok and check_mesh and rec.get("vertices") is not None:
                ok = mesh_matches(rec, rec.get("nodes", n))
            if not ok:
                dropped.append(f"{kind} {n}")
                del data[kind][n]
    return dropped


def run_member(folder, overrides, expected, reuse=(), timeout=4 * 3600):
    """Summary of a complete member of the expected case: reused from ``folder`` or ``reuse``,
    or run into ``folder`` after a warm-up run (None if the run did not complete)."""
    def accept(s):
        return summary_matches(s, expected)

    s, where, warm = C.run_member(CASE, folder, overrides, reuse=reuse, accept=accept, timeout=timeout, warm=True)
    complete = s is not None and s.get("status") == "complete" and accept(s)
    return (s if complete else None), where, warm


def common(s, folder):
    tot = C.step_totals(s)
    return {"folder": C.rel(folder), "vertices": s["mesh"]["vertices"], "triangles": s["mesh"].get("triangles"),
            "area": s["mesh"]["area"], "poisson": s.get("model", {}).get("poisson"),
            "bending": s.get("model", {}).get("bending"), "threads": s.get("model", {}).get("threads"),
            "h": math.sqrt(s["mesh"]["area"] / s["mesh"]["vertices"]),
            "wall_time": s["wall_time"], "steps": tot["steps"],
            "outside_steps": s["wall_time"] - tot["wall_time"],
            "newton_iterations": int(tot["newton_iterations"]), "factorizations": int(tot["factorizations"]),
            "backend": s["environment"]["linear_solver"],
            "source_digest": s["environment"].get("source_digest"),
            "started": s.get("started"), "photoshell": s.get("photoshell_version")}


def extract_critical(s, folder):
    out = common(s, folder)
    loss = C.first(s)
    out["bifurcations"] = [{k: b.get(k) for k in ("kind", "intensity", "tolerance", "note")}
                           for b in s.get("bifurcations", [])]
    if loss is not None:
        out.update(critical_intensity=loss["intensity"], tolerance=loss["tolerance"],
                   modes_held=loss.get("modes_held"),
                   first_split=loss.get("first_split_intensity"), eigenvalue_gap=loss.get("eigenvalue_gap"),
                   mode_direction_deg=loss.get("mode_direction_deg"), analysis_time=loss.get("wall_time"))
    return out


def rim_height_from_series(folder):
    """Mean z of the boundary vertices minus mean z of the clamped ones, last written step."""
    import numpy as np

    from photoshell_cli.mesh.quality import boundary_edges
    from photoshell_cli.output.reader import read_series

    last = read_series(folder)[-1]
    z = last["points"][:, 2]
    rim = np.unique(boundary_edges(last["triangles"]))
    fixed = np.asarray(last["point_data"]["fixed"]).ravel().astype(bool)
    return float(z[rim].mean() - z[fixed].mean()), float(last["time"])


def extract_i05(s, folder):
    out = common(s, folder)
    last = s["steps"][-1]
    k1, k2 = last["mean_principal_curvatures"]
    rim, rim_time = rim_height_from_series(folder)
    out.update(intensity=last["intensity"], energy=last["energy"], bending_energy=last["bending_energy"],
               stretching_energy=last["stretching_energy"], k1=k1, k2=k2,
               curvature_direction_deg=last["curvature_direction_deg"], branch=last["branch"],
               rim_height=rim, rim_height_summary=last.get("rim_height"), rim_height_time=rim_time)
    loss = C.first(s)
    out["critical_intensity_on_the_way"] = None if loss is None else loss["intensity"]
    out["as_requested"] = None if loss is None else (loss.get("branch_chosen") or {}).get("as_requested")
    return out


# --------------------------------------------------------------------------- analytic cylinder
def rolled_ansatz(X, curvature, axis_deg):
    """The disc rolled onto the ansatz cylinder whose axis is at ``axis_deg`` from x."""
    import numpy as np

    from photoshell_cli.shell.analytic import cylinder_shape

    a = math.radians(axis_deg)
    Rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    r = cylinder_shape(X[:, :2] @ Rot, curvature)  # coordinates along / across the axis
    r[:, :2] = r[:, :2] @ Rot.T
    return r


def ansatz_triangle_energies(model, X, T, curvature, poisson):
    """``(energies, interior)``: the continuum bending energy of the lit ansatz cylinder (axis
    along x, I = INTENSITY) integrated over each triangle (edge-midpoint rule, exact to h^2),
    and which triangles have no boundary edge."""
    import numpy as np

    c1 = poisson / (2 * (1 - poisson**2))
    c2 = 1 / (2 * (1 + poisson))

    def density(y):
        c = INTENSITY * np.cos(curvature * y)
        m1, m2 = -c, curvature - c
        return THICKNESS**3 / 12 * (c1 * (m1 + m2) ** 2 + c2 * (m1**2 + m2**2))

    interior = np.all(model.stencil[:, 3:] >= 0, axis=1)
    y = X[T][:, :, 1]
    mids = 0.5 * (y + np.roll(y, -1, axis=1))
    return model.area * density(mids).mean(axis=1), interior


def cylinder_member(nodes, angles=(0.0, 45.0, 90.0), threads=0):
    """Discrete energies of the rolled ansatz (lit) and of the patch test (unlit) on one mesh
    (``threads``: of the assembly, 0 one per core)."""
    import numpy as np

    from photoshell_cli.mesh.generate import disc
    from photoshell_cli.shell.analytic import cylinder_ansatz
    from photoshell_cli.shell.light import Light
    from photoshell_cli.shell.model import ShellModel

    ans = cylinder_ansatz(INTENSITY, thickness=THICKNESS, poisson=POISSON)
    k = ans["curvature"]
    t0 = time.perf_counter()
    X, T = disc(RADIUS, nodes)
    t_mesh = time.perf_counter() - t0
    model = ShellModel(X, T, THICKNESS, 1.0, POISSON, np.zeros(len(X), bool), threads=threads)
    light = Light.of(INTENSITY, 0.0, 0.0)
    t_model = time.perf_counter() - t0 - t_mesh
    energies = {}
    for a in angles:
        ev = model.evaluate((rolled_ansatz(X, k, a) - X).ravel(), light, 0)
        energies[f"{a:g}"] = {"bending": ev.parts["bending"], "stretching": ev.parts["stretching"]}
    t_eval = (time.perf_counter() - t0 - t_mesh - t_model) / len(angles)
    # split at axis 0: rim triangles (a boundary edge) against interior ones
    exact_tri, interior = ansatz_triangle_energies(model, X, T, k, POISSON)
    f = model.fields((rolled_ansatz(X, k, 0.0) - X).ravel(), light)
    disc_tri = f["bending_energy_density"] * model.area
    E = ans["energy"]
    split = {"rim": float((disc_tri[~interior] - exact_tri[~interior]).sum() / E),
             "interior": float((disc_tri[interior] - exact_tri[interior]).sum() / E),
             "polygon": float(exact_tri.sum() / E - 1.0), "rim_triangles": int((~interior).sum())}
    # the unlit patch test (studies/cylinder_patch.py): rho = 2, t = 0.01, axis along x
    patch = ShellModel(X, T, PATCH_THICKNESS, 1.0, POISSON, np.zeros(len(X), bool), threads=threads)
    rp = rolled_ansatz(X, 1.0 / PATCH_RHO, 0.0)
    fp = patch.fields((rp - X).ravel())
    D = PATCH_THICKNESS**3 / (12 * (1 - POISSON**2))
    ex = D * patch.area / (2 * PATCH_RHO**2)
    ep = fp["bending_energy_density"] * patch.area
    Ep = ex.sum()
    pc = fp["principal_curvatures"][interior, 0]
    patch_out = {"total": float(ep.sum() / Ep - 1), "rim": float((ep[~interior] - ex[~interior]).sum() / Ep),
                 "interior": float((ep[interior] - ex[interior]).sum() / Ep),
                 "curvature_scatter": float(np.std(pc) * PATCH_RHO)}
    return {"nodes": nodes, "vertices": len(X), "triangles": len(T), "poisson": POISSON, "bending": BENDING,
            "source_digest": C.source_digest(), "threads": model.threads, "area": float(model.area.sum()),
            "h": math.sqrt(float(model.area.sum()) / len(X)), "curvature": k, "continuum_energy": E,
            "energies": energies, "split": split, "patch": patch_out,
            "time_mesh": t_mesh, "time_model": t_model, "time_evaluate": t_eval,
            "wall_time": t_mesh + t_model + t_eval}


# --------------------------------------------------------------------------- convergence fits
def richardson(h, q):
    """Fit ``q = q0 + C h^p`` exactly through three members (h descending).

    Returns ``{"q0", "C", "p"}``, or ``{"q0": None, "why": ...}`` when the three
    values are not monotone (the sequence oscillates) or imply p <= 0.
    """
    from scipy.optimize import brentq

    (h0, h1, h2), (q0_, q1, q2) = h, q
    d1, d2 = q0_ - q1, q1 - q2
    if d1 == 0.0 or d2 == 0.0 or (d1 > 0) != (d2 > 0):
        return {"q0": None, "C": None, "p": None,
                "why": "the three finest values are not monotone (the sequence oscillates)"}
    ratio = d1 / d2

    def g(p):
        return (h0**p - h1**p) / (h1**p - h2**p) - ratio

    lo, hi = 1e-3, 12.0
    if g(lo) >= 0.0:
        return {"q0": None, "C": None, "p": None,
                "why": f"the last two differences do not shrink fast enough for a positive order "
                       f"(ratio {ratio:.2f})"}
    if g(hi) <= 0.0:
        return {"q0": None, "C": None, "p": None, "why": f"order above {hi:g} (ratio {ratio:.3g})"}
    p = brentq(g, lo, hi, xtol=1e-12)
    C = d2 / (h1**p - h2**p)
    return {"q0": q2 - C * h2**p, "C": C, "p": p}


def slope_fit(h, err):
    """Least-squares line through (log h, log err): ``{"p", "C"}`` with err ~ C h^p."""
    import numpy as np

    h, err = np.asarray(h, float), np.asarray(err, float)
    ok = err > 0
    if ok.sum() < 2:
        return {"p": None, "C": None}
    p, logC = np.polyfit(np.log(h[ok]), np.log(err[ok]), 1)
    return {"p": float(p), "C": float(math.exp(logC))}


def power_fit(h, q):
    """Least-squares ``q = q0 + C h^p`` over every member (needs four or more).

    Returns ``{"q0", "C", "p", "scatter"}`` (``scatter``: rms residual over |q0|),
    or ``{"q0": None, "why": ...}``."""
    import numpy as np
    from scipy.optimize import least_squares

    h, q = np.asarray(h, float), np.asarray(q, float)
    if len(h) < 4:
        return {"q0": None, "C": None, "p": None, "why": "fewer than four members"}
    scale = float(np.max(np.abs(q))) or 1.0
    hs = h / h.max()
    best = None
    for p0 in (0.5, 1.0, 2.0, 3.0):
        A = np.c_[np.ones_like(hs), hs**p0]
        c0 = np.linalg.lstsq(A, q / scale, rcond=None)[0]
        res = least_squares(lambda x: x[0] + x[1] * hs ** x[2] - q / scale, [c0[0], c0[1], p0],
                            bounds=([-np.inf, -np.inf, 0.1], [np.inf, np.inf, 8.0]))
        if best is None or res.cost < best.cost:
            best = res
    q0, C, p = best.x
    q0, C = q0 * scale, C * scale / h.max() ** p
    resid = q - (q0 + C * h**p)
    return {"q0": float(q0), "C": float(C), "p": float(p),
            "scatter": float(np.sqrt(np.mean(resid**2)) / abs(q0)), "at_bound": bool(p <= 0.1001 or p >= 7.999)}


def fixed_order_fit(h, q, p):
    """Least-squares ``q = q0 + C h^p`` at a given order p: ``{"q0", "C", "p"}``."""
    import numpy as np

    h, q = np.asarray(h, float), np.asarray(q, float)
    A = np.c_[np.ones_like(h), h**p]
    q0, C = np.linalg.lstsq(A, q, rcond=None)[0]
    return {"q0": float(q0), "C": float(C), "p": float(p)}


def one_percent(members, err, fit, area, times):
    """The coarsest member from which every finer one is within 1 %, and the fitted estimate."""
    import numpy as np

    order = np.argsort([m["vertices"] for m in members])
    first = None
    for i in reversed(order):
        if err[i] < TOLERANCE_1PCT:
            first = i
        else:
            break
    out = {"member": None if first is None else int(members[first]["vertices"]),
           "member_time": None if first is None else float(times[first])}
    if fit.get("p") and fit["p"] > 0 and fit.get("C"):
        h1 = (TOLERANCE_1PCT / fit["C"]) ** (1.0 / fit["p"])
        n1 = area / h1**2
        nn = np.array([m["vertices"] for m in members], float)
        tt = np.asarray(times, float)
        a, b = np.polyfit(np.log(nn), np.log(tt), 1)
        out.update(fitted_vertices=float(n1), fitted_time=float(math.exp(b) * n1**a),
                   time_exponent=float(a), extrapolated=bool(n1 > nn.max() or n1 < nn.min()))
    return out


def quantity_series(data):
    """Every quantity: its members (sorted coarse to fine), values, times and reference."""
    out = []
    crit = sorted((m for m in data["critical"].values() if m.get("critical_intensity") is not None),
                  key=lambda m: m["vertices"])
    if crit:
        out.append({"key": "critical_intensity", "label": "(a) critical intensity I_c", "members": crit,
                    "values": [m["critical_intensity"] for m in crit],
                    "times": [m["wall_time"] for m in crit], "exact": None})
    i05 = sorted((m for m in data["i05"].values() if m.get("energy") is not None), key=lambda m: m["vertices"])
    for key, label in (("energy", "(b) energy at I = 0.5"), ("rim_height", "(b) rim height at I = 0.5"),
                       ("k1", "(b) k1 at I = 0.5"), ("k2", "(b) k2 at I = 0.5")):
        if i05:
            out.append({"key": key, "label": label, "members": i05, "values": [m[key] for m in i05],
                        "times": [m["wall_time"] for m in i05], "exact": None})
    cyl = sorted(data["cylinder"].values(), key=lambda m: m["vertices"])
    if cyl:
        out.append({"key": "cylinder_energy", "label": "(c) analytic cylinder energy", "members": cyl,
                    "values": [m["energies"]["0"]["bending"] for m in cyl],
                    "times": [m["wall_time"] for m in cyl], "exact": cyl[0]["continuum_energy"]})
    return out


def analyse(series):
    """Richardson on the three finest, errors, least-squares order, 1 % resolution."""
    import numpy as np

    for q in series:
        h = [m["h"] for m in q["members"]]
        v = q["values"]
        q["richardson"] = richardson(h[-3:], v[-3:]) if len(v) >= 3 else {"q0": None, "why": "fewer than 3"}
        q["power_fit"] = power_fit(h, v)
        q["order1"] = fixed_order_fit(h, v, 1.0)
        q["order2"] = fixed_order_fit(h, v, 2.0)
        pf = q["power_fit"]
        if q["exact"] is not None:
            ref, kind = q["exact"], "closed form"
        elif q["richardson"]["q0"] is not None and SANE_ORDER[0] <= q["richardson"]["p"] <= SANE_ORDER[1]:
            ref, kind = q["richardson"]["q0"], "Richardson, three finest"
        elif pf.get("q0") is not None and SANE_ORDER[0] <= pf["p"] <= SANE_ORDER[1]:
            ref, kind = pf["q0"], "power fit, all members"
        else:
            ref, kind = q["order1"]["q0"], "p = 1 fit, all members"
        q["reference"] = ref
        q["reference_kind"] = kind
        if ref is None:
            q["errors"] = None
            q["fit"] = {"p": None, "C": None}
            q["one_percent"] = None
            continue
        err = [abs(x - ref) / abs(ref) for x in v]
        q["errors"] = err
        q["signed_errors"] = [(x - ref) / abs(ref) for x in v]
        q["fit"] = slope_fit(h, err)
        area = float(np.mean([m["area"] for m in q["members"]]))
        q["one_percent"] = one_percent(q["members"], err, q["fit"], area, q["times"])
        if q["exact"] is not None:
            for fit in (q["richardson"], q["power_fit"]):
                if fit.get("q0") is not None:
                    fit["q0_error"] = (fit["q0"] - ref) / abs(ref)
        diffs = [b - a for a, b in itertools.pairwise(v)]
        q["monotone"] = all(d > 0 for d in diffs) or all(d < 0 for d in diffs)
    return series


# --------------------------------------------------------------------------- report
def fmt(x, spec=".4g"):
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def pct(x, digits=2):
    return "—" if x is None else f"{100 * x:.{digits}f} %"


def spct(x, digits=2):
    return "—" if x is None else f"{100 * x:+.{digits}f} %"


def plot(series, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 5.4))
    markers = {"critical_intensity": "o", "energy": "s", "rim_height": "^", "k1": "v", "k2": "<",
               "cylinder_energy": "D"}
    for i, q in enumerate(series):
        if q["errors"] is None:
            continue
        c = f"C{i}"
        err = np.array(q["errors"])
        t = np.array(q["times"])
        h = np.array([m["h"] for m in q["members"]])
        ok = err > 0
        p = q["fit"]["p"]
        label = f"{q['label']} (p = {p:.2f})" if p is not None else q["label"]
        ax1.loglog(t[ok], err[ok], marker=markers.get(q["key"], "o"), color=c, label=q["label"])
        for m, x, y in zip(q["members"], t, err):
            if y > 0:
                ax1.annotate(f"{m['vertices']}", (x, y), textcoords="offset points", xytext=(4, 3),
                             fontsize=6.5, color=c)
        ax2.loglog(h[ok], err[ok], marker=markers.get(q["key"], "o"), color=c, ls="none", label=label)
        if p is not None:
            hh = np.geomspace(h.min(), h.max(), 20)
            ax2.loglog(hh, q["fit"]["C"] * hh**p, color=c, lw=1)
    for ax in (ax1, ax2):
        ax.axhline(TOLERANCE_1PCT, color="0.5", ls="--", lw=0.8)
        ax.grid(True, which="both", lw=0.3, alpha=0.5)
    ax1.set_xlabel("wall time (s); (c): mesh + model + one energy evaluation")
    ax1.set_ylabel("relative error against the reference")
    ax1.set_title("error against wall time (labels: vertices)")
    ax2.set_xlabel("h = sqrt(area / vertices)")
    ax2.set_title("error against h, least-squares slopes p")
    ax2.invert_xaxis()
    from matplotlib.ticker import NullFormatter

    ax2.xaxis.set_minor_formatter(NullFormatter())
    ax1.legend(fontsize=7.5, loc="lower left")
    ax2.legend(fontsize=7.5, loc="lower left")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=130)
    plt.close(fig)
    tmp.replace(path)


def report(data, args):
    series = analyse(quantity_series(data))
    data["analysis"] = {q["key"]: {k: q.get(k) for k in ("label", "reference", "reference_kind", "richardson",
                                                        "power_fit", "order1", "order2", "monotone", "errors",
                                                        "signed_errors",
                                                        "fit", "one_percent")}
                        | {"vertices": [m["vertices"] for m in q["members"]], "values": q["values"],
                           "times": q["times"]} for q in series}
    C.save(args.out, data, measured=not args.report)
    plot(series, args.docs / "img" / "accuracy.png")
    page = args.docs / "accuracy.md"
    for name, text in blocks(data, series).items():
        C.splice(page, f"accuracy:{name}", text, "studies/accuracy.py")
    print(f"wrote {C.rel(args.out)}, the accuracy blocks of {C.rel(page)} and "
          f"{C.rel(args.docs / 'img' / 'accuracy.png')}")


def simulations(data) -> list[dict]:
    """Every simulated member ((a), (b) and the checks) that has a record."""
    return [m for kind in ("critical", "i05", "i05_other_branch", "i05_other_axis")
            for m in data.get(kind, {}).values() if m.get("wall_time") is not None]


def duration(seconds: float) -> str:
    return f"{seconds / 3600:.1f} h" if seconds >= 3600 else f"{seconds / 60:.0f} min"


def time_law(members):
    """``(a, b)`` of wall time ~ exp(b) N^a fitted over simulated members, or None."""
    import numpy as np

    pts = [(m["vertices"], m["wall_time"]) for m in members if m.get("wall_time")]
    if len({n for n, _ in pts}) < 2:
        return None
    a, b = np.polyfit(np.log([n for n, _ in pts]), np.log([t for _, t in pts]), 1)
    return float(a), float(b)


def axis_noise(cyl_m) -> float | None:
    """The median spread of (c)'s energy over the axis angles at one mesh, relative to the exact energy."""
    import statistics

    spreads = [(max(v) - min(v)) / m["continuum_energy"] for m in cyl_m
               for v in [[e["bending"] for e in m["energies"].values()]] if len(v) > 1]
    return statistics.median(spreads) if spreads else None


def richardson_used(q) -> bool:
    """Whether a quantity's reference is exact or the Richardson fit through the three finest
    members (its order in SANE_ORDER)."""
    return q["reference_kind"] in ("closed form", "Richardson, three finest")


def settled(q) -> bool:
    """Whether the Richardson order has settled: the three finest members' order within SETTLED
    (relative) of the order through the three members before the finest."""
    tri = [p for _, p in triple_orders(q)]
    return (len(tri) >= 2 and tri[-1] is not None and tri[-2] is not None
            and abs(tri[-1] - tri[-2]) <= SETTLED * abs(tri[-1]))


def asymptotic(q) -> bool:
    """Whether a quantity's reference comes from its asymptotic range: exact, or a Richardson fit
    whose order is plausible (SANE_ORDER) and has settled (``settled``)."""
    return q["reference_kind"] == "closed form" or (richardson_used(q) and settled(q))


def simulated_series(data) -> list[dict]:
    """The analysed quantities of (a) and (b)."""
    return [q for q in analyse(quantity_series(data)) if q["key"] != "cylinder_energy"]


def triple_orders(q) -> list[tuple[str, float | None]]:
    """The Richardson order through each three consecutive members, coarse to fine: where the
    order settles, the sequence is in its asymptotic range."""
    h, v = [m["h"] for m in q["members"]], q["values"]
    out = []
    for i in range(len(v) - 2):
        r = richardson(h[i:i + 3], v[i:i + 3])
        out.append(("/".join(str(m["vertices"]) for m in q["members"][i:i + 3]), r.get("p")))
    return out


def regenerate_command(data) -> str:
    cmd = data.get("command") or "python -m studies.accuracy"
    nice = data.get("niceness")
    return (f"nice -n {nice} " if nice else "nice -n 19 ") + cmd


def compute_seconds(data) -> dict:
    """The page's compute: the members' wall times summed per part (warm-up runs not counted)."""
    part = {kind: sum(m["wall_time"] for m in data.get(kind, {}).values() if m.get("wall_time"))
            for kind in ("critical", "i05", "i05_other_branch", "i05_other_axis", "cylinder")}
    part["failed"] = sum(f.get("wall_time") or 0.0 for f in data.get("failed", {}).values())
    part["total"] = sum(part.values())
    return part


def pairwise_orders(h, err):
    """Observed order between consecutive members: log(e_i / e_i+1) / log(h_i / h_i+1)."""
    out = []
    for i in range(len(h) - 1):
        if err[i] > 0 and err[i + 1] > 0:
            out.append(math.log(err[i] / err[i + 1]) / math.log(h[i] / h[i + 1]))
        else:
            out.append(None)
    return out


def within(q, ref):
    """The coarsest member (vertices, as text) from which every finer one is within 1 % of ref."""
    first = None
    for m, x in sorted(zip(q["members"], q["values"]), key=lambda mx: -mx[0]["vertices"]):
        if abs(x - ref) / abs(ref) < TOLERANCE_1PCT:
            first = m["vertices"]
        else:
            break
    return "no member" if first is None else f"{first:,}"


def kv_table(rows, head=("item", "value")) -> list[str]:
    """``rows`` (label, value) as a two-column table; a row whose value is None is left out."""
    rows = [(a, b) for a, b in rows if b is not None]
    return [f"| {head[0]} | {head[1]} |", "|---|---|", *[f"| {a} | {b} |" for a, b in rows], ""] if rows else []


# --------------------------------------------------------------------------- the page's blocks
def blocks(data, series) -> dict[str, str]:
    """The generated blocks of docs/report/accuracy.md, by name (``accuracy:NAME``): tables and numbers;
    the prose around them is the page's, written by hand."""
    parts = {"provenance": provenance_block(data), "references": references_block(data),
             "summary": summary_block(series), "convergence": convergence_block(data, series),
             "orders": orders_block(series), "critical": critical_block(data, series),
             "i05": i05_block(data, series), "cylinder": cylinder_block(data), "axis": axis_block(data),
             "limits": limits_block(data)}
    return {name: "\n".join(lines).strip() + "\n" for name, lines in parts.items() if lines}


def provenance_block(data) -> list[str]:
    """The code, the machine and the compute of the series; the commands that regenerate it."""
    sims = simulations(data)
    digests = sorted({m["source_digest"] for m in sims if m.get("source_digest")}
                     | {m["source_digest"] for m in data["cylinder"].values() if m.get("source_digest")})
    m = data.get("machine") or {}
    env = (m.get("thread_env") or {}) if isinstance(m, dict) else {}
    t = compute_seconds(data)
    load = data.get("load_average_start") or []
    load_end = data.get("load_average_end") or []
    unknown = [x for x in sims if not x.get("source_digest")]
    return kv_table([
        ("source digest (`photoshell_cli`)", ", ".join(f"`{d}`" for d in digests) or "not recorded"),
        ("members without a source digest", len(unknown) or None),
        ("machine", C.machine_line(data["machine"])),
        ("niceness", data.get("niceness")),
        ("`solver.threads`", data.get("threads") or None),
        ("thread settings", ", ".join(f"{k}={v}" for k, v in sorted(env.items())) or None),
        ("load average, start / end of the last invocation",
         f"{load[0]:.1f} / {load_end[0]:.1f}" if load and load_end else (f"{load[0]:.1f} / —" if load else None)),
        ("conditions", data.get("conditions") or None),
        ("Poisson ratio; `model.bending`", f"{POISSON:g}; `{BENDING}`"),
        ("largest simulated mesh (vertices)", f"{max((x['vertices'] for x in sims), default=0):,}"),
        ("compute: (a) critical intensity (s)", f"{t['critical']:,.0f}"),
        ("compute: (b) I = 0.5 (s)", f"{t['i05']:,.0f}"),
        ("compute: the 2000-vertex checks (s)", f"{t['i05_other_branch'] + t['i05_other_axis']:,.0f}"),
        ("compute: (c) analytic cylinder (s)", f"{t['cylinder']:,.0f}"),
        ("compute: members that did not complete (s)", f"{t['failed']:,.0f}" if t["failed"] else None),
        ("compute: total (warm-up runs not counted)", f"{t['total']:,.0f} s ({duration(t['total'])})"),
        ("(a) bracket of the critical point", bracket(data)),
        ("regenerate", f"`{regenerate_command(data)}`"),
        ("regenerate from the JSON only", "`python -m studies.accuracy --report`"),
    ])


def bracket(data) -> str | None:
    tol = [m["tolerance"] for m in data["critical"].values() if m.get("tolerance")]
    return f"{max(tol):.2g}" if tol else None


def references_block(data) -> list[str]:
    """Whether each reference of (a) and (b) comes from its asymptotic range (the rule in the head)."""
    qs = simulated_series(data)
    if not qs:
        return []
    L = [f"| quantity | reference from | Richardson p, three finest | orders through consecutive triples, "
         f"coarse to fine | p in [{SANE_ORDER[0]:g}, {SANE_ORDER[1]:g}] and settled within {100 * SETTLED:.0f} % |",
         "|---|---|---|---|---|"]
    for q in qs:
        r = q["richardson"]
        orders = ", ".join(fmt(p, ".2f") if p is not None else "none" for _, p in triple_orders(q))
        rich = fmt(r.get("p"), ".2f") if r.get("p") is not None else f"none ({r.get('why') or 'no usable order'})"
        L.append(f"| {q['label']} | {q['reference_kind']} | {rich} | {orders} | "
                 f"{'yes' if asymptotic(q) else 'no'} |")
    return L + [""]


def summary_block(series) -> list[str]:
    """Per quantity: the observed orders, the reference, the error at the paper's mesh, 1 %."""
    L = ["| quantity | asymptotic | Richardson p | power fit p | slope p | reference | from | error at 12417 "
         "vertices | 1 % from (every finer member) | wall time there |",
         "|---|---|---|---|---|---|---|---|---|---|"]
    for q in series:
        paper = next((e for m, e in zip(q["members"], q.get("signed_errors") or []) if m["vertices"] == 12417),
                     None)
        o = q.get("one_percent") or {}
        if o.get("member"):
            at, when = f"{o['member']:,}", f"{o['member_time']:.0f} s"
        elif o.get("fitted_vertices") and o["fitted_vertices"] <= 4 * max(m["vertices"] for m in q["members"]):
            at, when = f"~{o['fitted_vertices']:,.0f} (extrapolated)", f"~{o['fitted_time']:.0f} s (extrapolated)"
        else:
            at, when = "not within the series", "—"
        rp = q["richardson"].get("p")
        L.append(f"| {q['label']} | {'yes' if asymptotic(q) else 'no'} | {fmt(rp, '.2f') if rp is not None else 'none'} | "
                 f"{fmt(q['power_fit'].get('p'), '.2f')} | {fmt(q['fit'].get('p'), '.2f')} | "
                 f"{fmt(q['reference'], '.6g')} | {q['reference_kind']} | {spct(paper)} | {at} | {when} |")
    return L + [""]


def convergence_block(data, series) -> list[str]:
    """(c) by parts at a few meshes: the error of the prescribed cylinder and of the unlit patch,
    split into rim and interior triangles, the curvature scatter, and each part's order."""
    cyl_m = sorted(data["cylinder"].values(), key=lambda m: m["vertices"])
    if not cyl_m:
        return []
    E = cyl_m[0]["continuum_energy"]
    h = [m["h"] for m in cyl_m]
    at = [m for m in cyl_m if m["vertices"] in (1000, 12417, 50000)]
    if cyl_m[-1] not in at:
        at.append(cyl_m[-1])
    parts = {"lit cylinder, total (axis 0)": lambda m: m["energies"]["0"]["bending"] / E - 1,
             "lit cylinder, rim": lambda m: m["split"]["rim"],
             "lit cylinder, interior": lambda m: m["split"]["interior"],
             "unlit patch, total": lambda m: m["patch"]["total"],
             "unlit patch, rim": lambda m: m["patch"]["rim"],
             "unlit patch, interior": lambda m: m["patch"]["interior"]}
    L = ["| error against the continuum | " + " | ".join(f"{m['vertices']:,}" for m in at)
         + " | order in h (least squares) | consecutive orders, min to max | falls at every refinement |",
         "|---|" + "---|" * (len(at) + 3)]
    for name, f in parts.items():
        e = [f(m) for m in cyl_m]
        po = [x for x in pairwise_orders(h, [abs(x) for x in e]) if x is not None]
        falls = all(abs(b) < abs(a) for a, b in itertools.pairwise(e))
        L.append(f"| {name} | " + " | ".join(spct(f(m)) for m in at)
                 + f" | {fmt(slope_fit(h, [abs(x) for x in e])['p'], '.2f')} | "
                 + (f"{min(po):.2f} to {max(po):.2f}" if po else "—") + f" | {'yes' if falls else 'no'} |")
    sc = [m["patch"]["curvature_scatter"] for m in cyl_m]
    L.append("| curvature scatter, std / curvature (not an error) | "
             + " | ".join(f"{m['patch']['curvature_scatter']:.3f}" for m in at)
             + f" | {fmt(slope_fit(h, sc)['p'], '.2f')} | — | — |")
    fitted = (next((q for q in series if q["key"] == "cylinder_energy"), {}).get("one_percent") or {})
    L.append("")
    if fitted.get("fitted_vertices"):
        L += kv_table([("lit cylinder: 1 % by the slope (vertices)", f"{fitted['fitted_vertices']:,.0f}")])
    return L


def orders_block(series) -> list[str]:
    """The fits of every quantity, the orders through consecutive triples, the reference's
    sensitivity to the assumed order, and for (c) both extrapolations against the exact value."""
    L = ["| quantity | reference | from | monotone | Richardson p | power fit p (scatter) | slope p | 1 %: member | "
         "its wall time | fitted N for 1 % | fitted time |",
         "|---|---|---|---|---|---|---|---|---|---|---|"]
    for q in series:
        r, pf = q["richardson"], q["power_fit"]
        o = q.get("one_percent") or {}
        n1 = o.get("fitted_vertices")
        nmax = max(m["vertices"] for m in q["members"])
        if n1 is None:
            fitted, ftime = "—", "—"
        elif n1 > 4 * nmax:
            fitted, ftime = f"beyond the series (~{n1:.1e} by the slope)", "—"
        else:
            fitted = f"{n1:,.0f}" + (" (extrapolated)" if o.get("extrapolated") else "")
            ftime = f"{o['fitted_time']:.0f} s"
        rich = fmt(r.get("p"), ".2f") if r.get("p") is not None else f"none: {r.get('why', '—')}"
        pfs = "—" if pf.get("p") is None else f"{pf['p']:.2f} ({100 * pf['scatter']:.2g} %)"
        L.append(f"| {q['label']} | {fmt(q['reference'], '.6g')} | {q['reference_kind']} | "
                 f"{'yes' if q.get('monotone') else 'no'} | {rich} | {pfs} | {fmt(q['fit'].get('p'), '.2f')} | "
                 f"{format(o['member'], ',') if o.get('member') else 'none'} | "
                 f"{fmt(o.get('member_time'), '.0f')} s | {fitted} | {ftime} |")
    L.append("")
    sims = [q for q in series if q["key"] != "cylinder_energy" and len(q["members"]) >= 3]
    groups = {}
    for q in sims:
        groups.setdefault(tuple(m["vertices"] for m in q["members"]), []).append(q)
    for qs in groups.values():
        heads = [name for name, _ in triple_orders(qs[0])]
        L += ["| Richardson p through | " + " | ".join(heads) + " |", "|---|" + "---|" * len(heads)]
        L += [f"| {q['label']} | " + " | ".join(fmt(p, ".2f") if p is not None else "none"
                                               for _, p in triple_orders(q)) + " |" for q in qs]
        L.append("")
    L += ["| quantity | q0 (p = 1) | q0 (p = 2) | 12417 vertices | error vs reference | vs p = 1 | vs p = 2 |",
          "|---|---|---|---|---|---|---|"]
    for q in series:
        paper = next((x for m, x in zip(q["members"], q["values"]) if m["vertices"] == 12417), None)
        if paper is None:
            continue
        e = [None if r is None else (paper - r) / abs(r) for r in (q["reference"], q["order1"]["q0"],
                                                                 q["order2"]["q0"])]
        L.append(f"| {q['label']} | {q['order1']['q0']:.6g} | {q['order2']['q0']:.6g} | {paper:.6g} | "
                 f"{spct(e[0])} | {spct(e[1])} | {spct(e[2])} |")
    L.append("")
    cyl = next((q for q in series if q["key"] == "cylinder_energy"), None)
    if cyl is not None:
        r, pf = cyl["richardson"], cyl["power_fit"]
        L += ["| (c), exact reference known | p | limit against the exact energy |", "|---|---|---|",
              f"| Richardson, three finest | {fmt(r.get('p'), '.2f')} | {spct(r.get('q0_error'))} |",
              f"| power fit, every member | {fmt(pf.get('p'), '.2f')} | {spct(pf.get('q0_error'))} |", ""]
        noise = axis_noise(cyl["members"])
        L += kv_table([("(c): median spread over the axis angle at one mesh", None if noise is None else pct(noise, 2))])
    return L


def critical_block(data, series) -> list[str]:
    """(a): every member, and the critical intensity against its references."""
    from studies.table1 import classical_threshold

    by = {q["key"]: q for q in series}
    crit = sorted(data["critical"].values(), key=lambda m: m["nodes"])
    if not crit:
        return []
    q = by.get("critical_intensity")
    errs = {m["vertices"]: e for m, e in zip(q["members"], q.get("signed_errors") or [])} if q else {}
    i05 = data["i05"]
    L = ["| vertices | h | wall time (s) | set-up (s) | steps | I_c | error | I_c on the (b) path | difference | folder |",
         "|---|---|---|---|---|---|---|---|---|---|"]
    rows = sorted([("a", m) for m in crit] + [("b", m) for k, m in i05.items() if k not in data["critical"]],
                  key=lambda r: r[1]["vertices"])
    for which, m in rows:
        if which == "b":  # a (b) mesh without an (a) member: its I_c from the (b) path only
            L.append(f"| {m['vertices']} | {m['h']:.4f} | — | — | — | not run | — | "
                     f"{fmt(m.get('critical_intensity_on_the_way'), '.6f')} | — | |")
            continue
        ic = m.get("critical_intensity")
        other = i05.get(str(m["nodes"]), {}).get("critical_intensity_on_the_way")
        note = "" if ic is not None else "no crossing: " + "; ".join(
            b.get("note") or b["kind"] for b in m.get("bifurcations", []))
        diff = f"{abs(ic - other):.1e}" if ic is not None and other is not None else "—"
        L.append(f"| {m['vertices']} | {m['h']:.4f} | {m['wall_time']:.0f} | {m['outside_steps']:.1f} | "
                 f"{m['steps']} | {fmt(ic, '.6f') if ic is not None else note} | "
                 f"{spct(errs.get(m['vertices']), 3)} | {fmt(other, '.6f')} | {diff} | `{m['folder']}` |")
    L.append("")
    if q is None:
        return L
    v = dict(zip([m["vertices"] for m in q["members"]], q["values"]))
    lo, hi = min(v), max(v)
    rel = [abs(m["critical_intensity"] - o) / m["critical_intensity"] for n, m in crit_pairs(data)
           for o in [i05[n]["critical_intensity_on_the_way"]]]
    held = sorted({m["modes_held"] for m in crit if m.get("critical_intensity") is not None
                   and m.get("modes_held") is not None})
    L += ["| I_c | value | 1 % from (vertices) |", "|---|---|---|",
          f"| reference ({q['reference_kind']}) | {q['reference']:.5f} | {within(q, q['reference'])} |",
          f"| least squares, p = 1 | {q['order1']['q0']:.5f} | {within(q, q['order1']['q0'])} |",
          f"| least squares, p = 2 | {q['order2']['q0']:.5f} | {within(q, q['order2']['q0'])} |",
          f"| the paper's Table 1 | {PAPER_CRITICAL} | — |",
          f"| classical natural-curvature estimate (studies/table1.py) | {classical_threshold(POISSON, THICKNESS):.4f} | — |",
          ""]
    L += kv_table([(f"change from {lo:,} to {hi:,} vertices", f"{100 * (v[lo] - v[hi]) / v[hi]:+.1f} %"),
                   ("(a) against the (b) path: largest relative difference", f"{max(rel):.1e}" if rel else None),
                   ("modes held by the members that crossed", " or ".join(map(str, held)) if held else None)])
    return L


def crit_pairs(data):
    """(nodes, (a) member) of the meshes where (a) and the (b) path both found the critical point."""
    i05 = data["i05"]
    return [(n, m) for n, m in sorted(data["critical"].items(), key=lambda kv: int(kv[0]))
            if m.get("critical_intensity") is not None
            and i05.get(n, {}).get("critical_intensity_on_the_way") is not None]


def i05_block(data, series) -> list[str]:
    """(b): every member, the energy's gap to the analytic cylinder like for like, and where each
    quantity is within 1 %."""
    by = {q["key"]: q for q in series}
    i05 = sorted(data["i05"].values(), key=lambda m: m["nodes"])
    if not i05:
        return []
    errs = {k: {m["vertices"]: e for m, e in zip(by[k]["members"], by[k].get("signed_errors") or [])}
            for k in ("energy", "rim_height", "k1", "k2") if k in by}
    L = ["| vertices | wall time (s) | set-up (s) | steps | energy | error | rim height | error | k1 | "
         "error | k2 | error | curvature direction (deg) |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for m in i05:
        v = m["vertices"]
        L.append(f"| {v} | {m['wall_time']:.0f} | {m['outside_steps']:.1f} | {m['steps']} | "
                 f"{m['energy']:.5e} | {spct(errs.get('energy', {}).get(v))} | {m['rim_height']:.5f} | "
                 f"{spct(errs.get('rim_height', {}).get(v))} | {m['k1']:.5f} | {spct(errs.get('k1', {}).get(v))} | "
                 f"{m['k2']:.5f} | {spct(errs.get('k2', {}).get(v), 1)} | {m['curvature_direction_deg']:.1f} |")
    L.append("")
    e = by.get("energy")
    cyl = {m["vertices"]: m for m in data["cylinder"].values()}
    rows = []
    if e is not None:
        sim = dict(zip([m["vertices"] for m in e["members"]], e["values"]))
        diffs = [b - a for a, b in itertools.pairwise(e["values"])]
        rows.append(("energy converges from", "above" if all(d < 0 for d in diffs) else
                     "below" if all(d > 0 for d in diffs) else "neither (not monotone)"))
        if 12417 in sim and 12417 in cyl:
            ans_c, ans_d = cyl[12417]["continuum_energy"], cyl[12417]["energies"]["0"]["bending"]
            s12 = sim[12417]
            rows += [("energy at 12417 vertices", f"{s12:.5e}"),
                     ("against the reference at p = 2 / p = 1 / the reference",
                      f"{spct((s12 - e['order2']['q0']) / e['order2']['q0'])} / "
                      f"{spct((s12 - e['order1']['q0']) / e['order1']['q0'])} / "
                      f"{spct(e['signed_errors'][[m['vertices'] for m in e['members']].index(12417)])}"),
                     ("the paper's gap, analytic cylinder against the simulation", f"{100 * PAPER_ENERGY_GAP:.1f} %"),
                     ("gap: continuum ansatz against the 12417-vertex simulation", f"{100 * (ans_c / s12 - 1):.1f} %"),
                     ("gap: continuum ansatz against the extrapolated simulation",
                      f"{100 * (ans_c / e['reference'] - 1):.1f} % ({ans_c:.4e} against {e['reference']:.5e})"),
                     ("gap: both on the 12417-vertex mesh", f"{100 * (ans_d / s12 - 1):.1f} % (ansatz {ans_d:.4e})")]
    for key in ("rim_height", "k1", "k2"):
        q = by.get(key)
        if q is None or q.get("errors") is None:
            continue
        rows.append((f"{q['label']}: 1 % from (vertices); monotone",
                     f"{within(q, q['reference'])}; {'yes' if q.get('monotone') else 'no'}"))
    k = by.get("k1"), by.get("k2")
    if all(k):
        rows.append(("k2 / k1 on the finest mesh", f"{k[1]['values'][-1] / k[0]['values'][-1]:.3f}"))
    return L + kv_table(rows)


def cylinder_block(data) -> list[str]:
    """(c): every mesh, its error at three axis angles and by parts, and the orders between
    consecutive members."""
    cyl_m = sorted(data["cylinder"].values(), key=lambda m: m["nodes"])
    if not cyl_m:
        return []
    E = cyl_m[0]["continuum_energy"]
    L = kv_table([("continuum energy of the ansatz at its optimum (closed form)", f"{E:.6e}"),
                  ("its curvature", fmt(cyl_m[0].get("curvature"), ".6f"))])
    L += ["| vertices | h | time (s) | axis 0 | axis 45 | axis 90 | rim | interior | polygon | patch total | "
          "patch rim | patch interior | scatter (std rho) |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for m in cyl_m:
        e = {a: m["energies"][a]["bending"] / E - 1 for a in m["energies"]}
        sp, pa = m["split"], m["patch"]
        L.append(f"| {m['vertices']} | {m['h']:.4f} | {m['wall_time']:.1f} | {spct(e['0'])} | {spct(e['45'])} | "
                 f"{spct(e['90'])} | {spct(sp['rim'])} | {spct(sp['interior'])} | {spct(sp['polygon'], 3)} | "
                 f"{spct(pa['total'])} | {spct(pa['rim'])} | {spct(pa['interior'])} | "
                 f"{pa['curvature_scatter']:.3f} |")
    L.append("")
    h = [m["h"] for m in cyl_m]
    parts = {"total (axis 0)": [m["energies"]["0"]["bending"] / E - 1 for m in cyl_m],
             "rim": [m["split"]["rim"] for m in cyl_m], "interior": [m["split"]["interior"] for m in cyl_m],
             "patch rim": [-m["patch"]["rim"] for m in cyl_m],
             "patch interior": [m["patch"]["interior"] for m in cyl_m]}
    L += ["| order between | " + " | ".join(f"{a['vertices']}->{b['vertices']}" for a, b in itertools.pairwise(cyl_m))
          + " | least squares |",
          "|---|" + "---|" * len(cyl_m)]
    for name, e in parts.items():
        po = pairwise_orders(h, [abs(x) for x in e])
        ls = slope_fit(h, [abs(x) for x in e])["p"]
        L.append(f"| {name} | " + " | ".join(fmt(x, '.2f') for x in po) + f" | {fmt(ls, '.2f')} |")
    return L + [""]


def axis_block(data) -> list[str]:
    """The 2000-vertex checks of the cylinder's axis: the states, and how far they are apart."""
    base = data["i05"].get("2000")
    if not base:
        return []
    other = data.get("i05_other_branch", {}).get("2000")
    axis = data.get("i05_other_axis", {}).get("2000")
    L = ["| 2000 vertices | curvature direction (deg) | energy | rim height | k1 | k2 | wall time (s) |",
         "|---|---|---|---|---|---|---|"]
    for name, m in (("stability.sign = +1 (default)", base), ("stability.sign = -1", other),
                    (f"saddle imperfection {AXIS_IMPERFECTION:g} at "
                     f"{fmt(axis and axis.get('imperfection_angle'), 'g')} deg", axis)):
        if m:
            L.append(f"| {name} | {m['curvature_direction_deg']:.2f} | {m['energy']:.6e} | "
                     f"{m['rim_height']:.6f} | {m['k1']:.6f} | {m['k2']:.6f} | {m['wall_time']:.0f} |")
    L.append("")
    rows = [("curvature direction of (b), coarse to fine (deg)",
             ", ".join(f"{m['curvature_direction_deg']:.0f}" for m in sorted(data["i05"].values(),
                                                                           key=lambda m: m["vertices"])))]
    cyl = [m for m in sorted(data["cylinder"].values(), key=lambda m: m["vertices"])
           if m["vertices"] in (2000, 12417, 50000)]
    for m in cyl:
        v = [m["energies"][a]["bending"] for a in m["energies"]]
        rows.append((f"(c) at {m['vertices']} vertices: spread over the axis angles {', '.join(m['energies'])} deg",
                     f"{100 * (max(v) - min(v)) / min(v):.2f} %"))
    if other:
        asked = other.get("as_requested")
        rows += [("sign = -1 against +1: energies apart (relative)", f"{abs(other['energy'] / base['energy'] - 1):.0e}"),
                 ("sign = -1: the same state as +1", "yes" if abs(other["energy"] / base["energy"] - 1) < 1e-6 else "no"),
                 ("sign = -1: `branch_chosen.as_requested`", "not recorded" if asked is None else str(asked).lower())]
    if axis:
        crit = next((m["critical_intensity"] for m in data["critical"].values()
                     if m["vertices"] == base["vertices"] and m.get("critical_intensity")), None)
        turned = abs((axis["curvature_direction_deg"] - base["curvature_direction_deg"] + 90.0) % 180.0 - 90.0)
        d = {k: axis[k] / base[k] - 1 for k in ("energy", "rim_height", "k1", "k2")}
        rows += [("imperfection: reference curvature", f"+-{2 * axis['imperfection']:g}"),
                 ("imperfection: share of I_c", f"{100 * 2 * axis['imperfection'] / crit:.1g} %" if crit else None),
                 ("imperfection: axis turned by (deg)", f"{turned:.1f}"),
                 ("imperfection: energy, rim height, k1, k2 against +1",
                  f"{spct(d['energy'], 3)}, {spct(d['rim_height'], 3)}, {spct(d['k1'], 3)}, {spct(d['k2'], 2)}")]
    return L + kv_table(rows)


def limits_block(data) -> list[str]:
    """What the series leaves out, in numbers: the wall-time law and what finer members would
    cost, the rim part's noisy orders, reused and failed members."""
    sims = simulations(data)
    rows = []
    law = time_law(list(data["i05"].values()))
    finest = max((m["vertices"] for m in sims), default=None)
    if law is not None and finest is not None:
        a, b = law
        rows.append(("(b) wall time ~ N^a: a", f"{a:.2f}"))
        for n in [n for n in (25000, 50000, 100000) if n > finest][:2]:
            rows.append((f"(b) at {n:,} vertices by that law (min)", f"{math.exp(b) * n ** a / 60:.0f}"))
    cyl_m = sorted(data["cylinder"].values(), key=lambda m: m["vertices"])
    po = [x for x in pairwise_orders([m["h"] for m in cyl_m], [abs(m["split"]["rim"]) for m in cyl_m])
          if x is not None]
    if len(po) >= 3:
        rows.append(("(c) rim part: orders between consecutive members", f"{min(po):.2f} to {max(po):.2f}"))
    reused = sorted((m for m in data["critical"].values() if "table1" in m.get("folder", "")),
                    key=lambda m: m["vertices"])
    rows.append(("(a) members reused from studies/table1.py (vertices)",
                 ", ".join(f"{m['vertices']:,}" for m in reused) or None))
    for k, f in sorted((data.get("failed") or {}).items()):
        rows.append((f"did not complete: {k}", f"`{f['folder']}`: {f['status']}"
                     + (f", {f['reason']}" if f.get("reason") else "")
                     + (f", {f['wall_time']:.0f} s" if f.get("wall_time") else "")))
    return kv_table(rows)


# --------------------------------------------------------------------------- main
def parse_nodes(text):
    return [int(v) for v in text.split(",") if v.strip()] if text else []


def load(path):
    if path.exists():
        return json.loads(path.read_text())
    return {"machine": C.machine_info(), "critical": {}, "i05": {}, "i05_other_branch": {}, "cylinder": {}}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--critical-nodes", default=DEFAULT_CRITICAL, help="mesh.nodes of (a), comma list")
    ap.add_argument("--i05-nodes", default=DEFAULT_I05, help="mesh.nodes of (b), comma list")
    ap.add_argument("--cylinder-nodes", default=DEFAULT_CYLINDER, help="mesh.nodes of (c), comma list")
    ap.add_argument("--branch-check", default="2000",
                    help="mesh.nodes at which (b) is also run with stability.sign = -1")
    ap.add_argument("--axis-check", default="2000",
                    help="mesh.nodes at which (b) is also run with a saddle imperfection that turns the "
                         "cylinder's axis by 90 degrees")
    ap.add_argument("--workdir", type=Path, default=ROOT / "results" / "accuracy_lattice",
                    help="the member folders (an earlier results/accuracy/ holds photoshell 0.1's ring-mesh series)")
    ap.add_argument("--reuse", type=Path, default=ROOT / "results" / "table1",
                    help="folder of studies/table1.py members, reused for (a)")
    ap.add_argument("--out", type=Path, default=C.RESULTS / "accuracy.json")
    ap.add_argument("--docs", type=Path, default=C.REPORT, help="the report's folder (accuracy.md, img/)")
    ap.add_argument("--timeout", type=float, default=4 * 3600)
    ap.add_argument("--threads", type=int, default=0,
                    help="solver.threads of the members and the assembly threads of (c) (0: photoshell's "
                         "default, one per core); the numbers do not depend on it")
    ap.add_argument("--report", action="store_true", help="do not run; rewrite the blocks and the picture from --out")
    ap.add_argument("--conditions", default=None,
                    help="a sentence on the machine's conditions while the series ran (e.g. other users' load), "
                         "kept in the JSON and shown on the page; '' removes it")
    args = ap.parse_args(argv)

    data = load(args.out)
    data.setdefault("i05_other_axis", {})
    data.setdefault("failed", {})
    if args.conditions is not None:
        data["conditions"] = args.conditions
    dropped = stale_records(data, check_mesh=not args.report)
    if dropped:
        print(f"dropped {len(dropped)} record(s) of another Poisson ratio, scheme or mesh: "
              + ", ".join(dropped), flush=True)
    if not args.report:
        data.update(C.record("accuracy"))
        data["niceness"] = os.nice(0)
        data["threads"] = args.threads
        sets = [f"solver.threads={args.threads}"] if args.threads else []
        args.workdir.mkdir(parents=True, exist_ok=True)
        jobs = [("critical", n) for n in parse_nodes(args.critical_nodes)]
        jobs += [("i05", n) for n in parse_nodes(args.i05_nodes)]
        jobs += [("i05_other_branch", n) for n in parse_nodes(args.branch_check)]
        jobs += [("i05_other_axis", n) for n in parse_nodes(args.axis_check)]
        jobs.sort(key=lambda j: (j[1], j[0] == "i05_other_axis", j[0]))
        todo = [n for n in parse_nodes(args.cylinder_nodes) if str(n) not in data["cylinder"]]
        if todo:
            cylinder_member(300, threads=args.threads)  # untimed: loads the compiled kernels (warm members)
        for n in todo:
            print(f"[cylinder] {n}", flush=True)
            data["cylinder"][str(n)] = cylinder_member(n, threads=args.threads)
            C.save(args.out, data)
        for i, (kind, n) in enumerate(jobs):
            print(f"[{i + 1}/{len(jobs)}] {kind} {n}", flush=True)
            if kind == "critical":
                folder = args.workdir / f"critical_n{n}"
                s, where, warm = run_member(folder, critical_overrides(n) + sets, expected_case("critical", n),
                                            reuse=[args.reuse / f"flat_psi0_n{n}_nu{POISSON:g}"],
                                            timeout=args.timeout)
                rec = extract_critical(s, where) if s is not None else None
            else:
                sign = -1 if kind == "i05_other_branch" else 1
                imp, angle, suffix = 0.0, 0.0, "_sign-1" if sign < 0 else ""
                if kind == "i05_other_axis":
                    base = data["i05"].get(str(n), {}).get("curvature_direction_deg")
                    if base is None:
                        print("  skipped: run (b) at this size first", flush=True)
                        continue
                    imp, angle = AXIS_IMPERFECTION, float(round((base + 90.0) % 180.0))
                    suffix = f"_imperfection{angle:g}"
                folder = args.workdir / f"i05_n{n}{suffix}"
                s, where, warm = run_member(folder, i05_overrides(n, sign, imp, angle) + sets,
                                            expected_case("i05", n, sign, imp, angle), timeout=args.timeout)
                rec = extract_i05(s, where) if s is not None else None
                if rec is not None:
                    rec.update(sign=sign, imperfection=imp, imperfection_angle=angle)
            if rec is None:  # not complete: kept apart, so that the tables and fits leave it out
                left = C.read_summary(where) or {}
                data[kind].pop(str(n), None)
                data["failed"][f"{kind} {n}"] = {"kind": kind, "nodes": n, "folder": C.rel(where),
                                                 "status": left.get("status", "no summary"),
                                                 "reason": left.get("reason", ""),
                                                 "wall_time": left.get("wall_time")}
            else:
                rec["nodes"] = n
                rec["warm_up"] = warm
                if warm is not None:  # run now, not reused: how busy the machine was at its end
                    rec["load_average_end"] = C.load_average()
                data[kind][str(n)] = rec
                data["failed"].pop(f"{kind} {n}", None)
            C.save(args.out, data)
    report(data, args)


if __name__ == "__main__":
    main()
