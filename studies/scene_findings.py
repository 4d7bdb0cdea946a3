"""What each scene of docs/scenes.md measured, in sentences: the numbers the page's prose
discusses, written from the runs' ``summary.json`` by ``studies/scenes.py`` into each
scene's generated block (under "Measured"), so that no number of the page is copied by hand.

Each function takes a ``Runs`` (the scenes' summaries, read once) and returns the scene's
findings, one markdown line each; a finding whose runs are missing is left out. The
interpretation stays in the page's prose around the blocks.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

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


def walk_sentence(s: dict) -> str | None:
    w = walks(s)
    if not w:
        return None
    n = sum(x.get("valley_walks", 0) for _, x in w)
    parts = [f"t = {g(x['time'])}, I = {g(x['intensity'])}: axis {d1(p.get('axis_direction_deg'))} -> "
             f"{d1(x.get('axis_direction_deg'))}" for p, x in w[:4]]
    more = f", and {len(w) - 4} more steps" if len(w) > 4 else ""
    return (f"Valley walks (docs/stability.md, \"Neutral modes\"): {n} in {len(w)} step{'s' * (len(w) > 1)} "
            f"({'; '.join(parts)}{more}).")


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


def jump_sentence(s: dict) -> str | None:
    j = jumps(s)
    if not j:
        return None
    way = {True: "rising", False: "falling"}
    return ("The axis jumps (more than " + f"{JUMP:g} degrees in a step, the lamp's azimuth fixed): "
            + "; ".join(f"at I = {g(b['intensity'])} ({way[b['intensity'] >= a['intensity']]} light) "
                        f"{d1(a['axis_direction_deg'])} -> {d1(b['axis_direction_deg'])}" for a, b in j) + ".")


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
    """The distance from the paper's value in its schedule steps."""
    if value is None:
        return ""
    n = (value - paper) / C.PAPER_STEP
    return "the paper's value" if abs(n) < 0.05 else f"{n:+.1f} schedule steps from it"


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


def param(runs: Runs, name: str, key: str) -> list:
    """Each member's light parameter ``key`` (psi or theta) at its last step."""
    return [x[key] for _, _, x in last_steps(runs, name)]


# ------------------------------------------------------------------ the scenes


def over_members(name: str):
    """A sweep's findings function, given ``last`` (:func:`last_steps`); none while no member
    has finished."""
    def wrap(f):
        def findings(runs: Runs) -> list[str]:
            last = last_steps(runs, name)
            return f(runs, last) if last else []
        return findings
    return wrap


def flat_normal(runs: Runs) -> list[str]:
    s = runs.single("flat_normal")
    if s is None:
        return []
    out = []
    ic = critical(s)
    if ic is not None:
        paper = C.PAPER_TABLE1["flat"][0]
        split = C.first(s).get("first_split_time")
        out.append(f"Critical point I_c = {g(ic, 4)} (Table 1: {paper}; the first split on this schedule at "
                   f"I = {g(split, 4)}, {paper_steps(split, paper)}).")
    bowl = at(s, 0.025)
    out.append(f"At I = {g(bowl['intensity'])}, before it, a bowl: k1 = {g(k1(bowl))}, k2 = {g(k2(bowl))}, "
               f"anisotropy {g(bowl['anisotropy'], 2)}.")
    end = at(s)
    out.append(f"At I = {g(end['intensity'])}: a cylinder, k1 = {g(k1(end))}, k2 = {g(k2(end))}, anisotropy "
               f"{g(end['anisotropy'])}, its axis at {d1(end.get('axis_direction_deg'))} degrees (vertical light: "
               "the mesh picks it).")
    return out


def flat_angled(runs: Runs) -> list[str]:
    s, ref = runs.single("flat_angled"), runs.single("flat_normal")
    if s is None:
        return []
    out = []
    ic, ic0 = critical(s), critical(ref)
    if ic is not None:
        psi, split = C.first(s)["psi"], C.first(s).get("first_split_time")
        paper = C.PAPER_TABLE1["flat"][int(psi)]
        line = (f"I_c = {g(ic, 4)} at psi = {psi:g} (Table 1: {paper}; the first split on this schedule at "
                f"I = {g(split, 4)}, {paper_steps(split, paper)})"
                + (f", against {g(ic0, 4)} under normal light (Table 1: {C.PAPER_TABLE1['flat'][0]})" if ic0 else "")
                + f"; I_c cos psi = {g(ic * math.cos(math.radians(psi)), 4)}.")
        out.append(line)
    first = after_split(s)
    if first is not None:
        out.append(f"Just past the critical point (I = {g(first['intensity'])}) the cone's axis is at "
                   f"{d1(first['axis_direction_deg'])} degrees (tracking error {d1(first.get('tracking_error_deg'))}).")
    for sentence in (jump_sentence(s), walk_sentence(s)):
        if sentence:
            out.append(sentence)
    track = [at(s, t) for t in (0.25, 0.5)] + [at(s)]
    out.append("Tracking error as the light grows: " + ", ".join(
        f"{d1(x.get('tracking_error_deg'))} at I = {g(x['intensity'], 2)}" for x in track) + " degrees.")
    end = at(s)
    out.append(f"At I = {g(end['intensity'])}: k1 = {g(k1(end))}, axis {d1(end.get('axis_direction_deg'))} degrees, "
               f"normal tilt {d1(end.get('normal_tilt_deg'))} degrees, rim height {g(end.get('rim_height'))}.")
    return out


