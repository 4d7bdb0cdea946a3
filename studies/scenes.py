"""The paper's scenes: run each case file of cases/, draw it, measure it (docs/report/scenes.md).

Each scene is a case file or a sweep file of ``cases/``. This script runs them
with ``photoshell run`` / ``photoshell sweep --index K`` (one process per run or
sweep member, at ``nice -n 15``), draws them with ``photoshell render``
(sweeps: one picture per member, tiled into one PNG), and writes, for each
scene, the block of ``docs/report/scenes.md`` between its ``scene:NAME`` markers: the
picture, the exact commands, the table of observables read from the runs'
``summary.json`` and the numbers the page's prose discusses (``scene_findings.py``).
Everything it measured also goes to ``RESULTS/scenes.json``.

    python -m studies.scenes                    # every scene, coarse: mesh.nodes = 3000
    python -m studies.scenes --jobs 2           # two runs at a time (one MKL thread each)
    python -m studies.scenes --only flat_angled sunflower_hinge
    python -m studies.scenes --paper            # the case files as committed (12417 nodes; many hours)
    python -m studies.scenes --report           # pictures and page from the runs already there
    python -m studies.scenes --paper --status   # where each run stands (runs nothing)
    python -m studies.scenes --only flat_normal --nodes 300 --workdir results/smoke --page results/smoke/scenes.md

A run whose folder holds a complete summary is not run again (sweeps skip their
complete members themselves), so the script resumes after an interruption. A run
whose resolved case is that of a complete run of the set (less the output section:
``flat_theta_sweep``'s theta = 0 member is ``flat_angled``) is copied from it, with
``copied_from.json`` saying so: the same case on the same code gives the same run,
bitwise, and ``photoshell sweep`` takes the copy as the member's result.
Coarse runs go to ``results/scenes/coarse/NAME``, paper runs to
``results/scenes/paper/NAME`` (``--workdir`` moves ``results/scenes``).
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from studies import lab as C
from studies import scene_findings as F

ROOT = C.ROOT
#: The page, the folder of its pictures, the folder of the runs and the coarse runs' mesh.nodes
#: (``--page``, ``--workdir``, ``--nodes``).
PAGE = C.REPORT / "scenes.md"
IMG = PAGE.parent / "img" / "scenes"
RUNS = ROOT / "results" / "scenes"
COARSE_NODES = 3000
#: Largest GIF we commit (bytes); the movie is thinned with --every until it fits.
GIF_LIMIT = 3_000_000
NICE = 15


@dataclass
class Scene:
    name: str  #: the scene's name (its output folder and page block)
    sweep: bool = False
    picture_time: float | None = None  #: the step drawn (None: the last)
    gif: bool = False  #: also a movie of the run
    coarse: tuple[str, ...] = ()  #: overrides of the coarse run besides mesh.nodes
    needs: tuple[str, ...] = ()  #: other scenes its table compares with
    case: str = ""  #: the case or sweep file's stem in cases/ (default: the name)
    always: tuple[str, ...] = ()  #: overrides of both the coarse and the paper run (a variant)
    labels: dict = field(default_factory=dict)

    @property
    def file(self) -> Path:
        return ROOT / "cases" / f"{self.case or self.name}.toml"


SCENES = [
    Scene("flat_normal", picture_time=1.0),
    Scene("flat_angled", picture_time=1.0),
    Scene("swivel_flat_clamped", picture_time=1.45, gif=True),
    Scene("flat_theta_sweep", sweep=True),
    Scene("flat_psi_sweep", sweep=True),
    Scene("sunflower_hinge", sweep=True),
    Scene("azimuthal_defect", picture_time=2.0, needs=("flat_normal",)),
    Scene("rectangle_director", sweep=True),
    Scene("spherical_cap", picture_time=1.0, needs=("flat_normal", "spherical_dome")),
    # the paper does not say which way its cap bulges: the other way up (the dome), for the comparison
    Scene("spherical_dome", picture_time=1.0),
    Scene("spherical_cap_psi", sweep=True),
    Scene("spherical_cap_theta", sweep=True),
    Scene("cylindrical_shell_theta", sweep=True),
    Scene("cylindrical_shell_psi", sweep=True),
    Scene("swivel_flat_pinned", picture_time=1.45),
    Scene("swivel_cap", picture_time=1.45),
    Scene("swivel_cylinder", picture_time=1.45),
]
BY_NAME = {s.name: s for s in SCENES}


# ------------------------------------------------------------------ commands


def overrides(scene: Scene, paper: bool) -> list[str]:
    return [*scene.always, *([] if paper else [f"mesh.nodes={COARSE_NODES}", *scene.coarse])]


def out_dir(scene: Scene, paper: bool) -> Path:
    return RUNS / ("paper" if paper else "coarse") / scene.name


def shown_command(scene: Scene, paper: bool) -> str:
    """The command a reader types (from the repository root) for the scene's run(s)."""
    verb = "sweep" if scene.sweep else "run"
    return C.shown(["photoshell", verb, scene.file, "-o", out_dir(scene, paper),
                    *[x for o in overrides(scene, paper) for x in ("--set", o)]])


