"""What each scene of docs/report/scenes.md measured, as numbers under short labels: written from the
runs' summaries by ``studies/scenes.py`` into each scene's generated block (a two-column table
after the scene's own tables), so that no number of the page is copied by hand.

Each function takes a ``Runs`` (the scenes' summaries, read once) and returns the scene's
findings as rows ``(label, value)``, the value formatted as the page prints it; a finding
whose runs are missing is left out. What the numbers mean is the page's prose around the
blocks, written by hand.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

#: A finding: a short label and its value as the page prints it.
Row = tuple[str, str]

from studies import lab as C

#: Swivel schedule times: the turn at I = 1 (cases/swivel_*.toml).
TURN = (1.0, 2.8)


class Runs:
    """The summaries of the scenes' runs, by scene name (read on first use).

    ``single(name)`` is a case run's summary (None if it has none); ``members(name)`` the
    sweep's members as (label, summary or None, member) in the sweep's order."""

    def __init__(self, single: Callable[[str], dict | None], members: Callable[[str], list]):
        self._single, self._members, self._cache = single, members, {}

    def single(self, name: str) -> dict | None:
        """The run's summary once it has finished (complete or failed), else None."""
        if ("s", name) not in self._cache:
            self._cache["s", name] = finished(self._single(name))
        return self._cache["s", name]

    def members(self, name: str) -> list:
        if ("m", name) not in self._cache:
            self._cache["m", name] = [(lab, finished(s), m) for lab, s, m in self._members(name)]
        return self._cache["m", name]

    def complete_members(self, name: str) -> list:
        """(label, summary, member) of the members that have finished (complete or failed)."""
        return [(lab, s, m) for lab, s, m in self.members(name) if s is not None]


def finished(summary: dict | None) -> dict | None:
    """The summary of a run that has finished, complete or failed (a running or interrupted
    run's last step is not its result), else None."""
    return summary if summary is not None and summary.get("status") in ("complete", "failed") else None


# ------------------------------------------------------------------ numbers of a run


def g(x, digits=3) -> str:
    """A number as the page prints it: ``digits`` significant figures, '—' for none."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    if abs(x) < 1e-12:
        return "0"
    return f"{x:.{digits}g}"


def d1(x) -> str:
    """An angle in degrees to 0.1."""
    return "—" if x is None else f"{x:.1f}"


def k1(step: dict) -> float:
    return step["mean_principal_curvatures"][0]


def k2(step: dict) -> float:
    return step["mean_principal_curvatures"][1]


def at(s: dict, t: float | None = None) -> dict:
    """The step nearest schedule time ``t`` (the last one for None)."""
    steps = s["steps"]
    return steps[-1] if t is None else min(steps, key=lambda x: (abs(x["time"] - t), x["time"]))


def critical(s: dict | None) -> float | None:
    b = None if s is None else C.first(s)
    return None if b is None else b.get("intensity")


def after_split(s: dict) -> dict | None:
    """The first step past the first critical point whose shape has an axis."""
    b = C.first(s)
    if b is None:
        return None
    return next((x for x in s["steps"] if x["time"] > b["time"] and x.get("axis_direction_deg") is not None), None)


def walks(s: dict) -> list[tuple[dict, dict]]:
    """(step before, step) of each step that made valley walks."""
    st = s["steps"]
    return [(st[i - 1], st[i]) for i in range(1, len(st)) if st[i].get("valley_walks")]


def walk_rows(s: dict) -> list[Row]:
    """The valley walks (docs/guide/stability.md, "Neutral modes"): how many, in how many steps, and
    the first four steps' time, intensity and axis before and after (degrees)."""
    w = walks(s)
    if not w:
        return []
    n = sum(x.get("valley_walks", 0) for _, x in w)
    parts = [f"t = {g(x['time'])}, I = {g(x['intensity'])}: {d1(p.get('axis_direction_deg'))} -> "
             f"{d1(x.get('axis_direction_deg'))}" for p, x in w[:4]]
    more = f"; +{len(w) - 4} steps" if len(w) > 4 else ""
    return [("valley walks (steps)", f"{n} ({len(w)})"),
            ("valley walks: axis before -> after (deg)", "; ".join(parts) + more)]