@over_members("flat_theta_sweep")
def flat_theta_sweep(runs: Runs, last) -> list[str]:
    return [(f"theta = {col(last, 'theta', degrees)}: axis "
             f"{col(last, 'axis_direction_deg', d1)} degrees, tracking error "
             f"{col(last, 'tracking_error_deg', d1)} degrees; k1 "
             f"{span([k1(x) for _, _, x in last])} in every member."), *onsets(last)]


def onsets(last) -> list[str]:
    """Each member's axis just past its critical point, and its jumps on the way to I = 1."""
    out = []
    for _, s, x in last:
        first = after_split(s)
        if first is None:
            continue
        jumped = jump_sentence(s)
        out.append(f"theta = {x['theta']:g}: the axis at {d1(first['axis_direction_deg'])} degrees just past the "
                   f"critical point (I = {g(first['intensity'])})"
                   + (f"; {jumped[0].lower()}{jumped[1:]}" if jumped else "; no jump."))
    return out


@over_members("flat_psi_sweep")
def flat_psi_sweep(runs: Runs, last) -> list[str]:
    psi = [x["psi"] for _, _, x in last]
    out = [(f"psi = {listed(psi, degrees)}: k1 = {curv(last)}, rim height "
           f"{col(last, 'rim_height')}; k1 / cos psi = "
           f"{listed([k1(x) / math.cos(math.radians(x['psi'])) for _, _, x in last])}."),
           f"Tracking error {col(last, 'tracking_error_deg', d1)} degrees."]
    ics = [critical(s) for _, s, _ in last]
    out.append(f"I_c = {listed(ics, lambda v: g(v, 4))} (Table 1: "
               f"{', '.join(str(C.PAPER_TABLE1['flat'].get(int(p), '—')) for p in psi)}).")
    return out


@over_members("sunflower_hinge")
def sunflower_hinge(runs: Runs, last) -> list[str]:
    out = [f"{lab}: normal tilt {d1(x.get('normal_tilt_deg'))} degrees, k1 = {g(k1(x))}, mean m.n = "
           f"{g(x['mean_m_dot_n'])}" + (f", I_c = {g(critical(s), 4)}" if critical(s) else "") + "."
           for lab, s, x in last]
    pinned = [(lab, s, x) for lab, s, x in last if "no springs" in lab]
    if pinned:
        _lab, _s, x = pinned[0]
        out.append(f"The pinned sheet at I = {g(x['intensity'])}: max |k| {g(max(abs(k1(x)), abs(k2(x))))}, "
                   f"mean m.n {g(x['mean_m_dot_n'])}, turned by {d1(x.get('normal_tilt_deg'))} degrees "
                   f"(90 - psi = {90 - x['psi']:g}).")
    return out


def azimuthal_defect(runs: Runs) -> list[str]:
    s, ref = runs.single("azimuthal_defect"), runs.single("flat_normal")
    if s is None:
        return []
    out = [f"I_c = {g(critical(s), 4)}" + (f", against the isotropic disc's {g(critical(ref), 4)}" if ref else "")
           + "."]
    one, two = at(s, 1.0), at(s)
    if ref is not None:
        r1 = at(ref, 1.0)
        out.append(f"At I = 1: k1 = {g(k1(one))} (the isotropic disc: {g(k1(r1))}), rim height "
                   f"{g(one.get('rim_height'))} ({g(r1.get('rim_height'))}).")
        out.append(f"At I = {g(two['intensity'])}: k1 = {g(k1(two))}, k2 = {g(k2(two))}, rim height "
                   f"{g(two.get('rim_height'))}, against the isotropic disc at I = 1.")
    return out


