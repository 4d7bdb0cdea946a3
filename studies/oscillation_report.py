"""The report half of studies/oscillation.py: what the scenes' runs show, drawn and written
into docs/report/oscillation.md (between its ``oscillation:*`` markers), docs/report/img/oscillation_*.png and
studies/results/oscillation.json. The blocks hold tables and numbers only; what they mean is the
page's prose around them, written by hand. The runs' commands, code versions and the machine go
to one block at the page's foot (``oscillation:provenance``). Nothing here runs a scene: the
run folders are read, and ``photoshell render`` draws the pictures."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np

from studies import lab as C

IMG = C.REPORT / "img"
PAGE = C.REPORT / "oscillation.md"
RESULTS = C.RESULTS / "oscillation.json"
SOURCE = "studies/oscillation.py"
#: the strip's time runs, by the intensity held: 6 (below the fold) and the case's own 8
STRIP_TIMES = ("strip_time_I6", "strip_time_I7", "strip_time", "strip_time_I10")
#: the plots the report draws, by their key in its ``made``: their files under docs/report/img
PLOTS = {"strip": "oscillation_strip.png", "profiles": "oscillation_strip_profiles.png",
         "rates": "oscillation_strip_rates.png", "boundary": "oscillation_boundary.png",
         "strip_boundary": "oscillation_strip_boundary.png"}


def _run(path: Path):
    from photoshell_cli.output.reader import Run

    try:
        return Run(path)
    except Exception:  # noqa: BLE001 - a scene not run (yet): the page says so
        return None


g = C.g


def records(summary: dict, kind: str) -> list[dict]:
    return [b for b in summary.get("bifurcations", []) if b.get("kind") == kind]


def totals(summary: dict) -> dict:
    st = summary.get("steps", [])
    return {"status": summary.get("status"), "reason": summary.get("reason", ""), "steps": len(st),
            "factorizations": int(sum(s.get("factorizations", 0) for s in st)),
            "wall_time": summary.get("wall_time"), "cpu_time": summary.get("cpu_time"),
            "digest": (summary.get("environment") or {}).get("source_digest")}


# --------------------------------------------------------------------------- measure
def time_run(run) -> dict:
    """A kinetic run: its totals, snaps (with the buckle's side after each), limit cycles, and
    the cost of its last period in factorisations."""
    s = run.summary
    out = totals(s)
    t = run.series("time")
    rc = run.series("raised_centroid")
    out["series"] = {"time": t.tolist(), "x": rc[:, 0].tolist(), "z": rc[:, 2].tolist()}
    snaps = []
    for b in records(s, "snap"):
        k = int(np.searchsorted(t, b["time"]))
        after = rc[min(k, len(t) - 1), 2]
        snaps.append({"time": b["time"], "how": b.get("how"), "jump": b.get("jump"),
                      "side": "up" if after > 0 else "down"})
    out["snaps"] = snaps
    # the period from the snaps: the intervals between successive snaps to the same side (the
    # first snap, the buckling in the dark, left out)
    lit = snaps[1:]
    same = [b["time"] - a["time"] for side in ("up", "down")
            for a, b in zip([x for x in lit if x["side"] == side], [x for x in lit if x["side"] == side][1:])]
    out["snap_periods"] = sorted(same)
    if len(lit) >= 3:
        fact, rejected = run.series("factorizations"), run.series("rejected_steps")

        def cost(a, b):
            inside = (t > a["time"]) & (t <= b["time"])
            return {"factorizations": int(np.nansum(fact[inside])), "steps": int(inside.sum()),
                    "from": float(a["time"]), "to": float(b["time"]),
                    "rejected": int(np.nansum(rejected[inside]))}

        # the last period of snaps (the settled one), and the first under the lamp (the one a run
        # at any resolution has first: the like-for-like comparison across meshes)
        out["snap_period_cost"] = cost(lit[-3], lit[-1])
        out["first_period_cost"] = cost(lit[0], lit[2])
    if lit:
        # from the lamp's start to the first snap under it (the stretch a run at any resolution has)
        fact = run.series("factorizations")
        on = float(next((e["time"] for e in s.get("steps", []) if (e.get("intensity") or 0.0) > 0.0), t[0]))
        inside = (t > on) & (t <= lit[0]["time"])
        out["to_first_lit_snap"] = {"from": on, "to": float(lit[0]["time"]), "steps": int(inside.sum()),
                                    "factorizations": int(np.nansum(fact[inside]))}
    fact_all = run.series("factorizations")
    on = float(next((e["time"] for e in s.get("steps", []) if (e.get("intensity") or 0.0) > 0.0), t[0]))
    out["lamp_on"] = on
    out["window"] = {"time": t.tolist(), "factorizations": np.nan_to_num(fact_all).tolist()}
    out["cycles"] = records(s, "limit_cycle")
    from photoshell_cli.sweep.collect import motion_of

    out["motion"] = motion_of(s.get("steps", []))
    if out["cycles"]:
        c = out["cycles"][-1]
        end = c.get("last_time", t[-1])
        fact = run.series("factorizations")
        inside = (t > end - c["period"]) & (t <= end)
        out["period_cost"] = {"factorizations": int(np.nansum(fact[inside])), "steps": int(inside.sum()),
                              "from": float(end - c["period"]), "to": float(end)}
    last = s["steps"][-1] if s.get("steps") else {}
    out["last"] = {k: last.get(k) for k in ("time", "intensity", "raised_centroid", "max_displacement",
                                            "normal_tilt_toward_light_deg", "mean_m_dot_n")}
    out["shade"] = shade_of(run)
    return out


def shade_of(run) -> dict | None:
    """The shade over a run's written steps (its cell field ``lit``): the largest fraction of
    the faces not fully lit, when, and at the last step."""
    if "lit" not in run.field_names()["cell"]:
        return None
    fr = []
    for w in run.written:
        v = np.asarray(run.field("lit", w))
        fr.append((w.entry["time"], float(np.mean(v < 1.0)), float(np.mean(1.0 - v))))
    if not fr:
        return None
    worst = max(fr, key=lambda x: x[1])
    return {"most_faces": worst[1], "at": worst[0], "last_faces": fr[-1][1], "last_light_taken": fr[-1][2]}


def steady_run(run) -> dict:
    s = run.summary
    out = totals(s)
    st = s.get("steps", [])
    lit = [e for e in st if e.get("intensity", 0) > 0 and e.get("growth_rates")]
    out["rates"] = [{"intensity": e["intensity"], "leading": e["growth_rates"][0]} for e in lit]
    out["folds"] = records(s, "fold")
    out["losses"] = [b for b in records(s, "loss_of_stability") if (b.get("intensity") or 0.0) > 0.0]
    out["hopf"] = records(s, "hopf")
    out["hopf_curve"] = records(s, "hopf_curve")
    out["fold_curve"] = records(s, "fold_curve")
    out["last_intensity"] = st[-1]["intensity"] if st else None
    out["converged_rates"] = sum(1 for e in lit if e.get("growth_rates_converged", True))
    out["lit_steps"] = len(lit)
    return out


def measure(scenes: dict, folder) -> dict:
    res = {}
    for name in scenes:
        run = _run(folder(name))
        if run is None:
            res[name] = {"status": "not run"}
            continue
        kinetic = bool((run.summary.get("model") or {}).get("kinetics"))
        res[name] = time_run(run) if kinetic else steady_run(run)
        res[name]["kinetic"] = kinetic
    return res


#: the smooth shadow's widths compared (element sizes) on the strip's last lit steady state
WIDTHS = (0.5, 1.0, 2.0, 4.0, 8.0)


def width_study(folder) -> dict | None:
    """On the last written lit state of the strip's steady path (psi = 65): how many faces lie
    in the penumbra and how much light the shade takes, against the step's width."""
    from photoshell_cli.kernels.shadow import smooth_visibility
    from photoshell_cli.shell.light import light_direction

    run = _run(folder("strip_steady"))
    if run is None:
        return None
    lit = [w for w in run.written if w.entry.get("intensity", 0) > 0]
    if not lit:
        return None
    w = lit[-1]
    X, T = run.positions(w), run.triangles
    h = float(np.median(np.sqrt(2.0 * C.triangle_areas(X, T))))
    m = light_direction(w.entry["psi"], w.entry["theta"])
    rows = []
    for k in WIDTHS:
        V = smooth_visibility(X, T, m, k * h)
        rows.append({"width": k, "penumbra": int(len(V.penumbra)), "dark": int((V.v < 1e-12).sum()),
                     "shaded": float((1.0 - V.v).mean())})
    return {"intensity": w.entry["intensity"], "faces": int(len(T)), "edge": h, "rows": rows}


# --------------------------------------------------------------------------- draw
def figure(n=1, height=2.6, width=6.4):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, 0.6 + height * n), layout="constrained")
    return fig, fig.subplots(n, 1, squeeze=False)[:, 0]


