"""The case-file schema: one declarative entry per key.

Every key a case file may hold is listed here once, with its type, default,
unit, description and validator. :mod:`photoshell_cli.case.load` walks this
table to validate a case and fill in defaults; ``python -m
photoshell_cli.case.schema --markdown`` renders it as ``docs/guide/cases.md``.

The dotted key names are a public interface: batch scripts address them with
``--set dotted.key=value``. Keep them stable.

A validator ``check(value, ctx)`` receives the converted value and ``ctx``, the
resolved case built so far (sections and keys earlier in this table). It
returns ``None`` when the value is fine, or the rule it breaks, such as
``"must be > 0"``; the loader appends ``", got <value>"``. A :class:`Full`
message is used verbatim instead. This module imports nothing heavy.
"""

from __future__ import annotations

import json
import math
import re
import sys
from dataclasses import dataclass
from typing import Any, Callable

# the word lists and limits of the physics, owned by the layers that define them
from ..mesh.generate import MIN_RIM_GRADING, SHAPES
from ..shell.names import (BENDING_SCHEMES, COUPLINGS, DEFAULT_SHADOW_WIDTH, KINETIC_LAWS, PATTERNS,
                           SHADOW_MODES)
from ..solvers.names import KINETIC_SCHEMES, LINEAR_BACKENDS, SHOOT_STEPS


class _Marker:
    def __init__(self, name: str):
        self.name = name

    def __repr__(self) -> str:
        return self.name


REQUIRED = _Marker("REQUIRED")  #: the key must be given
ABSENT = _Marker("ABSENT")  #: optional with no default: omitted from the resolved case


class Full(str):
    """A validator message used verbatim (no ``", got <value>"`` appended)."""


Check = Callable[[Any, dict], "str | None"]

#: Type names used in the table, and how the docs spell them.
TYPE_NAMES = {
    "str": "string",
    "float": "float",
    "int": "integer",
    "bool": "bool",
    "xy": "[float, float]",
    "point": "[float, float] or [float, float, float]",
    "box": "[xmin, ymin, xmax, ymax]",
    "clamp": "inline table, or array of inline tables",
    "motion": "array of tables",
    "displacement": "[float, float] or [float, float, float]",
    "springs": "inline table",
    "keyframes": "array of tables",
    "crossings": "array of tables",
    "kinetics": "table",
    "shadows": "string (or bool)",
}


@dataclass(frozen=True)
class Key:
    """One key of the case file.

    ``path`` is the dotted key (``"material.thickness"``); for the keys of an
    inline table or keyframe it is the name inside that table. ``default`` is
    a value, :data:`REQUIRED`, :data:`ABSENT`, or a callable ``default(ctx)``
    computing it from the keys resolved before it.
    """

    path: str
    type: str
    default: Any
    unit: str
    description: str
    check: Check | None = None
    default_doc: str | None = None  # how the docs show a computed default
    missing: str = ""  # for a required key: what to give, in the "missing" message
    #: For an :data:`ABSENT` key that some values of an earlier key of its section need:
    #: ``(name, value)``, e.g. ``("pattern", "defect")``: missing when that key has that value.
    required_when: tuple[str, Any] | None = None

    #: For a key that applies only when an earlier key of its table has a value: ``(name,
    #: value)``, e.g. ``("scheme", "tr_bdf2")``. Otherwise it is absent from the resolved case,
    #: and giving it is an error.
    only_when: tuple[str, Any] | None = None

    @property
    def section(self) -> str:
        return self.path.split(".")[0]

    @property
    def name(self) -> str:
        return self.path.split(".")[-1]


# ----------------------------------------------------------------- validators


def _rule(test: Callable[[Any], bool], text: str) -> Check:
    return lambda v, ctx: None if test(v) else text


def gt(x: float) -> Check:
    return _rule(lambda v: v > x, f"must be > {x}")


def ge(x: float) -> Check:
    return _rule(lambda v: v >= x, f"must be >= {x}")


def one_of(*choices: str) -> Check:
    allowed = ", ".join(repr(c) for c in choices)
    return _rule(lambda v: v in choices, f"must be one of {allowed}")


LINEAR_SOLVERS = ("auto", *LINEAR_BACKENDS)
#: ``light.intensity_unit``: the paper's non-dimensional I, or watts per square metre.
INTENSITY_UNITS = ("nondimensional", "W/m2")
#: The key under which the resolver's context holds the case as given (while it resolves).
GIVEN = "__given__"
#: ``light.kinetics.limit_cycle``: what a kinetic run does once its motion has settled onto a
#: limit cycle (solvers/cycles.py): record it and go on, or record it and end there.
LIMIT_CYCLE_ACTIONS = ("detect", "stop", "shoot")
#: ``light.kinetics.tolerance``'s default: the local error of the photo-curvature per step
#: relative to its scale. The global error of the rim height is a few times the tolerance to
#: the power 2/3 (the relaxation damps what the steps leave behind): at this default the step
#: response of cases/kinetics_step.toml follows its reference to below 1e-4 of the static rim
#: height (8e-5 at 300 vertices, 3e-4 at a tolerance of 1e-4; studies/kinetics_scheme.py).
KINETIC_TOLERANCE = 1e-5
#: The paper's material (its appendix, from Korner et al. 2020): photocompliance (m^2/W)
#: and penetration depth (m).
PAPER_PHOTOCOMPLIANCE, PAPER_PENETRATION_DEPTH = 5.4e-5, 0.56e-6
#: The nominal load step of a static run (``light.step``'s default), in schedule time.
LOAD_STEP = 0.0025
#: The time step of a kinetic run (``light.step``'s default there), in units of ``tau``.
KINETIC_STEP = 0.1
#: ``light.max_step``'s default of an adaptive (TR-BDF2) kinetic run, in units of ``tau``: the
#: error control picks the steps below it; Newton on a step much longer than ``tau`` starts far
#: from its answer.
KINETIC_MAX_STEP = 1.0
#: The smallest step's default (``light.min_step``), in schedule time.
MIN_STEP = 1e-6
#: ``light.max_step``'s default on a load path, in ``light.step``s: where nothing is critical the
#: step grows to this many of the schedule's (the plain 1000-vertex disc from 0 to 0.5 takes a
#: seventh of the steps it took at ``step``; docs/report/performance.md)
MAX_STEP_FACTOR = 20


def _shape(v: str, ctx: dict) -> str | None:
    if v in SHAPES:
        return None
    return f"must be one of {', '.join(repr(s) for s in SHAPES)}"


def _curvature_radius(rc: float, ctx: dict) -> str | None:
    if rc == 0:
        return "must be nonzero (its sign says which way the shell bulges)"
    geometry = ctx.get("geometry", {})
    radius = geometry.get("radius", 0.0)
    shape = geometry.get("shape")
    if shape == "spherical_cap" and not abs(rc) > radius:
        return f"must satisfy |curvature_radius| > geometry.radius ({radius!r}) for a spherical_cap"
    if shape == "cylindrical_shell" and not abs(rc) > radius / math.pi:
        return (f"must satisfy |curvature_radius| > geometry.radius / pi ({radius / math.pi:.6g}) "
                "for a cylindrical_shell")
    return None


def _thickness(t: float, ctx: dict) -> str | None:
    if not t > 0:
        return "must be > 0"
    if ctx.get("mesh", {}).get("file"):
        return None  # the size of a mesh file is only known once it is read
    geometry = ctx.get("geometry", {})
    if geometry.get("shape") == "rectangle":
        size = min(geometry["width"], geometry["height"])
        what = "the shorter rectangle side"
    else:
        size = geometry.get("radius", math.inf)
        what = "the disc radius"
    if not t < size:
        return f"must be > 0 and < {what} ({size!r})"
    return None


