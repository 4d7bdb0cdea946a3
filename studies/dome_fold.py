"""The dome through its fold, both ways: the picture and the table of docs/guide/stability.md.

``cases/spherical_dome.toml`` is run twice, with ``solver.path = "load"`` (the
default: the fold is recorded and the sheet snaps to the stable shape at the
same light) and with ``solver.path = "arclength"`` (the whole equilibrium curve
through the fold, each step marked stable or not). The figure draws the
intensity against the rim height (mean z of the rim minus that of the clamp):
the arclength curve, stable parts solid and unstable parts dashed, with the
load path's steps and its snap on top.

    python -m studies.dome_fold [--nodes 12417] [--work results/dome_fold] [--jobs 2]
    python -m studies.dome_fold --report            # redraw from the folders already run

``--jobs 2`` runs the two side by side, each on one thread (``solver.threads = 1``,
``MKL_NUM_THREADS = 1``).

Writes ``studies/results/dome_fold.json``, ``docs/guide/img/dome_fold.png`` and the
``dome-fold`` block of ``docs/guide/stability.md``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from studies import lab as C

CASE = "cases/spherical_dome.toml"
WAYS = {"load": [], "arclength": ["solver.path=arclength"]}
FIGURE = C.GUIDE / "img" / "dome_fold.png"
PAGE = C.GUIDE / "stability.md"


def _sets(args, way: str) -> list[str]:
    return [f"mesh.nodes={args.nodes}", *WAYS[way], *(["solver.threads=1"] if args.jobs > 1 else [])]


def run(args) -> dict:
    import os
    from concurrent.futures import ThreadPoolExecutor

    env = dict(os.environ, MKL_NUM_THREADS="1", OMP_NUM_THREADS="1") if args.jobs > 1 else None

    def one(way):
        sets = _sets(args, way)
        print(f"{way}: photoshell run {CASE} " + " ".join(f"--set {s}" for s in sets), flush=True)
        wall, _ = C.run_photoshell(CASE, Path(args.work) / way, sets, env=env)
        return way, {"wall": wall}

    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        return dict(pool.map(one, WAYS))


def facts(args) -> dict:
    """The records and the curve of each way, read from its summary.json."""
    from photoshell_cli.output.reader import read_summary

    out = {}
    for way in WAYS:
        folder = Path(args.work) / way
        s = read_summary(folder)
        tot = C.step_totals(s)
        steps = s["steps"]
        out[way] = {
            "command": C.shown(["photoshell", "run", CASE, "-o", str(folder)]
                               + [a for x in _sets(args, way) for a in ("--set", x)]),
            "status": s["status"], "wall_time": s["wall_time"], "steps": tot["steps"],
            "newton_per_step": tot["newton_iterations"] / tot["steps"],
            "factorizations_per_step": tot["factorizations"] / tot["steps"],
            "vertices": s["mesh"]["vertices"], "source_digest": s["environment"]["source_digest"],
            "records": s["bifurcations"],
            "curve": [[st["intensity"], st["rim_height"], st["stable"], st["index"], st.get("path", "load")]
                      for st in steps],
        }
    return out


def draw(data: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.6), dpi=120)
    labelled = set()

    def line(points, stable):
        label = "stable" if stable else "unstable"
        ax.plot([p[1] for p in points], [p[0] for p in points], "-" if stable else "--",
                color="tab:blue" if stable else "tab:red", lw=1.8, label=None if label in labelled else label)
        labelled.add(label)

    arc = data["ways"]["arclength"]
    jumps = {r["step"] for r in arc["records"] if r["kind"] == "snap"}
    # the arclength curve in pieces of equal stability, solid where stable and dashed where
    # not; a snap is a jump, not a piece of the curve
    piece = [arc["curve"][0]]
    for p in arc["curve"][1:]:
        if p[3] in jumps:
            line(piece, bool(piece[-1][2]))
            piece = [p]
        elif bool(p[2]) != bool(piece[-1][2]):
            line(piece + [p], bool(piece[-1][2]))
            piece = [p]
        else:
            piece.append(p)
    line(piece, bool(piece[-1][2]))
    load = data["ways"]["load"]["curve"]
    ax.plot([p[1] for p in load], [p[0] for p in load], "o", ms=2.5, color="k", label='path = "load" steps')
    for way in ("load", "arclength"):
        curve = data["ways"][way]["curve"]
        for r in data["ways"][way]["records"]:
            if r["kind"] != "snap":
                continue
            before = [p for p in curve if p[3] < r["step"]]
            after = next((p for p in curve if p[3] == r["step"]), None)
            if before and after:
                top = max(before, key=lambda p: p[0])  # the last state before the fold
                ax.annotate("", xy=(after[1], after[0]), xytext=(top[1], r["intensity"]),
                            arrowprops={"arrowstyle": "->", "color": "k", "lw": 1.0})
                if way == "load":
                    ax.text(0.5 * (top[1] + after[1]), r["intensity"], " snap", va="bottom", fontsize=8)
    for r in data["ways"]["load"]["records"]:
        if r["kind"] == "fold":
            ax.axhline(r["intensity"], color="grey", lw=0.7, ls=":")
            ax.text(ax.get_xlim()[0], r["intensity"], f" fold I = {r['intensity']:.5f}", va="bottom", fontsize=8)
    ax.set_xlabel("rim height (mean z of the rim minus z of the clamp)")
    ax.set_ylabel("intensity I")
    n = data["ways"]["load"]["vertices"]
    ax.set_title(f"{Path(CASE).name}, {n} vertices: the fold and the snap-through")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    FIGURE.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGURE)
    plt.close(fig)


def _fmt(x, spec=".5g"):
    return "-" if x is None else format(x, spec)


def report(data: dict) -> str:
    ways = data["ways"]
    lines = [f"Measured on {C.machine_line(data['machine'])}; code {ways['load']['source_digest']} "
             f"(summary.json `environment.source_digest`), at `nice`"
             + (", the two runs side by side on one thread each" if data["jobs"] > 1 else "")
             + f". `python -m studies.dome_fold --nodes {data['nodes']} --jobs {data['jobs']}` reruns it.", "",
             "| way | command | steps | Newton / step | factorisations / step | wall time |",
             "|---|---|---|---|---|---|"]
    for way, w in ways.items():
        lines.append(f"| `{way}` | `{w['command']}` | {w['steps']} | {w['newton_per_step']:.2f} | "
                     f"{w['factorizations_per_step']:.2f} | {w['wall_time']:.0f} s |")
    lines += ["", "| way | record | intensity | details |", "|---|---|---|---|"]
    for way, w in ways.items():
        for r in w["records"]:
            if r["kind"] == "fold":
                detail = (f"bracket {_fmt(r['tolerance'], '.1e')} in time, eigenvalue of the fold's mode "
                          f"{_fmt(r['smallest_eigenvalue'], '.2e')}, load alignment {_fmt(r['load_alignment'], '.2f')}")
            elif r["kind"] == "snap":
                detail = (f"{r['how']}: from I = {_fmt(r['from_intensity'])}, energy {_fmt(r['energy_before'])} -> "
                          f"{_fmt(r['energy_after'])} (released {_fmt(r['energy_released'])}), largest jump "
                          f"{_fmt(r['jump'], '.3g')}, {r['path_steps']} path steps")
            else:
                detail = r.get("note", "")
            lines.append(f"| `{way}` | `{r['kind']}` | {_fmt(r.get('intensity'), '.6g')} | {detail} |")
    arc = ways["arclength"]["curve"]
    unstable = [p for p in arc if p[2] is False]
    if unstable:
        lines += ["", f"The arclength curve has {len(arc)} points, {len(unstable)} of them unstable, between "
                      f"I = {min(p[0] for p in unstable):.5g} and {max(p[0] for p in unstable):.5g}."]
    lines += ["", f"![the dome's fold]({FIGURE.relative_to(PAGE.parent)})"]
    return "\n".join(lines)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--nodes", type=int, default=12417)
    ap.add_argument("--work", default="results/dome_fold", help="where the two run folders go")
    ap.add_argument("--jobs", type=int, default=1, help="2: both ways at once, one thread each")
    ap.add_argument("--report", action="store_true", help="only redraw from the folders already run")
    ap.add_argument("--out", type=Path, default=C.RESULTS / "dome_fold.json")
    args = ap.parse_args(argv)
    data = C.record("dome_fold", ["studies/dome_fold.py", *argv])
    data["nodes"], data["jobs"] = args.nodes, args.jobs
    if not args.report:
        data["runs"] = run(args)
    data["ways"] = facts(args)
    C.save(args.out, data)
    draw(data)
    C.splice(PAGE, "dome-fold", report(data), "studies/dome_fold.py")
    print(f"wrote {C.shown([args.out])}, {C.shown([FIGURE])} and the dome-fold block of {C.shown([PAGE])}")


if __name__ == "__main__":
    main()
