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
(``--rerun`` runs everything again). ``--report`` rebuilds the page and the plots from
the folders alone. It writes ``studies/results/kinetics.json``,
``docs/report/kinetics.md`` and ``docs/report/img/kinetics_*.png`` / ``.gif``.

    python -m studies.kinetics            # run what is missing, then report
    python -m studies.kinetics --report   # plots and page only
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from studies import lab as C

ROOT = C.ROOT
OUT = ROOT / "results" / "kinetics"
IMG = C.REPORT / "img"
PAGE = C.REPORT / "kinetics.md"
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


def render(args):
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
def page(res, commands):
    st, sh, sw = res["step"], res["shadow"], res["swivel"]
    shadow_rows = "\n".join(
        f"| {name} | {r['min_lit_fraction']:.3f} | {r['min_lit_time']:.2f} | {r['final_lit_fraction']:.3f} | "
        f"{r['final_tip_height']:.3f} | {r['late_tip_range']:.1e} | {r['steps']} | {r['wall_time']:.0f} |"
        for name, r in (("from above", res["shadow"]), ("psi = 60, behind the clamp", res["shadow_psi60"])))
    settles = all(res[k]["late_tip_range"] < 1e-3 for k in ("shadow", "shadow_psi60"))
    verdict = "settles (the tip moves by less than 1e-3 over the second half)" if settles else \
        "keeps moving (see the tip range)"
    tr = sorted(res["tracking"], key=lambda r: r["omega_tau"])
    rows = "\n".join(f"| {r['omega_tau']:g} | {r['lamp_turn_deg']:.1f} | {r['axis_turn_deg']:.1f} | "
                     f"{r['following']:.3f} | {r['final_lag_deg']:.1f} | {r['axis_range_deg']:.1f} | "
                     f"{r['steps']} | {r['wall_time']:.0f} |" for r in tr)
    fit = res["tracking_fit"]
    stuck = [r["omega_tau"] for r in tr if r["following"] < 0.1]
    stuck_above = min(stuck) if stuck else math.inf
    fit_caption = "; dotted: the first-order follower fitted to the slow members" if fit else ""
    fit_lag_caption = " beside the fitted follower's steady lag" if fit else ""
    fit_text = "" if not fit else (
        f"A first-order follower `dpsi/dt = (theta - psi) / T`, fitted to the members with omega tau <= "
        f"{FIT_OMEGA_TAU:g}, gives **T = {fit['T']:.1f} s = {fit['T_over_tau']:.1f} tau** (rms misfit "
        f"{fit['rms_deg']:.1f} degrees): the cone follows with a time constant an order of magnitude longer than "
        f"the photo-curvature's own, so its steady lag is about atan(omega T) and it loses the lamp once omega T "
        f"nears 1.")
    if all(r["following"] < 0.1 for r in tr):
        track_text = (f"**What the model does.** The cone does not follow the lamp at any rate measured: at every "
                      f"omega tau from {tr[0]['omega_tau']:g} up its axis turns less than a tenth of the lamp's turn "
                      "(the fraction column) and only wobbles about where it formed, and no first-order follower "
                      "fits the slow members (the fit runs to its bound).")
    else:
        track_text = (f"**What the model does.** The cone follows a slowly turning lamp, with a lag, and does not "
                      f"follow a fast one at all: above omega tau of about {stuck_above:g} its axis only wobbles "
                      "about where it formed while the lamp goes round. ") + fit_text
    reason_text = (
        "The reason is in the coupling. In the paper's static model the photo-curvature `I (m.n) kappa0` of the "
        "current shape is part of the energy, so turning the cone toward the lamp lowers the energy at once (a "
        "torque no material exerts, [coupling.md](coupling.md)). With kinetics the photo-curvature is a state "
        "and the sheet is in equilibrium at it: there is no such torque, and the cone's orientation moves only "
        "as the curvature field re-forms around the new light direction. "
        + ("In these runs that drive does not turn the cone even at the slowest lamp: the light sets the "
           "cone's orientation where it forms (coupling.md, the hinge), but the paper's sunflower following a "
           "turning lamp is the energy coupling's torque."
           if all(r["following"] < 0.1 for r in tr) else
           "A material with a photo-response time tau tracks only lamps slower than that."))
    shadow_why = (" The shade is transient: a face curled past facing the lamp is lit from behind "
                  "(m . n > 0), which drives it to curl back, so the curl stops where it no longer hangs over "
                  "much of the strip. No oscillation appears in these configurations." if settles else "")
    swivel_verdict = (": at omega tau = 0.31 it does not follow the lamp (section 2), where the paper's static "
                      "swivel follows it at every step" if abs(sw["axis_turn_deg"]) < 0.1 * sw["lamp_turn_deg"]
                      else "")
    compute = st["wall_time"] + res["static_wall_time"] + sum(r["wall_time"] for r in tr) + sh["wall_time"] \
        + res["shadow_psi60"]["wall_time"] + sw["wall_time"]
    text = f"""# Photo-kinetics: the light's effect in time

The paper writes the photo-curvature as a rate law, `tau dkappa/dt = alpha I (m.n) kappa0`, and
then studies only its fixed-time limit. With `[light.kinetics]` photoshell follows the law in
time ([derivation.md](derivation.md#photo-kinetics-a-state-coupled-step)): each element's
photo-curvature `kappa = c kappa0` is a state,
and at every instant the sheet is in mechanical equilibrium at the photo-curvature it has (the
state coupling, [coupling.md](coupling.md)): each time step solves the rate law and that
equilibrium together, by Newton on their exact, non-symmetric Jacobian, so the steady state under
constant light is the state-coupled static equilibrium whatever the step. The steps are adaptive
TR-BDF2 (second order, an embedded error estimate held to `light.kinetics.tolerance`, default
1e-5; `scheme = "backward_euler"` gives fixed first-order steps). `light.shadows`
switches off the light on elements that the sheet itself hides from the lamp. The keys are in
[cases.md](cases.md#kinetics); the XDMF gains the cell fields `photo_curvature` (c) and `lit`
([output.md](output.md)).

```toml
[light.kinetics]
tau = 1.0          # seconds; keyframe times and light.step are seconds too
law = "relax"      # tau dc/dt = I v (m.n) - c; "accumulate": tau dc/dt = I v (m.n) (the paper's)
# scheme = "tr_bdf2", tolerance = 1e-5 (the defaults)
```

Regenerate every number and picture on this page (about {compute / 60:.0f} minutes of compute here):

```sh
python -m studies.kinetics            # runs what is missing (nice 10), then writes this page
python -m studies.kinetics --report   # the page and the plots from the run folders only
```

Machine: {C.machine_line(res['machine'])}; shared with other jobs while these ran. Source digest
{res['source_digest']} (every run's `environment.source_digest`). Wall times are whole-process
figures of single runs on a busy machine.

## 1. Step response

`{STEP_CASE}`: the clamped disc ({st['vertices']} vertices), light straight down at I = 1e-4
switched on at t = 0 and off at t = {st['t_off']:g} s, tau = {st['tau']:g} s, first step {st['dt']:g} s,
adaptive TR-BDF2 at the default tolerance.
At this intensity the disc is linear (kappa R^2 / t = 0.03), so the rim height is the static
rim height ({st['rim_static']:.4g} at I = 1e-4: `photoshell run {C.FLAT_NORMAL} --set {STATIC_SETS[0]} --set
'{STATIC_SETS[1]}'`) times the photo-curvature's response.

![step response](img/kinetics_step.png)

* rim height / static at t = tau: **{st['ratio_at_tau']:.4f}**; the linear response 1 - 1/e = 0.6321.
* largest difference from the exact linear response over the run: {st['max_error_vs_exact']:.1e} (the
  scheme's error and the disc's geometric nonlinearity together). TR-BDF2's observed order is 2 and
  backward Euler's 1 (`tests/shell/test_kinetics.py`); steps against accuracy for both schemes are in
  [performance.md](performance.md#photo-kinetic-steps) (`python -m studies.kinetics_scheme`).
* {st['steps']} steps, {st['wall_time']:.0f} s. Plot of the run itself: `photoshell render results/kinetics/step --path --versus time`.

## 2. Tracking a turning lamp

`{TRACK_SWEEP}` and `{TRACK_SLOW_SWEEP}` (base `cases/kinetics_tracking.toml`): the clamped
sunflower ({tr[0]['vertices']} vertices, psi = 30, I = 1, tau = 1 s). The light comes on over 1 s and is
held until t = {TURN_START:g} s (the cone forms and settles, its axis {tr[0]['offset_deg']:.1f} degrees from the
light's in-plane direction on this mesh); then the lamp turns in theta at omega, for 36 s in the slow
members and 6 s in the others. The axis's turn is `axis_direction_deg` unwrapped since the lamp started (the
axis is a line, so mod 180 degrees).

![tracking](img/kinetics_tracking.png)

*Left: the lamp's turn (dashed) and the cone axis's (solid){fit_caption}. Right: the fraction of the lamp's
turn the axis made by the end, and the lag at the end{fit_lag_caption}.*

| omega tau | lamp turn (deg) | axis turn (deg) | fraction | lag at the end (deg) | axis range (deg) | steps | wall (s) |
|---|---|---|---|---|---|---|---|
{rows}

{track_text}

{reason_text}

## 3. Shadows under constant light

`{SHADOW_CASE}`: a strip 2 x 0.4 ({sh['vertices']} vertices, director along x, clamped over its first 0.1)
under constant light I = 3, tau = 1 s, shadows on: from straight above (the case file), and at psi = 60
from behind the clamp (`--set '{SHADOW_PSI60_SETS[0]}'`), where the curl can hang back over the clamp.
The strip curls up toward the lamp; while part of it hangs over the rest it shades it.

![shadow time series](img/kinetics_shadow.png)

![the strip at its most shaded moment (light from above), coloured by lit](img/kinetics_shadow_lit.png)

| light | smallest lit fraction | at t (s) | final lit fraction | final tip height | tip range, second half | steps | wall (s) |
|---|---|---|---|---|---|---|---|
{shadow_rows}

**What the model does:** in both it {verdict}.{shadow_why}

## 4. The paper's swivel in seconds and watts

`{SWIVEL_CASE}`: the paper's movie S2 written in physical units: the 1 cm disc (`[units] length = 0.01`,
every length in metres), 30 um thick, Y = 1.5 MPa, the paper's c_p and d, light in W/m^2
(`light.intensity_unit = "W/m2"`; summary.json records alpha = {sw['alpha']:.4f} m/W and the intensity scale
{sw['intensity_scale']:.1f} W/m^2, the paper's 0.194 and 515). 515 W/m^2 over 2 s, held to 5 s, one turn of
the lamp in 20 s (omega tau = {2 * math.pi / 20:.2f}), off over 2 s, relaxing to 32 s; tau = 1 s.

![swivel movie](img/kinetics_swivel.gif)

![the cone axis against the lamp](img/kinetics_swivel.png)

* while the lamp turns {sw['lamp_turn_deg']:.0f} degrees, the cone's axis turns {sw['axis_turn_deg']:.1f} degrees
  net and stays within a range of {sw['axis_range_deg']:.1f} degrees{swivel_verdict}. At t = 32 s, 5 tau after the
  light went off, the largest displacement is {sw['final_max_displacement']:.2e} model lengths
  ({sw['final_max_displacement'] * 1e4:.2f} um at L = 1 cm).
* {sw['steps']} steps, {sw['wall_time']:.0f} s.

## Commands behind the pictures

```sh
{chr(10).join(commands)}
```
"""
    PAGE.write_text(text)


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
    commands = [f"photoshell run {STEP_CASE} -o results/kinetics/step",
                f"photoshell sweep {TRACK_SWEEP} -o results/kinetics/tracking --jobs 1",
                f"photoshell sweep {TRACK_SLOW_SWEEP} -o results/kinetics/tracking_slow --jobs 1",
                f"photoshell run {SHADOW_CASE} -o results/kinetics/shadow",
                C.shown(["photoshell", "run", SHADOW_CASE, "-o", "results/kinetics/shadow_psi60", "--set",
                         SHADOW_PSI60_SETS[0]]),
                f"photoshell run {SWIVEL_CASE} -o results/kinetics/swivel"]
    here = {k: f.relative_to(ROOT) for k, f in folders.items()}  # as the docs show them (cwd = ROOT)
    commands.append(render([here["shadow"], "--time", f"{res['shadow']['min_lit_time']:.4g}", "--field", "lit",
                            "-o", IMG.relative_to(ROOT) / "kinetics_shadow_lit.png"]))
    commands.append(render([here["swivel"], "--movie", "--every", 8, "--fps", 8,
                            "-o", IMG.relative_to(ROOT) / "kinetics_swivel.gif"]))
    page(res, commands)
    for k in ("step", "shadow", "shadow_psi60", "swivel"):
        for key in ("t", "ratio", "exact", "backward_euler", "lit_fraction", "tip_height", "mean_m_dot_n",
                    "mean_m_dot_n_t", "theta", "axis_unwrapped"):
            res[k].pop(key, None)
    for r in res["tracking"]:
        for key in ("t", "axis_turn", "lamp"):
            r.pop(key)
    C.save(C.RESULTS / "kinetics.json", res, measured=not a.report)
    print(f"wrote {C.rel(PAGE)}")


if __name__ == "__main__":
    main()
