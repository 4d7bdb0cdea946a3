"""Euler buckling of a clamped-clamped strip under refinement (not a timing).

    python -m studies.euler_strip [--nodes 300,750,1500,3000] [--poisson 0.0]

Runs tests/shell/test_euler_strip.py's strip (1.2 x 0.1, t = 0.01, ends clamped over 0.1
and pushed together by 0.002 along the schedule, no light) at each vertex count and
prints the shortening at the follower's loss of stability against the exact value of
this model's energy, with the discrete free length and with the boxes' gap L = 1
(docs/report/validation.md, "Euler buckling of a strip"). ``light.step`` is 0.05 at 300
vertices, 0.02 above.
"""

from __future__ import annotations

import argparse
import importlib.util
import tempfile
from pathlib import Path

from studies import lab as C

#: The strip, its exact critical shortening and its discrete free length are the test's.
STRIP_TEST = C.ROOT / "tests" / "shell" / "test_euler_strip.py"


def strip_module():
    """tests/shell/test_euler_strip.py as a module, loaded from its file."""
    spec = importlib.util.spec_from_file_location("euler_strip_test", STRIP_TEST)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", default="300,750,1500,3000")
    ap.add_argument("--poisson", type=float, default=0.0)
    args = ap.parse_args()
    strip = strip_module()

    if args.poisson != 0.0:  # off the exact case: the formula is then the narrow-strip limit
        strip.CASE = strip.CASE.replace("poisson = 0.0", f"poisson = {args.poisson!r}")
    print("| vertices | discrete L | Delta_c | against the exact value at that L | against L = 1 | run wall time |")
    print("|---|---|---|---|---|---|")
    for n in (int(x) for x in args.nodes.split(",")):
        with tempfile.TemporaryDirectory() as tmp:
            s, L = strip.buckle(Path(tmp), n, 0.05 if n <= 300 else 0.02)
        loss = C.first(s)
        d = strip.SHORTENING * loss["time"]
        exact, nominal = strip.critical_shortening(L, strip.THICKNESS), strip.critical_shortening(strip.GAP, strip.THICKNESS)
        print(f"| {n} | {L:.4f} | {d:.4e} | {100 * (d / exact - 1):+.2f} % | {100 * (d / nominal - 1):+.2f} % | "
              f"{s['wall_time']:.0f} s |", flush=True)


if __name__ == "__main__":
    main()