def draw_strip(res: dict, folder) -> Path | None:
    runs = [(k, res[k]) for k in STRIP_TIMES if res.get(k, {}).get("series")]
    if not runs:
        return None
    fig, (ax1, ax2) = figure(2)
    for name, r in runs:
        s = r["series"]
        label = f"I = {r['last']['intensity']:g}"
        ax1.plot(s["time"], s["x"], label=label)
        ax2.plot(s["time"], s["z"], label=label)
        for sn in r["snaps"][1:]:
            ax2.axvline(sn["time"], color="0.7", lw=0.6)
    ax1.set_ylabel("raised centroid x")
    ax2.set_ylabel("raised centroid z")
    ax2.set_xlabel("time / tau")
    ax1.legend(fontsize=8)
    ax1.set_title("the buckled strip under a lamp at psi = 65 (grey: snaps)", fontsize=10)
    out = IMG / PLOTS["strip"]
    fig.savefig(out, dpi=110)
    return out


def draw_profiles(res: dict, folder) -> Path | None:
    """The strip's centre line (x, z) at moments of its last cycle (or its last steps)."""
    r = res.get("strip_time", {})
    if not r.get("series"):
        return None
    run = _run(folder("strip_time"))
    t = np.array(r["series"]["time"])
    written = run.written
    tw = np.array([w.entry["time"] for w in written])
    if r.get("cycles"):
        c = r["cycles"][-1]
        end = c.get("last_time", t[-1])
        moments = np.linspace(end - c["period"], end, 7)[:-1]
    else:
        moments = np.linspace(max(t[-1] - 6.0, t[0]), t[-1], 6)
    fig, (ax,) = figure(1, height=2.4)
    X0 = run.positions(written[0])
    mid = np.abs(X0[:, 1] - np.median(X0[:, 1])) < 0.3 * np.ptp(X0[:, 1]) / 2
    cmap = __import__("matplotlib").colormaps["viridis"]
    for j, m in enumerate(moments):
        w = written[int(np.argmin(np.abs(tw - m)))]
        X = run.positions(w)[mid]
        order = np.argsort(X[:, 0])
        ax.plot(X[order, 0], X[order, 2], ".", ms=2, color=cmap(j / max(len(moments) - 1, 1)),
                label=f"t = {w.entry['time']:.2f}")
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("z")
    ax.legend(fontsize=6, ncol=3)
    ax.set_title("centre line through " + ("one period" if r.get("cycles") else "the last steps")
                 + " (lamp from the left, 25 deg above the horizon)", fontsize=9)
    out = IMG / PLOTS["profiles"]
    fig.savefig(out, dpi=110)
    return out


