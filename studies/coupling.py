"""The paper's scenes under both couplings, side by side (docs/guide/coupling.md).

``model.coupling = "energy"`` is the paper's formulation (the photo-curvature
``kappa(n_f)`` inside the energy, so its torque toward the lamp acts);
``"state"`` is the material's (kappa a state, the sheet in mechanical
equilibrium at kappa held: docs/guide/coupling.md). Each scene runs under
both, as ``photoshell`` subprocesses at ``nice -n 10``:

1. ``flat_normal``: ``cases/flat_normal.toml`` as written (12417 vertices): the
   critical intensity and the cylinder at I = 1; its two wall times are the
   speed comparison of docs/report/performance.md (one invocation, one after the other);
2. ``table1_flat``: the Table 1 flat row (I_c at psi = 0 ... 60), at 3000 vertices;
3. ``sunflower_hinge``: the tilt toward a lamp at psi = 30 of the clamped disc, the
   pinned disc on springs of k = 3e-5 and the pinned disc, at 3000 vertices;
4. ``swivel_flat_pinned``: the pinned sheet under a lamp at psi = 60, the light coming
   on and a quarter of the lamp's turn (does it stand edge-on?), at 3000 vertices.

Runs go to ``results/coupling/COUPLING/SCENE``; a folder holding a complete run of
the same source digest is reused (``--rerun`` runs again). ``--report`` only
draws and writes: ``studies/results/coupling.json``, the block of
``docs/guide/coupling.md`` between its ``coupling:*`` markers (a table each, and the
provenance block at its foot), the block of
``docs/report/performance.md`` between its ``coupling:speed`` markers, and
``docs/guide/img/coupling_*.png``. ``--from-json`` only rewrites the blocks from
``studies/results/coupling.json``: no run folder is read and no picture drawn.

    python -m studies.coupling                  # run what is missing, then report
    python -m studies.coupling --only table1_flat sunflower_hinge
    python -m studies.coupling --report
    python -m studies.coupling --from-json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from studies import lab as C
from studies import scene_findings as F

ROOT = C.ROOT
RUNS = ROOT / "results" / "coupling"
IMG = C.GUIDE / "img"
PAGE = C.GUIDE / "coupling.md"
PERF = C.REPORT / "performance.md"
RESULTS = C.RESULTS / "coupling.json"
NICE = 10
COUPLINGS = ("energy", "state")
#: The split of Table 1's runs, the same event under both couplings: the anisotropy rising
#: through stability.split's default 0.1 (the paper's "visibly split"), located to
#: stability.critical_tolerance, and the run ends there. On a mesh the bowl's symmetry is
#: imperfect, so a path in the paper's steps goes round the pitchfork without a crossing of
#: the state coupling's mechanical eigenvalue; the energy coupling's symmetric-branch
#: analysis (docs/guide/stability.md) has no state-coupled counterpart yet.
SPLIT = 0.1
SPLIT_EVENT = ('events.crossing=[{name="split",observable="anisotropy",value=%g,direction="up",stop=true}]'
               % SPLIT)
#: The swivel up to a quarter of its turn: I 0 -> 1 at theta = 0 (schedule time 0 -> 1), then
#: theta 0 -> 90 at I = 1 (to 1.45, the case's rate of 10 degrees per 0.05).
SWIVEL_QUARTER = ("light.keyframes=[{time=0.0,intensity=0.0,psi=60.0,theta=0.0},"
                  "{time=1.0,intensity=1.0,psi=60.0,theta=0.0},{time=1.45,intensity=1.0,psi=60.0,theta=90.0}]")
#: the scenes: (case or sweep file, is a sweep, overrides besides model.coupling)
SCENES = {
    "flat_normal": ("cases/flat_normal.toml", False, ()),
    "table1_flat": ("cases/table1_flat.toml", True, ("mesh.nodes=3000", "stability.stop=never", SPLIT_EVENT)),
    "sunflower_hinge": ("cases/sunflower_hinge.toml", True, ("mesh.nodes=3000",)),
    "swivel_flat_pinned": ("cases/swivel_flat_pinned.toml", False, ("mesh.nodes=3000", SWIVEL_QUARTER)),
}
#: The hinge's members run: the clamped disc, the pinned disc on springs of k = 3e-5, the pinned
#: disc without springs (``photoshell sweep --index``; the other three lie between these).
HINGE_MEMBERS = (0, 2, 5)
#: the paper's Table 1, flat row (docs/report/derivation.md)
PAPER_TABLE1 = {0: 0.0325, 15: 0.0375, 30: 0.0375, 45: 0.0450, 60: 0.0625}
#: the swivel's turn at I = 1 (schedule time) and the step drawn
SWIVEL_DRAWN = 1.45


def folder(coupling, scene) -> Path:
    return RUNS / coupling / scene


def sets(coupling, scene) -> list[str]:
    return [f"model.coupling={coupling}", *SCENES[scene][2]]


def fresh(path: Path, rerun: bool) -> dict | None:
    s = C.complete_summary(path)
    if s is None or rerun or s["environment"].get("source_digest") != C.source_digest():
        return None
    return s


def members(path: Path, scene: str) -> list[Path]:
    """The member folders of a sweep's run (those with a summary), of the members the scene
    runs (``--index``: HINGE_MEMBERS for the hinge)."""
    got = sorted(p.parent for p in Path(path).glob("*/summary.json"))
    if scene == "sunflower_hinge":
        got = [m for m in got if int(m.name.split("_")[0]) in HINGE_MEMBERS]
    return got


NICENESS = RUNS / "niceness.json"


def remember_niceness(scene: str, coupling: str) -> None:
    """The niceness a scene's run had (``NICE`` over this script's own), kept beside the runs."""
    got = json.loads(NICENESS.read_text()) if NICENESS.is_file() else {}
    got[f"{coupling}/{scene}"] = os.nice(0) + NICE
    NICENESS.write_text(json.dumps(got, indent=1, sort_keys=True))


def niceness(scene: str) -> str:
    """``nice -n K`` of a scene's runs (both couplings'), as :func:`remember_niceness` kept it."""
    got = json.loads(NICENESS.read_text()) if NICENESS.is_file() else {}
    values = sorted({got.get(f"{c}/{scene}", NICE) for c in COUPLINGS})
    return " and ".join(f"`nice -n {v}`" for v in values)


def run_scene(scene: str, rerun: bool) -> None:
    case, sweep, _ = SCENES[scene]
    for coupling in COUPLINGS:
        out = folder(coupling, scene)
        if sweep:
            got = members(out, scene)
            every = scene != "sunflower_hinge" or len(got) == len(HINGE_MEMBERS)
            if got and every and not rerun and all(fresh(m, False) is not None for m in got):
                print(f"  reuse {C.rel(out)}", flush=True)
                continue
            args = ["sweep", case, "-o", out, "--jobs", "1", "-q"] + [a for s in sets(coupling, scene)
                                                                      for a in ("--set", s)]
            if scene == "sunflower_hinge":
                args += [a for k in HINGE_MEMBERS for a in ("--index", str(k))]
        else:
            if fresh(out, rerun) is not None:
                print(f"  reuse {C.rel(out)}", flush=True)
                continue
            args = C.run_args(case, out, sets(coupling, scene)) + ["-q"]
        wall, p = C.photoshell(args, nice=NICE)
        remember_niceness(scene, coupling)
        print(f"  {C.rel(out)}: exit {p.returncode} in {wall:.0f} s", flush=True)
        if p.returncode != 0:
            print("   ", (p.stderr.strip().splitlines() or ["?"])[-1], flush=True)


def command(scene: str, coupling: str) -> str:
    case, sweep, _ = SCENES[scene]
    out = C.rel(folder(coupling, scene))
    extra = " ".join(f"--set '{s}'" if "[" in s else f"--set {s}" for s in sets(coupling, scene))
    if scene == "sunflower_hinge":
        extra += "".join(f" --index {k}" for k in HINGE_MEMBERS)
    return f"photoshell {'sweep' if sweep else 'run'} {case} -o {out} {extra}".strip()


# --------------------------------------------------------------------------- measure
def totals(s: dict) -> dict:
    return {"wall_time": s["wall_time"], "cpu_time": s.get("cpu_time"), "steps": len(s["steps"]),
            "factorizations": sum(x.get("factorizations", 0) for x in s["steps"])}


def shape(step: dict) -> dict:
    k1, k2 = step["mean_principal_curvatures"]
    return {"intensity": step["intensity"], "k1": k1, "k2": k2, "anisotropy": step["anisotropy"],
            "rim_height": step.get("rim_height"), "axis_deg": step.get("axis_direction_deg"),
            "m_dot_n": step["mean_m_dot_n"], "tilt_deg": step.get("normal_tilt_deg"),
            "toward_deg": step.get("normal_tilt_toward_light_deg")}


def split(s: dict) -> dict | None:
    """The split event's record (Table 1's runs), or None."""
    b = next((x for x in s["bifurcations"] if x["kind"] == "crossing" and x["name"] == "split"), None)
    return None if b is None else {"intensity": b["intensity"], "tolerance": b["tolerance"], "located": b["located"]}


def first_loss(s: dict) -> dict | None:
    b = C.first(s)
    if b is None:
        return None
    return {"intensity": b["intensity"], "tolerance": b["tolerance"], "cause": b.get("cause"),
            "evaluations": b.get("evaluations"), "jump": bool(b.get("jump", False)),
            "bracket": b.get("bracket_intensity")}


def hinge_label(s: dict) -> str:
    b = s["case"]["boundary"]
    if b["clamp"].get("nearest", 0) > 1:
        return "clamped (5 vertices)"
    k = b.get("springs", {}).get("stiffness", 0.0)
    return f"pinned, k = {k:g}" if k else "pinned, no springs"


def measure() -> dict:
    out: dict = {}
    for scene, (_, sweep, _) in SCENES.items():
        res = {}
        for coupling in COUPLINGS:
            path = folder(coupling, scene)
            if sweep:
                rows = []
                for m in members(path, scene):
                    s = C.read_summary(m)
                    if s is None or s["status"] != "complete":
                        rows.append({"member": m.name, "status": None if s is None else s["status"]})
                        continue
                    row = {"member": m.name, "status": s["status"], "digest": s.get("environment", {}).get("source_digest"),
                           "vertices": s["mesh"]["vertices"], "critical": first_loss(s), **totals(s),
                           "last": shape(F.at(s))}
                    if scene == "table1_flat":
                        row["psi"] = s["steps"][-1]["psi"]
                        row["split"] = split(s)
                    if scene == "sunflower_hinge":
                        row["label"] = hinge_label(s)
                    rows.append(row)
                res[coupling] = rows
                continue
            s = C.read_summary(path)
            if s is None:
                res[coupling] = {"status": None}
                continue
            r = {"status": s["status"], "digest": s.get("environment", {}).get("source_digest"), "vertices": s["mesh"]["vertices"],
                 "critical": first_loss(s), **totals(s), "last": shape(F.at(s))}
            r["hopf"] = [{k: b.get(k) for k in ("time", "intensity", "theta", "frequency", "growth_rate",
                                                "direction", "tolerance", "located", "mode_index")}
                         for b in s["bifurcations"] if b["kind"] == "hopf"]
            if scene == "swivel_flat_pinned":
                r["drawn"] = shape(F.at(s, SWIVEL_DRAWN))
                turn = F.turn(s)
                if turn:
                    r["turn"] = {"m_dot_n": [min(x["mean_m_dot_n"] for x in turn),
                                             max(x["mean_m_dot_n"] for x in turn)],
                                 "tilt_deg": [min(x["normal_tilt_deg"] for x in turn),
                                              max(x["normal_tilt_deg"] for x in turn)],
                                 "steps": len(turn)}
            res[coupling] = r
        out[scene] = res
    return out


# --------------------------------------------------------------------------- draw
def render(args) -> bool:
    _, p = C.photoshell(["render", *map(str, args), "-q"], nice=NICE)
    if p.returncode != 0:
        print("   render failed:", (p.stderr.strip().splitlines() or ["?"])[-1], flush=True)
    return p.returncode == 0


def tile(pictures: list[tuple[str, Path]], out: Path) -> None:
    """The pictures side by side, each with its title."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image as mpimg
    import matplotlib.pyplot as plt

    n = len(pictures)
    cols = min(n, 2)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(8.0 * cols, 2.6 * rows), squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    for ax, (title, png) in zip(axes.ravel(), pictures):
        ax.imshow(mpimg.imread(png))
        ax.set_title(title, fontsize=10)
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def pictures(res: dict) -> dict:
    """docs/guide/img/coupling_*.png; returns the render commands by picture. The tiles are
    rendered into a temporary folder (the run folders are only read); a command names its tile
    by its file name."""
    import tempfile

    IMG.mkdir(parents=True, exist_ok=True)
    made = {}
    with tempfile.TemporaryDirectory(prefix="photoshell_coupling_") as tmp:
        tmp = Path(tmp)
        # flat_normal at I = 1 and the pinned swivel mid-turn, under each coupling
        for scene, when, name in (("flat_normal", None, "coupling_flat_normal.png"),
                                  ("swivel_flat_pinned", SWIVEL_DRAWN, "coupling_swivel_pinned.png")):
            tiles, cmds = [], []
            for coupling in COUPLINGS:
                src = folder(coupling, scene)
                if C.read_summary(src) is None:
                    continue
                png = tmp / f"{scene}_{coupling}.png"
                when_args = [] if when is None else ["--time", when]
                if render([src, "-o", png, *when_args]):
                    tiles.append((f'coupling = "{coupling}"', png))
                    cmds.append(C.shown(["photoshell", "render", C.rel(src), "-o", png.name, *map(str, when_args)]))
            if tiles:
                tile(tiles, IMG / name)
                made[name] = cmds
        # the hinge: the clamped disc and the pinned one, each coupling
        tiles, cmds = [], []
        for coupling in COUPLINGS:
            for m in members(folder(coupling, "sunflower_hinge"), "sunflower_hinge"):
                s = C.read_summary(m)
                if s is None or hinge_label(s) not in ("clamped (5 vertices)", "pinned, no springs"):
                    continue
                png = tmp / f"hinge_{coupling}_{m.name}.png"
                if render([m, "-o", png]):
                    tiles.append((f"{coupling}: {hinge_label(s)}", png))
                    cmds.append(C.shown(["photoshell", "render", C.rel(m), "-o", png.name]))
        if tiles:
            tile(tiles, IMG / "coupling_hinge.png")
            made["coupling_hinge.png"] = cmds
    # Table 1: I_c against psi
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    psi = sorted(PAPER_TABLE1)
    ax.plot(psi, [PAPER_TABLE1[p] for p in psi], "ks--", label="paper (to its step 0.0025)")
    rows = [r for r in res["table1_flat"].get("energy", []) if r.get("critical")]
    if rows:
        ax.plot([r["psi"] for r in rows], [r["critical"]["intensity"] for r in rows], "o-",
                label='energy: I_c (symmetric branch)')
    for coupling, mark in zip(COUPLINGS, "v^"):
        rows = [r for r in res["table1_flat"].get(coupling, []) if r.get("split")]
        if rows:
            ax.plot([r["psi"] for r in rows], [r["split"]["intensity"] for r in rows], mark + ":",
                    label=f'{coupling}: split (anisotropy {SPLIT:g})')
    ax.set_xlabel("psi (deg)")
    ax.set_ylabel("intensity")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(IMG / "coupling_table1.png", dpi=110)
    plt.close(fig)
    made["coupling_table1.png"] = []
    return made