def _max_step_default(ctx: dict) -> float:
    """``MAX_STEP_FACTOR`` steps on a load path (the paper's cases: 0.05 for 0.0025); in a
    kinetic run ``step`` itself under backward Euler (its time steps are its accuracy), and
    ``KINETIC_MAX_STEP`` tau (at least ``step``) under TR-BDF2 (its error control sizes them)."""
    step = ctx["light"]["step"]
    kinetics = ctx["light"].get("kinetics")
    if kinetics is None:
        return MAX_STEP_FACTOR * step
    if kinetics["scheme"] == "backward_euler":
        return step
    return max(step, KINETIC_MAX_STEP * kinetics["tau"])


def _kinetic(ctx: dict) -> bool:
    """Does the case as given have ``[light.kinetics]`` (for a key resolved before [light])?"""
    light = ctx.get(GIVEN, {}).get("light") if isinstance(ctx.get(GIVEN), dict) else None
    return isinstance(light, dict) and "kinetics" in light


def _coupling_default(ctx: dict) -> str:
    return "state" if _kinetic(ctx) else "energy"


def _coupling(v: str, ctx: dict) -> str | None:
    if (rule := one_of(*COUPLINGS)(v, ctx)) is not None:
        return rule
    if v == "energy" and _kinetic(ctx):
        return Full('"energy" is the static model\'s; a kinetic run ([light.kinetics]) is state-coupled '
                    '(docs/guide/model.md "Photo-kinetics"): leave model.coupling out or set "state", got "energy"')
    return None


def _poisson(nu: float, ctx: dict) -> str | None:
    return None if -1.0 < nu <= 0.5 else "must be in (-1, 0.5]"


def _step_default(ctx: dict) -> float:
    kinetics = ctx["light"].get("kinetics")
    return LOAD_STEP if kinetics is None else KINETIC_STEP * kinetics["tau"]


def _intensity_unit(v: str, ctx: dict) -> str | None:
    if v not in INTENSITY_UNITS:
        return f"must be one of {', '.join(repr(u) for u in INTENSITY_UNITS)}"
    if v == "W/m2" and "units" not in ctx:
        return Full('"W/m2" needs [units] length (the thickness in metres gives the '
                    'photo-curvature per intensity), got "W/m2"')
    return None


def _shadows(v: str, ctx: dict) -> str | None:
    if (rule := one_of(*SHADOW_MODES)(v, ctx)) is not None:
        return rule
    if v == "lagged" and ctx["light"].get("kinetics") is None:
        return Full('"lagged" (or true) needs [light.kinetics] (a shadow is evaluated on the state at '
                    'the start of each time step); a static case takes "smooth" with model.coupling = '
                    '"state", got "lagged"')
    if v == "smooth" and ctx["model"]["coupling"] != "state":
        return Full('"smooth" needs model.coupling = "state" (the visibility moves the photo-curvature, '
                    'not the energy), got "smooth"')
    return None


#: ``stability.follow``: which onset on the path is followed in a second parameter.
FOLLOW = ("none", "hopf", "fold")
#: ``stability.follow_parameter``: the light's angle it is followed in.
FOLLOW_PARAMETERS = ("psi", "theta")
#: ``stability.follow_step``'s default: the range in this many steps.
FOLLOW_POINTS = 20


def _follow(v: str, ctx: dict) -> str | None:
    if (rule := one_of(*FOLLOW)(v, ctx)) is not None:
        return rule
    if v != "none" and (ctx["model"]["coupling"] != "state" or ctx["light"].get("kinetics") is not None):
        return Full(f'"{v}" needs model.coupling = "state" and no [light.kinetics] (a {v} of the '
                    f'steady states), got "{v}"')
    return None


def _follow_parameter(v: str, ctx: dict) -> str | None:
    if (rule := one_of(*FOLLOW_PARAMETERS)(v, ctx)) is not None:
        return rule
    if ctx["stability"]["follow"] == "none":
        return None
    angles = {k[v] for k in ctx["light"]["keyframes"]}
    if len(angles) > 1:
        return Full(f'"{v}" needs the same {v} in every keyframe (the curve sets it), got "{v}" with '
                    f'{v} = {", ".join(repr(a) for a in sorted(angles))}')
    return None


def _follow_range_default(ctx: dict) -> list[float]:
    return [-180.0, 180.0] if ctx["stability"]["follow_parameter"] == "theta" else [0.0, 89.0]


def _follow_range(v: list, ctx: dict) -> str | None:
    if not v[0] < v[1]:
        return "must be [a, b] with a < b"
    if ctx["stability"]["follow"] != "none":
        name = ctx["stability"]["follow_parameter"]
        own = ctx["light"]["keyframes"][0][name]
        if not v[0] <= own <= v[1]:
            return f"must hold the case value {name} = {own!r}"
    return None


def _min_step(v: float, ctx: dict) -> str | None:
    step = ctx["light"]["step"]
    return None if 0 < v <= step else f"must be > 0 and <= light.step ({step!r})"


def _max_step(v: float, ctx: dict) -> str | None:
    step = ctx["light"]["step"]
    return None if v >= step else f"must be >= light.step ({step!r})"


def _tolerance(v: float, ctx: dict) -> str | None:
    return None if 0 < v < 1 else "must be in (0, 1)"


def _sign(v: int, ctx: dict) -> str | None:
    return None if v in (1, -1) else "must be 1 or -1"


def _nodes(v: int, ctx: dict) -> str | None:
    return None if 20 <= v <= 5_000_000 else "must be between 20 and 5000000"


def _rim_grading(v: float, ctx: dict) -> str | None:
    if not MIN_RIM_GRADING <= v <= 1.0:
        return f"must be between {MIN_RIM_GRADING:g} and 1"
    if v != 1.0 and ctx["mesh"].get("file"):
        return "grades the built-in mesh; it cannot apply to mesh.file"
    if v != 1.0 and ctx["geometry"]["shape"] == "rectangle":
        return "applies to the disc-based shapes (disc, spherical_cap, cylindrical_shell), not to a rectangle"
    return None


def _box(b: list, ctx: dict) -> str | None:
    xmin, ymin, xmax, ymax = b
    return None if xmin < xmax and ymin < ymax else "needs xmin < xmax and ymin < ymax"


def _charge(v: float, ctx: dict) -> str | None:
    if v == 0 or not float(2.0 * v).is_integer():
        return "must be a nonzero multiple of 0.5 (a charge k/2: 0.5, -0.5, 1, ...)"
    return None


def _mask_file(v: str, ctx: dict) -> str | None:
    if not v.lower().endswith((".npy", ".csv")):
        return "must be a .npy or .csv file"
    return None


def _mask_turns(v: bool, ctx: dict) -> str | None:
    if v and ctx["light"].get("kinetics") is None:
        return Full("a mask turns with the lamp in a kinetic run ([light.kinetics]) only, got true")
    return None


def _director_file(v: str, ctx: dict) -> str | None:
    if not v:
        return "must name a .npy or .csv file"
    if not v.lower().endswith((".npy", ".csv")):
        return "must be a .npy or .csv file"
    return None


# ---------------------------------------------------------------------- table