def draw_rates(res: dict) -> Path | None:
    got = [(k, res[k]) for k in ("strip_steady_psi55", "strip_steady", "strip_steady_psi75")
           if res.get(k, {}).get("rates")]
    if not got:
        return None
    fig, (ax,) = figure(1)
    for name, r in got:
        psi = {"strip_steady_psi55": 55, "strip_steady": 65, "strip_steady_psi75": 75}[name]
        I = [p["intensity"] for p in r["rates"]]
        ax.plot(I, [p["leading"][0] for p in r["rates"]], "o-", ms=3, label=f"psi = {psi}")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("intensity I")
    ax.set_ylabel("leading growth rate (1/tau)")
    ax.legend(fontsize=8)
    ax.set_title("the lit strip's steady states, until they end", fontsize=10)
    out = IMG / PLOTS["rates"]
    fig.savefig(out, dpi=110)
    return out


def measure_grid(folder) -> dict:
    """The time-run grid's members (a sweep's folders ``K_psi=P_intensity=I``)."""
    out = {}
    root = folder("swivel_grid")
    for d in sorted(root.glob("*_psi=*_intensity=*")) if root.exists() else ():
        run = _run(d)
        if run is not None and run.summary.get("steps"):
            out[d.name] = time_run(run)
    return out


def grid_points(res: dict) -> list[dict]:
    out = []
    for name, r in (res.get("swivel_grid") or {}).items():
        psi = float(name.split("_psi=")[1].split("_")[0])
        intensity = float(name.split("_intensity=")[1])
        cyc = r.get("cycles") or []
        complete = r.get("status") == "complete"
        motion = r.get("motion") if complete else f"{r.get('status')} at t = {g((r.get('last') or {}).get('time'), 3)}"
        out.append({"name": name, "psi": psi, "complete": complete, "motion": motion, "intensity": intensity, "status": r.get("status"),
                    "cycle": bool(cyc and cyc[-1].get("settled")), "period": cyc[-1]["period"] if cyc else None,
                    "amplitudes": cyc[-1].get("amplitudes") if cyc else None,
                    "factorizations": r.get("factorizations"), "wall_time": r.get("wall_time"),
                    "cpu_time": r.get("cpu_time"), "steps": r.get("steps"), "time": (r.get("last") or {}).get("time")})
    return sorted(out, key=lambda p: (p["psi"], p["intensity"]))


def draw_boundary(res: dict) -> Path | None:
    hc = (res.get("swivel_hopf") or {}).get("hopf_curve") or []
    grid = grid_points(res)
    if not hc and not grid:
        return None
    fig, (ax, ax2) = figure(2, height=2.4)
    if hc:
        c = hc[0]
        ax.plot(c["parameter"], c["intensity"], "-", color="C3", label="Hopf curve (continued)")
        ax2.plot(c["parameter"], c["frequency"], "-", color="C3")
    styles = {"cycle": dict(marker="o", color="C0", label="time run: limit cycle"),
              "oscillating": dict(marker="o", color="C0", mfc="none", label="time run: oscillating, not settled"),
              "growing": dict(marker="^", color="C1", mfc="none", label="time run: growing"),
              "decaying": dict(marker="x", color="0.3", label="time run: decaying to rest"),
              "steady": dict(marker="x", color="0.3", label="time run: at rest")}
    seen = set()
    for p in grid:
        st = dict(styles.get(p["motion"], dict(marker=".", color="0.7", label="not complete")))
        if st["label"] in seen:
            st.pop("label")
        seen.add(st.get("label"))
        ax.plot(p["psi"], p["intensity"], linestyle="none", ms=7, **st)
    ax.set_ylabel("intensity I")
    ax.legend(fontsize=7)
    ax.set_title("pinned sheet, state coupling: where its steady state starts to oscillate", fontsize=10)
    ax2.set_ylabel("omega tau at onset")
    ax2.set_xlabel("psi (deg)")
    out = IMG / PLOTS["boundary"]
    fig.savefig(out, dpi=110)
    return out


def strip_boundary(res: dict) -> dict:
    """What scene 4 draws for the strip: its fold curve (the case's own run follows its fold in
    psi), the folds and the loss the paths at psi = 55, 65, 75 found, and the time runs at psi =
    65 with their motion."""
    fc = (res.get("strip_steady") or {}).get("fold_curve") or []
    ends = []
    for name, psi in (("strip_steady_psi55", 55.0), ("strip_steady", 65.0), ("strip_steady_psi75", 75.0)):
        r = res.get(name) or {}
        if r.get("folds"):
            ends.append({"psi": psi, "intensity": r["folds"][0]["intensity"], "what": "fold"})
        elif r.get("losses"):
            ends.append({"psi": psi, "intensity": r["losses"][0]["intensity"], "what": "mechanical loss"})
    runs = []
    for name in STRIP_TIMES:
        r = res.get(name) or {}
        if r.get("last"):
            # a run that snapped under the lamp is snapping, whatever the detector has seen yet
            snapped = len((r.get("snaps") or [])[1:])
            runs.append({"psi": 65.0, "intensity": r["last"]["intensity"],
                         "motion": f"snapping ({snapped} snaps)" if snapped else r.get("motion"),
                         "status": r.get("status"), "factorizations": r.get("factorizations"),
                         "wall_time": r.get("wall_time"), "time": r["last"].get("time")})
    return {"curve": fc[0] if fc else None, "ends": ends, "runs": runs}


