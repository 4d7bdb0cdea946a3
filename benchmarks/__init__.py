"""Performance measurements of photoshell: scripts that time it on the machine they run
on, run from the repository root as ``python -m benchmarks.bench_path``. The
framework they share with ``studies/`` is :mod:`studies.lab`; their results are in
``benchmarks/results/``.
"""

from pathlib import Path

#: The folder of the benchmarks' JSON results.
RESULTS = Path(__file__).resolve().parent / "results"


def shell_problem(case, sets=(), state=None):
    """``(problem, vertices, u, t)``: the :class:`~photoshell_cli.shell.problem.ShellProblem` that
    ``photoshell run`` builds for the case file ``case`` (``sets``: ``KEY=VALUE`` overrides, as
    ``--set``), its mesh's vertices, and, given ``state`` (a run's ``state.npz``), the state's
    displacement and time (None, None without)."""
    from photoshell_cli.case import load_case
    from photoshell_cli.mesh.build import build_mesh
    from photoshell_cli.output.reader import read_npz
    from photoshell_cli.run import build_model
    from photoshell_cli.shell.light import Schedule
    from photoshell_cli.shell.problem import ShellProblem

    c = load_case(str(case), list(sets))
    X, T = build_mesh(c)
    problem = ShellProblem(build_model(c, X, T), Schedule.from_keyframes(c.data["light"]["keyframes"]))
    if state is None:
        return problem, X, None, None
    z = read_npz(state, "the state")
    return problem, X, z["u"], float(z["time"])
