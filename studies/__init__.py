"""The paper's reproduction and the scientific studies of photoshell: scripts that run
photoshell on the paper's scenes and on studies of its accuracy, kinetics and
stability, fit what they measured and write a block of a docs page.

Run each from the repository root as a module, ``python -m studies.table1 --report``.
What they and ``benchmarks/`` share (the machine, the source digest, running
``photoshell``, writing a generated block into a page) is :mod:`studies.lab`; their
results are in ``studies/results/``.
"""