def draw_strip_boundary(res: dict) -> Path | None:
    b = strip_boundary(res)
    if b["curve"] is None:
        return None
    c = b["curve"]
    fig, (ax,) = figure(1, height=3.2)
    ax.plot(c["parameter"], c["intensity"], "-", color="C3", label="fold curve (continued)")
    for e in b["ends"]:
        fold = e["what"] == "fold"
        ax.plot(e["psi"], e["intensity"], linestyle="none", marker="s" if fold else "D", ms=7, mfc="none",
                color="C2" if fold else "C4", label=f"path: {e['what']}")
    styles = {"snapping": dict(marker="o", color="C0", label="time run: snapping to and fro"),
              "steady": dict(marker="x", color="0.3", label="time run: at rest")}
    for r in b["runs"]:
        kind = "snapping" if str(r["motion"]).startswith("snapping") else r["motion"]
        ax.plot(r["psi"], r["intensity"], linestyle="none", ms=8,
                **styles.get(kind, dict(marker=".", color="0.6", label=f"time run: {r['motion']}")))
    handles, labels = ax.get_legend_handles_labels()
    keep = dict(zip(labels, handles))
    ax.legend(keep.values(), keep.keys(), fontsize=7)
    ax.set_xlabel("psi (deg)")
    ax.set_ylabel("intensity I")
    ax.set_title("buckled strip: where its lit steady states end (above: no steady state)", fontsize=10)
    out = IMG / PLOTS["strip_boundary"]
    fig.savefig(out, dpi=110)
    return out


def render(res: dict, folder) -> dict:
    """``photoshell render`` pictures: the strip coloured by its visibility at two moments of
    its last cycle (or its last step), and a short movie; the cantilever and the sunflower at
    their last step. Returns {name: (path, command)}."""
    jobs = []
    r = res.get("strip_time", {})
    if r.get("series"):
        t = r["series"]["time"]
        if r.get("cycles"):
            c = r["cycles"][-1]
            moments = [c["last_time"] - c["period"], c["last_time"] - 0.5 * c["period"]]
        else:
            moments = [t[-1]]
        for k, m in enumerate(moments):
            jobs.append((f"strip_lit_{k}", ["render", folder("strip_time"), "--time", f"{m:.6g}", "--field", "lit"],
                         IMG / f"oscillation_strip_lit_{k}.png"))
        jobs.append(("strip_movie", ["render", folder("strip_time"), "--movie", "--field", "lit", "--every", "20"],
                     IMG / "oscillation_strip.gif"))
    for name in ("cantilever", "sunflower"):
        if res.get(name, {}).get("series"):
            jobs.append((name, ["render", folder(name), "--field", "lit"], IMG / f"oscillation_{name}.png"))
    return C.render_pictures(jobs)


# --------------------------------------------------------------------------- write
#: the steady paths of scene 1, by psi (deg)
STEADY_PATHS = {"strip_steady_psi55": 55, "strip_steady": 65, "strip_steady_psi75": 75}
table = C.markdown_table


def rate(lead) -> str:
    """A growth rate ``[re, im]`` as ``re`` or ``re ± |im|i``."""
    if not lead:
        return "-"
    return g(lead[0], 3) + (f" ± {g(abs(lead[1]), 3)}i" if lead[1] else "")


def path_end(r: dict) -> tuple[str, float | None]:
    """How a steady path's steady states ended, and at which intensity: its first fold, else its
    first mechanical (or other) loss of stability, else its status."""
    if r.get("folds"):
        return "fold", r["folds"][0].get("intensity")
    if r.get("losses"):
        b = r["losses"][0]
        return f"{b.get('cause') or ''} loss of stability".strip(), b.get("intensity")
    return str(r.get("status")), None


def steady_rows(res: dict) -> list[tuple]:
    """Scene 1's steady paths, one row each (psi 55, 65, 75)."""
    out = []
    for name, psi in STEADY_PATHS.items():
        r = res.get(name) or {"status": "not run"}
        if r.get("status") == "not run":
            out.append((psi, "not run", *[""] * 9))
            continue
        how, at = path_end(r)
        hopf = ", ".join(f"{g(h.get('intensity'))} ({g(h.get('frequency'))})" for h in r.get("hopf") or []) or "none"
        lead = r["rates"][-1]["leading"] if r.get("rates") else None
        out.append((psi, r["status"], g(r.get("last_intensity"), 5), how, g(at, 5), hopf, rate(lead),
                    f"{r['converged_rates']} of {r['lit_steps']}", r["steps"], r["factorizations"],
                    g(r["wall_time"], 3)))
    return out


def cycle_cell(cycles: list) -> str:
    """The last limit-cycle record of a run, in a table cell."""
    if not cycles:
        return "none"
    c = cycles[-1]
    main = (c.get("amplitudes") or {}).get(c.get("observable"))
    return (f"period {g(c['period'], 4)}, {c['cycles']} cycles, {c.get('observable')} amplitude {g(main, 3)}"
            + ("" if c.get("settled") else ", not settled"))


def period_amplitude(q: dict) -> tuple | None:
    """After the first snap under the lamp (the first snap of all, in the dark, left out): the
    intensity, the snaps, the periods (snap to the next snap to the same side), the half periods
    (snap to snap), the range of the raised centroid's z (the amplitude) and of its x (the
    drift). None for a run with fewer than two snaps under the lamp."""
    lit = (q.get("snaps") or [])[1:]
    if len(lit) < 2 or not q.get("series"):
        return None
    t, z, x = (np.asarray(q["series"][k]) for k in ("time", "z", "x"))
    after = t >= lit[0]["time"]
    half = np.diff([sn["time"] for sn in lit])
    return (q["last"]["intensity"], len(lit), q.get("snap_periods") or [], half.tolist(), float(np.ptp(z[after])),
            float(np.ptp(x[after])))


def within(window: dict, lo: float, hi: float) -> dict:
    """The steps and factorisations of a run's window (its steps' times and factorisations) over
    ``lo < t <= hi``."""
    tt, ff = np.asarray(window["time"]), np.asarray(window["factorizations"])
    inside = (tt > lo) & (tt <= hi)
    return {"from": lo, "to": hi, "steps": int(inside.sum()), "factorizations": int(ff[inside].sum())}


