r"""A strip clamped at both ends, its ends pushed together: Euler buckling, exactly.

**The critical shortening, from the model's own energy** (docs/report/derivation.md "Energy totals"; the
derivation is also in docs/report/validation.md, "Euler buckling of a strip"). Per unit
reference area the energy is ``t/4 Ws(g) + t^3/12 Wb(Ht)``, with ``g = abar^-1 a`` and,
without light or reference curvature, ``Ht = H = abar^-1 b``: the curvature itself (the
mid-edge ``b`` of docs/report/derivation.md, with its factor 2, is the second fundamental form, not twice
it: a sphere of radius rho gives ``H = Id / rho``, tests/kernels/test_elements.py).

Take Poisson's ratio ``nu = 0``. Then ``Ws = Y/4 (tr g - 2 - ln det g)`` and
``Wb = Y/2 tr(H^2)`` split into independent x and y parts, so a strip with free long
sides compresses uniaxially with no lateral stress and bends cylindrically with no
anticlastic coupling: plate and beam, plane strain and plane stress are the same, and the
answer does not depend on the strip's width or on the clamps holding its ends' width.

The ends pushed together by ``Delta`` over the free length ``L`` between the clamps give
the uniform stretch ``lambda = 1 - Delta / L`` along x (``g_xx = lambda^2``, ``g_yy = 1``).
Perturb it by a deflection ``w(x)`` (reference coordinates): ``g_xx = lambda^2 + w'^2`` to
second order and ``H_xx = w''`` (``abar`` is the identity in x-y), so the energy's second
variation per unit width is

    d2E = int_0^L [ (Y t^3 / 12) w''^2 - (Y t / 8) (1 / lambda^2 - 1) w'^2 ] dx,

(the first term ``2 t^3/12 Y/2``, the second ``2 t/4 dWs/dg_xx`` with
``dWs/dg_xx = Y/4 (1 - 1/g_xx)``). In-plane and out-of-plane perturbations decouple at
the flat state. With both ends clamped (``w = w' = 0``) the smallest ``int w''^2 /
int w'^2`` is ``(2 pi / L)^2`` (``w = 1 - cos(2 pi x / L)``), so the flat strip loses
stability at

    1 / lambda_c^2 - 1 = (2/3) t^2 (2 pi / L)^2,
    Delta_c = L (1 - 1 / sqrt(1 + (2/3) t^2 (2 pi / L)^2)),

which to first order is the Euler load ``eps_c = (B / S) (2 pi / L)^2`` with the bending
modulus ``B = Y t^3 / 12`` and the stretching modulus ``S = Y t / 4`` per unit width of
this energy (``B / S = t^2 / 3``; the paper's t/4 on the stretching, not the usual t).

**The discrete free length.** A clamp region holds whole vertices, so the clamped line
is where the innermost clamped vertices are (within an edge of the box's side): ``L`` is
the mean x of the clamped vertices with a free neighbour in the right region minus that
in the left one. (The boxes' nominal gap differs from it by about an edge length.)

**Measured** (``Delta_c`` against the formula, ``L`` from the mesh; against the boxes'
nominal gap L = 1 in brackets; studies/euler_strip.py): 300 vertices -2.1 % (-3.5 %),
750: -0.7 % (-2.5 %), 1500: +0.7 % (-0.4 %), 3000: -0.4 % (-1.2 %), 6000: +0.1 % (-0.2 %). The loss of stability is the follower's own ``loss_of_stability``
record, its bracket refined to ``stability.critical_tolerance``."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from photoshell_cli.cli.main import app

THICKNESS = 0.01
#: the boxes' inner sides; the strip is 1.2 x 0.1, each end's 0.1 clamped
GAP = 1.0
#: the total shortening at the schedule's end (time 1): about 1.5 the critical one
SHORTENING = 2e-3

CASE = """
[geometry]
shape = "rectangle"
width = 1.2
height = 0.1
[mesh]
nodes = {nodes}
[material]
thickness = {thickness}
poisson = 0.0
[boundary]
clamp = [
  {{ box = [-0.7, -0.1, -0.5, 0.1], motion = [{{ time = 0.0, displacement = [0.0, 0.0] }}, {{ time = 1.0, displacement = [{half}, 0.0] }}] }},
  {{ box = [0.5, -0.1, 0.7, 0.1], motion = [{{ time = 0.0, displacement = [0.0, 0.0] }}, {{ time = 1.0, displacement = [-{half}, 0.0] }}] }},
]
[light]
step = {step}
keyframes = [
  {{ time = 0.0, intensity = 0.0, psi = 0.0, theta = 0.0 }},
  {{ time = 1.0, intensity = 0.0, psi = 0.0, theta = 0.0 }},
]
"""


def critical_shortening(length: float, thickness: float) -> float:
    """``Delta_c`` of a clamped-clamped strip of this energy at nu = 0 (module doc)."""
    x = 2.0 / 3.0 * thickness**2 * (2.0 * math.pi / length) ** 2
    return length * (1.0 - 1.0 / math.sqrt(1.0 + x))


def free_length(points: np.ndarray, triangles: np.ndarray, clamped: np.ndarray) -> float:
    """Mean x of the right clamp's vertices that have a free neighbour minus the left's."""
    mask = np.zeros(len(points), bool)
    mask[clamped] = True
    edges = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    border = np.zeros(len(points), bool)
    for a, b in ((0, 1), (1, 0)):
        e = edges[mask[edges[:, a]] & ~mask[edges[:, b]]]
        border[e[:, a]] = True
    x = points[border, 0]
    return float(x[x > 0].mean() - x[x < 0].mean())


def buckle(tmp_path, nodes: int, step: float):
    from photoshell_cli.output.xdmf import read_series

    case = tmp_path / "strip.toml"
    case.write_text(CASE.format(nodes=nodes, thickness=THICKNESS, half=SHORTENING / 2, step=step))
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["run", str(case), "-o", str(out), "-q"])
    assert res.exit_code == 0, res.output
    s = json.loads((out / "summary.json").read_text())
    first = read_series(out)[0]
    rest = first["points"] - first["point_data"]["displacement"]
    L = free_length(rest, first["triangles"], np.array(s["model"]["clamped_vertices"]))
    return s, L


def check_onset(s, L, tolerance):
    assert s["status"] == "complete"
    losses = [b for b in s["bifurcations"] if b["kind"] == "loss_of_stability"]
    assert len(losses) == 1, s["bifurcations"]
    loss = losses[0]
    assert loss["located"] and not loss["jump"]
    lo, hi = loss["bracket_time"]
    assert hi - lo <= s["case"]["stability"]["critical_tolerance"]
    assert loss["negative_above"] >= 1  # the flat branch past the bracket is unstable
    # the flat strip is stable up to the bracket, compressed in its plane only, and its energy
    # is the uniform compression's: t/4 Y/4 (lambda^2 - 1 - 2 ln lambda) per area, the free
    # part L x 0.1 (the clamps are rigid)
    before = [st for st in s["steps"] if 0 < st["time"] < lo]
    assert len(before) >= 3 and all(st["negative_pivots"] == 0 for st in before)
    assert all(st["smallest_eigenvalues"][0] > 0 for st in before if st.get("smallest_eigenvalues"))
    for st in before:
        lam = 1.0 - SHORTENING * st["time"] / L
        uniform = THICKNESS / 16.0 * (lam**2 - 1.0 - 2.0 * math.log(lam)) * L * 0.1
        assert st["energy"] == pytest.approx(uniform, rel=0.03)
        assert st["max_displacement"] <= SHORTENING / 2 * (1 + 1e-9)  # no vertex moves more than a clamp
    measured = SHORTENING * loss["time"]
    assert measured == pytest.approx(critical_shortening(L, THICKNESS), rel=tolerance)
    assert abs(L - GAP) < 0.03  # the discrete clamp line is within an edge or two of the boxes'
    return measured


def test_a_strip_buckles_at_the_euler_shortening_coarse(tmp_path):
    """300 vertices (fast): within 3 % (measured -2.1 %)."""
    s, L = buckle(tmp_path, 300, 0.05)
    check_onset(s, L, 0.03)


@pytest.mark.slow
def test_a_strip_buckles_at_the_euler_shortening(tmp_path):
    """3000 vertices: within 2 % of the exact shortening (measured -0.4 %; -1.2 % against the
    boxes' nominal gap, also within 2 %)."""
    s, L = buckle(tmp_path, 3000, 0.02)
    measured = check_onset(s, L, 0.02)
    assert measured == pytest.approx(critical_shortening(GAP, THICKNESS), rel=0.02)
