"""The solver layer's words: the values its code dispatches on, in one light module.

Each belongs to the code that interprets it (the module named beside it), which imports it
from here; the case schema imports it too, without importing SciPy or numba (reading and
checking a case stays cheap: tests/test_api.py).
"""

from __future__ import annotations

#: ``light.kinetics.scheme`` (solvers/kinetic.py): adaptive TR-BDF2 (second order,
#: error-controlled), or backward Euler at the fixed step ``light.step`` (first order).
KINETIC_SCHEMES = ("tr_bdf2", "backward_euler")
#: The sparse factorisations by name (``solver.linear`` besides ``"auto"``; solvers/linear.py).
LINEAR_BACKENDS = ("pardiso", "kvxopt", "superlu", "cholmod")
#: Backward-Euler steps a period of the orbit ``light.kinetics.limit_cycle = "shoot"`` computes
#: (solvers/shooting.py).
SHOOT_STEPS = 64