def stretch_estimate(q: dict, r: dict) -> dict | None:
    """A run ``q`` without a period of its own against the reference run ``r`` (the strip at 600
    vertices) over the same stretch: from the lamp's start to the first snap under it in each, or,
    before ``q`` has snapped, from ``q``'s lamp to where it stopped in both. With the reference's
    period cost, the estimated factorisations of one period of ``q`` (the reference's times the
    ratio) and, at ``q``'s CPU seconds a factorisation, its hours of CPU. None when a stretch is
    missing or the reference's is empty."""
    a, b = q.get("to_first_lit_snap"), r.get("to_first_lit_snap")
    if a is None and q.get("window") and r.get("window"):
        end = float(q["window"]["time"][-1])
        a, b = within(q["window"], q["lamp_on"], end), within(r["window"], q["lamp_on"], end)
    if not (a and b and b["factorizations"]):
        return None
    out = {"this": a, "reference": b, "ratio": a["factorizations"] / b["factorizations"],
           "cpu_per_factorization": (q.get("cpu_time") or math.nan) / max(q.get("factorizations") or 0, 1)}
    pc = r.get("period_cost") or r.get("snap_period_cost")
    if pc:
        out["period_factorizations"] = out["ratio"] * pc["factorizations"]
        out["period_cpu_hours"] = out["period_factorizations"] * out["cpu_per_factorization"] / 3600
    return out


def first_period_comparison(res) -> list[tuple] | None:
    """Rows of the first period of snaps under the lamp at 600 and at 3000 vertices (its time
    span, time steps, factorisations, rejected steps, and CPU hours at each run's mean CPU
    seconds a factorisation), or None unless both runs have one."""
    a = (res.get("strip_time") or {}).get("first_period_cost")
    b = (res.get("strip_period_3000") or {}).get("first_period_cost")
    if not (a and b):
        return None

    def cpu_hours(run, cost):
        per = (run.get("cpu_time") or math.nan) / max(run.get("factorizations") or 0, 1)
        return cost["factorizations"] * per / 3600

    ha, hb = cpu_hours(res["strip_time"], a), cpu_hours(res["strip_period_3000"], b)

    def ratio(x, y):
        return g(y / x, 3) if x else "-"

    return [("from t to t (tau)", f"{g(a['from'], 4)} to {g(a['to'], 4)}", f"{g(b['from'], 4)} to {g(b['to'], 4)}",
             ratio(a["to"] - a["from"], b["to"] - b["from"])),
            ("time steps", a["steps"], b["steps"], ratio(a["steps"], b["steps"])),
            ("factorisations", a["factorizations"], b["factorizations"], ratio(a["factorizations"], b["factorizations"])),
            ("steps rejected", a["rejected"], b["rejected"], ratio(a["rejected"], b["rejected"])),
            ("CPU hours (the run's mean CPU s a factorisation)", g(ha, 3), g(hb, 3), ratio(ha, hb))]


def strip_block(res, command, made) -> str:
    L = []
    ws = res.get("width_study")
    if ws:
        L += table(("the state measured", "value"), [("I", g(ws["intensity"])), ("faces", ws["faces"]),
                                                     ("median edge", g(ws["edge"], 3))])
        L += ["", *table(("`light.shadow_width` (element sizes)", "faces in the penumbra", "fully dark",
                          "light the shade takes (mean 1 - v)"),
                         [(g(r["width"]), r["penumbra"], r["dark"], g(r["shaded"], 4)) for r in ws["rows"]]), ""]
    L += table(("psi (deg)", "status", "last steady state: I", "ended by", "at I", "Hopf points: I (omega tau)",
                "leading growth rate at the last steady state", "rates converged (lit steps)", "steps",
                "factorisations", "wall (s)"), steady_rows(res))
    if made.get("rates"):
        L += ["", "![leading growth rate against intensity](img/oscillation_strip_rates.png)"]
    rows = []
    for name in STRIP_TIMES:
        r = res.get(name, {})
        if r.get("status") in (None, "not run"):
            rows.append((name, "not run", *[""] * 7))
            continue
        snaps = "; ".join(f"{g(s['time'], 4)}: {s['side']}" for s in r["snaps"][1:]) or "none"
        rows.append((g(r["last"]["intensity"]), r["status"], g(r["last"].get("time"), 4), r["steps"], snaps,
                     cycle_cell(r.get("cycles")), r["motion"], r["factorizations"], g(r["wall_time"], 3)))
    L += ["", *table(("I", "status", "t reached (tau)", "steps", "snaps under the lamp (t: side after)",
                      "limit cycle", "motion at the end", "factorisations", "wall (s)"), rows)]
    pa = sorted(filter(None, (period_amplitude(res.get(n) or {}) for n in STRIP_TIMES)))
    L += ["", *table(("I", "snaps", "period (same side to same side, tau)", "half periods (snap to snap, tau)",
                      "amplitude in z", "drift in x"),
                     [(g(i), n, ", ".join(g(v, 4) for v in per) or "-", ", ".join(g(v, 3) for v in half),
                       g(az, 3), g(ax_, 3)) for i, n, per, half, az, ax_ in pa])] if pa else []
    for key, alt in (("strip", "raised centroid against time"), ("profiles", "centre line through a period")):
        if made.get(key):
            L += ["", f"![{alt}](img/{made[key].name})"]
    pics = made.get("render", {})
    shown = [k for k in ("strip_lit_0", "strip_lit_1", "strip_movie") if k in pics]
    if shown:
        L += ["", *[f"![{k}](img/{pics[k][0].name})" for k in shown]]
    return "\n".join(L)


#: the heads of the tables :func:`strip_3000_block` writes (an older page's strip block held them)
TABLES_3000 = ("| vertices | period from t |", "| the first period under the lamp |", "| the run at 3000 vertices |",
               "| the same stretch |", "| 3000 vertices against 600 |")