def members(scene: Scene, paper: bool):
    """The sweep's members (spec.Member), as ``photoshell sweep`` expands them."""
    from photoshell_cli.sweep.spec import load_sweep

    return load_sweep(scene.file, sets=overrides(scene, paper), directory=out_dir(scene, paper)).members


def tasks(scene: Scene, paper: bool) -> list[tuple[str, list[str], Path, object]]:
    """(label, photoshell arguments, folder, resolved case) of each process the scene needs;
    the case is a zero-argument function (read when it is needed: ``twin_of``)."""
    from photoshell_cli.case.load import load_case

    sets = overrides(scene, paper)
    if not scene.sweep:
        folder = out_dir(scene, paper)
        return [(scene.name, C.run_args(scene.file, folder, sets, extra=()), folder,
                 lambda: load_case(scene.file, sets))]
    out = []
    for m in members(scene, paper):
        args = ["sweep", str(scene.file), "-o", str(out_dir(scene, paper)), "--index", str(m.index), "-q",
                *[x for o in sets for x in ("--set", o)]]
        out.append((f"{scene.name}/{m.folder}", args, Path(m.directory), lambda m=m: m.case))
    return out


#: The file a run folder copied from its twin holds (``twin_of``): where it came from.
COPIED = "copied_from.json"


def twin_of(label: str, case, work) -> tuple[str, Path] | None:
    """A complete run folder of the set whose resolved case is this task's (less its output
    section: ``photoshell sweep``'s own test, so the sweep takes the copy as this member's
    result). The same case on the same code gives the same run, bitwise (docs/report/provenance.md),
    so the set copies it instead of running it again."""
    from photoshell_cli.sweep.member import case_difference

    for other, _, folder, _ in work:
        s = C.read_summary(folder)
        if other != label and s is not None and s.get("status") == "complete" and not (folder / COPIED).exists() \
                and case_difference(folder, case) is None:
            return other, Path(folder)
    return None


def copy_twin(label: str, twin: tuple[str, Path], folder: Path) -> dict:
    import json
    import shutil

    name, source = twin
    folder = Path(folder)
    if folder.exists():
        shutil.rmtree(folder)
    shutil.copytree(source, folder, ignore=shutil.ignore_patterns(".lock", "render"))
    (folder / COPIED).write_text(json.dumps({"from": name, "why": "the same resolved case"}) + "\n")
    print(f"  {label}: the same case as {name}: copied", flush=True)
    return {"task": label, "status": "complete", "action": "copied", "from": name}


def copied_from(folder) -> str | None:
    """The run of the set a run folder was copied from (its label, ``twin_of``), or None."""
    import json

    try:
        return json.loads((Path(folder) / COPIED).read_text())["from"]
    except (OSError, ValueError, KeyError):
        return None


def execute(label: str, args: list[str], folder: Path, case, env: dict, timeout: float, work=()) -> dict:
    s = C.read_summary(folder)
    if s is not None and s.get("status") == "complete":
        return {"task": label, "status": "complete", "action": "skipped"}
    twin = twin_of(label, case(), work) if s is None else None
    if twin is not None:
        return copy_twin(label, twin, folder)
    if args[0] == "run":  # a case: continue or replace what is there
        state = Path(folder) / "state.npz"
        args = args + (["--resume"] if s is not None and s.get("status") in ("interrupted", "running")
                       and state.exists() else ["--overwrite"])
    wall, proc = C.photoshell(args, env=env, timeout=timeout, nice=NICE)
    tail = (proc.stderr.strip().splitlines() or [""])[-1]
    print(f"  {label}: exit {proc.returncode} in {wall:.0f} s" + (f"  {tail}" if proc.returncode else ""),
          flush=True)
    return {"task": label, "status": "complete" if proc.returncode == 0 else "failed", "action": "ran",
            "exit": proc.returncode, "wall": wall, "message": tail if proc.returncode else ""}


