"""Design files: read and validate (docs/guide/design.md).

A design file names a base case, the variables (fields over the sheet with a basis, bounds
and a start; or, on a kinetic base case, the schedule's keyframe intensities), the objective
(a weighted sum of terms, a kinetic run's summed over its steps), a smoothness penalty and the
optimiser's options::

    [design]
    base = "../cases/flat_normal.toml"     # relative to this file
    set = ["mesh.nodes=300"]               # overrides of the base case
    [[variables]]
    kind = "light_weight"                  # or "director_angle"
    basis = "polynomial"                   # or "face"
    degree = 2
    [[objective]]
    kind = "observable"
    name = "rim_height"
    value = 0.05
    [optimizer]
    method = "SLSQP"

A kinetic one (docs/guide/design.md, "A kinetic design")::

    [[variables]]
    kind = "intensity"
    keyframes = [2, 3, 4]                  # of the base case's light.keyframes
    [[objective]]
    kind = "tracking"
    name = "axis"
    window = [6.0, 12.0]

Every default is :data:`DEFAULTS`' (or a variable kind's, :data:`KINDS`); every bad input is a
:class:`~photoshell_cli.errors.CaseError` naming the design file (or the base case, or ``--set``),
the dotted key and the value. The base case is loaded with its overrides here, so a typo there
fails before anything runs. What needs the mesh (a target file's vertex count, a target run's)
is checked when the design is built (:mod:`.objective`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..case.load import Case, format_key, format_value, load_case, read_toml, suggest
from ..errors import CaseError

#: The variable kinds: their name in shell/design.py, the unit of their values in a design
#: file, and their default bounds (None: unbounded).
KINDS = {
    "director_angle": {"variable": "director", "unit": "deg", "bounds": None},
    "light_weight": {"variable": "weight", "unit": "", "bounds": (0.0, 1.0)},
    "intensity": {"variable": "intensity", "unit": "intensity", "bounds": (0.0, math.inf)},
}
#: The kinds that are fields over the sheet (a basis, a static base case); the others are
#: numbers of the light's schedule (a kinetic base case: :mod:`.kinetic`).
FIELD_KINDS = ("director_angle", "light_weight")
#: A key that must be given.
REQUIRED = object()
BASES = ("face", "polynomial")
OBJECTIVE_KINDS = ("shape", "observable", "tracking")
#: The observables an objective may aim at: those with an exact gradient (shell/design.py).
OBSERVABLES = ("rim_height", "mean_m_dot_n")
#: What a tracking term integrates over a kinetic run's steps: the axis's misalignment with
#: the lamp (no ``value``), or an observable's miss of its ``value``.
TRACKED = ("axis", "mean_m_dot_n")
#: The analytic target surfaces and their parameters (required ones marked).
SURFACES = {
    "sphere": {"radius": REQUIRED},
    "cylinder": {"radius": REQUIRED, "axis": 0.0},
    "saddle": {"a": REQUIRED, "angle": 0.0},
    "paraboloid": {"k1": REQUIRED, "k2": REQUIRED, "angle": 0.0},
}
TARGET_FORMS = ("surface", "run", "file")
METHODS = ("L-BFGS-B", "SLSQP")
ON_BIFURCATION = ("stop", "continue")
#: The tables of a design file and each one's keys with its default (REQUIRED: must be given).
DEFAULTS: dict[str, dict[str, Any]] = {
    "design": {"base": REQUIRED, "set": [], "directory": ""},
    "variables": {"kind": REQUIRED, "basis": "face", "degree": None, "bounds": None, "initial": "base",
                  "keyframes": None},
    "objective": {"kind": REQUIRED, "weight": 1.0, "target": None, "name": None, "value": None, "window": None},
    "smoothness": {"weight": 0.0},
    "optimizer": {"method": "L-BFGS-B", "max_iterations": 50, "tolerance": 1e-8, "on_bifurcation": "stop"},
}
ARRAYS = ("variables", "objective")
#: The highest polynomial degree a basis may have.
MAX_DEGREE = 12


@dataclass(frozen=True)
class Variable:
    """One designed quantity: ``kind`` (a :data:`KINDS` name); for a field its ``basis``
    (``degree`` for a polynomial one), for the schedule's intensities the ``keyframes``
    designed (indices into the base case's, None: all); ``bounds`` in the model's units
    (radians for an angle; None: free) and ``initial`` ("base", or a number in the model's
    units)."""

    kind: str
    basis: str
    degree: int | None
    bounds: tuple[float, float] | None
    initial: Any
    key: str   #: ``variables[i]``, for messages
    keyframes: tuple[int, ...] | None = None

    @property
    def variable(self) -> str:
        return KINDS[self.kind]["variable"]

    @property
    def field(self) -> bool:
        """Is it a field over the sheet (not a number of the schedule)?"""
        return self.kind in FIELD_KINDS


@dataclass(frozen=True)
class Term:
    """One objective term: ``kind`` "shape" (``target``: a dict with one of
    :data:`TARGET_FORMS`, files absolute), "observable" (``name``, ``value``) or "tracking"
    (``name`` in :data:`TRACKED`, ``value`` for an observable, ``window`` (t0, t1) or None:
    the whole schedule); ``weight``."""

    kind: str
    weight: float
    target: dict | None
    name: str | None
    value: float | None
    key: str
    window: tuple[float, float] | None = None

    @property
    def label(self) -> str:
        """The term's name among the objective's parts (design.json)."""
        if self.kind == "observable":
            return self.name
        if self.kind == "tracking":
            return f"tracking:{self.name}"
        form = next(iter(self.target))
        return f"shape:{self.target[form] if form == 'surface' else form}"


@dataclass(frozen=True)
class DesignSpec:
    """A validated design file."""

    source: str
    case: Case
    variables: tuple[Variable, ...]
    objective: tuple[Term, ...]
    smoothness: float
    method: str
    max_iterations: int
    tolerance: float
    on_bifurcation: str
    directory: str = ""
    raw: dict = field(default_factory=dict)

    @property
    def stem(self) -> str:
        return Path(self.source).stem

    def output_directory(self, cwd=None) -> Path:
        """``design.directory`` as an absolute path (default ``results/<design file stem>``),
        relative to ``cwd`` (default: the current directory)."""
        base = Path(cwd) if cwd is not None else Path.cwd()
        directory = self.directory or os.path.join("results", self.stem)
        return Path(os.path.abspath(base / os.path.expanduser(directory)))


class _Invalid(Exception):
    def __init__(self, message: str, path: tuple):
        super().__init__(message)
        self.message, self.path = message, path


def _keys(table: Any, path: tuple, defaults: dict) -> dict:
    if not isinstance(table, dict):
        raise _Invalid(f"expected a table, got {format_value(table)}", path)
    for name in table:
        if name not in defaults:
            guess = suggest(format_key((*path, name)), [format_key((*path, k)) for k in defaults])
            hint = f"did you mean {guess}?" if guess else f"allowed here: {', '.join(defaults)}"
            raise _Invalid(f"unknown key; {hint}", (*path, name))
    out = {}
    for name, default in defaults.items():
        if name in table:
            out[name] = table[name]
        elif default is REQUIRED:
            raise _Invalid("required key is missing", (*path, name))
        else:
            out[name] = default
    return out


def _number(v, path, *, positive=False, nonnegative=False, nonzero=False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise _Invalid(f"expected a finite number, got {format_value(v)}", path)
    v = float(v)
    if positive and not v > 0:
        raise _Invalid(f"must be > 0, got {format_value(v)}", path)
    if nonnegative and not v >= 0:
        raise _Invalid(f"must be >= 0, got {format_value(v)}", path)
    if nonzero and v == 0:
        raise _Invalid(f"must be nonzero, got {format_value(v)}", path)
    return v


def _choice(v, path, choices) -> str:
    if v not in choices:
        raise _Invalid(f"must be one of {', '.join(repr(c) for c in choices)}, got {format_value(v)}", path)
    return v


def _file(v, path, base_dir: Path, what: str, *, folder=False) -> str:
    if not isinstance(v, str) or not v:
        raise _Invalid(f"expected the path of {what}, got {format_value(v)}", path)
    full = os.path.abspath(base_dir / os.path.expanduser(v))
    ok = os.path.isdir(full) if folder else os.path.isfile(full)
    if not ok:
        raise _Invalid(f"no such {'folder' if folder else 'file'} {full!r} (relative to the design file's "
                       f"folder), got {format_value(v)}", path)
    return full


def _variable(i: int, raw, base_dir) -> Variable:
    path = ("variables", i)
    d = _keys(raw, path, DEFAULTS["variables"])
    kind = _choice(d["kind"], (*path, "kind"), tuple(KINDS))
    field_kind = kind in FIELD_KINDS
    for name, what in (("basis", "a field over the sheet"), ("degree", "a field over the sheet"),
                       ("keyframes", "the schedule's intensities")):
        if name in raw and (name == "keyframes") == field_kind:
            only = 'kind = "intensity"' if name == "keyframes" else " or ".join(f'kind = "{k}"' for k in FIELD_KINDS)
            raise _Invalid(f"applies only to {what} ({only}), got {format_value(raw[name])}", (*path, name))
    basis = _choice(d["basis"], (*path, "basis"), BASES)
    degree = d["degree"]
    if basis == "polynomial":
        if degree is None:
            raise _Invalid('required key is missing when basis = "polynomial" (the total degree, e.g. 2)',
                           (*path, "degree"))
        if isinstance(degree, bool) or not isinstance(degree, int) or not 0 <= degree <= MAX_DEGREE:
            raise _Invalid(f"must be an integer from 0 to {MAX_DEGREE}, got {format_value(degree)}", (*path, "degree"))
    elif degree is not None:
        raise _Invalid(f'applies only when basis = "polynomial", got {format_value(degree)}', (*path, "degree"))
    keyframes = d["keyframes"]
    if keyframes is not None:
        if (not isinstance(keyframes, list) or not keyframes
                or not all(isinstance(k, int) and not isinstance(k, bool) and k >= 0 for k in keyframes)):
            raise _Invalid(f"expected a list of keyframe indices (integers >= 0, from 0), got {format_value(keyframes)}",
                           (*path, "keyframes"))
        if len(set(keyframes)) != len(keyframes):
            raise _Invalid(f"lists a keyframe twice, got {format_value(keyframes)}", (*path, "keyframes"))
        keyframes = tuple(sorted(keyframes))
    scale = math.pi / 180.0 if KINDS[kind]["unit"] == "deg" else 1.0
    bounds = d["bounds"]
    if bounds is None:
        bounds = KINDS[kind]["bounds"]
    else:
        if not isinstance(bounds, list) or len(bounds) != 2:
            raise _Invalid(f"expected [lo, hi] (2 numbers), got {format_value(bounds)}", (*path, "bounds"))
        lo, hi = (_number(b, (*path, "bounds", j)) for j, b in enumerate(bounds))
        if not lo < hi:
            raise _Invalid(f"needs lo < hi, got {format_value(bounds)}", (*path, "bounds"))
        if kind == "light_weight" and (lo < 0.0 or hi > 1.0):
            raise _Invalid(f"must lie within [0, 1] (a weight of the light), got {format_value(bounds)}",
                           (*path, "bounds"))
        if kind == "intensity" and lo < 0.0:
            raise _Invalid(f"must be >= 0 (an intensity), got {format_value(bounds)}", (*path, "bounds"))
        bounds = (lo * scale, hi * scale)
    initial = d["initial"]
    if initial != "base":
        initial = _number(initial, (*path, "initial")) if not isinstance(initial, str) else None
        if initial is None:
            raise _Invalid(f'expected a number or "base", got {format_value(d["initial"])}', (*path, "initial"))
        initial *= scale
        if bounds is not None and not bounds[0] <= initial <= bounds[1]:
            within = (f"must be >= {format_value(bounds[0] / scale)}" if not math.isfinite(bounds[1])
                      else f"must lie within the bounds {format_value(d['bounds'] or list(bounds))}")
            raise _Invalid(f"{within}, got {format_value(d['initial'])}", (*path, "initial"))
    return Variable(kind, basis, degree, bounds, initial, format_key(path), keyframes)


def _target(raw, path, base_dir) -> dict:
    if not isinstance(raw, dict):
        raise _Invalid("expected an inline table { surface = ... }, { run = ... } or { file = ... }, "
                       f"got {format_value(raw)}", path)
    forms = [f for f in TARGET_FORMS if f in raw]
    if len(forms) != 1:
        given = " and ".join(repr(f) for f in forms) if forms else "none of them"
        raise _Invalid(f"needs exactly one of 'surface', 'run' or 'file', got {given}", path)
    form = forms[0]
    if form == "surface":
        surface = _choice(raw["surface"], (*path, "surface"), tuple(SURFACES))
        out = {"surface": surface}
        out |= _keys({k: v for k, v in raw.items() if k != "surface"}, path, SURFACES[surface])
        for k, v in list(out.items()):
            if k == "surface":
                continue
            out[k] = _number(v, (*path, k), nonzero=k in ("radius", "a"))
        return out
    extra = [k for k in raw if k != form]
    if extra:
        raise _Invalid(f"not allowed with {form!r}, got {format_value(raw[extra[0]])}", (*path, extra[0]))
    if form == "run":
        return {"run": _file(raw["run"], (*path, "run"), base_dir, "a run folder", folder=True)}
    return {"file": _file(raw["file"], (*path, "file"), base_dir, "a mesh file")}


def _term(i: int, raw, base_dir) -> Term:
    path = ("objective", i)
    d = _keys(raw, path, DEFAULTS["objective"])
    kind = _choice(d["kind"], (*path, "kind"), OBJECTIVE_KINDS)
    weight = _number(d["weight"], (*path, "weight"), positive=True)
    needs = {"shape": ("target",), "observable": ("name", "value"), "tracking": ("name",)}[kind]
    allowed = {"shape": ("target",), "observable": ("name", "value"), "tracking": ("name", "value", "window")}[kind]
    for name in ("target", "name", "value", "window"):
        given = isinstance(raw, dict) and name in raw
        if name in needs and not given:
            raise _Invalid(f'required key is missing when kind = "{kind}"', (*path, name))
        if name not in allowed and given:
            kinds = [k for k, keys in (("shape", ("target",)), ("observable", ("name", "value")),
                                       ("tracking", ("name", "value", "window"))) if name in keys]
            when = " or ".join(f'kind = "{k}"' for k in kinds)
            raise _Invalid(f"applies only when {when}, got {format_value(raw[name])}", (*path, name))
    if kind == "shape":
        return Term(kind, weight, _target(d["target"], (*path, "target"), base_dir), None, None, format_key(path))
    if kind == "observable":
        name = _choice(d["name"], (*path, "name"), OBSERVABLES)
        return Term(kind, weight, None, name, _number(d["value"], (*path, "value")), format_key(path))
    name = _choice(d["name"], (*path, "name"), TRACKED)
    value = None
    if name == "axis":
        if d["value"] is not None:
            raise _Invalid(f'applies only to a tracked observable (the axis\'s error is its misalignment with the lamp), '
                           f'got {format_value(d["value"])}', (*path, "value"))
    elif d["value"] is None:
        raise _Invalid(f'required key is missing when name = "{name}" (the value it tracks)', (*path, "value"))
    else:
        value = _number(d["value"], (*path, "value"))
    window = d["window"]
    if window is not None:
        if not isinstance(window, list) or len(window) != 2:
            raise _Invalid(f"expected [t0, t1] (2 times of the schedule), got {format_value(window)}",
                           (*path, "window"))
        t0, t1 = (_number(t, (*path, "window", j)) for j, t in enumerate(window))
        if not t0 < t1:
            raise _Invalid(f"needs t0 < t1, got {format_value(window)}", (*path, "window"))
        window = (t0, t1)
    return Term(kind, weight, None, name, value, format_key(path), window)


def _array(table: dict, name: str) -> list:
    v = table.get(name)
    if v is None:
        raise _Invalid(f"required: at least one [[{name}]] table", (name,))
    if not isinstance(v, list) or not v:
        raise _Invalid(f"expected an array of tables [[{name}]], got {format_value(v)}", (name,))
    return v


def _validate(raw: dict, source: str, base_dir: Path, sets) -> DesignSpec:
    for name in raw:
        if name not in DEFAULTS:
            guess = suggest(name, list(DEFAULTS))
            hint = f"did you mean {guess}?" if guess else f"allowed: {', '.join(DEFAULTS)}"
            raise _Invalid(f"unknown table; {hint}", (name,))
    design = _keys(raw.get("design", {}), ("design",), DEFAULTS["design"])
    base = _file(design["base"], ("design", "base"), base_dir, "a case file")
    overrides = design["set"]
    if not isinstance(overrides, list) or not all(isinstance(s, str) for s in overrides):
        raise _Invalid(f'expected an array of "key=value" strings, got {format_value(overrides)}', ("design", "set"))
    if not isinstance(design["directory"], str):
        raise _Invalid(f"expected a string, got {format_value(design['directory'])}", ("design", "directory"))
    variables = tuple(_variable(i, v, base_dir) for i, v in enumerate(_array(raw, "variables")))
    seen = {}
    for v in variables:
        if v.kind in seen:
            raise _Invalid(f"{v.kind!r} is designed once (already by {seen[v.kind]}), got it again",
                           (*_parse(v.key), "kind"))
        seen[v.kind] = v.key
    terms = tuple(_term(i, t, base_dir) for i, t in enumerate(_array(raw, "objective")))
    smooth = _keys(raw.get("smoothness", {}), ("smoothness",), DEFAULTS["smoothness"])
    weight = _number(smooth["weight"], ("smoothness", "weight"), nonnegative=True)
    opt = _keys(raw.get("optimizer", {}), ("optimizer",), DEFAULTS["optimizer"])
    method = _choice(opt["method"], ("optimizer", "method"), METHODS)
    iters = opt["max_iterations"]
    if isinstance(iters, bool) or not isinstance(iters, int) or iters < 1:
        raise _Invalid(f"must be an integer >= 1, got {format_value(iters)}", ("optimizer", "max_iterations"))
    tol = _number(opt["tolerance"], ("optimizer", "tolerance"), positive=True)
    on_bif = _choice(opt["on_bifurcation"], ("optimizer", "on_bifurcation"), ON_BIFURCATION)
    if method == "L-BFGS-B":
        for v in variables:
            if v.basis == "polynomial" and v.degree > 0 and v.bounds is not None:
                raise _Invalid(f'bounds a polynomial field of degree {v.degree} ({v.key}) on its values at the faces, '
                               'which are constraints: they need method = "SLSQP" (or basis = "face", or degree = 0)',
                               ("optimizer", "method"))
    # the base case, with its overrides (its own errors name it, or --set)
    case = load_case(base, [*overrides, *sets])
    _check_base(case, variables, terms, weight, design["base"])
    return DesignSpec(source, case, variables, terms, weight, method, iters, tol, on_bif,
                      design["directory"], raw)


def _check_base(case: Case, variables, terms, smoothness: float, base: str) -> None:
    """What the base case must be for these variables and terms: a static one for fields over
    the sheet, a kinetic one stepped by backward Euler for the schedule's intensities and the
    tracking terms (:mod:`.kinetic`)."""
    light = case.data["light"]
    kinetics = light.get("kinetics")
    for v in variables:
        at = (*_parse(v.key), "kind")
        if kinetics is not None and v.kind == "director_angle":
            raise _Invalid(f"a director is designed on static equilibria; the base case has "
                           f'[light.kinetics] ({base}): a kinetic design designs kind = "intensity" or '
                           f'"light_weight", got {format_value(v.kind)}', at)
        if kinetics is None and not v.field:
            raise _Invalid(f"the schedule's intensities are designed through a kinetic run; the base case "
                           f"has no [light.kinetics] ({base}), got {format_value(v.kind)}", at)
        if v.kind == "director_angle" and "director" not in case.data:
            raise _Invalid("a director is designed on a nematic sheet: the base case has no [director] "
                           f"({base}), got {format_value(v.kind)}", at)
        if v.keyframes is not None and max(v.keyframes) >= len(light["keyframes"]):
            raise _Invalid(f"the base case has {len(light['keyframes'])} keyframes (0 to "
                           f"{len(light['keyframes']) - 1}), got {format_value(list(v.keyframes))}",
                           (*_parse(v.key), "keyframes"))
    for t in terms:
        if t.kind == "tracking" and kinetics is None:
            raise _Invalid(f"a tracking error is integrated over a kinetic run; the base case has no "
                           f"[light.kinetics] ({base}), got {format_value(t.kind)}", (*_parse(t.key), "kind"))
        if t.window is not None:
            start, end = light["keyframes"][0]["time"], light["keyframes"][-1]["time"]
            if t.window[1] <= start or t.window[0] >= end:
                raise _Invalid(f"lies outside the schedule [{start:g}, {end:g}], got {format_value(list(t.window))}",
                               (*_parse(t.key), "window"))
    if kinetics is None:
        return
    if kinetics["scheme"] != "backward_euler" or light["max_step"] != light["step"]:
        raise _Invalid('a kinetic design steps backward Euler on the fixed grid of light.step; the base case has '
                       f'light.kinetics.scheme = "{kinetics["scheme"]}" and light.max_step = {light["max_step"]:g} '
                       f'(set light.kinetics.scheme = "backward_euler"), got {format_value(base)}', ("design", "base"))
    if smoothness > 0.0:
        raise _Invalid(f"smooths a field over the sheet; a kinetic design has none, got {format_value(smoothness)}",
                       ("smoothness", "weight"))


def _parse(key: str) -> tuple:
    name, _, rest = key.partition("[")
    return (name, int(rest.rstrip("]"))) if rest else (name,)


def load_design(path: str | os.PathLike, sets=()) -> DesignSpec:
    """Read and validate the design file ``path``; ``sets``: more overrides of the base case
    (after the file's ``design.set``). Raises CaseError only."""
    source = str(path)
    if not os.path.isfile(path):
        raise CaseError("cannot read the design file: " + ("it is a folder" if os.path.isdir(path) else "no such file"),
                        file=source)
    raw = read_toml(path)
    try:
        return _validate(raw, source, Path(os.path.abspath(path)).parent, list(sets))
    except _Invalid as exc:
        raise CaseError(exc.message, file=source, key=format_key(exc.path) or None) from None