def rectangle_director(runs: Runs) -> list[str]:
    rows = [(m.case.data["director"]["angle"], at(s)) for _, s, m in runs.complete_members("rectangle_director")]
    if not rows:
        return []

    def off(angle, x):
        a = x.get("axis_direction_deg")
        return None if a is None else ((a - (angle + 90.0)) + 90.0) % 180.0 - 90.0

    return [(f"Director {listed([a for a, _ in rows], lambda v: f'{v:g}')} degrees: bending axis "
            f"{listed([x.get('axis_direction_deg') for _, x in rows], d1)}, off director + 90 by "
            f"{listed([off(a, x) for a, x in rows], d1)} degrees; k1 = {listed([k1(x) for _, x in rows])}, "
            f"k2 {span([k2(x) for _, x in rows], 2)}, at I = {g(rows[0][1]['intensity'])}.")]


def spherical_cap(runs: Runs) -> list[str]:
    s, ref = runs.single("spherical_cap"), runs.single("flat_normal")
    if s is None:
        return []
    ic = critical(s)
    out = [f"I_c = {g(ic, 4)}" + (f", the flat disc's {g(critical(ref), 4)}" if ref else "")
           + f" (Table 1: {C.PAPER_TABLE1['cap'][0]} and {C.PAPER_TABLE1['flat'][0]})."]
    rest = s["steps"][0]
    out.append(f"At rest k1 = k2 = {g(k1(rest))} (1 / {C.PAPER_RADIUS:g} = {g(1 / C.PAPER_RADIUS)}); "
               + "; ".join(f"at I = {g(x['intensity'])} anisotropy {g(x['anisotropy'], 2)}, k1 = {g(k1(x))}"
                           for x in (at(s, 0.05), at(s, 0.1), at(s))) + ".")
    return out


def spherical_dome(runs: Runs) -> list[str]:
    s = runs.single("spherical_dome")
    if s is None:
        return []
    out = []
    fold, snap = C.first(s, "fold"), C.first(s, "snap")
    if fold:
        out.append(f"Fold at I = {g(fold['intensity'], 4)} (smallest eigenvalue {g(fold['smallest_eigenvalue'], 2)}).")
    if snap:
        out.append(f"Snap through at I = {g(snap['intensity'], 4)} ({snap['how']}): largest jump of a vertex "
                   f"{g(snap['jump'])}, energy {g(snap['energy_before'])} -> {g(snap['energy_after'])}.")
    if not fold and not snap:
        out.append("No fold or snap recorded.")
    end = at(s)
    out.append(f"At I = {g(end['intensity'])}: k1 = {g(k1(end))}, k2 = {g(k2(end))}, anisotropy "
               f"{g(end['anisotropy'], 2)}.")
    return out


@over_members("spherical_cap_psi")
def spherical_cap_psi(runs: Runs, last) -> list[str]:
    psi = [x["psi"] for _, _, x in last]
    return [(f"psi = {listed(psi, degrees)}: k1 = {curv(last)}, axis "
            f"{col(last, 'axis_direction_deg', d1)} degrees, tracking error "
            f"{col(last, 'tracking_error_deg', d1)}."),
            (f"I_c = {listed([critical(s) for _, s, _ in last], lambda v: g(v, 4))} (Table 1, the cap: "
            f"{', '.join(str(C.PAPER_TABLE1['cap'].get(int(p), '—')) for p in psi)}).")]


@over_members("spherical_cap_theta")
def spherical_cap_theta(runs: Runs, last) -> list[str]:
    nwalk = [sum(x.get("valley_walks", 0) for x in s["steps"]) for _, s, _ in last]
    return [(f"theta = {col(last, 'theta', degrees)}: axis "
            f"{col(last, 'axis_direction_deg', d1)} degrees, tracking error "
            f"{col(last, 'tracking_error_deg', d1)}; k1 {span([k1(x) for _, _, x in last])}; "
            f"valley walks {listed(nwalk, str)}."), *onsets(last)]


@over_members("cylindrical_shell_theta")
def cylindrical_shell_theta(runs: Runs, last) -> list[str]:
    out = [(f"theta = {col(last, 'theta', degrees)}: axis "
           f"{col(last, 'axis_direction_deg', d1)} degrees (the reference cylinder's "
           f"axis is 0), tracking error {col(last, 'tracking_error_deg', d1)}; k1 = "
           f"{curv(last)}, rim height {col(last, 'rim_height')}.")]
    flat = runs.single("flat_angled")
    if flat is not None:
        f = at(flat)
        out.append(f"The flat disc under the same light (flat_angled, I = {g(f['intensity'])}): k1 = {g(k1(f))}, "
                   f"rim height {g(f.get('rim_height'))}.")
    return out