def status(work: list[tuple[str, list[str], Path]]) -> list[str]:
    """Where each run stands, from its folder's summary.json (``--status``: runs nothing)."""
    lines = ["| run | status | steps | load reached | end | walks | wall (s) | code |", "|---|---|---|---|---|---|---|---|"]
    done = 0
    for label, _, folder, _ in work:
        s = C.read_summary(folder)
        if s is None:
            lines.append(f"| {label} | not started | | | | | | |")
            continue
        st = s.get("steps", [])
        frames = (s.get("case") or {}).get("light", {}).get("keyframes") or [{}]
        end = frames[-1].get("time")
        done += s.get("status") == "complete"
        twin = copied_from(folder)
        lines.append(f"| {label} | {s.get('status')}{f' (copy of {twin})' if twin else ''} | {len(st)} | {fmt(st[-1]['time'] if st else None, 4)} | "
                     f"{fmt(end, 4)} | {sum(x.get('valley_walks', 0) for x in st)} | "
                     f"{wall_of(s) or 0:.0f} | {digest_of(s) or '?'} |")
    return [f"{done} of {len(work)} runs complete.", "", *lines]


# --------------------------------------------------------------- observables


def row_of(step: dict) -> dict:
    k1, k2 = step["mean_principal_curvatures"]
    return {"I": step["intensity"], "psi": step["psi"], "theta": step["theta"], "k1": k1, "k2": k2,
            "anisotropy": step["anisotropy"], "axis": step.get("axis_direction_deg"),
            "tracking": step.get("tracking_error_deg"), "tilt": step.get("normal_tilt_deg"),
            "toward": step.get("normal_tilt_toward_light_deg"), "rim": step.get("rim_height"),
            "m_dot_n": step["mean_m_dot_n"], "max_u": step["max_displacement"]}


def member_label(scene: Scene, m) -> str:
    if scene.name == "sunflower_hinge":
        b = m.case.data["boundary"]
        if b["clamp"].get("nearest", 0) > 1:
            return "clamped (5 vertices)"
        k = b.get("springs", {}).get("stiffness", 0.0)
        return f"pinned, k = {k:g}" if k else "pinned, no springs"
    return ", ".join(f"{key.split('.')[-1].split(']')[-1]} = {lab}" for key, lab in m.labels.items())


def measure(scene: Scene, paper: bool) -> dict:
    """The scene's table rows (from the runs' summaries) and its summary numbers."""
    out: dict = {"scene": scene.name, "rows": []}
    if scene.sweep:
        for m in members(scene, paper):
            s = C.read_summary(m.directory)
            row = {"member": member_label(scene, m)}
            if s is None:
                row["status"] = "not run"
            else:
                row.update(row_of(F.at(s, scene.picture_time)), status=s["status"], I_c=F.critical(s),
                           vertices=s["mesh"]["vertices"], wall=wall_of(s), digest=digest_of(s),
                           copied_from=copied_from(m.directory))
                if scene.name == "rectangle_director":
                    row["director"] = m.case.data["director"]["angle"]
            out["rows"].append(row)
        return out
    s = C.read_summary(out_dir(scene, paper))
    if s is None:
        out["rows"].append({"member": scene.name, "status": "not run"})
        return out
    base = {"status": s["status"], "I_c": F.critical(s), "vertices": s["mesh"]["vertices"], "wall": wall_of(s),
            "digest": digest_of(s)}
    times = {"flat_angled": (0.025, 0.0375, 1.0), "azimuthal_defect": (1.0, 2.0),
             "spherical_cap": (0.05, 0.1, 1.0), "spherical_dome": (0.1, 0.3, 1.0),
             "flat_normal": (0.025, 0.0375, 1.0)}.get(scene.name)
    if scene.name.startswith("swivel_"):
        turn = F.turn(s)
        if turn:
            out["turn"] = turn_numbers(turn)
        times = (1.0, 1.45, 1.9, 2.35, 2.8, s["steps"][-1]["time"])
    for i, t in enumerate(times or (None,)):
        row = {"member": f"t = {F.at(s, t)['time']:.4g}", **row_of(F.at(s, t)), **base}
        if i:
            row.pop("wall")  # one wall time per run
        out["rows"].append(row)
    for other in scene.needs:
        o = C.read_summary(out_dir(BY_NAME[other], paper))
        if o is not None:
            t = 1.0
            out["rows"].append({"member": f"{other}, t = {t:g}", **row_of(F.at(o, t)), "status": o["status"],
                                "I_c": F.critical(o), "vertices": o["mesh"]["vertices"], "wall": wall_of(o),
                                "digest": digest_of(o)})
    return out