#: An axis that moves more than this in one step under a lamp that did not turn has jumped (degrees).
JUMP = 10.0


def jumps(s: dict) -> list[tuple[dict, dict]]:
    """(step before, step) of each jump of the axis: more than JUMP degrees (mod 180) in one
    step while the lamp's azimuth stayed put and both shapes had an axis (anisotropy above
    the run's ``stability.split``): the mesh letting go of the axis, or taking it back."""
    st = s["steps"]
    shaped = split_level(s)
    out = []
    for a, b in itertools.pairwise(st):
        x, y = a.get("axis_direction_deg"), b.get("axis_direction_deg")
        if x is None or y is None or abs(a["theta"] - b["theta"]) > 1e-9 or min(a["anisotropy"], b["anisotropy"]) < shaped:
            continue
        if abs(((y - x) + 90.0) % 180.0 - 90.0) > JUMP:
            out.append((a, b))
    return out


def split_level(s: dict) -> float:
    """The run's ``stability.split`` (the anisotropy that makes a shape a split one; below it
    a bowl's axis is noise), from its resolved case, else the schema's default."""
    from photoshell_cli.case.schema import KEYS_BY_PATH

    return ((s.get("case") or {}).get("stability") or {}).get("split", KEYS_BY_PATH["stability.split"].default)


def jump_rows(s: dict) -> list[Row]:
    """The axis's jumps (more than JUMP degrees in a step, the lamp's azimuth fixed): the
    intensity, whether the light was rising or falling, the axis before and after (degrees)."""
    j = jumps(s)
    if not j:
        return []
    way = {True: "rising", False: "falling"}
    return [(f"axis jumps > {JUMP:g} deg: I (light), before -> after",
             "; ".join(f"{g(b['intensity'])} ({way[b['intensity'] >= a['intensity']]}) "
                       f"{d1(a['axis_direction_deg'])} -> {d1(b['axis_direction_deg'])}" for a, b in j))]


def turn(s: dict) -> list[dict]:
    return [x for x in s["steps"] if TURN[0] <= x["time"] <= TURN[1] + 1e-9]


def span(values, digits=3) -> str:
    v = [x for x in values if x is not None]
    if not v:
        return "—"
    lo, hi = min(v), max(v)
    return g(lo, digits) if g(lo, digits) == g(hi, digits) else f"{g(lo, digits)} to {g(hi, digits)}"


def listed(values, how=g) -> str:
    return ", ".join(how(v) for v in values)


def paper_steps(value: float | None, paper: float) -> str:
    """The distance from the paper's value in its schedule steps (C.PAPER_STEP), to 0.1."""
    if value is None:
        return "—"
    n = (value - paper) / C.PAPER_STEP
    return "0" if abs(n) < 0.05 else f"{n:+.1f}"


def col(last, key: str, how=g) -> str:
    """One observable of every member's last step, listed (``last`` from :func:`last_steps`)."""
    return listed([x.get(key) for _, _, x in last], how)


def curv(last, which=0) -> str:
    """k1 (``which`` 0) or k2 (1) of every member's last step, listed."""
    return listed([x["mean_principal_curvatures"][which] for _, _, x in last])


def degrees(v) -> str:
    return f"{v:g}"


def last_steps(runs: Runs, name: str) -> list[tuple[str, dict, dict]]:
    """(label, summary, last step) of a sweep's members that ran."""
    return [(lab, s, at(s)) for lab, s, _ in runs.complete_members(name)]


# ------------------------------------------------------------------ the scenes


def over_members(name: str):
    """A sweep's findings function, given ``last`` (:func:`last_steps`); none while no member
    has finished."""
    def wrap(f):
        def findings(runs: Runs) -> list[Row]:
            last = last_steps(runs, name)
            return f(runs, last) if last else []
        return findings
    return wrap


def split_rows(s: dict, paper: float) -> list[Row]:
    """The critical point against the paper's Table 1 entry ``paper``: I_c, the first split on
    the run's schedule and its distance from the entry in the paper's schedule steps."""
    split = C.first(s).get("first_split_time")
    return [("I_c", g(critical(s), 4)), ("Table 1", f"{paper:g}"), ("first split on the schedule: I", g(split, 4)),
            ("first split - Table 1 (schedule steps)", paper_steps(split, paper))]