@over_members("cylindrical_shell_psi")
def cylindrical_shell_psi(runs: Runs, last) -> list[str]:
    out = [(f"psi = {col(last, 'psi', degrees)}: axis "
           f"{col(last, 'axis_direction_deg', d1)} degrees, k1 = "
           f"{curv(last)}, rim height {col(last, 'rim_height')}.")]
    flat = last_steps(runs, "flat_psi_sweep")
    if flat:
        out.append(f"The flat disc's psi sweep (psi = {col(flat, 'psi', degrees)}): "
                   f"k1 = {curv(flat)}, rim height "
                   f"{col(flat, 'rim_height')}.")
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


def swivel(name: str, compare_ic=None, sweep: str | None = None) -> Callable[[Runs], list[str]]:
    """The findings of a swivel run: its critical point (against ``compare_ic(runs)``, a
    (label, I_c) of the same light on the same mesh), where the turn ends against where it
    began (and, with ``sweep``, the turn's axis at each of the sweep's fixed-theta members),
    the ramp down (its return record and last state against the rest state)."""

    def findings(runs: Runs) -> list[str]:
        s = runs.single(name)
        if s is None:
            return []
        out = []
        ic = critical(s)
        if ic is not None:
            label, other = compare_ic(runs) if compare_ic else ("", None)
            out.append(f"I_c = {g(ic, 4)}" + (f" ({label}, the same light and mesh: {g(other, 4)})"
                                              if other else "") + ".")
        for sentence in (jump_sentence(s), walk_sentence(s)):
            if sentence:
                out.append(sentence)
        tr = turn(s)
        if tr:
            a, b = tr[0], tr[-1]
            diffs = [abs(k1(a) - k1(b)), abs(k2(a) - k2(b)), abs(a["rim_height"] - b["rim_height"])]
            out.append(f"The turn's first step (theta = {g(a['theta'])}) against its last (theta = {g(b['theta'])}): "
                       f"k1 {g(k1(a), 5)} and {g(k1(b), 5)}, axis {d1(a.get('axis_direction_deg'))} and "
                       f"{d1(b.get('axis_direction_deg'))} degrees; largest difference of k1, k2, rim height "
                       f"{g(max(diffs), 2)}.")
            if sweep:
                for lab, _, x in last_steps(runs, sweep):
                    y = min(tr, key=lambda st: abs(((st["theta"] - x["theta"]) + 180) % 360 - 180))
                    out.append(f"At theta = {g(y['theta'])} of the turn the axis is {d1(y.get('axis_direction_deg'))} "
                               f"degrees; the {sweep} member {lab}: {d1(x.get('axis_direction_deg'))}.")
        ret = C.first(s, "return")
        if ret:
            # the split on the way up: the record's own (since the hysteresis is in intensity), else
            # the critical point's split crossing (older runs wrote a difference of schedule times)
            rose = ret.get("rose_intensity", (C.first(s) or {}).get("split_intensity"))
            out.append(f"On the way down it is a bowl again at I = {g(ret['intensity'], 4)} (`return` record); "
                       + (f"it split on the way up at I = {g(rose, 4)}: hysteresis {g(rose - ret['intensity'], 2)} "
                          "in I." if rose is not None else "no split recorded on the way up."))
        rest, end = s["steps"][0], at(s)
        out.append(f"Last step (I = {g(end['intensity'])}, status {s['status']}): k1 = {g(k1(end))}, k2 = {g(k2(end))}, "
                   f"mean m.n = {g(end['mean_m_dot_n'])}; at rest k1 = {g(k1(rest))}, k2 = {g(k2(rest))}.")
        every = s["steps"]
        out.append(f"Over every step: |k1| up to {g(max(abs(k1(x)) for x in every))}, |mean m.n| up to "
                   f"{g(max(abs(x['mean_m_dot_n']) for x in every))}, normal tilt "
                   f"{span([x.get('normal_tilt_deg') for x in tr or every])} degrees over the turn.")
        return out

    return findings


FINDINGS: dict[str, Callable[[Runs], list[str]]] = {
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


def lines(name: str, runs: Runs, sweep: bool = False) -> list[str]:
    """The scene's "Measured" paragraph for its block (none without findings); a sweep's
    members that have not finished are counted, not measured."""
    found = FINDINGS.get(name, lambda r: [])(runs)
    if not found:
        return []
    head = "**Measured** (from the runs' `summary.json`"
    if sweep:
        n, done = len(runs.members(name)), len(runs.complete_members(name))
        head += "" if done == n else f"; {done} of {n} members finished, the others not measured"
    return [head + "):", "", *[f"- {x}" for x in found]]
