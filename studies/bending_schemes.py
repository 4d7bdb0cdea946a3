"""The two bending schemes side by side: the paper's mid-edge average and mid-edge angles
(``model.bending``), on the built-in (lattice) discs and on a jittered family whose
irregularity does not shrink with refinement. Writes the "bending schemes" section of
docs/report/accuracy.md, its picture and ``studies/results/bending_schemes.json``.

    nice -n 15 python -m studies.bending_schemes                 # every member (hours)
    python -m studies.bending_schemes --kinds cylinder            # (c) only (minutes)
    python -m studies.bending_schemes --nodes 1000 3000           # a subset
    python -m studies.bending_schemes --report                    # the page from the JSON

Per scheme, family and vertex count:

* **(a)** the critical intensity (the psi = 0 member of Table 1: I ramped at 0.0025 to the
  first critical point, refined on the symmetric branch);
* **(b)** flat_normal's equilibrium at I = 0.5: energy, k1, k2, rim height, and the
  roughness of the per-triangle ``mean_curvature`` as shell.h5 holds it (each triangle
  with three neighbours against its neighbours' mean: rms and 99th percentile, relative
  to the field's mean);
* **(c)** the analytic cylinder (the paper's ansatz at I = 0.5, rolled onto the mesh;
  edge angles relaxed with the positions held), split into rim and interior triangles as
  in studies/accuracy.py.

A consistent scheme gives the same (a) and (b) on both mesh families at the same vertex
count, up to its discretisation error: the page reports their difference (``--reference``
adds a finer lattice member of mid-edge angles); (c)'s reference is the closed form. Every run is a
``photoshell run`` of cases/flat_normal.toml with ``--set`` overrides (shown on the page).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from studies import lab as C
from studies import accuracy as A

from photoshell_cli.case.schema import BENDING_SCHEMES, KEYS_BY_PATH

ROOT = C.ROOT
NU = KEYS_BY_PATH["material.poisson"].default
FAMILIES = ("lattice", "jittered")
#: The rim-graded lattice (``mesh.rim_grading``): its (b) members resolve the free edge's layer.
GRADED, RIM_GRADING = "graded", 0.4
#: Interior vertices of the jittered family move by up to this many spacings (uniform, seed 0).
JITTER = 0.3
NODES = (1000, 3000, 12417)
#: (c) is one energy evaluation (and a Newton on the angles): it goes further
CYLINDER_NODES = (1000, 3000, 12417, 50000)
REFERENCE_NODES = 25000
WORK = ROOT / "results" / "bending_schemes"
OUT = C.RESULTS / "bending_schemes.json"
PAGE = C.REPORT / "accuracy.md"
PICTURE = C.REPORT / "img" / "bending_schemes.png"
SECTION = "bending_schemes"


def jittered_mesh(nodes: int) -> Path:
    """The built-in disc of ``nodes`` vertices with its interior vertices moved by up to
    JITTER spacings, written once as a .vtu under WORK."""
    import numpy as np

    from photoshell_cli.mesh.generate import disc
    from photoshell_cli.mesh.io import write_mesh
    from photoshell_cli.mesh.quality import boundary_edges

    path = WORK / "meshes" / f"jittered_{nodes}.vtu"
    if not path.exists():
        v, t = disc(1.0, nodes)
        h = math.sqrt(2.0 * math.pi / (math.sqrt(3.0) * nodes))
        inner = np.ones(len(v), bool)
        inner[np.unique(boundary_edges(t))] = False
        inner[0] = False  # the centre stays: the clamp's nearest vertices are the lattice's
        rng = np.random.default_rng(0)
        v[inner, :2] += JITTER * h * rng.uniform(-1.0, 1.0, (int(inner.sum()), 2))
        path.parent.mkdir(parents=True, exist_ok=True)
        write_mesh(path, v, t)
    return path


def mesh_sets(family: str, nodes: int) -> list[str]:
    if family == GRADED:
        return [f"mesh.nodes={nodes}", f"mesh.rim_grading={RIM_GRADING:g}"]
    return [f"mesh.nodes={nodes}"] if family == "lattice" else [f"mesh.file={C.rel(jittered_mesh(nodes))}"]


#: Members whose perfect lattice leaves the buckled cylinder's orientation neutral, so that Newton
#: stalls along it (docs/guide/stability.md, "Neutral modes"): they carry accuracy.py's saddle
#: imperfection, which changes every (b) quantity by less than 0.01 % (measured at 3000 vertices:
#: energy -0.009 %, k2 -0.008 %, k1 and the rim height below 0.003 %).
IMPERFECT = {("i05", BENDING_SCHEMES[1], "lattice", n) for n in (12417, 25000, 50000)} | {
    ("i05", BENDING_SCHEMES[1], GRADED, 12417)}


def overrides(kind: str, scheme: str, family: str, nodes: int) -> list[str]:
    base = A.critical_overrides(nodes) if kind == "critical" else A.i05_overrides(nodes)
    base = [s for s in base if not s.startswith(("mesh.nodes=", "material.poisson="))]
    if (kind, scheme, family, nodes) in IMPERFECT:
        base += [f"stability.imperfection={A.AXIS_IMPERFECTION:g}", "stability.imperfection_angle=0"]
    return [*base, *mesh_sets(family, nodes), f"material.poisson={NU}", f"model.bending={scheme}"]


def roughness(folder, intensity: float) -> dict:
    """rms and 99th percentile of (H_f - mean of its neighbours' H) / |mean H| over the
    triangles with three neighbours, at the written step of ``intensity``."""
    import numpy as np

    from photoshell_cli.mesh.quality import neighbour_departure
    from photoshell_cli.output.reader import read_series

    step = min(read_series(folder), key=lambda g: abs(g["time"] - intensity))
    H = np.asarray(step["cell_data"]["mean_curvature"]).ravel()
    d, inner = neighbour_departure(step["triangles"], H)
    scale = abs(float(H[inner].mean()))
    return {"rms": float(np.sqrt(np.mean(d * d)) / scale), "p99": float(np.percentile(np.abs(d), 99) / scale),
            "time": float(step["time"])}


def exact_angles(model, r, X, curvature):
    """The edge angles that turn each edge's bisector (face normal on the rim) into the
    normal of the ansatz cylinder (axis x) at the edge's midpoint: the mesh's exact
    rendering of the smooth surface, normals included."""
    import numpy as np

    from photoshell_cli.mesh.topology import unique_edges

    T = model.triangles
    edges, face_edges = unique_edges(T)
    nf = np.cross(r[T[:, 1]] - r[T[:, 0]], r[T[:, 2]] - r[T[:, 0]])
    nf /= np.linalg.norm(nf, axis=1)[:, None]
    acc = np.zeros((len(edges), 3))
    np.add.at(acc, face_edges.ravel(), np.repeat(nf, 3, axis=0))
    nb = acc / np.linalg.norm(acc, axis=1)[:, None]
    te = r[edges[:, 1]] - r[edges[:, 0]]  # the kernel turns about the edge from its lower vertex
    te /= np.linalg.norm(te, axis=1)[:, None]
    y = 0.5 * (X[edges[:, 0], 1] + X[edges[:, 1], 1])
    N = np.stack([np.zeros_like(y), -np.sin(curvature * y), np.cos(curvature * y)], axis=1)
    theta = np.arctan2(np.sum(np.cross(te, nb) * N, axis=1), np.sum(nb * N, axis=1))
    dof = np.empty(len(edges), np.int64)
    dof[face_edges.ravel()] = model.pattern.edge.ravel()
    return dof, theta


def cylinder(scheme: str, family: str, nodes: int) -> dict:
    """(c): the lit ansatz cylinder's bending energy on the mesh, split into rim and interior
    triangles. For mid-edge angles twice: the angles relaxed with the positions held (the
    rim's angles then make a moment-free edge, which the ansatz is not: an O(h) layer), and
    the angles of the ansatz's own normals (``exact``)."""
    import numpy as np
    import scipy.sparse.linalg as spla

    from photoshell_cli.mesh.generate import disc
    from photoshell_cli.mesh.io import read_mesh
    from photoshell_cli.shell.analytic import cylinder_ansatz
    from photoshell_cli.shell.light import Light
    from photoshell_cli.shell.model import ShellModel

    t0 = time.perf_counter()
    if family == "lattice":
        X, T = disc(1.0, nodes)
    else:
        X, T = read_mesh(jittered_mesh(nodes))
    ans = cylinder_ansatz(A.INTENSITY, thickness=A.THICKNESS, poisson=NU)
    m = ShellModel(X, T, A.THICKNESS, 1.0, NU, np.zeros(len(X), bool), bending=scheme)
    light = Light.of(A.INTENSITY, 0.0, 0.0)
    u = np.zeros(m.n_dofs)
    r = A.rolled_ansatz(X, ans["curvature"], 0.0)
    u[:m.n_position_dofs] = (r - X).ravel()
    exact, interior = A.ansatz_triangle_energies(m, X, T, ans["curvature"], NU)
    E = ans["energy"]

    def split(v):
        got = m.fields(v, light)["bending_energy_density"] * m.area
        return {"total": float(got.sum() / E - 1.0), "rim": float((got[~interior] - exact[~interior]).sum() / E),
                "interior": float((got[interior] - exact[interior]).sum() / E)}

    out = {}
    k = m.n_position_dofs
    if k < m.n_dofs:
        dof, theta = exact_angles(m, r, X, ans["curvature"])
        v = u.copy()
        v[dof] = theta
        out["exact"] = split(v)
    for _ in range(10 if k < m.n_dofs else 0):  # Newton on the angles, positions held
        ev = m.evaluate(u, light)
        if np.linalg.norm(ev.gradient[k:]) <= 1e-12 * np.abs(ev.gradient).max():
            break
        H = m.hessian_matrix(ev.hessian).tocsc()
        u[k:] -= spla.spsolve(H[k:, k:], ev.gradient[k:])
    out.update(split(u))
    out.update(wall_time=time.perf_counter() - t0, h=math.sqrt(float(m.area.sum()) / len(X)))
    return out


def member(kind, scheme, family, nodes):
    folder = WORK / f"{kind}_{scheme}_{family}_{nodes}"
    sets = overrides(kind, scheme, family, nodes)
    s, where, _ = C.run_member(ROOT / C.FLAT_NORMAL, folder, sets, warm=True, nice=15,
                               accept=lambda s: s.get("case", {}).get("model", {}).get("bending") == scheme)
    if s is None or s.get("status") != "complete":
        return {"status": "missing" if s is None else s.get("status"), "command": C.shown(
            ["photoshell", "run", C.FLAT_NORMAL, "-o", folder, *[x for o in sets for x in ("--set", o)]])}
    out = (A.extract_critical if kind == "critical" else A.extract_i05)(s, where)
    if kind == "i05":
        out["roughness"] = roughness(where, A.INTENSITY)
    out["status"] = "complete"
    out["command"] = C.shown(["photoshell", "run", C.FLAT_NORMAL, "-o", folder,
                              *[x for o in sets for x in ("--set", o)]])
    return out


QUANTITIES = (("critical", "critical_intensity", "(a) I_c"), ("i05", "energy", "(b) energy"),
              ("i05", "k1", "(b) k1"), ("i05", "k2", "(b) k2"), ("i05", "rim_height", "(b) rim height"))


def report(data) -> str:
    """The ``bending_schemes`` block of docs/report/accuracy.md: tables under short labels, the
    provenance table and the members' commands at its end (the prose is the page's)."""
    rows = data["members"]
    present = sorted({int(k.split("|")[3]) for k in rows})
    lines = ["| scheme | vertices | quantity | lattice | jittered | jittered / lattice - 1 |",
             "|---|---|---|---|---|---|"]
    for scheme in BENDING_SCHEMES:
        for n in present:
            for kind, q, label in QUANTITIES:
                a = rows.get(f"{kind}|{scheme}|lattice|{n}", {}).get(q)
                b = rows.get(f"{kind}|{scheme}|jittered|{n}", {}).get(q)
                if a is None and b is None:
                    continue
                diff = "—" if a is None or b is None or a == 0 else f"{100 * (b / a - 1):+.2f} %"
                lines.append(f"| {scheme} | {n} | {label} | {fmt(a)} | {fmt(b)} | {diff} |")
            for fam in FAMILIES:
                r = rows.get(f"i05|{scheme}|{fam}|{n}", {}).get("roughness")
                if r:
                    lines.append(f"| {scheme} | {n} | roughness of mean_curvature at I = 0.5 (rms / p99), {fam} | "
                                 f"{100 * r['rms']:.1f} % / {100 * r['p99']:.1f} % | | |")
            for fam in FAMILIES:
                c = rows.get(f"cylinder|{scheme}|{fam}|{n}")
                if c:
                    lines.append(f"| {scheme} | {n} | (c) cylinder energy error against the closed form (total / rim / interior), {fam} | "
                                 f"{100 * c['total']:+.2f} / {100 * c['rim']:+.2f} / {100 * c['interior']:+.3f} % | | |")
                if c and c.get("exact"):
                    e = c["exact"]
                    lines.append(f"| {scheme} | {n} | (c) with the ansatz's normals (total / rim / interior), {fam} | "
                                 f"{100 * e['total']:+.4f} / {100 * e['rim']:+.4f} / {100 * e['interior']:+.4f} % | | |")
            walls = [f"{fam} {rows[k]['wall_time']:.0f} + {rows[k2]['wall_time']:.0f} s" for fam in FAMILIES
                     if (k := f"critical|{scheme}|{fam}|{n}") in rows and (k2 := f"i05|{scheme}|{fam}|{n}") in rows
                     and rows[k].get("wall_time") and rows[k2].get("wall_time")]
            if walls:
                lines.append(f"| {scheme} | {n} | wall time (a) + (b) | " + " | ".join(walls) + " | |")
    lines += ["", *against_reference(rows), *profile_lines(data.get("k2_profile", {})), *cylinder_orders(rows)]
    failed = [(k, r) for k, r in rows.items() if r.get("status") not in (None, "complete") and "command" in r]
    if failed:
        lines += ["", "| member that did not complete | status |", "|---|---|",
                  *[f"| {k.replace('|', ' ')} | {r['status']} |" for k, r in failed]]
    lines += ["", f"![each (b) quantity, jittered / lattice - 1 at the same vertex count, against the wall time of "
              f"the jittered run; labels: vertices](img/{PICTURE.name})", "", *provenance_lines(data),
              "", "**Commands of the members**", "", "```sh"]
    lines += [r["command"] for r in rows.values() if r.get("command")]
    lines += ["```"]
    return "\n".join(lines)


def provenance_lines(data) -> list[str]:
    """The members' code, machine and niceness, the two mesh parameters and the commands that
    regenerate the block, as a two-column table."""
    digests = sorted({r.get("source_digest") for r in data["members"].values() if r.get("source_digest")})
    return C.kv_table([
        ("source digest (`photoshell_cli`)", ", ".join(f"`{d}`" for d in digests) or None),
        ("machine", C.machine_line(data["machine"])),
        ("niceness", "15 (a shared 2-core machine: the wall times are of a busy machine)"),
        ("nu", f"{NU:g}"),
        ("jittered family: interior vertices (but the centre) moved by up to (spacings)",
         f"{JITTER:g} (uniform, seed 0)"),
        ("regenerate (reuses complete members)", "`nice -n 15 python -m studies.bending_schemes`"),
        ("this block from the JSON only", "`python -m studies.bending_schemes --report`")],
        ("bending schemes: provenance", "value")).splitlines()


def against_reference(rows) -> list[str]:
    """(b) of both schemes on the lattice against the paper's scheme's extrapolated limit
    (``studies/results/accuracy.json``, docs/report/accuracy.md), and what 1 % costs each."""
    import json

    path = C.RESULTS / "accuracy.json"
    if not path.exists():
        return []
    acc = json.loads(path.read_text())
    members = acc.get("i05", {})
    if not members or any(abs(float(m.get("poisson", -1)) - NU) > 1e-12 for m in members.values()):
        return ["(b) against a reference: studies/results/accuracy.json is not at nu = " f"{NU:g}; not shown."]
    out = ["**(b) against the continuum**", "",
           C.kv_table([("reference", "[the main series](#summary): the paper's scheme extrapolated to h -> 0"),
                       ("main series: largest member (vertices)", f"{max(int(n) for n in members):,}")],
                      ("(b) against the continuum", "value")), "",
           "| quantity | reference (how) | scheme | lattice, vertices: error (wall s) | smallest member within 1 % "
           "(or the main series' fit) |", "|---|---|---|---|---|"]
    for kind, q, label in QUANTITIES:
        if kind != "i05":
            continue
        a = acc.get("analysis", {}).get(q)
        if not a or a.get("reference") is None:
            continue
        ref = float(a["reference"])
        for scheme in BENDING_SCHEMES:
            pts = series(rows, scheme, "lattice", q)
            if scheme == BENDING_SCHEMES[0]:  # the main series has more members of the paper's scheme
                pts = sorted((int(n), m) for n, m in members.items() if m.get(q) is not None)
            cells = [f"{n}: {100 * (r[q] / ref - 1):+.2f} % ({r['wall_time']:.0f})" for n, r in pts]
            hit = next(((n, r) for n, r in pts if abs(r[q] / ref - 1) <= 0.01), None)
            if hit is not None:
                at = f"{hit[0]} vertices, {hit[1]['wall_time']:.0f} s"
            elif scheme == BENDING_SCHEMES[0] and (a.get("one_percent") or {}).get("fitted_vertices"):
                o = a["one_percent"]
                at = f"about {o['fitted_vertices']:,.0f} vertices, {o['fitted_time']:,.0f} s (fitted)"
            else:
                at = "not in this series"
            out.append(f"| {label} | {ref:.6g} ({a.get('reference_kind', '')}) | {scheme} | " + "; ".join(cells)
                       + f" | {at} |")
    return out + [""] + own_limits(rows, members)


def series(rows, scheme, family, q=None, kind="i05"):
    """``[(vertices, member)]`` of one kind, scheme and family, coarsest first (those with a
    value of ``q`` when given)."""
    return sorted((int(k.split("|")[3]), r) for k, r in rows.items()
                  if k.startswith(f"{kind}|{scheme}|{family}|") and (q is None or r.get(q) is not None))


def own_limit(rows, q):
    """Mid-edge angles' own limit of ``q``: Richardson through its three finest lattice
    members, ``(q0, p, [(vertices, member)])`` (the finest member and ``p = nan`` when their
    changes are not monotone), or None with fewer than three members."""
    pts = series(rows, BENDING_SCHEMES[1], "lattice", q)
    if len(pts) < 3:
        return None
    lim = richardson([(r["h"], r[q]) for _, r in pts[-3:]])
    if lim is None:  # the last changes are not monotone (converged to round-off): the finest member
        lim = (pts[-1][1][q], math.nan)
    return (*lim, pts)


def own_limits(rows, members) -> list[str]:
    """(b) against mid-edge angles' own limit: the Richardson order of every three consecutive
    lattice members (settled when the last two agree), each member's error, and the
    rim-graded lattice's members of both schemes."""
    out = ["**(b) against mid-edge angles' own limit**", "",
           C.kv_table([("limit", "Richardson through the three finest lattice members of mid-edge angles"),
                       ("orders", "through each three consecutive lattice members, coarsest first"),
                       ("graded", f"the lattice with `mesh.rim_grading = {RIM_GRADING:g}`")],
                      ("own limit", "value")), "",
           "| quantity | angles' own limit | orders | angles on the lattice: error (wall s) | "
           "angles, graded: error (wall s) | paper's scheme, graded | paper's scheme at its finest |",
           "|---|---|---|---|---|---|---|"]
    for kind, q, label in QUANTITIES:
        if kind != "i05":
            continue
        got = own_limit(rows, q)
        if got is None:
            continue
        q0, p_, lattice = got
        orders = []
        for i in range(len(lattice) - 2):
            lim = richardson([(r["h"], r[q]) for _, r in lattice[i:i + 3]])
            orders.append("—" if lim is None else f"{lim[1]:.2f}")

        def cells(scheme, family):
            pts = series(rows, scheme, family, q)
            return "; ".join(f"{n}: {100 * (r[q] / q0 - 1):+.2f} % ({r['wall_time']:.0f})" for n, r in pts) or "—"

        finest = max(((int(n), m) for n, m in members.items() if m.get(q) is not None), default=None)
        paper = "—" if finest is None else f"{finest[0]}: {100 * (finest[1][q] / q0 - 1):+.2f} %"
        how = "" if p_ == p_ else " (finest member: its last changes are not monotone)"
        out.append(f"| {label} | {q0:.6g}{how} | {', '.join(orders)} | {cells(BENDING_SCHEMES[1], 'lattice')} | "
                   f"{cells(BENDING_SCHEMES[1], GRADED)} | {cells(BENDING_SCHEMES[0], GRADED)} | {paper} |")
    out += ["", "**Every (b) quantity within 1 % of that limit**", "",
            "| scheme | mesh (the paper's scheme on the lattice: the main series) | smallest member with every (b) "
            "quantity within 1 %: vertices, wall time |", "|---|---|---|"]
    limits = {q: own_limit(rows, q) for kind, q, _ in QUANTITIES if kind == "i05"}
    if all(limits.values()):
        sources = {(BENDING_SCHEMES[1], "lattice"): None, (BENDING_SCHEMES[1], GRADED): None,
                   (BENDING_SCHEMES[0], "lattice"): members, (BENDING_SCHEMES[0], GRADED): None}
        for (scheme, family), source in sources.items():
            pts = (sorted((int(n), m) for n, m in source.items()) if source is not None else
                   series(rows, scheme, family))
            hit = next(((n, r) for n, r in pts if all(r.get(q) is not None and abs(r[q] / lim[0] - 1) <= 0.01
                                                        for q, lim in limits.items())), None)
            largest = f"not up to {pts[-1][0]:,} vertices" if pts else "no members"
            out.append(f"| {scheme} | {family} | " + (largest if hit is None else
                       f"{hit[0]:,} vertices, {hit[1]['wall_time']:.0f} s") + " |")
    return out + [""]


def richardson(points):
    """``(q0, p)`` of ``q = q0 + C h^p`` through three ``(h, q)`` points, or None."""
    from scipy.optimize import brentq

    (h1, a), (h2, b), (h3, c) = sorted(points, reverse=True)
    d1, d2 = a - b, b - c
    if d2 == 0.0 or d1 / d2 <= 0.0:
        return None

    def f(p):
        return (h1**p - h2**p) / (h2**p - h3**p) - d1 / d2

    try:
        p = brentq(f, 0.05, 8.0)
    except ValueError:
        return None
    return c - d2 / (h2**p - h3**p) * h3**p, p


def cylinder_orders(rows) -> list[str]:
    """(c)'s observed order between consecutive members, log(error ratio) / log(h ratio)."""
    out = ["**(c), observed orders** between consecutive vertex counts", "",
           "| scheme | family | variant | vertices | order total | order rim | order interior |",
           "|---|---|---|---|---|---|---|"]
    for scheme in BENDING_SCHEMES:
        for fam in FAMILIES:
            for variant in ("relaxed", "exact"):
                seq = []
                for key, c in rows.items():
                    kind, s_, f_, n = key.split("|")
                    if kind != "cylinder" or s_ != scheme or f_ != fam:
                        continue
                    v = c if variant == "relaxed" else c.get("exact")
                    if v:
                        seq.append((int(n), c["h"], v))
                seq.sort()
                for (n0, h0, a), (n1, h1, b) in zip(seq, seq[1:]):
                    orders = [math.log(abs(a[q] / b[q])) / math.log(h0 / h1) if a[q] and b[q] else math.nan
                              for q in ("total", "rim", "interior")]
                    name = ("no angles" if scheme == BENDING_SCHEMES[0] else
                            "relaxed" if variant == "relaxed" else "ansatz normals")
                    out.append(f"| {scheme} | {fam} | {name} | {n0} -> {n1} | "
                               + " | ".join(f"{o:.2f}" for o in orders) + " |")
    return out


#: Radii (of the reference disc) that bin the k2 profile.
PROFILE_EDGES = (0.0, 0.5, 0.8, 0.9, 0.95, 1.0)


def k2_profile(nodes=(3000, 12417, 25000, 50000), scheme=BENDING_SCHEMES[1]) -> dict:
    """Where k2 lives: each lattice (b) member's area-weighted per-triangle curvature tensor
    (shell.h5 at I = 0.5) projected on the direction of the mean tensor's smaller principal
    value, summed by reference radius bands (each band's share of the mean k2)."""
    import numpy as np

    from photoshell_cli.output.reader import read_series

    out = {}
    for n in nodes:
        folder = WORK / f"i05_{scheme}_lattice_{n}"
        if not (folder / "summary.json").exists():
            continue
        step = min(read_series(folder), key=lambda g: abs(g["time"] - A.INTENSITY))
        X, T = np.asarray(step["points"]), np.asarray(step["triangles"])
        c = np.asarray(step["cell_data"]["curvature_tensor"])
        area = 0.5 * np.linalg.norm(np.cross(X[T[:, 1]] - X[T[:, 0]], X[T[:, 2]] - X[T[:, 0]]), axis=1)
        mean = (c * area[:, None]).sum(0) / area.sum()
        w, V = np.linalg.eigh(np.array([[mean[0], mean[2]], [mean[2], mean[1]]]))
        e = V[:, 0]
        along = c[:, 0] * e[0] ** 2 + c[:, 1] * e[1] ** 2 + 2.0 * c[:, 2] * e[0] * e[1]
        r = np.hypot(*X[T].mean(axis=1)[:, :2].T)
        edges = np.array(PROFILE_EDGES)
        edges[-1] += 1e-9
        bands = [float((along * area)[(r >= lo) & (r < hi)].sum() / area.sum()) for lo, hi in zip(edges, edges[1:])]
        out[str(n)] = {"k2": float(w[0]), "bands": bands}
    return out


def profile_lines(profile) -> list[str]:
    if len(profile) < 1:
        return []
    names = [f"{lo:g} - {hi:g}" for lo, hi in zip(PROFILE_EDGES, PROFILE_EDGES[1:])]
    lines = ["**Where k2 lives** (`--k2-profile`; mid-edge angles on the lattice at I = 0.5)", "",
             "| vertices | k2 | " + " | ".join(f"r {b}: share of k2" for b in names) + " |",
             "|---|---|" + "---|" * len(names)]
    for n, p in sorted(profile.items(), key=lambda kv: int(kv[0])):
        lines.append(f"| {n} | {p['k2']:.6f} | " + " | ".join(f"{x:+.6f}" for x in p["bands"]) + " |")
    rises = k2_rises(profile)
    if rises:
        lines += ["", "| vertices, from -> to | rise of k2 | from r >= 0.8 | from r < 0.8 |", "|---|---|---|---|"]
        lines += [f"| {n0} -> {n1} | {rise:.6f} | {outer:+.6f} | {inner:+.6f} |" for n0, n1, rise, outer, inner in rises]
    return lines + [""]


def k2_rises(profile) -> list[tuple[str, str, float, float, float]]:
    """Between consecutive vertex counts of ``profile`` (:func:`k2_profile`): ``(from, to, the
    rise of k2, the part of the bands' rise from r >= 0.8, the rest)``."""
    seq = sorted(profile.items(), key=lambda kv: int(kv[0]))
    out = []
    for (n0, a), (n1, b) in zip(seq, seq[1:]):
        d = [y - x for x, y in zip(a["bands"], b["bands"])]
        outer = sum(x for x, lo in zip(d, PROFILE_EDGES) if lo >= 0.8)
        out.append((n0, n1, b["k2"] - a["k2"], outer, sum(d) - outer))
    return out


def fmt(x):
    return "—" if x is None else f"{x:.5g}"


def plot(data, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = data["members"]
    present = sorted({int(k.split("|")[3]) for k in rows})
    qs = [q for q in QUANTITIES if q[0] == "i05"]
    fig, axes = plt.subplots(1, len(qs), figsize=(4.2 * len(qs), 3.8), squeeze=False)
    for ax, (kind, q, label) in zip(axes[0], qs):
        for scheme, colour in zip(BENDING_SCHEMES, ("C0", "C3")):
            pts = []
            for n in present:
                a = rows.get(f"{kind}|{scheme}|lattice|{n}", {})
                b = rows.get(f"{kind}|{scheme}|jittered|{n}", {})
                if a.get(q) and b.get(q) is not None and b.get("wall_time"):
                    pts.append((b["wall_time"], max(abs(b[q] / a[q] - 1), 1e-6), n))
            if pts:
                w, e, n = zip(*pts)
                ax.loglog(w, e, "-o", color=colour, label=scheme)
                for wi, ei, ni in pts:
                    ax.annotate(str(ni), (wi, ei), fontsize=6)
        ax.axhline(0.01, color="grey", lw=0.8, ls=":")
        ax.set_title(label)
        ax.set_xlabel("wall time of the jittered run (s)")
        ax.set_ylabel("|jittered / lattice - 1|")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--nodes", nargs="+", type=int, default=list(NODES))
    ap.add_argument("--reference", type=int, default=REFERENCE_NODES, help="vertices of the reference member")
    ap.add_argument("--schemes", nargs="+", default=list(BENDING_SCHEMES), choices=BENDING_SCHEMES)
    ap.add_argument("--families", nargs="+", default=list(FAMILIES), choices=(*FAMILIES, GRADED),
                    help=f"mesh families ({GRADED}: the lattice with mesh.rim_grading = {RIM_GRADING:g}, (b) only)")
    ap.add_argument("--kinds", nargs="+", default=["critical", "i05", "cylinder"],
                    choices=["critical", "i05", "cylinder"], help="which members to (re)compute")
    ap.add_argument("--report", action="store_true", help="Do not run; rewrite the page from the JSON.")
    ap.add_argument("--k2-profile", action="store_true",
                    help="Run nothing: measure where k2 lives in the lattice members' shell.h5, then the page.")
    args = ap.parse_args(argv)
    import json

    saved = json.loads(OUT.read_text()) if OUT.exists() else {}
    data = saved if (args.report or args.k2_profile) else {**saved, **C.record("bending_schemes")}
    data.setdefault("members", {})
    if not args.report or "reference_nodes" not in data:
        data["reference_nodes"] = args.reference
    if args.k2_profile:
        data["k2_profile"] = k2_profile()
        C.save(OUT, data)
    elif not args.report:
        runs = [k for k in ("critical", "i05") if k in args.kinds]
        jobs = [(k, s, f, n) for s in args.schemes for f in args.families for n in sorted(args.nodes) for k in runs
                if f != GRADED or k == "i05"]
        if "cylinder" in args.kinds:
            jobs += [("cylinder", s, f, n) for s in args.schemes for f in args.families if f != GRADED
                     for n in CYLINDER_NODES]
        if args.reference not in args.nodes:
            jobs += [(k, BENDING_SCHEMES[1], "lattice", args.reference) for k in runs]
        for i, (kind, scheme, family, n) in enumerate(jobs):
            print(f"[{i + 1}/{len(jobs)}] {kind} {scheme} {family} {n}", flush=True)
            r = cylinder(scheme, family, n) if kind == "cylinder" else member(kind, scheme, family, n)
            data["members"][f"{kind}|{scheme}|{family}|{n}"] = r
            C.save(OUT, data)
    C.splice(PAGE, SECTION, report(data), "studies/bending_schemes.py")
    plot(data, PICTURE)
    print(f"wrote {C.rel(OUT)}, {C.rel(PAGE)} and {C.rel(PICTURE)}")


if __name__ == "__main__":
    main()
