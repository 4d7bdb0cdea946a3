"""What every benchmark script shares: the machine it ran on, the code it measured,
running photoshell and reading what it wrote, and writing a generated block into
a docs page.

Run the scripts from the repository root with photoshell installed
(``pip install -e ".[fast,test]"``); every command they record is relative to
the repository root, with ``photoshell`` on PATH.
"""

from __future__ import annotations

import json
import os
import platform
import shlex
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
RESULTS = HERE / "results"
DOCS = ROOT / "docs"


# ------------------------------------------------------------------ the machine and the code
def machine_info() -> dict:
    """CPU model, cores, platform, Python and library versions, thread settings."""
    from importlib import metadata

    cpu = "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions = {}
    for name in ("numpy", "scipy", "numba", "llvmlite", "pypardiso", "mkl", "photoshell"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    env = {k: os.environ[k] for k in ("MKL_NUM_THREADS", "OMP_NUM_THREADS", "MKL_CBWR", "NUMBA_NUM_THREADS")
           if k in os.environ}
    return {"cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(),
            "python": platform.python_version(), "versions": versions, "thread_env": env}


def machine_line(m: dict) -> str:
    """The machine in one sentence, for a docs page."""
    v = m.get("versions", {})
    return (f"{m['cpu']}, {m['cores']} cores ({m['platform']}), Python {m['python']}, numpy {v.get('numpy')}, "
            f"scipy {v.get('scipy')}, numba {v.get('numba')}, MKL {v.get('mkl')} (pypardiso {v.get('pypardiso')})")


def source_digest() -> str:
    """The digest photoshell records in summary.json (``environment.source_digest``)."""
    from photoshell_cli.output.run_folder import source_digest as digest

    return digest()


def git_info() -> dict:
    def git(*a):
        p = subprocess.run(["git", *a], cwd=ROOT, capture_output=True, text=True)
        return p.stdout.strip() if p.returncode == 0 else None
    status = git("status", "--porcelain")
    return {"commit": git("rev-parse", "HEAD"), "modified": status.splitlines() if status else []}


def load_average() -> list[float]:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return []


def record(benchmark: str, argv: list[str]) -> dict:
    """The header every results file starts with."""
    return {"benchmark": benchmark, "command": shlex.join(["python", *argv]),
            "timestamp": time.strftime("%Y-%m-%dT%H:%M:%S"), "machine": machine_info(), "git": git_info(),
            "source_digest": source_digest(), "load_average_start": load_average()}


def summarize(samples: list[float]) -> dict:
    """Median, min, max and the samples (seconds)."""
    return {"median": statistics.median(samples), "min": min(samples), "max": max(samples),
            "samples": [round(s, 6) for s in samples]}


def save(path: Path, data: dict) -> None:
    data["load_average_end"] = load_average()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=1, default=float) + "\n")


# ------------------------------------------------------------------ running photoshell
def photoshell_command() -> list[str]:
    """``photoshell`` from this interpreter's environment (as a user runs it)."""
    exe = Path(sys.executable).parent / "photoshell"
    return [str(exe)] if exe.exists() else ["photoshell"]


def shown(cmd: list[str]) -> str:
    """A command as the docs show it: ``photoshell`` by name, paths relative to the repository."""
    parts = ["photoshell" if Path(c).name == "photoshell" else c for c in map(str, cmd)]
    out = []
    for c in parts:
        try:
            p = Path(c)
            if p.is_absolute() and ROOT in p.parents:
                c = str(p.relative_to(ROOT))
        except ValueError:
            pass
        out.append(c)
    return shlex.join(out)


def run_photoshell(case: str, out: Path, sets=(), *, env=None, timeout=None, extra=()) -> tuple[float, dict]:
    """``photoshell run CASE -o OUT -q --overwrite --set ...`` in a fresh process; returns
    ``(wall seconds, summary)``. Raises RuntimeError with the last of stderr on failure."""
    cmd = photoshell_command() + ["run", str(case), "-o", str(out), "-q", "--overwrite", *extra]
    for s in sets:
        cmd += ["--set", s]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=env, timeout=timeout)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"{shown(cmd)} failed ({p.returncode}):\n{p.stderr[-3000:]}")
    return wall, json.loads((Path(out) / "summary.json").read_text())


def first(summary: dict, kind: str = "loss_of_stability") -> dict | None:
    """The first bifurcation record of ``kind`` in a summary, or None."""
    return next((b for b in summary.get("bifurcations", []) if b.get("kind") == kind), None)


def step_totals(summary: dict) -> dict:
    """Sums over the steps of summary.json: iterations, factorisations, cuts and the times."""
    st = summary["steps"]
    keys = ("newton_iterations", "factorizations", "step_cuts", "time_assembly", "time_factorization",
            "time_solve", "time_line_search", "time_stability", "time_tangent", "wall_time")
    out = {k: float(sum(s.get(k, 0.0) for s in st)) for k in keys}
    out["steps"] = len(st)
    return out


# ------------------------------------------------------------------ docs pages
def splice(page: Path, name: str, text: str) -> None:
    """Put ``text`` between ``<!-- NAME:begin -->`` and ``<!-- NAME:end -->`` in ``page``
    (appended, with the markers, when the page has none)."""
    begin, end = f"<!-- {name}:begin (generated; do not edit) -->", f"<!-- {name}:end -->"
    block = f"{begin}\n{text.rstrip()}\n{end}\n"
    old = page.read_text() if page.exists() else ""
    i, j = old.find(f"<!-- {name}:begin"), old.find(end)
    new = old[:i] + block + old[j + len(end) + 1:] if i >= 0 and j > i else old + ("\n" if old else "") + block
    page.write_text(new)