# --------------------------------------------------------------------------- page
def g(x, digits=4) -> str:
    return "—" if x is None else f"{x:.{digits}g}"


def ic(r) -> str:
    """A critical record's intensity to its tolerance, or where its eigenvalue jumped."""
    c = None if r is None else r.get("critical")
    if c is None:
        return "none"
    if c.get("jump"):
        lo, hi = c["bracket"]
        return f"jump in [{lo:.5g}, {hi:.5g}]"
    return f"{c['intensity']:.5g} ± {c['tolerance']:.1g}"


def sp(r) -> str:
    c = None if r is None else r.get("split")
    return "none" if c is None else f"{c['intensity']:.5g} ± {c['tolerance']:.1g}"


table = C.markdown_table


def flat_normal_block(res: dict) -> str:
    rows = []
    for c in COUPLINGS:
        r = res["flat_normal"].get(c, {})
        if r.get("status") != "complete":
            rows.append((c, "not run", *[""] * 7))
            continue
        la = r["last"]
        rows.append((c, ic(r), g(la["k1"]), g(la["k2"]), g(la["anisotropy"], 3), g(la["rim_height"]), r["steps"],
                     r["factorizations"], f"{r['wall_time']:.0f}"))
    return "\n".join(["![flat_normal at I = 1](img/coupling_flat_normal.png)", "", *table(
        ("coupling", "I_c", "k1 at I = 1", "k2", "anisotropy", "rim height", "steps", "factorisations", "wall (s)"),
        rows)])


