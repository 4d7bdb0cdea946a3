"""The four photo-kinetics scenes of docs/report/kinetics.md: run them, plot them, write the page.

1. ``cases/kinetics_step.toml``: the step response of the clamped disc, against the
   linear response ``1 - exp(-t/tau)`` (and backward Euler's own ``1 - (1 + h)^-n``);
   the static rim height at the same intensity (``cases/flat_normal.toml`` at one
   keyframe) is the scale.
2. ``cases/kinetics_tracking_sweep.toml`` and ``kinetics_tracking_slow_sweep.toml``: the
   sunflower's cone axis behind a lamp turning at omega tau = 0.01 ... 10: how far the
   axis turns while the lamp turns, its lag, and the time constant of a first-order
   follower fitted to the slow members.
3. ``cases/kinetics_shadow.toml``: a strip that curls under strong light and shades
   itself: tip height, lit fraction and mean m . n against time.
4. ``cases/kinetics_swivel.toml``: the paper's swivel in metres, W/m^2 and seconds, as a
   movie (``photoshell render --movie``).

Each run is a ``photoshell`` subprocess at ``nice -n 10``; a folder under
``results/kinetics/`` that holds a complete run of the same source digest is reused
(``--rerun`` runs everything again). ``--report`` rebuilds the page's blocks and the plots
from the folders alone (it runs no photoshell, not even ``render``, and keeps the results
file's header: the machine and the code of the runs, not of the report). It writes
``studies/results/kinetics.json``, the blocks of ``docs/report/kinetics.md`` (its prose is
written by hand around them: ``kinetics:step``, ``kinetics:tracking``, ``kinetics:shadow``,
``kinetics:swivel``, ``kinetics:commands`` and, at its foot, ``kinetics:provenance``), and
``docs/report/img/kinetics_*.png`` / ``.gif``.

    python -m studies.kinetics            # run what is missing, then report
    python -m studies.kinetics --report   # plots and page only
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from studies import lab as C

ROOT = C.ROOT
OUT = ROOT / "results" / "kinetics"
IMG = C.REPORT / "img"
PAGE = C.REPORT / "kinetics.md"
RESULT = C.RESULTS / "kinetics.json"
#: The keys of the results file's header that ``--report`` keeps from the file it rewrites.
HEADER = ("command", "timestamp", "machine", "git", "load_average_start", "load_average_end")
NICE = 10
STEP_CASE = "cases/kinetics_step.toml"
TRACK_SWEEP = "cases/kinetics_tracking_sweep.toml"
TRACK_SLOW_SWEEP = "cases/kinetics_tracking_slow_sweep.toml"
SHADOW_CASE = "cases/kinetics_shadow.toml"
SWIVEL_CASE = "cases/kinetics_swivel.toml"
#: the static reference of the step response: the same disc at the step's intensity
STATIC_SETS = ("mesh.nodes=3000", "light.keyframes=[{time=0.0,intensity=1e-4,psi=0.0,theta=0.0}]")
TURN_START = 6.0   # s: the lamp starts turning (kinetics_tracking.toml)
#: members whose lamp turns at most this (omega tau) are fitted by a first-order follower
FIT_OMEGA_TAU = 0.03
#: the largest time constant the fit tries (s): one that runs to it fits no follower
FIT_T_MAX = 1000.0
#: the second shadow configuration: the same strip lit at psi = 60 from behind its clamp
SHADOW_PSI60_SETS = ("light.keyframes=[{time=0.0,intensity=3.0,psi=60.0,theta=0.0},"
                     "{time=20.0,intensity=3.0,psi=60.0,theta=0.0}]",)


def _fresh(folder, rerun):
    s = C.complete_summary(folder)
    if s is None or rerun:
        return None
    if s["environment"].get("source_digest") != C.source_digest():
        return None
    return s


def run(case, folder, sets=(), rerun=False):
    s = _fresh(folder, rerun)
    if s is not None:
        print(f"  reuse {C.rel(folder)}", flush=True)
        return s
    wall, p = C.photoshell(C.run_args(case, folder, sets), nice=NICE)
    print(f"  {C.rel(folder)}: exit {p.returncode} in {wall:.0f} s", flush=True)
    if p.returncode != 0:
        print("   ", (p.stderr.strip().splitlines() or ["?"])[-1], flush=True)
    return C.read_summary(folder)


def sweep_members(folder):
    """The member folders of a sweep (those with a summary)."""
    return sorted(p.parent for p in Path(folder).glob("*/summary.json"))


def run_sweep(sweep, folder, rerun=False):
    members = sweep_members(folder)
    if members and not rerun and all(_fresh(m, False) is not None for m in members):
        print(f"  reuse {C.rel(folder)}", flush=True)
    else:
        args = ["sweep", sweep, "-o", folder, "--jobs", "1", "-q"]
        wall, p = C.photoshell(args, nice=NICE)
        print(f"  {C.rel(folder)}: exit {p.returncode} in {wall:.0f} s", flush=True)
        if p.returncode != 0:
            print("   ", (p.stderr.strip().splitlines() or ["?"])[-1], flush=True)
    return [C.read_summary(m) for m in sweep_members(folder)]


def render(args, run=True):
    """The command ``photoshell render ARGS`` as the page shows it; run only when ``run``."""
    if run:
        _, p = C.photoshell(["render", *map(str, args)], nice=NICE)
        if p.returncode != 0:
            print("   render failed:", (p.stderr.strip().splitlines() or ["?"])[-1], flush=True)
    return C.shown(["photoshell", "render", *map(str, args)])


# --------------------------------------------------------------------------- analysis
def series(s, key):
    return np.array([st["time"] for st in s["steps"]]), np.array([st.get(key) for st in s["steps"]], float)


def step_response(s, static):
    t, rim = series(s, "rim_height")
    tau = s["case"]["light"]["kinetics"]["tau"]
    dt = s["case"]["light"]["step"]
    kf = s["case"]["light"]["keyframes"]
    t_off = kf[1]["time"]
    r0 = static["steps"][-1]["rim_height"]
    exact = np.where(t <= t_off, 1 - np.exp(-t / tau), (1 - np.exp(-t_off / tau)) * np.exp(-(t - t_off) / tau))
    # backward Euler's own solution of the linear law on the steps taken
    be = np.zeros_like(t)
    for i in range(1, len(t)):
        h = (t[i] - t[i - 1]) / tau
        drive = 1.0 if t[i] <= t_off + 1e-12 else 0.0
        be[i] = (be[i - 1] + h * drive) / (1 + h)
    ratio = rim / r0
    on = t <= t_off
    return {"t": t.tolist(), "ratio": ratio.tolist(), "exact": exact.tolist(), "backward_euler": be.tolist(),
            "rim_static": r0, "tau": tau, "dt": dt, "t_off": t_off,
            "max_error_vs_exact": float(np.max(np.abs(ratio - exact))),
            "max_error_vs_backward_euler": float(np.max(np.abs(ratio - be))),
            "ratio_at_tau": float(np.interp(tau, t, ratio)), "ratio_at_off": float(ratio[on][-1]),
            "wall_time": s["wall_time"], "steps": len(t), "vertices": s["mesh"]["vertices"]}


def tracking_lag(s):
    """The cone axis against the lamp: the axis's turn since the lamp started (unwrapped: the
    axis is a line, mod 180 degrees), the lamp's, and the lag between them."""
    kf = s["case"]["light"]["keyframes"]
    tau = s["case"]["light"]["kinetics"]["tau"]
    t0, t1 = kf[2]["time"], kf[3]["time"]
    omega = math.radians(kf[3]["theta"] - kf[2]["theta"]) / (t1 - t0)
    t, axis = series(s, "axis_direction_deg")
    w = (t >= t0 - 1e-9) & np.isfinite(axis)
    tt = t[w]
    turned = np.degrees(np.unwrap(np.radians(2.0 * axis[w]))) / 2.0
    turned = turned - turned[0]
    lamp = np.degrees(omega) * (tt - t0)
    return {"omega": omega, "omega_tau": omega * tau, "tau": tau, "turn_time": t1 - t0,
            "lamp_turn_deg": float(lamp[-1]), "axis_turn_deg": float(turned[-1]),
            "following": float(turned[-1] / lamp[-1]), "final_lag_deg": float(lamp[-1] - turned[-1]),
            "axis_range_deg": float(np.ptp(turned)), "offset_deg": float(axis[w][0]),
            "steps": len(t), "wall_time": s["wall_time"], "vertices": s["mesh"]["vertices"], "status": s["status"],
            "t": (tt - t0).tolist(), "axis_turn": turned.tolist(), "lamp": lamp.tolist()}


