"""What every study and benchmark script shares: the machine it ran on, the code it
measured, running photoshell and reading what it wrote (through
:mod:`photoshell_cli.output.reader`), and writing a generated block into a docs page.

Run the scripts from the repository root as modules (``python -m studies.table1``,
``python -m benchmarks.bench_path``) with photoshell installed
(``pip install -e ".[fast,test]"``); every command they record is relative to the
repository root, with ``photoshell`` on PATH. This module is the one owner of that
framework: ``benchmarks/`` imports it, and it imports nothing of ``benchmarks/``.
"""

from __future__ import annotations

import json
import math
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
#: The studies' results (the benchmarks' are ``benchmarks.RESULTS``).
RESULTS = HERE / "results"
DOCS = ROOT / "docs"
#: the docs' two parts: the guide (for users) and the report (for reviewers)
GUIDE = DOCS / "guide"
REPORT = DOCS / "report"
#: The case most benchmarks measure.
FLAT_NORMAL = "cases/flat_normal.toml"
#: A tiny ``photoshell run`` of FLAT_NORMAL (3 load steps on a 200-vertex disc): fills the numba
#: cache for the current code before a measured run, and is the end-to-end compile benchmark.
TINY_RUN_SET = ("mesh.nodes=200",
                "light.keyframes=[{time=0.0,intensity=0.0,psi=0.0,theta=0.0},"
                "{time=0.005,intensity=0.005,psi=0.0,theta=0.0}]")

# ------------------------------------------------------------------ the paper's numbers
#: Table 1 of the paper: the critical intensity of the flat disc and the spherical cap, by psi (deg).
PAPER_TABLE1 = {
    "flat": {0: 0.0325, 15: 0.0375, 30: 0.0375, 45: 0.0450, 60: 0.0625},
    "cap": {0: 0.0575, 15: 0.0625, 30: 0.0650, 45: 0.0775, 60: 0.1100},
}
#: The step of the paper's intensity schedule (its Table 1 entries are multiples of it).
PAPER_STEP = 0.0025
#: Section 3.2.1: the simulated energy at I = 0.5 against the analytic cylinder's, relative gap.
PAPER_ENERGY_GAP = 0.081
#: The radius of curvature of the paper's spherical cap and cylindrical shell.
PAPER_RADIUS = 10.025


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


def machine_line(m: dict | str) -> str:
    """The machine in one sentence, for a docs page (an older results file's string as it is,
    its flat dict of versions too)."""
    if isinstance(m, str):
        return m
    v = m.get("versions") or m
    libs = [f"{name} {v[key]}" for name, key in (("numpy", "numpy"), ("scipy", "scipy"), ("numba", "numba"),
                                                 ("MKL", "mkl"), ("pypardiso", "pypardiso")) if v.get(key)]
    return (f"{m.get('cpu', '?')}, {m.get('cores', m.get('nproc', '?'))} cores ({m.get('platform', '?')}), "
            f"Python {m.get('python', '?')}" + "".join(f", {x}" for x in libs))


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


def script_command(argv: list[str]) -> str:
    """``argv`` (a script and its arguments) as the command that runs it from the repository
    root: ``python -m studies.table1 ARGS`` for a module of the repository, else
    ``python ARGS``."""
    script = Path(argv[0]) if argv else None
    if script is not None and script.suffix == ".py":
        try:
            module = (script if script.is_absolute() else ROOT / script).resolve().relative_to(ROOT)
        except ValueError:
            pass
        else:
            return shown(["python", "-m", ".".join(module.with_suffix("").parts), *argv[1:]])
    return shown(["python", *argv])


def record(benchmark: str, argv: list[str] | None = None) -> dict:
    """The header every results file starts with; ``argv`` (default ``sys.argv``) is the
    script and its arguments, recorded as run from the repository root."""
    argv = sys.argv if argv is None else argv
    return {"benchmark": benchmark, "command": script_command(list(argv)),
            "timestamp": time.strftime("%Y-%m-%dT%H:%M:%S"), "machine": machine_info(), "git": git_info(),
            "source_digest": source_digest(), "load_average_start": load_average()}


def summarize(samples: list[float]) -> dict:
    """Median, min, max and the samples (seconds)."""
    return {"median": statistics.median(samples), "min": min(samples), "max": max(samples),
            "samples": [round(s, 6) for s in samples]}