def table1_block(res: dict) -> str:
    by = {c: {r.get("psi"): r for r in res["table1_flat"].get(c, [])} for c in COUPLINGS}
    rows = [(p, PAPER_TABLE1[p], ic(by["energy"].get(p)), sp(by["energy"].get(p)), sp(by["state"].get(p)),
             ic(by["state"].get(p))) for p in sorted(PAPER_TABLE1)]
    return "\n".join(["![Table 1](img/coupling_table1.png)", "", *table(
        ("psi", "paper", "energy: I_c", "energy: split", "state: split", "state: mechanical loss"), rows)])


def hinge_block(res: dict) -> str:
    rows = []
    for c in COUPLINGS:
        for r in res["sunflower_hinge"].get(c, []):
            if r.get("status") != "complete":
                rows.append((r["member"], c, r.get("status"), *[""] * 5))
                continue
            la = r["last"]
            rows.append((r["label"], c, ic(r), g(la["m_dot_n"], 3), g(la["tilt_deg"], 3), g(la["toward_deg"], 3),
                         g(la["k1"], 3), g(la["k2"], 3)))
    return "\n".join(["![hinge](img/coupling_hinge.png)", "", *table(
        ("member", "coupling", "I_c", "mean m.n", "normal tilt (deg)", "tilt toward the lamp (deg)", "k1", "k2"), rows)])