def strip_3000_block(res) -> str:
    """The strip at 3000 vertices: the cost of a period of snaps at both resolutions (each
    run's own: the 600-vertex run's last, the 3000-vertex run's), the first period under the
    lamp side by side when both runs have it, the run's totals and snaps, and, before it has a
    period, the estimate from a shared stretch."""
    L = []
    r = res.get("strip_time", {})
    costs = []
    for name, nodes in (("strip_time", 600), ("strip_period_3000", 3000)):
        q = res.get(name) or {}
        pc = q.get("period_cost") or q.get("snap_period_cost")
        if pc:
            costs.append((nodes, g(pc["from"], 4), g(pc["to"], 4), pc["steps"], pc["factorizations"],
                          pc.get("rejected")))
    if costs:
        L += ["", *table(("vertices", "period from t", "to t", "time steps", "factorisations", "steps rejected"),
                         costs)]
    first = first_period_comparison(res)
    if first:
        L += ["", *table(("the first period under the lamp", "600 vertices", "3000 vertices", "3000 against 600"),
                         first)]
    q = res.get("strip_period_3000") or {}
    if q.get("status") not in (None, "not run"):
        L += ["", *table(("the run at 3000 vertices", "value"), [
            ("status", q["status"]), ("t reached (tau)", g((q.get("last") or {}).get("time"), 4)),
            ("steps", q["steps"]), ("factorisations", q["factorizations"]), ("wall (s)", g(q["wall_time"], 3)),
            ("CPU (s)", g(q["cpu_time"], 3)),
            ("snaps under the lamp (t: side after)",
             "; ".join(f"{g(x['time'], 4)}: {x['side']}" for x in (q.get("snaps") or [])[1:]) or "none")])]
        est = None if (q.get("period_cost") or q.get("snap_period_cost")) else stretch_estimate(q, r)
        if est:
            a, b = est["this"], est["reference"]
            L += ["", *table(("the same stretch", "from t", "to t", "steps", "factorisations"),
                             [(3000, g(a["from"], 4), g(a["to"], 4), a["steps"], a["factorizations"]),
                              (600, g(b["from"], 4), g(b["to"], 4), b["steps"], b["factorizations"])])]
            L += ["", *table(("3000 vertices against 600", "value"), [
                ("factorisations over the stretch, ratio", g(est["ratio"], 3)),
                ("CPU s a factorisation (3000 vertices)", g(est["cpu_per_factorization"], 2)),
                *([("one period, estimated: factorisations", g(est["period_factorizations"], 2)),
                   ("one period, estimated: CPU hours", g(est["period_cpu_hours"], 2))]
                  if "period_factorizations" in est else [])])]
    return "\n".join(L).strip() or "\n".join(table(("the run at 3000 vertices", "status"),
                                                   [("strip_period_3000", "not run")]))


def without_tables(block: str, heads) -> str:
    """``block`` (a page's generated text) without the tables whose head row starts with one
    of ``heads``: what a block keeps of runs not measured again."""
    out, skipping = [], False
    for line in block.splitlines():
        if line.startswith("|"):
            if not skipping and any(line.startswith(h) for h in heads):
                skipping = True
            if skipping:
                continue
        else:
            skipping = False
        out.append(line)
    text = "\n".join(out)
    while "\n\n\n" in text:
        text = text.replace("\n\n\n", "\n\n")
    return text.strip()


def block_text(page: Path, name: str) -> str | None:
    """The text between ``<!-- NAME:begin ... -->`` and ``<!-- NAME:end -->`` of ``page``."""
    text = page.read_text() if page.exists() else ""
    i, j = text.find(f"<!-- {name}:begin"), text.find(f"<!-- {name}:end -->")
    if i < 0 or j < i:
        return None
    return text[text.index("-->", i) + 3:j].strip()


def one_block(res, command, name, what="", pics=None) -> str:
    r = res.get(name, {})
    if r.get("status") in (None, "not run"):
        return "\n".join(table(("run", "status"), [(name, "not run")]))
    cyc = r.get("cycles") or []
    la = r.get("last", {})
    sh = r.get("shade")
    rows = [("status", r["status"]), ("t reached (tau)", g(la.get("time"))), ("steps", r["steps"]),
            ("factorisations", r["factorizations"]), ("wall (s)", g(r["wall_time"], 3)),
            ("CPU (s)", g(r["cpu_time"], 3)), ("snaps", len(r["snaps"])),
            ("snaps at t", ", ".join(g(s["time"]) for s in r["snaps"]) or "-"),
            ("limit cycle", "none" if not cyc else "; ".join(
                f"period {g(c['period'])} after {c['cycles']} cycles, "
                + ("settled" if c.get("settled") else "not settled") for c in cyc)),
            ("faces not fully lit, at most (%)", g(100 * sh["most_faces"], 3) if sh else "not written"),
            ("faces not fully lit, at most: at t", g(sh["at"], 3) if sh else "-"),
            ("faces not fully lit, last step (%)", g(100 * sh["last_faces"], 3) if sh else "not written"),
            ("motion at the end", r.get("motion")),
            ("last step: raised centroid", ", ".join(g(x, 3) for x in (la.get("raised_centroid") or [])) or "-"),
            ("last step: tilt toward the lamp (deg)", g(la.get("normal_tilt_toward_light_deg"), 3)),
            ("last step: mean m.n", g(la.get("mean_m_dot_n"), 3))]
    if what:
        rows.append(("note", what))
    L = table(("measured", "value"), rows)
    if pics and name in pics:
        L += ["", f"![{name} at its last step](img/{pics[name][0].name})"]
    return "\n".join(L)