def first_order_fit(members):
    """The time constant T of ``dpsi/dt = (theta - psi) / T`` (psi the axis's turn, theta the
    lamp's, both 0 when the lamp starts) fitted to the slow members by least squares:
    ``psi = omega (t - T (1 - exp(-t/T)))``."""
    from scipy.optimize import minimize_scalar

    slow = [m for m in members if m["omega_tau"] <= FIT_OMEGA_TAU + 1e-12]
    if not slow:
        return None

    def model(m, T):
        t = np.array(m["t"])
        return np.degrees(m["omega"]) * (t - T * (1 - np.exp(-t / T)))

    def cost(T):
        return sum(float(np.sum((np.array(m["axis_turn"]) - model(m, T)) ** 2)) for m in slow)

    best = minimize_scalar(cost, bounds=(0.01, FIT_T_MAX), method="bounded", options={"xatol": 1e-4})
    T = float(best.x)
    if T >= 0.99 * FIT_T_MAX:  # the fit ran to its bound: no first-order follower describes the runs
        return None
    rms = math.sqrt(best.fun / sum(len(m["t"]) for m in slow))
    for m in slow:
        m["fit_final_lag_deg"] = float(m["lamp_turn_deg"] - model(m, T)[-1])
    return {"T": T, "T_over_tau": T / slow[0]["tau"], "rms_deg": rms, "members": [m["omega_tau"] for m in slow]}