def swivel_block(res: dict) -> str:
    sw = res["swivel_flat_pinned"]
    rows = []
    for c in COUPLINGS:
        r = sw.get(c, {})
        t = r.get("turn")
        if r.get("status") is None:
            rows.append((c, "not run", "", "", "", ""))
            continue
        rows.append((c, r["status"], "—" if t is None else "{:.3g} … {:.3g}".format(*t["m_dot_n"]),
                     "—" if t is None else "{:.3g} … {:.3g}".format(*t["tilt_deg"]), r.get("steps", ""),
                     f"{r.get('wall_time', 0):.0f}"))
    L = [f"![pinned swivel at schedule time {SWIVEL_DRAWN}](img/coupling_swivel_pinned.png)", "", *table(
        ("coupling", "status", "mean m.n during the turn", "normal tilt during the turn (deg)", "steps", "wall (s)"),
        rows)]
    hopf = [(c, h["direction"], f"{h['time']:.6g}", f"{h['tolerance']:.1g}", f"{h['intensity']:.4g}",
             f"{h['theta']:.4g}", f"{h['frequency']:.4g}", h["mode_index"])
            for c in COUPLINGS for h in sw.get(c, {}).get("hopf", [])]
    if hopf:
        L += ["", *table(("Hopf point: coupling", "of stability", "schedule time", "±", "I", "theta (deg)",
                          "omega tau", "mode: grid of modes.xdmf"), hopf)]
    return "\n".join(L)