def save(path: Path, data: dict, *, measured: bool = True) -> None:
    """Write ``data`` to ``path`` atomically: an interrupted benchmark leaves the previous file,
    never half of one. ``measured``: it was just measured (sets ``load_average_end``); False for a
    file only re-analysed."""
    if measured:
        data["load_average_end"] = load_average()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=1, default=float) + "\n")
    tmp.replace(path)


# ------------------------------------------------------------------ running photoshell
def photoshell_command() -> list[str]:
    """``photoshell`` from this interpreter's environment (as a user runs it)."""
    exe = Path(sys.executable).parent / "photoshell"
    return [str(exe)] if exe.exists() else ["photoshell"]


def rel(path) -> str:
    """``path`` relative to the repository root when it lies inside it (else as it is)."""
    p = Path(path)
    if p.is_absolute():
        # as written first (a results folder may be a symbolic link to elsewhere), then resolved
        for q in (Path(os.path.abspath(p)), p.resolve()):
            try:
                return str(q.relative_to(ROOT))
            except ValueError:
                pass
    return str(path)


def shown(cmd: list) -> str:
    """A command as the docs show it: ``photoshell`` and ``python`` by name, paths relative to
    the repository."""
    out = []
    for c in map(str, cmd):
        name = Path(c).name
        if Path(c).is_absolute() and (name == "photoshell" or name.startswith("python")):
            c = "photoshell" if name == "photoshell" else "python"
        elif Path(c).is_absolute():
            c = rel(c)
        out.append(c)
    return shlex.join(out)


def photoshell(args, *, env=None, timeout=None, nice: int | None = None,
               stop_after: float | None = None) -> tuple[float, subprocess.CompletedProcess]:
    """``photoshell ARGS`` in a fresh process from the repository root (under ``nice -n NICE``
    when given): ``(wall seconds, the completed process)``, whatever its exit code. ``timeout``
    kills the process; ``stop_after`` (seconds) asks it to stop instead (SIGTERM: the run ends
    after the step it is in, its folder marked interrupted and resumable)."""
    cmd = (["nice", "-n", str(nice)] if nice else []) + photoshell_command() + [str(a) for a in args]
    t0 = time.perf_counter()
    if stop_after is None:
        p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=env, timeout=timeout)
        return time.perf_counter() - t0, p
    with subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                          env=env) as proc:
        try:
            out, err = proc.communicate(timeout=stop_after)
        except subprocess.TimeoutExpired:
            proc.terminate()
            out, err = proc.communicate(timeout=timeout)
    return time.perf_counter() - t0, subprocess.CompletedProcess(cmd, proc.returncode, out, err)


def run_args(case, out, sets=(), extra=("--overwrite",)) -> list[str]:
    """The arguments of ``photoshell run CASE -o OUT -q EXTRA --set S ...``."""
    return ["run", str(case), "-o", str(out), "-q", *extra, *[x for s in sets for x in ("--set", s)]]


def read_summary(folder) -> dict | None:
    """The summary of the run folder ``folder`` (:func:`photoshell_cli.output.reader.read_summary`),
    or None when it has none (or an unreadable one)."""
    from photoshell_cli.errors import OutputError
    from photoshell_cli.output.reader import read_summary as read

    try:
        return read(folder)
    except OutputError:
        return None


def complete_summary(folder, accept=None) -> dict | None:
    """The summary of ``folder`` if its run is complete (and ``accept(summary)`` holds)."""
    s = read_summary(folder)
    return s if s is not None and s.get("status") == "complete" and (accept is None or accept(s)) else None


def run_photoshell(case, out, sets=(), *, env=None, timeout=None, extra=()) -> tuple[float, dict]:
    """``photoshell run CASE -o OUT -q --overwrite --set ...`` in a fresh process; returns
    ``(wall seconds, summary)``. Raises RuntimeError with the last of stderr on failure."""
    args = run_args(case, out, sets, ("--overwrite", *extra))
    wall, p = photoshell(args, env=env, timeout=timeout)
    if p.returncode != 0:
        raise RuntimeError(f"{shown(['photoshell', *args])} failed ({p.returncode}):\n{p.stderr[-3000:]}")
    from photoshell_cli.output.reader import read_summary as read

    return wall, read(out)


