"""Performance measurements of photoshell: scripts that time it on the machine they run
on, run from the repository root as ``python -m benchmarks.bench_path``. The
framework they share with ``studies/`` is :mod:`studies.lab`; their results are in
``benchmarks/results/``.
"""

from pathlib import Path

#: The folder of the benchmarks' JSON results.
RESULTS = Path(__file__).resolve().parent / "results"