def digests(res: dict) -> list[str]:
    """The source digests of every run measured (the sweeps' members too), each once."""
    got = set()
    for scene in res.values():
        for r in scene.values():
            for x in (r if isinstance(r, list) else [r]):
                if x.get("digest"):
                    got.add(x["digest"])
    return sorted(got)


#: the pictures of the page: file -> (scene, schedule time drawn or None for the last step)
PICTURES = {"coupling_flat_normal.png": ("flat_normal", None), "coupling_swivel_pinned.png": ("swivel_flat_pinned", SWIVEL_DRAWN)}
#: the hinge members drawn (of HINGE_MEMBERS), by their label
HINGE_DRAWN = ("clamped (5 vertices)", "pinned, no springs")


def picture_rows(res: dict) -> list[tuple[str, str]]:
    """The page's pictures and the ``photoshell render`` command of each tile (a run measured:
    each coupling's run of the scene, the hinge's clamped and unsprung members), from the
    measurements alone."""
    rows = []
    for name, (scene, when) in PICTURES.items():
        for c in COUPLINGS:
            if (res.get(scene) or {}).get(c, {}).get("status") is not None:
                rows.append((name, ["render", C.rel(folder(c, scene)), "-o", f"{scene}_{c}.png",
                                    *([] if when is None else ["--time", f"{when:g}"])]))
    for c in COUPLINGS:
        for r in (res.get("sunflower_hinge") or {}).get(c, []):
            if r.get("status") == "complete" and r.get("label") in HINGE_DRAWN:
                rows.append(("coupling_hinge.png", ["render", f"{C.rel(folder(c, 'sunflower_hinge'))}/{r['member']}",
                                                    "-o", f"hinge_{c}_{r['member']}.png"]))
    return [(f"`img/{name}`", f"`{C.shown(['photoshell', *args])}`") for name, args in rows]