def wall_of(summary: dict) -> float | None:
    """A run's wall time, the segments it resumed included (``photoshell sweep``'s own sum)."""
    from photoshell_cli.sweep.member import run_wall_time

    return run_wall_time(summary)


def digest_of(summary: dict) -> str | None:
    """The source digest of the code that wrote ``summary`` (None for an older summary)."""
    return summary.get("environment", {}).get("source_digest")


def turn_numbers(turn: list[dict]) -> dict:
    """The swivel's turn (I = 1, theta 0 -> 360) in a few numbers."""
    def finite(key):
        return [st[key] for st in turn if isinstance(st.get(key), (int, float))]

    track = finite("tracking_error_deg")
    k1 = [st["mean_principal_curvatures"][0] for st in turn]
    return {
        "steps": len(turn),
        "tracking_error_deg": [min(track), max(track)] if track else None,
        "tracked_steps": len(track),
        "k1": [min(k1), max(k1)],
        "max_abs_m_dot_n": max(abs(st["mean_m_dot_n"]) for st in turn),
        "normal_tilt_deg": [min(finite("normal_tilt_deg")), max(finite("normal_tilt_deg"))],
        "axis_direction_deg": axis_arc(finite("axis_direction_deg")),
    }


def axis_arc(angles: list[float]) -> list[float]:
    """The shortest arc [lo, hi] (degrees, lines mod 180, lo may be negative) that holds
    every axis direction: [-0.8, 1.3] for an axis wobbling about x, a width near 180
    for one that turns all the way round."""
    a = sorted(x % 180.0 for x in angles)
    if not a:
        return [float("nan"), float("nan")]
    gaps = [(a[(i + 1) % len(a)] - a[i]) % 180.0 for i in range(len(a))]
    if len(a) == 1:
        return [a[0], a[0]]
    k = max(range(len(a)), key=lambda i: gaps[i])  # the arc starts after the widest gap
    lo = a[(k + 1) % len(a)]
    hi = a[k]
    if hi < lo:
        lo -= 180.0
    return [lo, hi]


# ------------------------------------------------------------------ markdown