#: The sections in file order, with a one-line description each.
SECTIONS: dict[str, str] = {
    "units": ("Physical units. The whole section is optional: without it every length is in an "
              "arbitrary unit L and the intensity is the paper's non-dimensional I."),
    "geometry": "Shape of the built-in mesh.",
    "mesh": "The triangle mesh: built in from [geometry], or read from a file.",
    "material": "Shell thickness and the elastic constants.",
    "model": "Discretisation choices of the energy (the paper's are the defaults).",
    "director": (
        "Liquid-crystal director pattern. The whole section is optional: "
        "without it the spontaneous curvature is isotropic."
    ),
    "boundary": "Which vertices are clamped, and optional soft springs.",
    "light": "The illumination schedule and the load stepping in schedule time.",
    "solver": "Newton's method and the adaptive load-step control.",
    "stability": ("Smallest eigenvalues along the path, critical points of the symmetric "
                  "branch and branch switching (docs/guide/stability.md). Used when "
                  "solver.check_stability is true."),
    "events": ("What to watch for along the path besides its critical points: a scalar of the "
               "state crossing a value, located and recorded, and optionally the end of the run. "
               "The whole section is optional (see [Events](#events))."),
    "output": "Where and how often results are written.",
}

#: Sections that may be left out entirely (and are then absent from the resolved case).
OPTIONAL_SECTIONS = frozenset({"units", "director", "events"})