def shadow_series(s, folder):
    from photoshell_cli.output.reader import read_series

    t, mdn = series(s, "mean_m_dot_n")
    lit, tip = [], []
    for g in read_series(folder):
        X, T = g["points"], g["triangles"]
        A = 0.5 * np.linalg.norm(np.cross(X[T[:, 1]] - X[T[:, 0]], X[T[:, 2]] - X[T[:, 0]]), axis=1)
        lit.append(float(np.sum(A * g["cell_data"]["lit"]) / np.sum(A)))
        tip.append(float(X[:, 2].max()))
    written = [st["time"] for st in s["steps"] if st.get("written")]
    late = np.asarray(written) >= 0.5 * written[-1]
    tip_late = np.asarray(tip)[late]
    return {"t": written, "lit_fraction": lit, "tip_height": tip, "mean_m_dot_n_t": t.tolist(),
            "mean_m_dot_n": mdn.tolist(), "min_lit_fraction": min(lit), "final_lit_fraction": lit[-1],
            "min_lit_time": written[int(np.argmin(lit))],
            "late_tip_range": float(np.ptp(tip_late)), "final_tip_height": tip[-1],
            "wall_time": s["wall_time"], "steps": len(s["steps"]), "vertices": s["mesh"]["vertices"],
            "snaps": sum(1 for b in s["bifurcations"] if b["kind"] == "snap")}