def fmt(x, digits=3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if isinstance(x, str):
        return x
    if isinstance(x, int):
        return str(x)
    if abs(x) < 1e-12:
        return "0"
    if x != 0 and (abs(x) < 10 ** -digits or abs(x) >= 1e5):
        return f"{x:.{digits}g}"
    return f"{x:.{digits}f}".rstrip("0").rstrip(".") if "." in f"{x:.{digits}f}" else f"{x:.{digits}f}"


COLUMNS = [("member", "run / step"), ("I", "I"), ("I_c", "I_c"), ("k1", "k1"), ("k2", "k2"),
           ("anisotropy", "anisotropy"), ("axis", "axis (deg)"), ("tracking", "tracking error (deg)"),
           ("tilt", "normal tilt (deg)"), ("toward", "tilt toward lamp (deg)"), ("rim", "rim height"),
           ("m_dot_n", "mean m.n")]


def table(measured: dict) -> list[str]:
    rows = measured["rows"]
    cols = list(COLUMNS)
    if any("director" in r for r in rows):
        cols.insert(1, ("director", "director (deg)"))
    lines = ["| " + " | ".join(h for _, h in cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        if r.get("status") == "not run":
            lines.append(f"| {r['member']} | " + " | ".join("—" for _ in cols[1:]) + " |")
            continue
        cells = [fmt(r.get(k), 2 if k in ("axis", "tracking", "tilt", "toward", "director") else 4)
                 for k, _ in cols]
        if r.get("status") not in (None, "complete"):
            cells[0] += f" ({r['status']})"
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def runs_of(paper: bool) -> F.Runs:
    """The scenes' summaries for the findings (scene_findings.py)."""
    return F.Runs(lambda name: C.read_summary(out_dir(BY_NAME[name], paper)),
                  lambda name: [(member_label(BY_NAME[name], m), C.read_summary(m.directory), m)
                                for m in members(BY_NAME[name], paper)])


def block(scene: Scene, paper: bool, measured: dict, pictures: list[str], findings=()) -> str:
    res = "at the paper's resolution: the case file as committed" if paper else (
        f"coarse: `mesh.nodes = {COARSE_NODES}`; the committed case file is at the paper's resolution")
    lines = []
    for p in pictures:
        lines += [f"![{scene.name}]({p})", ""]
    lines += [f"Run ({res}):", "", "```sh", shown_command(scene, paper)]
    for p in pictures:
        lines.append(render_command_text(scene, paper, p))
    lines += ["```", ""]
    lines += table(measured)
    if "turn" in measured:
        t = measured["turn"]
        tr = t["tracking_error_deg"]
        lines += ["", f"Over the turn (I = 1, theta 0 -> 360, {t['steps']} steps): tracking error "
                  + (f"{fmt(tr[0], 2)} to {fmt(tr[1], 2)} deg ({t['tracked_steps']} steps with an axis)"
                     if tr else "undefined (no axis: anisotropy < 0.05 throughout)")
                  + ("" if not tr else "; the axis turns all the way round"
                     if t["axis_direction_deg"][1] - t["axis_direction_deg"][0] > 150
                     else f"; axis within [{fmt(t['axis_direction_deg'][0], 1)}, {fmt(t['axis_direction_deg'][1], 1)}] deg")
                  + f"; k1 {fmt(t['k1'][0])} to {fmt(t['k1'][1])}; normal tilt "
                  f"{fmt(t['normal_tilt_deg'][0], 2)} to {fmt(t['normal_tilt_deg'][1], 2)} deg; "
                  f"max |mean m.n| {fmt(t['max_abs_m_dot_n'])}."]
    if findings:
        lines += ["", *findings]
    walls = [r for r in measured["rows"] if isinstance(r.get("wall"), float)]
    shown = [f"{r['wall']:.0f}" + (f" (the run of {r['copied_from']}, copied: the same case)" if r.get("copied_from")
                                   else "") for r in walls]
    verts = sorted({r.get("vertices") for r in measured["rows"] if r.get("vertices")})
    digests = sorted({r["digest"] for r in measured["rows"] if r.get("digest")})
    if walls:
        lines += ["", f"Vertices: {', '.join(map(str, verts))}; wall time of the runs: "
                  f"{', '.join(shown)} s"
                  + (f"; code: source digest {', '.join(f'`{d}`' for d in digests)}" if digests else "") + "."]
    return "\n".join(lines) + "\n"


RENDER_DPI = {"single": 70, "member": 45, "gif": 45}


def render_command_text(scene: Scene, paper: bool, picture: str) -> str:
    out = C.rel(out_dir(scene, paper))
    target = C.rel(PAGE.parent / picture)
    if picture.endswith(".gif"):
        return f"photoshell render {out} -o {target} --every {{every}} --dpi {RENDER_DPI['gif']} --fps 6"
    if scene.sweep:
        when = "" if scene.picture_time is None else f" --time {scene.picture_time:g}"
        return (f"photoshell render {out}/<member>{when} --dpi {RENDER_DPI['member']} -o <member>.png   "
                f"# each member, tiled into {target}")
    when = "" if scene.picture_time is None else f" --time {scene.picture_time:g}"
    return f"photoshell render {out}{when} --dpi {RENDER_DPI['single']} -o {target}"


# ------------------------------------------------------------------ pictures


def render(argv: list) -> bool:
    proc = C.photoshell(["render", *argv, "-q"], nice=NICE)[1]
    if proc.returncode != 0:
        print(f"  render {C.shown(argv)}: {proc.stderr.strip()}", flush=True)
    return proc.returncode == 0


def on_page(path: Path) -> str:
    """A picture's path as the page links it (relative to the page's folder)."""
    return Path(path).relative_to(PAGE.parent).as_posix()


def tile(images: list[Path], labels: list[str], target: Path, columns: int = 2) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image as mpimg
    import matplotlib.pyplot as plt

    arrays = [mpimg.imread(p) for p in images]
    h, w = arrays[0].shape[:2]
    rows = math.ceil(len(arrays) / columns)
    dpi = 100
    fig, axes = plt.subplots(rows, columns, figsize=(columns * w / dpi, rows * (h / dpi + 0.3)), dpi=dpi,
                             squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, a, lab in zip(axes.ravel(), arrays, labels):
        ax.imshow(a)
        ax.set_title(lab, fontsize=11)
    fig.subplots_adjust(left=0, right=1, bottom=0, top=1 - 0.3 / (h / dpi + 0.3) / rows, wspace=0.01,
                        hspace=0.12)
    tmp = target.with_name(f".{target.stem}.tmp.png")
    fig.savefig(tmp, dpi=dpi)
    plt.close(fig)
    from PIL import Image  # a matplotlib dependency: 256 colours keep the tile small

    with Image.open(tmp) as im:
        im.convert("RGB").quantize(colors=256).save(tmp, optimize=True)
    os.replace(tmp, target)


def pictures(scene: Scene, paper: bool) -> list[str]:
    """Draw the scene; the pictures' paths relative to docs/."""
    IMG.mkdir(parents=True, exist_ok=True)
    out = out_dir(scene, paper)
    when = [] if scene.picture_time is None else ["--time", f"{scene.picture_time:g}"]
    made = []
    target = IMG / f"{scene.name}.png"
    if scene.sweep:
        images, labels = [], []
        for m in members(scene, paper):
            png = Path(m.directory) / "render" / "scene.png"
            if C.read_summary(m.directory) and render([m.directory, *when, "--dpi", str(RENDER_DPI["member"]),
                                                     "-o", str(png)]):
                images.append(png)
                labels.append(member_label(scene, m))
        if images:
            tile(images, labels, target)
            made.append(on_page(target))
    elif C.read_summary(out) and render([str(out), *when, "--dpi", str(RENDER_DPI["single"]), "-o", str(target)]):
        made.append(on_page(target))
    if scene.gif and C.read_summary(out):
        gif = IMG / f"{scene.name}.gif"
        written = sum(1 for st in C.read_summary(out)["steps"] if st.get("written"))
        every = max(1, written // 40)
        while True:
            ok = render([str(out), "-o", str(gif), "--every", str(every), "--dpi", str(RENDER_DPI["gif"]),
                         "--fps", "6"])
            if not ok or gif.stat().st_size <= GIF_LIMIT or every > written:
                break
            every += max(1, every // 2)
        if ok:
            made.append(on_page(gif))
            scene.labels["every"] = every
    return made


# ----------------------------------------------------------------------- main


def main(argv=None) -> int:
    global PAGE, IMG, RUNS, COARSE_NODES
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--paper", action="store_true", help="Run the case files as committed (paper resolution).")
    ap.add_argument("--only", nargs="+", choices=list(BY_NAME), help="These scenes only.")
    ap.add_argument("--jobs", type=int, default=1, help="Runs at a time (default 1).")
    ap.add_argument("--report", action="store_true", help="Run nothing: draw and write the page.")
    ap.add_argument("--status", action="store_true", help="Run nothing: where each run stands.")
    ap.add_argument("--no-pictures", action="store_true", help="Write the tables only.")
    ap.add_argument("--timeout", type=float, default=12 * 3600, help="Per run, seconds.")
    ap.add_argument("--nodes", type=int, default=COARSE_NODES, help="mesh.nodes of the coarse runs.")
    ap.add_argument("--workdir", type=Path, default=RUNS, help="Folder of the runs (coarse/ and paper/).")
    ap.add_argument("--page", type=Path, default=PAGE, help="The page (its pictures go to img/scenes/ beside it).")
    args = ap.parse_args(argv)
    # absolute without following links: a results folder may be a link to elsewhere (C.rel)
    PAGE, RUNS, COARSE_NODES = Path(os.path.abspath(args.page)), Path(os.path.abspath(args.workdir)), args.nodes
    IMG = PAGE.parent / "img" / "scenes"

    chosen = [BY_NAME[n] for n in args.only] if args.only else SCENES
    wanted = {s.name for s in chosen} | {d for s in chosen for d in s.needs}
    needed = [s for s in SCENES if s.name in wanted]
    env = dict(os.environ)
    threads = str(max(1, (os.cpu_count() or 1) // max(args.jobs, 1)))
    env.setdefault("MKL_NUM_THREADS", threads)
    env.setdefault("OMP_NUM_THREADS", threads)
    ran = []
    if args.status:
        print("\n".join(status([t for s in needed for t in tasks(s, args.paper)])))
        return 0
    if not args.report:
        work = [t for s in needed for t in tasks(s, args.paper)]
        print(f"{len(work)} runs, {args.jobs} at a time", flush=True)
        with cf.ThreadPoolExecutor(max_workers=max(args.jobs, 1)) as pool:
            futures = [pool.submit(execute, *t, env, args.timeout, work) for t in work]
            for f in cf.as_completed(futures):
                ran.append(f.result())
    results = {**C.record("scenes"), "paper_resolution": args.paper, "runs": ran, "scenes": {}}
    runs = runs_of(args.paper)
    for scene in chosen:
        measured = measure(scene, args.paper)
        pics = [] if args.no_pictures else pictures(scene, args.paper)
        found = F.rows(scene.name, runs, scene.sweep)
        measured["findings"] = [list(r) for r in found]
        text = block(scene, args.paper, measured, pics, F.table(found)).replace("{every}", str(scene.labels.get("every", 1)))
        C.splice(PAGE, f"scene:{scene.name}", text, source="studies/scenes.py")
        results["scenes"][scene.name] = measured
        print(f"{scene.name}: {len(measured['rows'])} rows, pictures {pics}", flush=True)
    if not args.only:
        text, results["compute"] = compute(args.paper)
        C.splice(PAGE, "scenes_compute", text, source="studies/scenes.py")
    C.save(RUNS / ("paper" if args.paper else "coarse") / "scenes.json", results)
    return 0 if all(r["status"] == "complete" for r in ran) else 1


def compute(paper: bool) -> tuple[str, dict]:
    """What the whole set cost: the run wall time of its finished runs (every segment of a
    resumed one; a copied twin not counted), per scene and in all, and the code versions."""
    per, digests, machines, copies, unfinished, runs = {}, set(), set(), 0, 0, 0
    for scene in SCENES:
        for _, _, folder, _ in tasks(scene, paper):
            s = C.read_summary(folder)
            if s is None or s.get("status") not in ("complete", "failed"):
                unfinished += 1
                continue
            if copied_from(folder):
                copies += 1
                continue
            runs += 1
            per[scene.name] = per.get(scene.name, 0.0) + (wall_of(s) or 0.0)
            digests.add(digest_of(s) or "?")
            env = s.get("environment", {})
            threads = (env.get("thread_env") or {}).get("MKL_NUM_THREADS", "unset")
            machines.add(f"{env.get('platform', '?')}, {env.get('cpus', '?')} cores, MKL_NUM_THREADS {threads}")
    total = sum(per.values())
    text = (f"**What the set cost.** {runs} runs, {total / 3600:.1f} h of run wall time in all "
            f"({', '.join(f'{name} {w / 60:.0f} min' for name, w in per.items())})"
            + (f"; {copies} more {'run was a copy' if copies == 1 else 'runs were copies'} of a twin (the same "
               "case) and cost nothing" if copies else "")
            + (f"; {unfinished} {'run' if unfinished == 1 else 'runs'} not finished (not counted)" if unfinished else "")
            + f". Code: source digest {', '.join(f'`{d}`' for d in sorted(digests))}. Machine (the runs' "
            "`summary.json`): " + "; ".join(sorted(machines)) + ".")
    return text, {"runs": runs, "copies": copies, "unfinished": unfinished, "seconds": total, "per_scene": per,
                  "digests": sorted(digests), "machines": sorted(machines)}


if __name__ == "__main__":
    raise SystemExit(main())