KEYS: tuple[Key, ...] = (
    # units
    Key("units.length", "float", REQUIRED, "m",
        "Metres per length unit (> 0). With it every length of the case (geometry, thickness, "
        "clamp and spring points and radii, director centre, imperfection, and a mesh file's "
        "coordinates) is in metres, and is divided by it: the model works in units of "
        "`length` (give the sheet's size, e.g. 0.01 for the paper's 1 cm disc). `material.young` "
        "may then be in Pa and spring stiffnesses in N/m; energies are reported in J / length^3. "
        "Required when [units] is present.", gt(0), missing="metres per length unit, e.g. 0.01"),
    # geometry
    Key("geometry.shape", "str", "disc", "",
        'Shape: "disc" or "rectangle" (flat), "spherical_cap" (a disc planform on a sphere) '
        'or "cylindrical_shell" (a disc rolled onto a cylinder); see docs/guide/meshes.md.', _shape),
    Key("geometry.radius", "float", 1.0, "L",
        'Disc radius (> 0); used when shape = "disc", "spherical_cap" (the rim\'s radius seen '
        'from above) or "cylindrical_shell" (the flat disc\'s radius, kept by the roll).', gt(0)),
    Key("geometry.width", "float", 2.0, "L",
        'Rectangle size along x (> 0); used when shape = "rectangle".', gt(0)),
    Key("geometry.height", "float", 1.3, "L",
        'Rectangle size along y (> 0); used when shape = "rectangle".', gt(0)),
    Key("geometry.curvature_radius", "float", -10.025, "L",
        'Signed radius of curvature of "spherical_cap" and "cylindrical_shell" (nonzero): '
        "< 0 a bowl or trough (edges up, toward a lamp above: the paper's cap, as the project "
        "fixes it: docs/guide/model.md), "
        "> 0 a dome or ridge (the centre is the highest point). A cap needs "
        "|curvature_radius| > radius, a cylinder |curvature_radius| > radius / pi.", _curvature_radius),
    Key("geometry.axis", "float", 0.0, "deg",
        'Direction of the cylinder axis in the x-y plane, from the x axis; used when shape = '
        '"cylindrical_shell". Any finite value (180 is the same cylinder).'),
    # mesh
    Key("mesh.nodes", "int", 12417, "",
        "Target vertex count of the built-in mesh (20 to 5000000). Ignored when `file` is given.",
        _nodes),
    Key("mesh.file", "str", "", "",
        "Path of a mesh file (any format meshio reads). A relative path is relative to the "
        "case file's folder (to the current directory when given with `--set`). "
        'Resolved to an absolute path; "" means: build the mesh from [geometry].'),
    Key("mesh.rim_grading", "float", 1.0, "",
        "Radial spacing of the built-in mesh at the free rim relative to its centre's (0.25 to 1; "
        "1: the uniform lattice). Below 1 the rim's edge layer (width about sqrt(thickness / "
        "curvature)) is resolved with fewer vertices; the disc-based shapes only (disc, "
        "spherical_cap, cylindrical_shell), not with `file` (docs/guide/meshes.md).", _rim_grading),
    # material
    Key("material.thickness", "float", 0.003, "L",
        "Shell thickness t (> 0, and smaller than the geometry size: the disc radius or the "
        "shorter rectangle side; not checked here when `mesh.file` is given).", _thickness),
    Key("material.young", "float", 1.0, "energy scale", "Young's modulus Y (> 0).", gt(0)),
    Key("material.poisson", "float", 0.4, "",
        "Poisson's ratio nu, in (-1, 0.5]; 0.5 (the incompressible limit) is allowed. The paper "
        "does not state it; 0.4 reproduces its Table 1 flat-disc row by its own criterion "
        "(docs/report/validation.md).", _poisson),
    Key("material.photocompliance", "float", PAPER_PHOTOCOMPLIANCE, "m^2/W",
        "Photocompliance c_p (> 0; the paper's value, from Korner et al. 2020). With [units] "
        "it gives alpha = (12 c_p / t^3) |integral_{-t/2}^{t/2} exp(-(t/2 - z)/d) z dz| "
        "(the paper's appendix, evaluated exactly for any d / t), the photo-curvature per "
        "intensity, which summary.json records.", gt(0)),
    Key("material.penetration_depth", "float", PAPER_PENETRATION_DEPTH, "m",
        "Penetration depth d of the light (> 0; the paper's value). Used with [units] "
        "(see `photocompliance`).", gt(0)),
    # model
    Key("model.bending", "str", BENDING_SCHEMES[0], "",
        '"midedge_average": the paper\'s bending scheme (each edge normal the average of its two '
        'faces\' normals; its error depends on the mesh\'s irregularity). "midedge_angle": each '
        "edge normal turned about its edge by an extra unknown angle, found with the positions "
        "(consistent on irregular meshes; docs/report/accuracy.md).", one_of(*BENDING_SCHEMES)),
    Key("model.coupling", "str", _coupling_default, "",
        '"energy": the paper\'s, the photo-curvature kappa = I (m . n_f) K0 is put into the energy '
        "before it is minimised (its dependence on the positions is a torque toward the lamp). "
        '"state": the photo-curvature is the state of the molecules; an equilibrium is the zero of '
        "the force at fixed kappa with kappa = I (m . n_f) K0, a non-potential problem solved by "
        "Newton on its non-symmetric Jacobian, whose stability is the mechanical inertia and the "
        "growth rates of the photo-kinetic relaxation (docs/guide/coupling.md). A kinetic run is "
        'state-coupled: "energy" there is an error.', _coupling,
        default_doc='"energy" ("state" with [light.kinetics])'),
    # director
    Key("director.pattern", "str", REQUIRED, "",
        'Director field: "uniform", "azimuthal" or "radial" (the +1 defects), "defect" (a point '
        'defect of charge `charge`) or "file" (one director per triangle read from `file`). '
        "Required when [director] is present.",
        one_of(*PATTERNS), missing="one of 'uniform', 'azimuthal', 'radial', 'defect', 'file'"),
    Key("director.angle", "float", 0.0, "deg",
        'For "uniform": director angle from the x axis. For "defect": the offset in '
        "`charge * atan2(y - cy, x - cx) + angle`."),
    Key("director.center", "xy", [0.0, 0.0], "L",
        'For "defect", "azimuthal" and "radial": centre [x, y] of the pattern.'),
    Key("director.charge", "float", ABSENT, "",
        'For "defect" (required there): the charge k/2, a nonzero multiple of 0.5 (0.5, -0.5, 1, '
        "...); the director angle is `charge * atan2(y - cy, x - cx) + angle`, so the director "
        "turns by charge * 360 degrees around the centre.", _charge, default_doc="none",
        missing="the charge k/2: 0.5, -0.5, 1, ...", required_when=("pattern", "defect")),
    Key("director.file", "str", ABSENT, "",
        'For "file" (required there): a .npy or .csv file of one director per triangle in mesh '
        "order: (F, 2) or (F, 3) vectors (nonzero, not normal to their triangle; normalised "
        "when read) or (F,) angles in degrees from x. CSV: comma-separated, `#` comments. A "
        "relative path is relative to the case file's folder (to the current directory when "
        "given with `--set`), as for `mesh.file`; resolved to an absolute path. That the file "
        "exists and can be read is checked when the case is loaded; its contents (row count, "
        "finite, nonzero, in-plane) when the mesh is built.", _director_file, default_doc="none",
        missing="a .npy or .csv of one director per triangle", required_when=("pattern", "file")),
    # boundary
    Key("boundary.clamp", "clamp", {"nearest": 5, "point": [0.0, 0.0]}, "",
        "Clamped vertices: one region in one of three forms, or an array of such regions (several "
        "clamps, e.g. both ends of a strip), each optionally moved along the schedule (see "
        "[Clamp forms](#clamp-forms), [Clamp motion](#clamp-motion))."),
    Key("boundary.springs", "springs", ABSENT, "",
        "Optional springs 1/2 k |r - R|^2 holding vertices near a point to their rest "
        "positions R (see [Springs](#springs)).", default_doc="none"),
    # light
    Key("light.keyframes", "keyframes", REQUIRED, "",
        "The illumination schedule: at least one keyframe { time, intensity, psi, theta } "
        "(see [Keyframes](#keyframes)).",
        missing="an array of at least one { time, intensity, psi, theta }"),
    Key("light.intensity_unit", "str", INTENSITY_UNITS[0], "",
        '"nondimensional": keyframe intensities are the paper\'s I; "W/m2": they are in watts per '
        "square metre, converted by I = alpha L I_phys (alpha from the material, L = "
        "`units.length`; the paper's 1 cm disc: 1 = 515 W/m^2). \"W/m2\" needs [units].",
        _intensity_unit),
    Key("light.kinetics", "kinetics", ABSENT, "",
        "Photo-kinetics (docs/guide/kinetics.md): each element's photo-curvature is a state that follows the "
        "light with relaxation time `tau`; keyframe times and the steps are then in seconds "
        "(see [Kinetics](#kinetics)). Without it the model is static (the paper's).",
        default_doc="none"),
    Key("light.shadows", "shadows", "none", "",
        'Self-shadowing. "lagged": an element whose centroid another part of the sheet hides '
        "from the lamp gets no light, evaluated on the state at the start of each time step "
        '(needs [light.kinetics]; `true` reads as "lagged", `false` as "none"). "smooth": the '
        "visibility is a smooth step of how deep the centroid lies in the sheet's shade, on the "
        "state itself, with its derivatives in the Jacobian, so steady states, growth rates and "
        'Hopf points see it (needs model.coupling = "state"; static or kinetic; '
        "docs/report/oscillation.md).", _shadows),
    Key("light.shadow_width", "float", DEFAULT_SHADOW_WIDTH, "element sizes",
        'Width of the smooth shadow\'s step (> 0), in typical edge lengths: the depth of shade '
        "over which an element goes from lit to dark (docs/report/oscillation.md, \"The shadow's "
        'width\").', gt(0), only_when=("shadows", "smooth")),
    Key("light.mask", "str", ABSENT, "",
        "A projector's mask: a .npy or .csv file of one weight `w` per triangle in mesh order, "
        "each face lit by `I w` at every time (0 <= w <= 1; `photoshell design` writes one). A "
        "relative path is relative to the case file's folder (to the current directory when given "
        "with `--set`), as for `mesh.file`. That the file exists is checked when the case is "
        "loaded; its contents (one finite weight in [0, 1] per triangle) when the mesh is built. "
        "In a kinetic run the weights at a step's start light the step.", _mask_file, default_doc="none"),
    Key("light.mask_turns", "bool", ABSENT, "",
        "The mask turns with the lamp (a kinetic run only): it is fixed in the lamp's frame and "
        "turns about the clamp point by the lamp's in-plane turn since the schedule's start, each "
        "face taking the weight of the face nearest its centroid turned back. Without "
        "`light.mask` there is nothing to turn (a design of the mask sets one).", _mask_turns,
        default_doc="false"),
    Key("light.step", "float", _step_default, "schedule time",
        "Nominal load step (> 0). Default 0.0025; in a kinetic run 0.1 tau (seconds): the "
        "time step of backward Euler, the first step of TR-BDF2 (and its first after each "
        "keyframe).", gt(0),
        default_doc="0.0025 (0.1 tau with kinetics)"),
    Key("light.min_step", "float", lambda ctx: min(MIN_STEP, ctx["light"]["step"]), "schedule time",
        "Smallest step before giving up (> 0, <= step).", _min_step,
        default_doc="1e-6 (`step` if smaller)"),
    Key("light.max_step", "float", _max_step_default, "schedule time",
        "Largest step the adaptive control may grow to (>= step). The step grows only where "
        "nothing is critical: up to the first critical point it stays `step` while an eigenvalue "
        "falls, and it is held to half the load in which one would reach zero "
        "(docs/guide/stability.md). Default: 20 `step` on a load path (0.05, as the paper's cases "
        "set it); in a kinetic run max(`step`, tau) under `light.kinetics.scheme = \"tr_bdf2\"`, "
        "`step` under \"backward_euler\" (the resolved case holds the number).", _max_step,
        default_doc="20 step (with kinetics: tau under tr_bdf2, step under backward_euler)"),
    # solver
    Key("solver.tolerance", "float", 1e-9, "",
        "Convergence when the relative residual ||g|| / ||f_internal|| is below this "
        "(0 < tolerance < 1).", _tolerance),
    Key("solver.max_iterations", "int", 30, "",
        "Newton iterations (full or chord) per load step attempt (>= 1).", ge(1)),
    Key("solver.valley_walks", "int", 8, "",
        "Walks along a neutral valley per minimisation (>= 0; 0: none). A minimisation whose "
        "residual stops falling more than 100 times above the tolerance while a neutral mode (a "
        "buckled cone's orientation on a nearly isotropic sheet) carries a force follows the valley "
        "down instead of crawling along it. A minimisation that never stalls so is unchanged by "
        "them. On the paper's tilted lamp at 12417 vertices they turn a crawl into one step; "
        "where the valley is easy, or there is none, they cost factorisations (docs/guide/stability.md, "
        "\"Neutral modes\").", ge(0)),
    Key("solver.linear", "str", "auto", "",
        'Sparse factorisation: "auto", "pardiso", "kvxopt", "superlu" or "cholmod" (whether it is '
        'installed is checked by the solver; "auto" is pardiso, else kvxopt, else superlu).',
        one_of(*LINEAR_SOLVERS)),
    Key("solver.line_search", "bool", True, "", "Backtracking line search in Newton's method."),
    Key("solver.reuse", "str", "exact", "",
        'When Newton factorises the Hessian: "first" (the first iteration of a step uses the '
        "factorisation of the last equilibrium, which the stability analysis made anyway, every "
        'later one its own), "exact" (a fresh factorisation at every iteration) or "chord" (the '
        "held factorisation while each iteration cuts the residual fourfold; docs/report/performance.md "
        "measures all three).", one_of("first", "exact", "chord")),
    Key("solver.check_stability", "bool", True, "",
        "Factorise the exact Hessian at every converged step: its inertia is the step's "
        "stability (`negative_pivots`), and an unstable state is left along its critical mode."),
    Key("solver.predictor", "str", "tangent", "",
        'Start of each step: "tangent" (the Hermite cubic through the last two equilibria and '
        "their tangents du/dt = -H^-1 dg/dt, which come from the factorisation the stability "
        'analysis made; the tangent line after a jump) or "none" (the last equilibrium itself).',
        one_of("tangent", "none")),
    Key("solver.path", "str", "load", "",
        'What happens at a fold (a limit point of the load): "load" (a lamp controls the '
        "intensity: the fold is recorded and the sheet snaps to the stable state at the same light, "
        'found by following the equilibrium curve round), or "arclength" (every state of the '
        "equilibrium curve through the fold is a step, marked stable or not; docs/guide/stability.md).",
        one_of("load", "arclength")),
    Key("solver.max_cuts", "int", 10, "",
        "Halvings of a failed load step before giving up (>= 0).", ge(0)),
    Key("solver.grow", "float", 1.5, "",
        "Factor by which the step grows after an easy step (>= 1).", ge(1)),
    Key("solver.easy_iterations", "int", 4, "",
        'A step that converges in at most this many Newton iterations without a cut is "easy" '
        "and lets the next step grow (>= 0).", ge(0)),
    Key("solver.threads", "int", 0, "",
        "Threads of the assembly (>= 0; 0: one per core). The numbers do not depend on it "
        "(docs/report/performance.md). The factorisation's threads are MKL's (`MKL_NUM_THREADS`).", ge(0)),
    Key("solver.eigensolver", "str", "lobpcg", "",
        'The smallest eigenpairs of a step: "lobpcg" (block iterations preconditioned by the '
        "factorisation, started from the last step's vectors) or \"lanczos\" (shift-invert Lanczos "
        "on the same factorisation).", one_of("lobpcg", "lanczos")),
    # stability
    Key("stability.eigenvalues", "int", 4, "",
        "Smallest eigenvalues of H v = lambda M v (M the lumped mass) computed at a converged "
        "step (>= 0; 0: the inertia only; where they are left out: `every_step`).", ge(0)),
    Key("stability.every_step", "bool", False, "",
        "Compute the smallest eigenvalues at every step. By default, past the first critical "
        "point a stable step at which the last two computed spectra put no eigenvalue near zero "
        "(none reaches it within 4 `light.max_step`) records its inertia alone, as long as the "
        "last computed spectrum is at most 2 `light.max_step` behind; a change of the inertia brings them back at once."),
    Key("stability.critical_tolerance", "float", 1e-5, "schedule time",
        "Width of the bracket to which a critical point or a fold is refined (> 0), in schedule "
        "time (on a ramp I = time, as in the paper's cases, the intensity bracket).", gt(0)),
    Key("stability.detect", "float", 0.02, "",
        "Start the bifurcation analysis when a step's shape anisotropy (k1 - k2) / (|k1| + |k2|) "
        "grew by more than this over the last symmetric state, or when it lost stability (> 0).",
        gt(0)),
    Key("stability.split", "float", 0.1, "",
        "Anisotropy above which a state counts as visibly split (the paper's criterion), and "
        "below which a state on the way down has returned to a bowl (0 < split < 1).", _tolerance),
    Key("stability.sign", "int", 1, "",
        "Branch taken at a critical point: +1 the one that curls across a direction in "
        "[0, 90) degrees, -1 in [90, 180).", _sign),
    Key("stability.switch", "str", "mode", "",
        '"mode": leave the critical point along its eigenvector with `sign`; "natural": keep '
        "the branch the sheet's own imperfection picks.", one_of("mode", "natural")),
    Key("stability.refine", "bool", True, "",
        "Refine a critical point to `tolerance` (false: report the bracket of the schedule step)."),
    Key("stability.stop", "str", "never", "",
        '"bifurcation": end the run once the first critical point is refined and the path has '
        'visibly split (for Table 1 sweeps); "never": follow the whole schedule.',
        one_of("never", "bifurcation")),
    Key("stability.imperfection", "float", 0.0, "L",
        "Amplitude of a saddle-shaped imperfection z += a (x'^2 - y'^2) / R of the reference "
        "shape, x' along `imperfection_angle` from the centre of the planform's bounding box, "
        "R half its larger side (0: none).", ge(0)),
    Key("stability.imperfection_angle", "float", 0.0, "deg",
        "Direction x' of the imperfection in the x-y plane."),
    Key("stability.follow", "str", "none", "",
        'An onset found on the path to follow in a second parameter (`follow_parameter`) once the '
        'path is done: "hopf" (its first Hopf point: a `hopf_curve` record of the load and the '
        'frequency against the parameter), "fold" (its first fold, where the steady states end: a '
        '`fold_curve` record of the load), or "none" (docs/report/oscillation.md). Needs model.coupling = '
        '"state" and a static case.', _follow),
    Key("stability.follow_parameter", "str", "psi", "",
        'The second parameter of `follow`: "psi" or "theta" (every keyframe\'s angle set to it; the '
        "case's keyframes must all have the same one).", _follow_parameter),
    Key("stability.follow_range", "xy", _follow_range_default, "deg",
        "The interval [a, b] of the second parameter the onset is followed over, both ways from the "
        "case's own value (which must lie in it).", _follow_range,
        default_doc="[0, 89] for psi, [-180, 180] for theta"),
    Key("stability.follow_step", "float",
        lambda ctx: (ctx["stability"]["follow_range"][1] - ctx["stability"]["follow_range"][0]) / FOLLOW_POINTS,
        "deg", "First step of the curve in the second parameter (> 0); it grows after easy points up "
        "to 4 times this, and is halved where a point fails.", gt(0), default_doc="the range over 20"),
    # events
    Key("events.crossing", "crossings", [], "",
        "Scalars of the state to watch: each entry { name, observable, value, direction, stop } "
        "(see [Events](#events)).", default_doc="none"),
    # output
    Key("output.directory", "str", "", "",
        'Output folder; "" means `results/<case file stem>`. A relative path is relative '
        "to the current directory."),
    Key("output.every", "int", 1, "",
        "Write every k-th completed step to the XDMF (>= 1); the last step is always written.",
        ge(1)),
)