# --------------------------------------------------------------------------- plots
def plots(res):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    IMG.mkdir(parents=True, exist_ok=True)
    st = res["step"]
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.plot(st["t"], st["exact"], "k-", lw=1, label="linear response 1 - exp(-t/tau), then decay")
    ax.plot(st["t"], st["backward_euler"], "C1--", lw=1, label=f"backward Euler, dt = {st['dt'] / st['tau']:g} tau")
    ax.plot(st["t"], st["ratio"], "C0.", ms=3, label="photoshell: rim height / static rim height")
    ax.set_xlabel("t (s), tau = %g s" % st["tau"])
    ax.set_ylabel("rim height / static")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(IMG / "kinetics_step.png", dpi=120)
    plt.close(fig)

    tr = sorted(res["tracking"], key=lambda r: r["omega_tau"])
    fit = res["tracking_fit"]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10.4, 3.8))
    for i, r in enumerate(tr):
        c = f"C{i}"
        a1.plot(r["t"], r["lamp"], "--", color=c, lw=0.8)
        a1.plot(r["t"], r["axis_turn"], "-", color=c, lw=1.2, label=f"omega tau = {r['omega_tau']:g}")
        if fit and r["omega_tau"] <= FIT_OMEGA_TAU + 1e-12:
            t = np.array(r["t"])
            T = fit["T"]
            a1.plot(t, np.degrees(r["omega"]) * (t - T * (1 - np.exp(-t / T))), ":", color="k", lw=0.8)
    a1.set_ylim(-30, 230)
    a1.set_xlabel("time since the lamp started turning (s)")
    a1.set_ylabel("turn (deg): lamp dashed, cone axis solid")
    a1.legend(fontsize=7)
    x = np.array([r["omega_tau"] for r in tr])
    a2.semilogx(x, [r["following"] for r in tr], "C0o-", label="axis turn / lamp turn (left)")
    a2.axhline(0.0, color="grey", lw=0.5)
    a2.set_xlabel("omega tau")
    a2.set_ylabel("fraction of the lamp's turn the axis made")
    a3 = a2.twinx()
    a3.semilogx(x, np.minimum([r["final_lag_deg"] for r in tr], 180.0), "C3s:",
                label="lag at the end, 180 = lost (right)")
    if fit:
        xs = np.logspace(-2.2, 1.2, 100)
        a3.semilogx(xs, np.degrees(np.arctan(xs * fit["T_over_tau"])), "k--", lw=0.8,
                    label="steady lag atan(omega T) of the fitted follower")
    a3.set_ylim(0, 180)
    a3.set_ylabel("lag (deg)")
    h1, l1 = a2.get_legend_handles_labels()
    h2, l2 = a3.get_legend_handles_labels()
    a2.legend(h1 + h2, l1 + l2, fontsize=7, loc="center right")
    fig.tight_layout()
    fig.savefig(IMG / "kinetics_tracking.png", dpi=120)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(10.4, 3.6), sharey=True)
    for a1, key, title in zip(axes, ("shadow", "shadow_psi60"), ("light from above (psi = 0)",
                                                                "light at psi = 60 from behind the clamp")):
        sh = res[key]
        a1.plot(sh["t"], sh["tip_height"], "C0-", label="tip height (highest z)")
        a1.plot(sh["t"], sh["lit_fraction"], "C1-", label="lit fraction (by area)")
        a1.plot(sh["mean_m_dot_n_t"], -np.array(sh["mean_m_dot_n"]), "C2:", label="-mean m . n")
        a1.set_xlabel("t (s)")
        a1.set_title(title, fontsize=9)
    axes[0].legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(IMG / "kinetics_shadow.png", dpi=120)
    plt.close(fig)

    sw = res["swivel"]
    fig, ax = plt.subplots(figsize=(6.4, 3.2))
    ax.plot(sw["t"], sw["theta"], "k-", lw=1, label="lamp theta")
    ax.plot(sw["t"], sw["axis_unwrapped"], "C0.", ms=3, label="cone axis direction (mod 180, the branch nearest the lamp)")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("deg")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(IMG / "kinetics_swivel.png", dpi=120)
    plt.close(fig)


def unwrap_axis(theta, axis):
    """The axis direction (mod 180) continued next to the lamp's theta."""
    out = []
    for th, a in zip(theta, axis):
        if a is None or not math.isfinite(a):
            out.append(math.nan)
            continue
        k = round((th - a) / 180.0)
        out.append(a + 180.0 * k)
    return out