def state_rows(prefix: str, x: dict, keys=("k1", "k2", "anisotropy")) -> list[Row]:
    """Observables of one step, each labelled ``prefix: name``."""
    how = {"I": lambda y: g(y["intensity"]), "k1": lambda y: g(k1(y)), "k2": lambda y: g(k2(y)),
           "anisotropy": lambda y: g(y["anisotropy"]), "axis (deg)": lambda y: d1(y.get("axis_direction_deg")),
           "normal tilt (deg)": lambda y: d1(y.get("normal_tilt_deg")), "rim height": lambda y: g(y.get("rim_height")),
           "mean m.n": lambda y: g(y["mean_m_dot_n"]),
           "tracking error (deg)": lambda y: d1(y.get("tracking_error_deg"))}
    return [(f"{prefix}: {k}", how[k](x)) for k in ("I", *keys)]


def flat_normal(runs: Runs) -> list[Row]:
    s = runs.single("flat_normal")
    if s is None:
        return []
    out = split_rows(s, C.PAPER_TABLE1["flat"][0]) if critical(s) is not None else []
    out += state_rows("bowl", at(s, 0.025), ("k1", "k2", "anisotropy"))
    out += state_rows("last step", at(s), ("k1", "k2", "anisotropy", "axis (deg)"))
    return out


def flat_angled(runs: Runs) -> list[Row]:
    s, ref = runs.single("flat_angled"), runs.single("flat_normal")
    if s is None:
        return []
    out = []
    ic, ic0 = critical(s), critical(ref)
    if ic is not None:
        psi = C.first(s)["psi"]
        out += [("psi (deg)", f"{psi:g}"), *split_rows(s, C.PAPER_TABLE1["flat"][int(psi)])]
        if ic0:
            out += [("I_c, normal light", g(ic0, 4)), ("Table 1, normal light", f"{C.PAPER_TABLE1['flat'][0]:g}")]
        out.append(("I_c cos psi", g(ic * math.cos(math.radians(psi)), 4)))
    first = after_split(s)
    if first is not None:
        out += state_rows("first step past I_c", first, ("axis (deg)", "tracking error (deg)"))
    out += jump_rows(s) + walk_rows(s)
    track = [at(s, t) for t in (0.25, 0.5)] + [at(s)]
    out.append(("tracking error (deg) at I = " + ", ".join(g(x["intensity"], 2) for x in track),
                listed([x.get("tracking_error_deg") for x in track], d1)))
    out += state_rows("last step", at(s), ("k1", "axis (deg)", "normal tilt (deg)", "rim height"))
    return out


def onsets(last) -> list[Row]:
    """Each member's axis just past its critical point, and its jumps on the way to I = 1."""
    out = []
    for _, s, x in last:
        first = after_split(s)
        if first is None:
            continue
        jumped = jump_rows(s)
        out += [(f"theta = {x['theta']:g}: first step past I_c: I", g(first["intensity"])),
                (f"theta = {x['theta']:g}: first step past I_c: axis (deg)", d1(first["axis_direction_deg"])),
                (f"theta = {x['theta']:g}: {jumped[0][0] if jumped else 'axis jumps'}",
                 jumped[0][1] if jumped else "none")]
    return out


@over_members("flat_theta_sweep")
def flat_theta_sweep(runs: Runs, last) -> list[Row]:
    return [("theta (deg)", col(last, "theta", degrees)), ("axis (deg)", col(last, "axis_direction_deg", d1)),
            ("tracking error (deg)", col(last, "tracking_error_deg", d1)),
            ("k1, every member", span([k1(x) for _, _, x in last])), *onsets(last)]


@over_members("flat_psi_sweep")
def flat_psi_sweep(runs: Runs, last) -> list[Row]:
    psi = [x["psi"] for _, _, x in last]
    return [("psi (deg)", listed(psi, degrees)), ("k1", curv(last)), ("rim height", col(last, "rim_height")),
            ("k1 / cos psi", listed([k1(x) / math.cos(math.radians(x["psi"])) for _, _, x in last])),
            ("tracking error (deg)", col(last, "tracking_error_deg", d1)),
            ("I_c", listed([critical(s) for _, s, _ in last], lambda v: g(v, 4))),
            ("Table 1", ", ".join(str(C.PAPER_TABLE1["flat"].get(int(p), "—")) for p in psi))]