# Keys of the inline tables and of one keyframe (``path`` is the name inside the table).

CLAMP_KEYS: tuple[Key, ...] = (
    Key("nearest", "int", REQUIRED, "", "Clamp this many vertices (>= 1) nearest to `point`.",
        ge(1), missing="an integer >= 1"),
    Key("point", "point", [0.0, 0.0], "L", "The point [x, y] or [x, y, z]."),
    Key("radius", "float", REQUIRED, "L", "Clamp every vertex within this distance (> 0) of `center`.",
        gt(0)),
    Key("center", "point", [0.0, 0.0], "L", "The centre [x, y] or [x, y, z]."),
    Key("box", "box", REQUIRED, "L", "Clamp every vertex inside the box (xmin < xmax, ymin < ymax).",
        _box),
    Key("motion", "motion", ABSENT, "",
        "Prescribed rigid translation of the region along the schedule: keyframes "
        "{ time, displacement } (see [Clamp motion](#clamp-motion)). Without it the region "
        "stays at its rest position.", default_doc="none"),
)

_MOTION = "every motion keyframe needs time and displacement"

MOTION_KEYS: tuple[Key, ...] = (
    Key("time", "float", REQUIRED, "schedule time",
        "Strictly increasing from one keyframe to the next (the clock of `light.keyframes`).",
        missing=_MOTION),
    Key("displacement", "displacement", REQUIRED, "L",
        "The region's displacement [dx, dy] or [dx, dy, dz] from its rest position at `time`.",
        missing=_MOTION),
)