# --------------------------------------------------------------------------- page
#: A strip whose tip moves by less than this over the second half of its run has settled.
SETTLED = 1e-3
#: A member whose axis turned less than this fraction of the lamp's turn did not follow it.
FOLLOWS = 0.1


def followers(tracking) -> int:
    """How many members' axes turned at least FOLLOWS of their lamp's turn."""
    return sum(1 for r in tracking if r["following"] >= FOLLOWS)


def step_block(st) -> str:
    return C.kv_table([
        ("vertices", st["vertices"]), ("tau (s)", f"{st['tau']:g}"), ("light off at (s)", f"{st['t_off']:g}"),
        ("first step (s)", f"{st['dt']:g}"), ("static rim height", f"{st['rim_static']:.4g}"),
        ("rim height / static at t = tau", f"**{st['ratio_at_tau']:.4f}**"),
        ("linear response at t = tau, 1 - 1/e", f"{1 - math.exp(-1):.4f}"),
        ("largest difference from the linear response", f"{st['max_error_vs_exact']:.1e}"),
        ("steps", st["steps"]), ("wall (s)", f"{st['wall_time']:.0f}")], ("step response", "value"))


def tracking_block(tracking, fit) -> str:
    tr = sorted(tracking, key=lambda r: r["omega_tau"])
    head = C.kv_table([
        ("vertices", tr[0]["vertices"]), ("the lamp starts turning at (s)", f"{TURN_START:g}"),
        ("axis from the light's in-plane direction when the lamp starts (deg)", f"{tr[0]['offset_deg']:.1f}"),
        (f"members whose axis turned at least {FOLLOWS:g} of the lamp's turn", f"{followers(tr)} of {len(tr)}"),
        (f"first-order follower fitted to omega tau <= {FIT_OMEGA_TAU:g}",
         "none (the fit runs to its bound)" if not fit else f"T = {fit['T']:.1f} s = {fit['T_over_tau']:.1f} tau"),
        ("its rms misfit (deg)", f"{fit['rms_deg']:.1f}" if fit else None)], ("tracking", "value"))
    rows = [f"| {r['omega_tau']:g} | {r['lamp_turn_deg']:.1f} | {r['axis_turn_deg']:.1f} | {r['following']:.3f} | "
            f"{r['final_lag_deg']:.1f} | {r['axis_range_deg']:.1f} | {r['steps']} | {r['wall_time']:.0f} |" for r in tr]
    return "\n".join([head, "", "| omega tau | lamp turn (deg) | axis turn (deg) | fraction | lag at the end (deg) | "
                      "axis range (deg) | steps | wall (s) |", "|---|---|---|---|---|---|---|---|", *rows])


def shadow_block(res) -> str:
    rows = [f"| {name} | {r['min_lit_fraction']:.3f} | {r['min_lit_time']:.2f} | {r['final_lit_fraction']:.3f} | "
            f"{r['final_tip_height']:.3f} | {r['late_tip_range']:.1e} | {'yes' if r['late_tip_range'] < SETTLED else 'no'} "
            f"| {r['steps']} | {r['wall_time']:.0f} |"
            for name, r in (("from above", res["shadow"]), ("psi = 60, behind the clamp", res["shadow_psi60"]))]
    return "\n".join([C.kv_table([("vertices", res["shadow"]["vertices"])], ("shadows", "value")), "",
                      "| light | smallest lit fraction | at t (s) | final lit fraction | final tip height | "
                      f"tip range, second half | settled (range < {SETTLED:g}) | steps | wall (s) |",
                      "|---|---|---|---|---|---|---|---|---|", *rows])