def warm_up(case=FLAT_NORMAL) -> float:
    """A tiny run (``TINY_RUN_SET``), so that the run after it finds its kernels compiled; its seconds."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="photoshell_warm_") as tmp:
        return photoshell(run_args(case, tmp, TINY_RUN_SET))[0]


def run_member(case, folder, sets=(), *, reuse=(), accept=None, timeout=None, warm=False, nice=None):
    """One member of a series: reused when ``folder`` (or a folder of ``reuse``) holds a complete
    summary that ``accept`` takes, else run into ``folder`` (after a warm-up run when ``warm``).
    Returns ``(summary or None, the folder it is in, warm-up seconds or None)``; the summary is
    whatever the run left, complete or not."""
    for f in (folder, *reuse):
        s = complete_summary(f, accept)
        if s is not None:
            print(f"  reuse {rel(f)}", flush=True)
            return s, Path(f), None
    warm_s = warm_up() if warm else None
    wall, p = photoshell(run_args(case, folder, sets), timeout=timeout, nice=nice)
    print(f"  {Path(folder).name}: exit {p.returncode} in {wall:.0f} s"
          + (f" (warm-up {warm_s:.1f} s)" if warm_s is not None else ""), flush=True)
    if p.returncode != 0 and p.stderr.strip():
        print("   ", p.stderr.strip().splitlines()[-1], flush=True)
    return read_summary(folder), Path(folder), warm_s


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
def kv_table(rows, head=("item", "value")) -> str:
    """``rows`` of ``(label, value)`` as a two-column markdown table (a row whose value is None is
    left out; "" when none is left)."""
    rows = [(a, b) for a, b in rows if b is not None]
    return "\n".join([f"| {head[0]} | {head[1]} |", "|---|---|", *[f"| {a} | {b} |" for a, b in rows]]) if rows else ""


def splice(page: Path, name: str, text: str, source: str | None = None) -> None:
    """Put ``text`` between ``<!-- NAME:begin ... -->`` and ``<!-- NAME:end -->`` in ``page``
    (appended, with the markers, when the page has none); ``source`` names the script that
    generates the block."""
    by = f"generated by {source}; do not edit" if source else "generated; do not edit"
    begin, end = f"<!-- {name}:begin ({by}) -->", f"<!-- {name}:end -->"
    block = f"{begin}\n\n{text.strip()}\n\n{end}\n"
    page = Path(page)
    old = page.read_text() if page.exists() else ""
    i, j = old.find(f"<!-- {name}:begin"), old.find(end)
    if i >= 0 and j > i:
        new = old[:i] + block + old[j + len(end):].removeprefix("\n")
    else:
        new = old.rstrip() + ("\n\n" if old.strip() else "") + block
    page.parent.mkdir(parents=True, exist_ok=True)
    tmp = page.with_name(f".{page.name}.tmp")
    tmp.write_text(new)
    tmp.replace(page)


def g(x, digits=4) -> str:
    """A number for a table: ``digits`` significant digits, ``-`` for None or a non-finite one."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{digits}g}"


def sampled(n: int, every: int) -> list[int]:
    """Indices ``0, every, 2 every, ...`` of ``n`` points, and the last once."""
    step = max(1, every)
    return [*range(0, n, step), *([n - 1] if n and (n - 1) % step else [])]


def triangle_areas(X, T):
    """The areas (F,) of the triangles ``T`` (F, 3) over the vertices ``X`` (n, 3)."""
    import numpy as np

    return 0.5 * np.linalg.norm(np.cross(X[T[:, 1]] - X[T[:, 0]], X[T[:, 2]] - X[T[:, 0]]), axis=1)


def render_pictures(jobs) -> dict:
    """``photoshell ARGS -o PATH`` for each ``(name, ARGS, PATH)`` of ``jobs``: ``{name: (PATH,
    the command as the docs show it)}``; a picture that fails is said on a line and left out."""
    out = {}
    for name, args, path in jobs:
        _, p = photoshell([*args, "-o", path])
        if p.returncode == 0:
            out[name] = (path, shown(["photoshell", *args, "-o", path]))
        else:
            print(f"  {name}: exit {p.returncode}: {(p.stderr.strip().splitlines() or ['?'])[-1]}", flush=True)
    return out


def markdown_table(head, rows) -> list[str]:
    """``rows`` (sequences of cells, as long as ``head``) as the lines of a markdown table,
    none for no rows; a cell is ``str()`` of its value, ``None`` shown as ``—``, a ``|`` escaped."""
    rows = list(rows)
    if not rows:
        return []
    def cell(x):
        return "—" if x is None else str(x).replace("|", "\\|")
    out = ["| " + " | ".join(map(cell, head)) + " |", "|" + "---|" * len(head)]
    for r in rows:
        if len(r) != len(head):
            raise ValueError(f"a row of {len(r)} cells under a head of {len(head)}: {r!r}")
        out.append("| " + " | ".join(map(cell, r)) + " |")
    return out