#: Each clamp form: its distinguishing key first, then the keys it allows.
CLAMP_FORMS: dict[str, tuple[str, ...]] = {
    "nearest": ("nearest", "point", "motion"),
    "radius": ("radius", "center", "motion"),
    "box": ("box", "motion"),
}

SPRINGS_KEYS: tuple[Key, ...] = (
    Key("stiffness", "float", REQUIRED, "energy / L^2", "Spring constant k (>= 0).", ge(0),
        missing="a number >= 0"),
    Key("nearest", "int", 4, "",
        "Number of vertices nearest to `point` that get a spring (>= 1); clamped ones are skipped.",
        ge(1)),
    Key("point", "point", [0.0, 0.0], "L", "The point [x, y] or [x, y, z]."),
)

KINETICS_KEYS: tuple[Key, ...] = (
    Key("tau", "float", REQUIRED, "s", "Relaxation time of the photo-curvature (> 0).", gt(0),
        missing="the relaxation time in seconds, > 0"),
    Key("law", "str", KINETIC_LAWS[0], "",
        '"relax": tau dkappa/dt = kappa_eq - kappa (photo-stationary relaxation, Korner et al. '
        '2020); "accumulate": tau dkappa/dt = kappa_eq (the paper\'s equation as written, no '
        "relaxation). kappa_eq = I (m . n) kappa0 on a lit element.", one_of(*KINETIC_LAWS)),
    Key("scheme", "str", KINETIC_SCHEMES[0], "",
        '"tr_bdf2": TR-BDF2 (a trapezoid stage to gamma dt, gamma = 2 - sqrt(2), then a BDF2 '
        "stage to dt; second order, L-stable), each step's size chosen by its embedded error "
        "estimate against `tolerance`, starting at `light.step` (again after each keyframe), "
        'within `light.min_step` and `light.max_step`; "backward_euler": one backward-Euler '
        "step of `light.step` (first order; halved only when Newton fails).",
        one_of(*KINETIC_SCHEMES)),
    Key("tolerance", "float", KINETIC_TOLERANCE, "",
        'The error a "tr_bdf2" step may make (0 < tolerance < 1): the estimated local error of '
        "the photo-curvature kappa per step, at its worst element, relative to its scale (the "
        "schedule's largest I kappa0, or the largest |kappa| if that is larger); a step above "
        "it is rejected and retried smaller. The rim height's error is then a few tolerance^(2/3): "
        "the default 1e-5 follows the step response of cases/kinetics_step.toml to below 1e-4 of "
        "its static rim height (studies/kinetics_scheme.py). "
        'Only with scheme = "tr_bdf2".', _tolerance, default_doc='`1e-5` (with "tr_bdf2")',
        only_when=("scheme", KINETIC_SCHEMES[0])),
    Key("limit_cycle", "str", LIMIT_CYCLE_ACTIONS[0], "",
        "What the run does once its motion under a constant light has settled onto a limit cycle "
        "(three successive cycles, timed by the upward crossings of a step observable through its "
        "mean, whose periods and amplitudes agree within 1 %): \"detect\" records it in "
        "summary.json `bifurcations` (kind `limit_cycle`: its period, each observable's "
        "amplitude, the cycles seen; docs/guide/stability.md, \"Limit cycles of a kinetic run\") and goes on; \"stop\" also ends the run "
        "there, complete; \"shoot\" ends it there and computes the periodic orbit through its last state by "
        "shooting (64 backward-Euler steps a period, Newton on the period map with the monodromy of the "
        "linearised steps), its period and Floquet multipliers (the record's `orbit_*`, `multipliers`, "
        "`stable`; docs/report/oscillation.md).", one_of(*LIMIT_CYCLE_ACTIONS)),
)

#: How a watched scalar may cross its value (``events.crossing[i].direction``).
CROSSING_DIRECTIONS = ("up", "down", "either")

CROSSING_KEYS: tuple[Key, ...] = (
    Key("name", "str", REQUIRED, "", "A name for the event, unique in the case (non-empty): the record's `name`.",
        _rule(lambda v: bool(v.strip()), "must be a non-empty name"), missing="a name for the event"),
    Key("observable", "str", REQUIRED, "",
        "The scalar to watch: a number a step records in summary.json (`rim_height`, "
        "`axis_direction_deg`, `anisotropy`, `energy`, `intensity`, ...), or `key[i]` for entry `i` "
        "of a list (`smallest_eigenvalues[0]`, `mean_principal_curvatures[1]`); docs/guide/output.md lists "
        "them. Checked when the run starts.", missing="a step key such as rim_height"),
    Key("value", "float", REQUIRED, "", "The value whose crossing is the event.",
        missing="the value whose crossing is the event"),
    Key("direction", "str", "either", "",
        '"up" (the observable rises through `value`), "down", or "either".', one_of(*CROSSING_DIRECTIONS)),
    Key("stop", "bool", False, "", "End the run (complete) once the step past the crossing is written."),
)

_KF = "every keyframe needs time, intensity, psi and theta"

KEYFRAME_KEYS: tuple[Key, ...] = (
    Key("time", "float", REQUIRED, "schedule time",
        "Strictly increasing from one keyframe to the next; seconds in a kinetic run.",
        missing=_KF),
    Key("intensity", "float", REQUIRED, "", "Non-dimensional light intensity I (>= 0).", ge(0),
        missing=_KF),
    Key("psi", "float", REQUIRED, "deg",
        "Angle of the beam from the vertical; any finite value (psi > 90 is light from below).",
        missing=_KF),
    Key("theta", "float", REQUIRED, "deg",
        "In-plane angle of the beam from the x axis; any finite value (the physics wraps it).",
        missing=_KF),
)

#: The keys of each inline table / array-of-tables key, by dotted path.
SUBKEYS: dict[str, tuple[Key, ...]] = {
    "boundary.clamp": CLAMP_KEYS,
    "boundary.clamp.motion": MOTION_KEYS,
    "boundary.springs": SPRINGS_KEYS,
    "light.keyframes": KEYFRAME_KEYS,
    "light.kinetics": KINETICS_KEYS,
    "events.crossing": CROSSING_KEYS,
}

KEYS_BY_PATH: dict[str, Key] = {k.path: k for k in KEYS}

#: The types whose value is an array of tables of ``SUBKEYS`` (addressed as ``key[i].name``).
ARRAY_TYPES = ("keyframes", "crossings")

#: Keys of earlier versions: the loader names the new key instead of guessing.
RENAMED: dict[str, str] = {
    "stability.tolerance": "stability.critical_tolerance (now in schedule time)",
    "solver.reuse_factorization": "solver.reuse (\"first\", \"exact\" or \"chord\")",
}


def section_keys(section: str) -> tuple[Key, ...]:
    return tuple(k for k in KEYS if k.section == section)


def dotted_keys() -> list[str]:
    """Every valid dotted key (keyframe keys spelled ``light.keyframes[0].time``)."""
    out: list[str] = list(SECTIONS)
    for key in KEYS:
        out.append(key.path)
        if key.type in ARRAY_TYPES:
            out += [f"{key.path}[0].{sub.name}" for sub in SUBKEYS[key.path]]
        elif key.path in SUBKEYS:
            out += [f"{key.path}.{sub.name}" for sub in SUBKEYS[key.path]]
        if key.type == "clamp":  # one region, or an array of them; each with its motion
            out += [f"{key.path}[0].{sub.name}" for sub in SUBKEYS[key.path]]
            out += [f"{key.path}{i}.motion[0].{sub.name}" for i in ("", "[0]") for sub in MOTION_KEYS]
    return out