def swivel_block(sw) -> str:
    return C.kv_table([
        ("vertices", sw["vertices"]), ("alpha (m/W)", f"{sw['alpha']:.4f}"),
        ("intensity scale (W/m^2)", f"{sw['intensity_scale']:.1f}"), ("omega tau", f"{2 * math.pi / 20:.2f}"),
        ("lamp turn (deg)", f"{sw['lamp_turn_deg']:.0f}"), ("axis turn, net (deg)", f"{sw['axis_turn_deg']:.1f}"),
        ("axis range while the lamp turns (deg)", f"{sw['axis_range_deg']:.1f}"),
        ("largest displacement at the end (model lengths)", f"{sw['final_max_displacement']:.2e}"),
        ("the same at L = 1 cm (um)", f"{sw['final_max_displacement'] * 1e4:.2f}"),
        ("steps", sw["steps"]), ("wall (s)", f"{sw['wall_time']:.0f}")], ("swivel", "value"))


def compute_seconds(res) -> float:
    """The wall time of every run behind the page (s)."""
    return (res["step"]["wall_time"] + res["static_wall_time"] + sum(r["wall_time"] for r in res["tracking"])
            + res["shadow"]["wall_time"] + res["shadow_psi60"]["wall_time"] + res["swivel"]["wall_time"])


def provenance_block(res) -> str:
    return C.kv_table([
        ("source digest (`photoshell_cli`, every run's)", f"`{res['source_digest']}`"),
        ("machine", C.machine_line(res["machine"]) + "; shared with other jobs while the runs ran"),
        ("niceness", NICE), ("wall times", "whole-process figures of single runs on a busy machine"),
        ("compute (min)", f"{compute_seconds(res) / 60:.0f}"),
        ("regenerate (runs what is missing, then the page)", "`python -m studies.kinetics`"),
        ("the page and the plots from the run folders only", "`python -m studies.kinetics --report`")],
        ("kinetics", "value"))


def blocks(res, commands) -> dict[str, str]:
    """The generated blocks of docs/report/kinetics.md, by name: tables and numbers; the prose
    around them is the page's, written by hand."""
    return {"kinetics:step": step_block(res["step"]),
            "kinetics:tracking": tracking_block(res["tracking"], res["tracking_fit"]),
            "kinetics:shadow": shadow_block(res), "kinetics:swivel": swivel_block(res["swivel"]),
            "kinetics:commands": "\n".join(["```sh", *commands, "```"]),
            "kinetics:provenance": provenance_block(res)}


def page(res, commands):
    for name, text in blocks(res, commands).items():
        C.splice(PAGE, name, text, "studies/kinetics.py")