def provenance_block(res: dict, machine: str, nice: dict) -> str:
    """The machine, the code versions and the niceness of the runs (``nice``: scene -> what
    :func:`niceness` says), and every command."""
    L = table(("what", "value"), [
        ("regenerate (runs what is missing)", "`python -m studies.coupling`"),
        ("redraw from the run folders", "`python -m studies.coupling --report`"),
        ("rewrite the tables from studies/results/coupling.json", "`python -m studies.coupling --from-json`"),
        ("machine", machine), ("source digests", ", ".join(f"`{d[:12]}`" for d in digests(res)) or "—"),
        *[(f"niceness: {sc}", nice.get(sc, "—")) for sc in SCENES]])
    L += ["", *table(("scene", "coupling", "command"),
                     [(sc, c, f"`{command(sc, c)}`") for sc in SCENES for c in COUPLINGS])]
    L += ["", *table(("picture", "render of a tile"), picture_rows(res))]
    return "\n".join(L)


#: the blocks of docs/guide/coupling.md: name -> what writes it
BLOCKS = {"coupling:flat_normal": flat_normal_block, "coupling:table1": table1_block,
          "coupling:hinge": hinge_block, "coupling:swivel": swivel_block}


def speed_rows(res: dict) -> list[tuple] | None:
    """The rows of the speed table: each coupling's wall, CPU, steps and factorisations, then
    the state coupling's over the energy's. None while either run is missing."""
    fn = res["flat_normal"]
    e, s = fn.get("energy", {}), fn.get("state", {})
    if e.get("status") != "complete" or s.get("status") != "complete":
        return None
    cpu = e.get("cpu_time") and s.get("cpu_time") and s["cpu_time"] / e["cpu_time"]
    return [("energy", f"{e['wall_time']:.0f}", g(e.get("cpu_time"), 3), e["steps"], e["factorizations"]),
            ("state", f"{s['wall_time']:.0f}", g(s.get("cpu_time"), 3), s["steps"], s["factorizations"]),
            ("state / energy", f"{s['wall_time'] / e['wall_time']:.2f}", f"{cpu:.2f}" if cpu else "—",
             f"{s['steps'] / e['steps']:.2f}", f"{s['factorizations'] / e['factorizations']:.2f}")]