@over_members("sunflower_hinge")
def sunflower_hinge(runs: Runs, last) -> list[Row]:
    out = []
    for lab, s, x in last:
        out += [(f"{lab}: normal tilt (deg)", d1(x.get("normal_tilt_deg"))), (f"{lab}: k1", g(k1(x))),
                (f"{lab}: mean m.n", g(x["mean_m_dot_n"]))]
        if critical(s):
            out.append((f"{lab}: I_c", g(critical(s), 4)))
    pinned = [(lab, s, x) for lab, s, x in last if "no springs" in lab]
    if pinned:
        x = pinned[0][2]
        out += [("pinned sheet: I", g(x["intensity"])), ("pinned sheet: max |k|", g(max(abs(k1(x)), abs(k2(x))))),
                ("pinned sheet: normal tilt (deg)", d1(x.get("normal_tilt_deg"))),
                ("pinned sheet: 90 - psi (deg)", f"{90 - x['psi']:g}")]
    return out


def azimuthal_defect(runs: Runs) -> list[Row]:
    s, ref = runs.single("azimuthal_defect"), runs.single("flat_normal")
    if s is None:
        return []
    out = [("I_c", g(critical(s), 4))]
    one, two = at(s, 1.0), at(s)
    if ref is not None:
        r1 = at(ref, 1.0)
        out += [("I_c, isotropic disc", g(critical(ref), 4)),
                *state_rows("defect", one, ("k1", "rim height")), *state_rows("isotropic disc", r1, ("k1", "rim height")),
                *state_rows("defect, last step", two, ("k1", "k2", "rim height"))]
    return out


def rectangle_director(runs: Runs) -> list[Row]:
    rows = [(m.case.data["director"]["angle"], at(s)) for _, s, m in runs.complete_members("rectangle_director")]
    if not rows:
        return []

    def off(angle, x):
        a = x.get("axis_direction_deg")
        return None if a is None else ((a - (angle + 90.0)) + 90.0) % 180.0 - 90.0

    return [("director (deg)", listed([a for a, _ in rows], lambda v: f"{v:g}")),
            ("bending axis (deg)", listed([x.get("axis_direction_deg") for _, x in rows], d1)),
            ("axis - (director + 90) (deg)", listed([off(a, x) for a, x in rows], d1)),
            ("k1", listed([k1(x) for _, x in rows])), ("k2", span([k2(x) for _, x in rows], 2)),
            ("I", g(rows[0][1]["intensity"]))]


def spherical_cap(runs: Runs) -> list[Row]:
    s, ref = runs.single("spherical_cap"), runs.single("flat_normal")
    if s is None:
        return []
    out = [("I_c", g(critical(s), 4)), ("Table 1", f"{C.PAPER_TABLE1['cap'][0]:g}")]
    if ref:
        out += [("I_c, flat disc", g(critical(ref), 4)), ("Table 1, flat disc", f"{C.PAPER_TABLE1['flat'][0]:g}")]
    rest = s["steps"][0]
    out += [("at rest: k1 = k2", g(k1(rest))), (f"1 / {C.PAPER_RADIUS:g}", g(1 / C.PAPER_RADIUS))]
    for x in (at(s, 0.05), at(s, 0.1), at(s)):
        out += [(f"I = {g(x['intensity'])}: anisotropy", g(x["anisotropy"], 2)), (f"I = {g(x['intensity'])}: k1", g(k1(x)))]
    return out


def spherical_dome(runs: Runs) -> list[Row]:
    s = runs.single("spherical_dome")
    if s is None:
        return []
    out = []
    fold, snap = C.first(s, "fold"), C.first(s, "snap")
    if fold:
        out += [("fold: I", g(fold["intensity"], 4)), ("fold: smallest eigenvalue", g(fold["smallest_eigenvalue"], 2))]
    if snap:
        out += [("snap: I", g(snap["intensity"], 4)), ("snap: how", str(snap["how"])),
                ("snap: largest jump of a vertex", g(snap["jump"])),
                ("snap: energy before -> after", f"{g(snap['energy_before'])} -> {g(snap['energy_after'])}")]
    if not fold and not snap:
        out.append(("fold or snap", "none"))
    out += state_rows("last step", at(s), ("k1", "k2", "anisotropy"))
    return out