def swivel_summary(s):
    t, theta = series(s, "theta")
    _, axis = series(s, "axis_direction_deg")
    _, maxd = series(s, "max_displacement")
    kf = s["case"]["light"]["keyframes"]
    w = (t >= kf[2]["time"] - 1e-9) & (t <= kf[3]["time"] + 1e-9) & np.isfinite(axis)
    turned = np.degrees(np.unwrap(np.radians(2.0 * axis[w]))) / 2.0
    return {"t": t.tolist(), "theta": theta.tolist(), "axis_unwrapped": unwrap_axis(theta, axis),
            "lamp_turn_deg": float(theta[w][-1] - theta[w][0]), "axis_turn_deg": float(turned[-1] - turned[0]),
            "axis_range_deg": float(np.ptp(turned)), "final_max_displacement": float(maxd[-1]),
            "alpha": s["model"]["alpha"], "intensity_scale": s["model"]["intensity_scale"],
            "wall_time": s["wall_time"], "steps": len(t), "vertices": s["mesh"]["vertices"]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--report", action="store_true", help="plots and page from the run folders only")
    ap.add_argument("--rerun", action="store_true", help="run every scene again")
    ap.add_argument("--only", default="step,static,tracking,shadow,swivel", help="scenes to run")
    a = ap.parse_args(argv)
    only = set(a.only.split(","))
    folders = {"step": OUT / "step", "static": OUT / "step_static", "tracking": OUT / "tracking",
               "tracking_slow": OUT / "tracking_slow",
               "shadow": OUT / "shadow", "shadow_psi60": OUT / "shadow_psi60", "swivel": OUT / "swivel"}
    if not a.report:
        C.warm_up()
        if "static" in only:
            run(C.FLAT_NORMAL, folders["static"], STATIC_SETS, a.rerun)
        if "step" in only:
            run(STEP_CASE, folders["step"], (), a.rerun)
        if "shadow" in only:
            run(SHADOW_CASE, folders["shadow"], (), a.rerun)
            run(SHADOW_CASE, folders["shadow_psi60"], SHADOW_PSI60_SETS, a.rerun)
        if "swivel" in only:
            run(SWIVEL_CASE, folders["swivel"], (), a.rerun)
        if "tracking" in only:
            run_sweep(TRACK_SWEEP, folders["tracking"], a.rerun)
            run_sweep(TRACK_SLOW_SWEEP, folders["tracking_slow"], a.rerun)
    s = {k: C.read_summary(f) for k, f in folders.items() if not k.startswith("tracking")}
    res = C.record("kinetics", argv=[sys.argv[0], *(argv if argv is not None else sys.argv[1:])])
    if a.report and RESULT.exists():  # the runs' header stays: the machine and code that ran them, not this report's
        old = json.loads(RESULT.read_text())
        res.update({k: old[k] for k in HEADER if k in old})
    res["step"] = step_response(s["step"], s["static"])
    res["static_wall_time"] = s["static"]["wall_time"]
    members = [C.read_summary(f) for k in ("tracking", "tracking_slow") for f in sweep_members(folders[k])]
    res["tracking"] = [tracking_lag(m) for m in members if m is not None and m["status"] == "complete"]
    res["tracking_fit"] = first_order_fit(res["tracking"])
    res["shadow"] = shadow_series(s["shadow"], folders["shadow"])
    res["shadow_psi60"] = shadow_series(s["shadow_psi60"], folders["shadow_psi60"])
    res["swivel"] = swivel_summary(s["swivel"])
    res["source_digest"] = s["step"]["environment"].get("source_digest")
    plots(res)
    commands = [C.shown(["photoshell", "run", C.FLAT_NORMAL, "-o", "results/kinetics/step_static",
                         *[x for o in STATIC_SETS for x in ("--set", o)]]),
                f"photoshell run {STEP_CASE} -o results/kinetics/step",
                f"photoshell sweep {TRACK_SWEEP} -o results/kinetics/tracking --jobs 1",
                f"photoshell sweep {TRACK_SLOW_SWEEP} -o results/kinetics/tracking_slow --jobs 1",
                f"photoshell run {SHADOW_CASE} -o results/kinetics/shadow",
                C.shown(["photoshell", "run", SHADOW_CASE, "-o", "results/kinetics/shadow_psi60", "--set",
                         SHADOW_PSI60_SETS[0]]),
                f"photoshell run {SWIVEL_CASE} -o results/kinetics/swivel"]
    here = {k: f.relative_to(ROOT) for k, f in folders.items()}  # as the docs show them (cwd = ROOT)
    commands.append(render([here["shadow"], "--time", f"{res['shadow']['min_lit_time']:.4g}", "--field", "lit",
                            "-o", IMG.relative_to(ROOT) / "kinetics_shadow_lit.png"], run=not a.report))
    commands.append(render([here["swivel"], "--movie", "--every", 8, "--fps", 8,
                            "-o", IMG.relative_to(ROOT) / "kinetics_swivel.gif"], run=not a.report))
    page(res, commands)
    for k in ("step", "shadow", "shadow_psi60", "swivel"):
        for key in ("t", "ratio", "exact", "backward_euler", "lit_fraction", "tip_height", "mean_m_dot_n",
                    "mean_m_dot_n_t", "theta", "axis_unwrapped"):
            res[k].pop(key, None)
    for r in res["tracking"]:
        for key in ("t", "axis_turn", "lamp"):
            r.pop(key)
    C.save(RESULT, res, measured=not a.report)
    print(f"wrote {C.rel(PAGE)}")


if __name__ == "__main__":
    main()