def curve_at(psi: float, parameter, intensity) -> float | None:
    """A curve's intensity at ``psi`` (linear between its points), None outside its range."""
    p, i = np.asarray(parameter, float), np.asarray(intensity, float)
    order = np.argsort(p)
    if not len(p) or not p.min() <= psi <= p.max():
        return None
    return float(np.interp(psi, p[order], i[order]))


sampled = C.sampled


def strip_boundary_block(res, command, made) -> str:
    b = strip_boundary(res)
    c = b["curve"]
    r = res.get("strip_steady") or {}
    if c is None:
        return "\n".join(table(("the steady run at psi = 65", "value"), [
            ("status", r.get("status", "not run")), ("reason", (r.get("reason") or "")[:200] or "-"),
            ("fold curve", "none")]))
    p, inten = c["parameter"], c["intensity"]
    L = table(("the fold curve", "value"), [
        ("points", len(p)), ("psi (deg)", f"{g(min(p))} to {g(max(p))}"),
        ("factorisations", c["total_factorizations"]), ("wall (s)", g(c["wall_time"], 3)), ("stop", c["stop"]),
        ("the run with its path: factorisations", r.get("factorizations")),
        ("the run with its path: wall (s)", g(r.get("wall_time"), 3))])
    L += ["", *table(("psi", "I at the fold", "iterations", "factorisations", "the state's residual"),
                     [(g(p[k]), g(inten[k], 5), c["iterations"][k], c["factorizations"][k],
                       g(c["state_residual"][k], 2)) for k in sampled(len(p), len(p) // 10)])]
    if b["ends"]:
        rows = []
        for e in b["ends"]:
            at = curve_at(e["psi"], p, inten)
            rows.append((g(e["psi"]), e["what"], g(e["intensity"], 5), "outside" if at is None else g(at, 5),
                         "-" if at is None else g(100 * (at - e["intensity"]) / e["intensity"], 2)))
        L += ["", *table(("psi", "the path at fixed psi ended by", "at I", "the curve at psi: I",
                          "curve - path (%)"), rows)]
    if b["runs"]:
        tot = sum(x["factorizations"] or 0 for x in b["runs"])
        L += ["", *table(("time run at psi = 65: I", "motion", "status", "t reached (tau)", "factorisations"),
                         [*[(g(x["intensity"]), x["motion"], x["status"], g(x["time"], 4), x["factorizations"])
                            for x in b["runs"]], ("all", "", "", "", tot)])]
    if made.get("strip_boundary"):
        L += ["", "![the strip's oscillation boundary](img/oscillation_strip_boundary.png)"]
    return "\n".join(L)


def above_onset(psi: float, intensity: float, curve: dict | None) -> float | None:
    """How far ``intensity`` lies above the Hopf curve's onset intensity at ``psi``, in percent
    of it (negative below); None without a curve there."""
    at = None if not curve else curve_at(psi, curve["parameter"], curve["intensity"])
    return None if at is None else 100.0 * (intensity - at) / at


def boundary_block(res, command, made, grid_commands=()) -> str:
    hc = (res.get("swivel_hopf") or {}).get("hopf_curve") or []
    grid = grid_points(res)
    L = []
    h = res.get("swivel_hopf", {})
    if hc:
        c = hc[0]
        n = len(c["parameter"])
        L += table(("the Hopf curve", "value"), [
            ("points", n), ("psi (deg)", f"{g(min(c['parameter']))} to {g(max(c['parameter']))}"),
            ("real factorisations", c["total_factorizations"]),
            ("complex factorisations", c["total_complex_factorizations"]), ("wall (s)", g(c["wall_time"], 3)),
            ("stop", c["stop"])])
        L += ["", *table(("psi", "I at onset", "omega tau"),
                         [(g(c["parameter"][k]), g(c["intensity"][k], 5), g(c["frequency"][k], 4))
                          for k in sampled(n, n // 8)])]
    elif h.get("status") not in (None, "not run"):
        L += table(("the swivel's path", "value"), [("status", h["status"]),
                                                    ("reason", (h.get("reason") or "")[:200] or "-"),
                                                    ("Hopf curve", "none")])
    if grid:
        curve = hc[0] if hc else None
        L += ["", *table(("psi", "I held", "I held above the onset (%)", "t reached (tau)", "motion at the end",
                          "limit cycle (period, tau)", "steps", "factorisations", "wall (s)"),
                         [(g(p["psi"]), g(p["intensity"]), g(above_onset(p["psi"], p["intensity"], curve), 2),
                           g(p.get("time"), 4), p["motion"], "yes, " + g(p["period"]) if p["cycle"] else "no",
                           p["steps"], p["factorizations"], g(p["wall_time"], 3)) for p in grid])]
        L += ["", *table(("cost", "value"), [
            ("grid: time runs", len(grid)), ("grid: factorisations", sum(p["factorizations"] or 0 for p in grid)),
            ("grid: wall (s)", g(sum(p["wall_time"] or 0 for p in grid), 3)),
            *([("Hopf curve: factorisations, real and complex",
                hc[0]["total_factorizations"] + hc[0]["total_complex_factorizations"]),
               ("Hopf curve: wall (s)", g(hc[0]["wall_time"], 3)),
               ("the run with its path: factorisations", h.get("factorizations")),
               ("the run with its path: wall (s)", g(h.get("wall_time"), 3))] if hc else [])])]
    if made.get("boundary"):
        L += ["", "![the oscillation boundary](img/oscillation_boundary.png)"]
    return "\n".join(L)


def provenance_block(res, scenes, command, grid_commands, made, machine: dict, nice: int) -> str:
    """The page's provenance: the machine, the runs' niceness, and each run's code version and
    command, then the commands of the grid and of the pictures."""
    L = table(("what", "value"), [
        ("regenerate (runs what is missing)", "`python -m studies.oscillation`"),
        ("redraw from the run folders", "`python -m studies.oscillation --report`"),
        ("machine", C.machine_line(machine)), ("niceness of the runs", f"`nice -n {nice}`"),
        ("CPU times", "`studies/results/oscillation.json`")])
    rows = [(name, ((res.get(name) or {}).get("digest") or "-")[:12], f"`{command(name)}`") for name in scenes]
    digests = sorted({p.get("digest") for p in (res.get("swivel_grid") or {}).values() if p.get("digest")})
    rows += [(f"swivel_grid ({len(res.get('swivel_grid') or {})} members)", ", ".join(d[:12] for d in digests) or "-",
              "; ".join(f"`{c}`" for c in grid_commands))]
    L += ["", *table(("run", "source digest", "command"), rows)]
    pics = (made or {}).get("render", {})
    if pics:
        L += ["", *table(("picture", "command"), [(f"`img/{path.name}`", f"`{how}`") for path, how in pics.values()])]
    return "\n".join(L)


#: a picture's row in the provenance block: ``| `img/NAME` | `COMMAND` |``
PICTURE_ROW = re.compile(r"^\| `img/([^`]+)` \| `(.+)` \|$")


def pictures_on_page(page: Path | None = None) -> dict:
    """What :func:`report` drew, as the page has it: ``{"strip": path, ...}`` for the plots
    whose files exist and ``"render"``: ``{name: (path, command)}`` from the picture rows of the
    provenance block (what :func:`update` keeps, drawing nothing)."""
    made = {k: IMG / f for k, f in PLOTS.items() if (IMG / f).exists()}
    block = block_text(PAGE if page is None else page, "oscillation:provenance") or ""
    rows = [PICTURE_ROW.match(line) for line in block.splitlines()]
    made["render"] = {}
    for m in filter(None, rows):
        name = m.group(1).removeprefix("oscillation_").rsplit(".", 1)[0]
        made["render"]["strip_movie" if name == "strip" else name] = (IMG / m.group(1), m.group(2))
    return made


def update(names, scenes: dict, folder, command, grid_commands=(), nice: int = 10) -> None:
    """Measure only the scenes ``names`` from their folders; every other scene keeps its results
    from ``studies/results/oscillation.json`` (its run folder need not exist). Rewrites the
    3000-vertex strip's block (``oscillation:strip_3000``) and the provenance, with the pictures
    the page already has, and the strip's time runs' block (``oscillation:strip``) when every
    one of them has its series here; else that block keeps its tables as the page has them (less
    the 3000-vertex ones, which have their own block). The file records which scenes were
    measured now."""
    saved = json.loads(RESULTS.read_text())
    fresh = measure({n: scenes[n] for n in names}, folder)
    missing = [n for n, r in fresh.items() if r.get("status") == "not run"]
    if missing:
        raise SystemExit(f"studies.oscillation --update: no run in {', '.join(C.rel(folder(n)) for n in missing)}")
    res = {**saved["results"], **{n: plain(r) for n, r in fresh.items()}}
    made = pictures_on_page()
    C.save(RESULTS, C.record("oscillation") | {
        "measured_now": list(names),
        "carried_over": {"from": saved.get("timestamp"), "git": saved.get("git"),
                         "source_digest": saved.get("source_digest")},
        "results": res})
    if all((res.get(n) or {}).get("series") for n in STRIP_TIMES):
        C.splice(PAGE, "oscillation:strip", strip_block(res, command, made), SOURCE)
    else:   # the time runs' folders are not here: their tables stay as the page has them
        old = block_text(PAGE, "oscillation:strip")
        if old is not None:
            C.splice(PAGE, "oscillation:strip", without_tables(old, TABLES_3000), SOURCE)
    C.splice(PAGE, "oscillation:strip_3000", strip_3000_block(res), SOURCE)
    C.splice(PAGE, "oscillation:provenance", provenance_block(res, scenes, command, grid_commands, made,
                                                             C.machine_info(), nice), SOURCE)


def plain(v):
    """A measured result without its per-step series (what the results file keeps)."""
    return {kk: vv for kk, vv in v.items() if kk not in ("series", "window")} if isinstance(v, dict) else v


def report(scenes: dict, folder, command, grid_commands=(), nice: int = 10) -> None:
    """Measure, draw and write; ``nice``: the niceness the runs were started at."""
    res = measure(scenes, folder)
    res["swivel_grid"] = measure_grid(folder)
    res["width_study"] = width_study(folder)
    made = {}
    try:
        made = {k: v for k, v in (("strip", draw_strip(res, folder)), ("profiles", draw_profiles(res, folder)),
                                  ("rates", draw_rates(res)), ("boundary", draw_boundary(res)),
                                  ("strip_boundary", draw_strip_boundary(res))) if v is not None}
    except ImportError:
        pass
    made["render"] = render(res, folder)
    machine = C.machine_info()
    C.save(RESULTS, C.record("oscillation") | {"results": {
        k: ({m: plain(x) for m, x in v.items()} if k == "swivel_grid" else plain(v)) for k, v in res.items()}})
    C.splice(PAGE, "oscillation:strip", strip_block(res, command, made), SOURCE)
    C.splice(PAGE, "oscillation:strip_3000", strip_3000_block(res), SOURCE)
    C.splice(PAGE, "oscillation:cantilever", one_block(res, command, "cantilever", "", made["render"]), SOURCE)
    C.splice(PAGE, "oscillation:sunflower", one_block(res, command, "sunflower", "", made["render"]), SOURCE)
    C.splice(PAGE, "oscillation:strip_boundary", strip_boundary_block(res, command, made), SOURCE)
    C.splice(PAGE, "oscillation:boundary", boundary_block(res, command, made, grid_commands), SOURCE)
    C.splice(PAGE, "oscillation:provenance", provenance_block(res, scenes, command, grid_commands, made, machine, nice),
             SOURCE)