@over_members("spherical_cap_psi")
def spherical_cap_psi(runs: Runs, last) -> list[Row]:
    psi = [x["psi"] for _, _, x in last]
    return [("psi (deg)", listed(psi, degrees)), ("k1", curv(last)), ("axis (deg)", col(last, "axis_direction_deg", d1)),
            ("tracking error (deg)", col(last, "tracking_error_deg", d1)),
            ("I_c", listed([critical(s) for _, s, _ in last], lambda v: g(v, 4))),
            ("Table 1, the cap", ", ".join(str(C.PAPER_TABLE1["cap"].get(int(p), "—")) for p in psi))]


@over_members("spherical_cap_theta")
def spherical_cap_theta(runs: Runs, last) -> list[Row]:
    nwalk = [sum(x.get("valley_walks", 0) for x in s["steps"]) for _, s, _ in last]
    return [("theta (deg)", col(last, "theta", degrees)), ("axis (deg)", col(last, "axis_direction_deg", d1)),
            ("tracking error (deg)", col(last, "tracking_error_deg", d1)),
            ("k1, every member", span([k1(x) for _, _, x in last])), ("valley walks", listed(nwalk, str)),
            *onsets(last)]


@over_members("cylindrical_shell_theta")
def cylindrical_shell_theta(runs: Runs, last) -> list[Row]:
    out = [("theta (deg)", col(last, "theta", degrees)), ("axis (deg; the reference cylinder's: 0)",
                                                         col(last, "axis_direction_deg", d1)),
           ("tracking error (deg)", col(last, "tracking_error_deg", d1)), ("k1", curv(last)),
           ("rim height", col(last, "rim_height"))]
    flat = runs.single("flat_angled")
    if flat is not None:
        out += state_rows("flat_angled, last step", at(flat), ("k1", "rim height"))
    return out


@over_members("cylindrical_shell_psi")
def cylindrical_shell_psi(runs: Runs, last) -> list[Row]:
    out = [("psi (deg)", col(last, "psi", degrees)), ("axis (deg)", col(last, "axis_direction_deg", d1)),
           ("k1", curv(last)), ("rim height", col(last, "rim_height"))]
    flat = last_steps(runs, "flat_psi_sweep")
    if flat:
        out += [("flat_psi_sweep: psi (deg)", col(flat, "psi", degrees)), ("flat_psi_sweep: k1", curv(flat)),
                ("flat_psi_sweep: rim height", col(flat, "rim_height"))]
    return out


def member_critical(sweep: str, **light) -> Callable[[Runs], tuple[str, float | None]]:
    """The critical intensity of the sweep's member whose last step has this light (psi=30)."""
    def find(runs: Runs):
        for lab, s, x in last_steps(runs, sweep):
            if all(abs(x[k] - v) < 1e-9 for k, v in light.items()):
                return f"{sweep} member {lab}", critical(s)
        return sweep, None
    return find


def scene_critical(name: str) -> Callable[[Runs], tuple[str, float | None]]:
    return lambda runs: (name, critical(runs.single(name)))