# ----------------------------------------------------------------------- docs

EXAMPLE_CASE = """\
[geometry]
shape = "disc"
radius = 1.0
[mesh]
nodes = 12417
[material]
thickness = 0.003
young = 1.0
poisson = 0.4
[boundary]
clamp = { nearest = 5, point = [0.0, 0.0] }
[light]
step = 0.0025
keyframes = [
  { time = 0.0, intensity = 0.0, psi = 0.0, theta = 0.0 },
  { time = 1.0, intensity = 1.0, psi = 0.0, theta = 0.0 },
]
"""


_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def toml_inline(v: Any) -> str:
    """``v`` as an inline TOML value that ``tomllib`` reads back equal (the docs' defaults,
    a sweep's ``--set`` text). Keys are bare where TOML allows it."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_inline(x) for x in v) + "]"
    if isinstance(v, dict):
        items = [f"{k if _BARE_KEY.match(str(k)) else toml_inline(str(k))} = {toml_inline(x)}"
                 for k, x in v.items()]
        return "{ " + ", ".join(items) + " }" if items else "{}"
    if hasattr(v, "isoformat"):  # TOML dates and times
        return v.isoformat()
    raise TypeError(f"cannot write {type(v).__name__} as TOML")  # pragma: no cover


def _default_doc(key: Key) -> str:
    if key.default_doc is not None:
        return key.default_doc
    if key.default is REQUIRED:
        return "required"
    return "`" + toml_inline(key.default) + "`"


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _table(keys: tuple[Key, ...], prefix: str = "") -> list[str]:
    lines = ["| Key | Type | Default | Unit | Description |", "|---|---|---|---|---|"]
    for key in keys:
        name = prefix + key.name
        lines.append(
            f"| `{name}` | {TYPE_NAMES[key.type]} | {_cell(_default_doc(key))} | "
            f"{key.unit or '-'} | {_cell(key.description)} |"
        )
    return lines


def markdown() -> str:
    """The text of ``docs/guide/cases.md``."""
    out = [
        "# Case files",
        "",
        "A photoshell run is described by a *case file* in [TOML](https://toml.io). Every key "
        "except `light.keyframes` has a default, so a case file only needs what differs. "
        "This is the flat disc of the paper, clamped at its centre and lit from above with "
        "an intensity ramped from 0 to 1:",
        "",
        "```toml",
        EXAMPLE_CASE.rstrip("\n"),
        "```",
        "",
        "Lengths are in an arbitrary unit L (the thickness, radius and positions share it), "
        "energies are in units of Young's modulus, and angles are in degrees; with `[units] "
        "length` every length is in metres instead (see [units]), and with "
        '`light.intensity_unit = "W/m2"` intensities are in W/m^2. The loader '
        "rejects unknown keys (suggesting the closest valid one), values of the wrong type, "
        "and out-of-range, NaN or infinite numbers, with a one-line message naming the file, "
        "the key and the value. Integers are accepted where a float is expected; a float is "
        "accepted for an integer only if it is integral (`3.0`); `true`/`false` are never "
        "numbers.",
        "",
        "The *resolved* case (every default filled in, `mesh.file` and `director.file` made "
        "absolute, "
        "`light.max_step` given as a number) is what a run records next to its results; it "
        "loads again to the same case.",
        "",
        "## Keys",
    ]
    for section, text in SECTIONS.items():
        out += ["", f"### [{section}]", "", text, ""]
        out += _table(section_keys(section))
    out += [
        "",
        "## Clamp forms",
        "",
        "`boundary.clamp` is an inline table in exactly one of these forms:",
        "",
        "```toml",
        "clamp = { nearest = 5, point = [0.0, 0.0] }   # the 5 vertices nearest to point",
        "clamp = { radius = 0.25, center = [0.0, 0.0] } # every vertex within 0.25 of center",
        "clamp = { box = [-0.1, -0.1, 0.1, 0.1] }       # every vertex in [xmin, ymin, xmax, ymax]",
        "```",
        "",
        "The key `nearest`, `radius` or `box` picks the form; keys of another form are errors. "
        "Without `boundary.clamp` the default is `{ nearest = 5, point = [0.0, 0.0] }`. "
        "To switch forms with `--set`, set the whole table: "
        "`--set 'boundary.clamp={ radius = 0.1 }'`.",
        "",
        "Several clamped regions (both ends of a strip, say) are an array of such tables; the "
        "clamped vertices are their union. A region addressed in a message or with `--set` is "
        "`boundary.clamp[i]` (from 0); a single table means exactly what it always meant.",
        "",
        "```toml",
        "[geometry]",
        "shape = \"rectangle\"",
        "width = 1.2",
        "height = 0.1",
        "[[boundary.clamp]]",
        "box = [-0.6, -0.05, -0.5, 0.05]",
        "[[boundary.clamp]]",
        "box = [0.5, -0.05, 0.6, 0.05]",
        "```",
        "",
        "(or inline, `clamp = [{ box = [...] }, { box = [...] }]`). Two regions may not share a "
        "vertex; a region that selects no vertex, and regions that together select every vertex, "
        "are errors naming the region (`boundary.clamp[1]`) or `boundary.clamp`.",
        "",
    ]
    out += _table(CLAMP_KEYS, "boundary.clamp.")
    out += [
        "",
        "## Clamp motion",
        "",
        "A region's `motion` moves it rigidly along the schedule: keyframes `{ time, displacement }` "
        "in schedule time (the clock of `light.keyframes`), the displacement [dx, dy] or "
        "[dx, dy, dz] of every vertex of the region from its rest position, linear between "
        "keyframes, constant before the first and after the last. A region without `motion` stays "
        "at rest. The ends of a strip pushed together by 0.002 in total, before the light comes on "
        "at time 1:",
        "",
        "```toml",
        "[[boundary.clamp]]",
        "box = [-0.6, -0.05, -0.5, 0.05]",
        "motion = [{ time = 0.0, displacement = [0.0, 0.0] }, { time = 1.0, displacement = [0.001, 0.0] }]",
        "[[boundary.clamp]]",
        "box = [0.5, -0.05, 0.6, 0.05]",
        "motion = [{ time = 0.0, displacement = [0.0, 0.0] }, { time = 1.0, displacement = [-0.001, 0.0] }]",
        "[light]",
        "keyframes = [",
        "  { time = 0.0, intensity = 0.0, psi = 0.0, theta = 0.0 },",
        "  { time = 1.0, intensity = 0.0, psi = 0.0, theta = 0.0 },",
        "  { time = 1.5, intensity = 1.0, psi = 60.0, theta = 0.0 },",
        "]",
        "```",
        "",
        "The clamps' positions are part of the load, like the light: the model is the same "
        "object at every step, and the state at schedule time t is the equilibrium of the free "
        "vertices with the clamped ones where the motion puts them at t. The path follower's "
        "load derivative (its tangent predictor, fold and arclength steps) includes the clamps' "
        "rate exactly, and the motion's keyframe times inside the schedule are landing points of "
        "the step control, as the light's are. Written states (`shell.xdmf`, summary.json's "
        "observables) show the clamps moved. Both couplings (`model.coupling`) follow it, and so "
        "does a kinetic run ([light.kinetics]; its times in seconds), each time step with the "
        "clamps where they are at its end. The state at the schedule's "
        "start is found from the reference shape, so a first keyframe far from zero is a "
        "sudden jump of the clamp: start the motion at zero. docs/report/validation.md, \"Euler "
        "buckling of a strip\", checks it against the exact buckling shortening.",
        "",
    ]
    out += _table(MOTION_KEYS, "boundary.clamp.motion[i].")
    out += [
        "",
        "## Springs",
        "",
        "`boundary.springs` adds an energy 1/2 k |r - R|^2 for each of the `nearest` vertices "
        "nearest to `point` that are not clamped (R is the vertex's rest position), e.g. "
        "`springs = { stiffness = 3e-4, nearest = 4, point = [0.0, 0.0] }`. Without it there "
        "are no springs (and the resolved case has no `boundary.springs`).",
        "",
    ]
    out += _table(SPRINGS_KEYS, "boundary.springs.")
    out += [
        "",
        "## Keyframes",
        "",
        "`light.keyframes` is an array of at least one table; all four keys are required in "
        "each, and `time` (schedule time, the clock of `light.step`) must strictly increase "
        "from one keyframe to the next. A single keyframe is a single static load (one step).",
        "",
        "```toml",
        "[light]",
        "keyframes = [",
        "  { time = 0.0, intensity = 0.0, psi = 0.0, theta = 0.0 },",
        "  { time = 1.0, intensity = 1.0, psi = 0.0, theta = 0.0 },",
        "  { time = 2.0, intensity = 1.0, psi = 45.0, theta = 90.0 },",
        "]",
        "```",
        "",
    ]
    out += _table(KEYFRAME_KEYS, "light.keyframes[i].")
    out += [
        "",
        "## Kinetics",
        "",
        "`[light.kinetics]` makes each element's photo-curvature `kappa` a state that lags the "
        "light (docs/guide/kinetics.md; docs/guide/model.md, \"Photo-kinetics\"). Keyframe times, `light.step`, "
        "`min_step` and `max_step` are then in seconds. Each time step holds the sheet in "
        "mechanical equilibrium at the photo-curvature of the step's end, which follows the rate "
        "law with the normals there (state-coupled). By default (`scheme = \"tr_bdf2\"`) a step "
        "is two such implicit stages, a trapezoid one to `gamma dt` and a BDF2 one to `dt` "
        "(second order), whose embedded error estimate sizes the next step against `tolerance`; "
        "`scheme = \"backward_euler\"` takes steps of `light.step`: `kappa_new = (kappa_old + "
        "(dt/tau) kappa_eq) / (1 + dt/tau)` for \"relax\", `kappa_old + (dt/tau) kappa_eq` for "
        "\"accumulate\", with `kappa_eq = I v (m . n) kappa0` at the new state (`v` = 0 for a "
        "shadowed element with `light.shadows`). Either way the steady state under constant light "
        "is the state-coupled static equilibrium, whatever the step. `kappa` starts at 0, is "
        "written to the XDMF as the cell field `photo_curvature` (the factor of kappa0) and to "
        "`state.npz`.",
        "",
        "```toml",
        "[light.kinetics]",
        "tau = 1.0          # seconds",
        "law = \"relax\"",
        "```",
        "",
    ]
    out += _table(KINETICS_KEYS, "light.kinetics.")
    out += [
        "",
        "## Events",
        "",
        "`[[events.crossing]]` entries watch a scalar of the state along the path. Where it "
        "crosses `value` between two steps, the crossing is located like a critical point "
        "(equilibria solved between the two steps, to `stability.critical_tolerance` in "
        "schedule time) and recorded in summary.json `bifurcations` as a record of kind "
        "`crossing` (docs/guide/output.md); with `stop = true` the run ends there, complete, once the "
        "step past it is written. Across a branch switch, a snap or a fold the crossing is "
        "interpolated between the two steps instead (`located = false`). Events are watched on "
        "the static path (not yet in a kinetic run).",
        "",
        "```toml",
        "[[events.crossing]]",
        "name = \"rim up\"",
        "observable = \"rim_height\"",
        "value = 0.1",
        "direction = \"up\"",
        "stop = true",
        "",
        "[[events.crossing]]",
        "name = \"unstable\"",
        "observable = \"smallest_eigenvalues[0]\"",
        "value = 0.0",
        "direction = \"down\"",
        "```",
        "",
    ]
    out += _table(CROSSING_KEYS, "events.crossing[i].")
    out += [
        "",
        "## Overriding keys with `--set`",
        "",
        "Batch scripts change keys on the command line without editing the file: "
        "`--set dotted.key=value`, repeatable, applied in order before validation.",
        "",
        "```sh",
        "photoshell run cases/flat_normal.toml --set material.thickness=0.002 --set geometry.shape=rectangle",
        "photoshell run cases/flat_normal.toml --set 'light.keyframes[1].intensity=0.5'",
        "photoshell run cases/flat_normal.toml --set 'boundary.clamp={ radius = 0.1 }'",
        "photoshell run cases/flat_normal.toml \\",
        "    --set 'light.keyframes=[{time=0,intensity=0,psi=0,theta=0},{time=1,intensity=2,psi=0,theta=0}]'",
        "```",
        "",
        "- The value is read as a TOML value (`0.5`, `true`, `[0.0, 1.0]`, `{ nearest = 3 }`, "
        '`"text"`); if it is not valid TOML it is taken as a bare string, so '
        "`--set geometry.shape=disc` works. For a string key the text is always taken as "
        'it is unless it is a quoted TOML string, so `--set output.directory=2024-01-01` '
        "is a folder name, not a date.",
        "- `name[i]` addresses entry `i` (from 0) of an array, e.g. `light.keyframes[1].time` "
        "or `boundary.clamp.point[0]`; `i` equal to the array's length appends an entry.",
        "- A missing table is created, e.g. `--set director.pattern=radial` on a case "
        "without [director].",
        "- Unknown keys are errors (with a suggestion), reported against `--set`; so are "
        "invalid values given with `--set`.",
        "- A relative `mesh.file` or `director.file` given with `--set` is relative to the "
        "current directory.",
        "",
        "---",
        "",
        "This page is generated from the case schema, `photoshell_cli/case/schema.py`, the one owner of "
        "every key's default: edit the schema, then regenerate it with "
        "`python -m photoshell_cli.case.schema --markdown > docs/guide/cases.md`.",
        "",
    ]
    return "\n".join(_wrap_prose("\n".join(out).split("\n")))


#: The width the page's prose is wrapped to (tables and fenced blocks are left as they are).
PROSE_WIDTH = 100
#: A word of the prose: a run of characters and whole code spans, which are never broken.
_TOKEN = re.compile(r"(?:[^\s`]|`[^`]*`)+|\S+")


def _wrap_prose(lines: list[str]) -> list[str]:
    """``lines`` with every prose line longer than :data:`PROSE_WIDTH` wrapped at spaces
    outside code spans (a list item's continuation indented under its text); headings,
    table rows and fenced blocks are kept as they are."""
    out: list[str] = []
    fenced = False
    for line in lines:
        if line.startswith("```"):
            fenced = not fenced
        if fenced or len(line) <= PROSE_WIDTH or line.startswith(("|", "#", "```")):
            out.append(line)
            continue
        indent = "  " if line.startswith("- ") else ""
        current = ""
        for word in _TOKEN.findall(line):
            if current and len(current) + 1 + len(word) > PROSE_WIDTH:
                out.append(current)
                current = indent + word
            else:
                current = f"{current} {word}" if current else word
        out.append(current)
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv == ["--markdown"]:
        sys.stdout.write(markdown())
        return 0
    sys.stderr.write("usage: python -m photoshell_cli.case.schema --markdown > docs/guide/cases.md\n")
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