def speed(res: dict) -> str:
    rows = speed_rows(res)
    if rows is None:
        return "\n".join(table(("coupling", "status"), [("energy and state", "not run")]))
    return "\n".join(table(("coupling", "wall (s)", "CPU (s)", "steps", "factorisations"), rows))


def speed_provenance(res: dict, machine: str, nice: dict) -> str:
    """The speed table's provenance, for performance.md's foot."""
    fn = {"flat_normal": res.get("flat_normal") or {}}
    return "\n".join(table(("the two couplings", "value"), [
        ("runs", "`python -m studies.coupling --only flat_normal`"),
        ("block from the JSON only", "`python -m studies.coupling --from-json`"),
        ("source digest (`photoshell_cli`)", ", ".join(f"`{d[:12]}`" for d in digests(fn)) or "—"),
        ("machine", machine), ("niceness", nice.get("flat_normal", "—")),
        *[(f"command: {c}", f"`{command('flat_normal', c)}`") for c in COUPLINGS]]))


def write(res: dict, machine: str, nice: dict) -> None:
    """The blocks of docs/guide/coupling.md and docs/report/performance.md."""
    for name, block in BLOCKS.items():
        C.splice(PAGE, name, block(res), "studies/coupling.py")
    C.splice(PAGE, "coupling:provenance", provenance_block(res, machine, nice), "studies/coupling.py")
    C.splice(PERF, "coupling:speed", speed(res), "studies/coupling.py")
    C.splice(PERF, "coupling:speed:provenance", speed_provenance(res, machine, nice), "studies/coupling.py")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", choices=list(SCENES), help="these scenes only")
    ap.add_argument("--report", action="store_true", help="draw and write from the runs there")
    ap.add_argument("--from-json", action="store_true",
                    help="only rewrite the blocks from studies/results/coupling.json (no run folder read, no picture drawn)")
    ap.add_argument("--rerun", action="store_true", help="run again even where a complete run is reused")
    a = ap.parse_args(argv)
    if a.from_json:
        saved = json.loads(RESULTS.read_text())
        nice = saved.get("niceness") or {sc: niceness(sc) for sc in SCENES}
        write(saved["results"], C.machine_line(saved["machine"]), nice)
        print(f"wrote {C.rel(PAGE)}, {C.rel(PERF)} from {C.rel(RESULTS)}")
        return 0
    if not a.report:
        for scene in a.only or list(SCENES):
            print(scene, flush=True)
            run_scene(scene, a.rerun)
    res = measure()
    pictures(res)
    info = C.record("coupling", [__file__, *(sys.argv[1:] if argv is None else argv)])
    nice = {sc: niceness(sc) for sc in SCENES}
    C.save(RESULTS, info | {"results": res, "niceness": nice,
                            "commands": {s: {c: command(s, c) for c in COUPLINGS} for s in SCENES}})
    write(res, C.machine_line(info["machine"]), nice)
    print(f"wrote {C.rel(RESULTS)}, {C.rel(PAGE)}, {C.rel(PERF)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