def swivel(name: str, compare_ic=None, sweep: str | None = None) -> Callable[[Runs], list[Row]]:
    """The findings of a swivel run: its critical point (against ``compare_ic(runs)``, a
    (label, I_c) of the same light on the same mesh), where the turn ends against where it
    began (and, with ``sweep``, the turn's axis at each of the sweep's fixed-theta members),
    the ramp down (its return record and last state against the rest state)."""

    def findings(runs: Runs) -> list[Row]:
        s = runs.single(name)
        if s is None:
            return []
        out = []
        ic = critical(s)
        if ic is not None:
            out.append(("I_c", g(ic, 4)))
            label, other = compare_ic(runs) if compare_ic else ("", None)
            if other:
                out.append((f"I_c, {label} (same light and mesh)", g(other, 4)))
        out += jump_rows(s) + walk_rows(s)
        tr = turn(s)
        if tr:
            a, b = tr[0], tr[-1]
            diffs = [abs(k1(a) - k1(b)), abs(k2(a) - k2(b)), abs(a["rim_height"] - b["rim_height"])]
            out += [("turn, first -> last step: theta (deg)", f"{g(a['theta'])} -> {g(b['theta'])}"),
                    ("turn, first -> last step: k1", f"{g(k1(a), 5)} -> {g(k1(b), 5)}"),
                    ("turn, first -> last step: axis (deg)",
                     f"{d1(a.get('axis_direction_deg'))} -> {d1(b.get('axis_direction_deg'))}"),
                    ("turn, first vs last step: largest difference of k1, k2, rim height", g(max(diffs), 2))]
            if sweep:
                for lab, _, x in last_steps(runs, sweep):
                    y = min(tr, key=lambda st: abs(((st["theta"] - x["theta"]) + 180) % 360 - 180))
                    out.append((f"axis (deg) at theta = {g(y['theta'])}: the turn, the {sweep} member {lab}",
                                f"{d1(y.get('axis_direction_deg'))}, {d1(x.get('axis_direction_deg'))}"))
        ret = C.first(s, "return")
        if ret:
            # the split on the way up: the record's own (since the hysteresis is in intensity), else
            # the critical point's split crossing (older runs wrote a difference of schedule times)
            rose = ret.get("rose_intensity", (C.first(s) or {}).get("split_intensity"))
            out += [("ramp down, a bowl again (`return`): I", g(ret["intensity"], 4)),
                    ("ramp up, split: I", g(rose, 4)),
                    ("hysteresis in I", "—" if rose is None else g(rose - ret["intensity"], 2))]
        rest, end = s["steps"][0], at(s)
        out += [("status", s["status"]), *state_rows("last step", end, ("k1", "k2", "mean m.n")),
                ("at rest: k1", g(k1(rest))), ("at rest: k2", g(k2(rest)))]
        every = s["steps"]
        out += [("every step: max |k1|", g(max(abs(k1(x)) for x in every))),
                ("every step: max |mean m.n|", g(max(abs(x["mean_m_dot_n"]) for x in every))),
                ("normal tilt over the turn (deg)", span([x.get("normal_tilt_deg") for x in tr or every]))]
        return out

    return findings


FINDINGS: dict[str, Callable[[Runs], list[Row]]] = {
    "flat_normal": flat_normal,
    "flat_angled": flat_angled,
    "flat_theta_sweep": flat_theta_sweep,
    "flat_psi_sweep": flat_psi_sweep,
    "sunflower_hinge": sunflower_hinge,
    "azimuthal_defect": azimuthal_defect,
    "rectangle_director": rectangle_director,
    "spherical_cap": spherical_cap,
    "spherical_dome": spherical_dome,
    "spherical_cap_psi": spherical_cap_psi,
    "spherical_cap_theta": spherical_cap_theta,
    "cylindrical_shell_theta": cylindrical_shell_theta,
    "cylindrical_shell_psi": cylindrical_shell_psi,
    "swivel_flat_clamped": swivel("swivel_flat_clamped", compare_ic=scene_critical("flat_angled")),
    "swivel_flat_pinned": swivel("swivel_flat_pinned"),
    "swivel_cap": swivel("swivel_cap", compare_ic=member_critical("spherical_cap_psi", psi=30.0)),
    "swivel_cylinder": swivel("swivel_cylinder", sweep="cylindrical_shell_theta"),
}


def table(rows: list[Row], head: tuple[str, str] = ("measured", "value")) -> list[str]:
    """``rows`` as a two-column markdown table (none for no rows); a ``|`` in a cell escaped."""
    if not rows:
        return []
    cell = lambda x: str(x).replace("|", "\\|")  # noqa: E731
    return [f"| {head[0]} | {head[1]} |", "|---|---|", *[f"| {cell(a)} | {cell(b)} |" for a, b in rows]]


def rows(name: str, runs: Runs, sweep: bool = False) -> list[Row]:
    """The scene's findings (none without); a sweep's members that have not finished are
    counted (a first row ``members finished``), not measured."""
    found = FINDINGS.get(name, lambda r: [])(runs)
    if found and sweep:
        n, done = len(runs.members(name)), len(runs.complete_members(name))
        if done != n:
            found = [("members finished", f"{done} of {n}"), *found]
    return found
