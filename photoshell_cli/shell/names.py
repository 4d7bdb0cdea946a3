"""The shell layer's words: the values its code dispatches on, in one light module.

Each list belongs to the code that interprets it (the module named beside it), which imports
it from here; the case schema imports it too, to check a case file, without importing the
numerics (numba, SciPy) behind it: reading and checking a case stays cheap
(tests/test_api.py).
"""

from __future__ import annotations

#: The bending discretisations (``model.bending``; shell/model.py): the paper's mid-edge
#: average, and mid-edge angles (one extra unknown per edge; docs/report/accuracy.md).
BENDING_SCHEMES = ("midedge_average", "midedge_angle")
#: ``model.coupling`` (shell/problem.py): the photo-curvature in the energy (the paper's,
#: ``ShellProblem``), or a state (``StateShellProblem``; docs/guide/coupling.md).
COUPLINGS = ("energy", "state")
#: The director patterns (``director.pattern``; shell/director.py).
PATTERNS = ("uniform", "azimuthal", "radial", "defect", "file")
#: ``light.shadows`` (shell/shading.py, shell/kinetics.py): none, binary and lagged a time
#: step (kinetics only), or smooth at the state (state coupling: its derivatives are in the
#: Jacobian). ``true`` reads as "lagged".
SHADOW_MODES = ("none", "lagged", "smooth")
#: ``light.shadow_width``'s default, in element sizes (docs/report/oscillation.md, "The shadow's width").
DEFAULT_SHADOW_WIDTH = 2.0
#: ``light.kinetics.law`` (shell/kinetics.py): photo-stationary relaxation, or the paper's pure
#: accumulation.
KINETIC_LAWS = ("relax", "accumulate")
#: The design variables, per face (shell/design.py): the director's angle in the sheet's plane,
#: and the light's weight (a projector's mask ``I w``, ``0 <= w <= 1``).
DESIGN_VARIABLES = ("director", "weight")
