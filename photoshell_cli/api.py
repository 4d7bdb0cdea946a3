"""The Python API: load a case, run it, read the result, sweep (docs/guide/api.md).

>>> from photoshell_cli import api
>>> case = api.load_case("cases/flat_normal.toml", {"mesh.nodes": 3000})  # doctest: +SKIP
>>> run = api.run(case, "results/quick", on_step=lambda step: print(step["intensity"]))  # doctest: +SKIP
>>> run.series("intensity"), run.series("rim_height"), run.positions().shape  # doctest: +SKIP

* :func:`load_case`: a case file (TOML) or a dict of its tables, with overrides as
  ``--set`` takes them, validated as ``photoshell run`` validates a file;
* :func:`run`: what ``photoshell run`` does, with a callback per completed step;
  returns the reader of the finished run;
* :func:`read`: the reader (:class:`~photoshell_cli.output.reader.Run`) of a run folder:
  its steps as numpy arrays, its fields, its state;
* :func:`sweep`: what ``photoshell sweep`` does, over a sweep file or a case and
  parameters given as a dict; returns every member's result and reader;
* :func:`design`: what ``photoshell design`` does with a design file; returns its
  design.json record.

The CLI's commands are a layer over these functions. Errors are the CLI's: a
:class:`~photoshell_cli.errors.CaseError` (a bad case, key or value),
:class:`~photoshell_cli.errors.MeshError`, :class:`~photoshell_cli.errors.ConvergenceError`
(the run failed; its folder holds the steps before) or
:class:`~photoshell_cli.errors.OutputError`, each with the one-line message the CLI
prints. Importing this module is cheap: numba and scipy are imported when a case runs.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .case.load import DICT_SOURCE, Case, load_case_data, override_texts
from .case.load import load_case as _load_case_file
from .errors import CaseError, OutputError
from .output.layout import COMPLETE, INTERRUPTED
from .output.reader import Run

__all__ = ["load_case", "run", "read", "sweep", "run_members", "design", "SweepResult", "Case", "Run"]

#: What :func:`load_case` takes as a case: a file's path, a dict of tables, or a loaded case.
CaseLike = str | os.PathLike | Mapping | Case
#: Overrides as ``--set`` texts (``"mesh.nodes=300"``) or a mapping ``{"mesh.nodes": 300}``.
Overrides = Iterable[str] | Mapping[str, Any]


def load_case(case: CaseLike, overrides: Overrides = (), *, source: str | None = None) -> Case:
    """A validated, resolved case (every default filled in) from a TOML file, a dict of its
    tables (what ``tomllib.load`` makes of a file; ``source``, default ``"<dict>"``, names it
    in errors) or a loaded :class:`Case`, with ``overrides`` applied as ``--set`` applies
    them. A bad key or value is a :class:`CaseError` naming the file (or ``<dict>``, or
    ``--set``), the key and the value."""
    texts = override_texts(overrides)
    if isinstance(case, Case):
        return load_case_data(case.data, texts, source=source or case.source) if texts else case
    if isinstance(case, Mapping):
        return load_case_data(case, texts, source=source or DICT_SOURCE)
    if isinstance(case, (str, os.PathLike)):
        return _load_case_file(case, texts)
    raise CaseError(f"expected a case file's path, a dict of its tables or a Case, got {type(case).__name__}")


class _Callback:
    """A reporter of :func:`photoshell_cli.run.run_case` that hands each step's summary entry
    to ``on_step`` (a copy: the summary's own stays as written) and forwards every call to
    a progress display; ``on_step`` returning True asks the run to stop."""

    def __init__(self, on_step, display=None):
        self.on_step, self.display, self.stop_asked = on_step, display, False

    def start(self, schedule, resume_time=None):
        if self.display is not None:
            self.display.start(schedule, resume_time=resume_time)

    def step(self, entry):
        if self.display is not None:
            self.display.step(entry)
        if self.on_step is not None and self.on_step(copy.deepcopy(entry)) is True:
            self.stop_asked = True

    def event(self, text):
        if self.display is not None:
            self.display.event(text)

    def stop(self):
        if self.display is not None:
            self.display.stop()


def output_folder(case: Case, output: str | os.PathLike | None) -> Path:
    """Where :func:`run` writes: ``output``, else the case's ``output.directory`` (default
    ``results/<case file name>``, which a case given as a dict has not)."""
    if output is not None:
        return Path(output)
    if case.file is None and not case.data["output"]["directory"]:
        raise CaseError("a case given as a dict has no file to name its folder after; give output "
                        "(or output.directory)", file=case.source, key="output.directory")
    return case.output_directory()


def run(case: CaseLike, output: str | os.PathLike | None = None, *, overrides: Overrides = (),
        overwrite: bool = False, resume: bool = False,
        on_step: Callable[[dict], Any] | None = None, quiet: bool = True) -> Run:
    """Run a case (anything :func:`load_case` takes, with ``overrides``) into the folder
    ``output`` and return its reader, as ``photoshell run`` does.

    ``output`` defaults to the case's ``output.directory`` (``results/<case file name>``);
    an existing result is refused unless ``overwrite`` (start again) or ``resume``
    (continue it from its last completed step). ``on_step(entry)`` is called after each
    completed step, once it is written, with its ``summary.json`` entry (a dict: ``index``,
    ``time``, ``intensity``, ``rim_height``, ... docs/guide/output.md); returning True stops
    the run there (status ``interrupted``, resumable), as Ctrl-C does. ``quiet=False``
    shows ``photoshell run``'s progress bar on stderr.

    A run that stops early (Ctrl-C, ``on_step``) returns its reader too: check
    ``.status``. A run that fails raises (a :class:`~photoshell_cli.errors.ConvergenceError`
    when Newton gave up); its folder keeps the steps before, ``read(output)`` reads them.
    """
    from .progress import Progress
    from .run import run_case

    if overwrite and resume:
        raise OutputError("overwrite and resume exclude each other")
    loaded = load_case(case, overrides)
    folder = output_folder(loaded, output)
    reporter = _Callback(on_step, None if quiet else Progress())
    run_case(loaded, folder, overwrite=overwrite, resume=resume, reporter=reporter,
             should_stop=lambda: reporter.stop_asked)
    return Run(folder)


def read(folder: str | os.PathLike) -> Run:
    """The reader of the run folder ``folder`` (:class:`~photoshell_cli.output.reader.Run`)."""
    return Run(folder)


# ------------------------------------------------------------------ sweeps
@dataclass(frozen=True)
class SweepResult:
    """What :func:`sweep` did: the expanded sweep, each selected member's result (status,
    action, reason, wall time) and the collected table (``collected.csv``'s rows)."""

    sweep: Any  #: the :class:`~photoshell_cli.sweep.spec.Sweep`: members, parameters, folder
    results: tuple  #: one :class:`~photoshell_cli.sweep.member.MemberResult` per member run
    table: tuple  #: one dict per member of the sweep, the columns of collected.csv

    def runs(self) -> list[tuple[Any, Run]]:
        """``(member, reader)`` of every complete member, in index order; ``member.values``
        holds its parameters' values."""
        complete = {r.index for r in self.results if r.status == COMPLETE}
        return [(m, Run(m.directory)) for m in self.sweep.members if m.index in complete]


def run_members(sweep, members: Sequence, *, jobs: int = 1, scheduler: str | None = None,
                overwrite: bool = False, on_result: Callable | None = None,
                log: Callable[[str], None] | None = None,
                reporter: Callable | None = None) -> list:
    """Run ``members`` of ``sweep`` as ``photoshell sweep`` does: complete ones skipped (unless
    ``overwrite``), the others serially in this process, in ``jobs`` local processes, or on
    the Dask ``scheduler``. ``on_result(result, done, total)`` follows each member,
    ``log(line)`` the sweep; ``reporter(task)`` makes a serial member's progress display.
    Returns the members' :class:`~photoshell_cli.sweep.member.MemberResult` s in order."""
    from .sweep import executors
    from .sweep.member import MemberTask, prior_state, skipped_result

    log = log or (lambda text: None)
    tasks, results = [], {}
    for m in members:  # complete members are skipped here, without a worker
        task = MemberTask.of(m, overwrite)
        if not overwrite and prior_state(Path(m.directory), m.case) == COMPLETE:
            results[m.index] = skipped_result(task)
        else:
            tasks.append(task)
    total, done = len(members), [len(results)]

    def counted(res) -> None:
        done[0] += 1
        if on_result is not None:
            on_result(res, done[0], total)

    log(f"{sweep.source}: {total} of {len(sweep)} members, {len(results)} complete before, "
        f"{len(tasks)} to run -> {sweep.directory}")
    if tasks:
        if scheduler:
            ran = executors.run_dask(tasks, scheduler, jobs, counted, log)
        elif jobs > 1 and len(tasks) > 1:
            ran = executors.run_local(tasks, min(jobs, len(tasks)), counted, log)
        else:
            ran = executors.run_serial(tasks, counted, reporter, log)
        results.update((r.index, r) for r in ran)
    return [results[m.index] for m in members]


def sweep(spec: CaseLike, parameters: Mapping[str, Any] | None = None, *, overrides: Overrides = (),
          mode: str | None = None, output: str | os.PathLike | None = None, jobs: int = 1,
          overwrite: bool = False, quiet: bool = True,
          on_result: Callable[[Any], Any] | None = None) -> SweepResult:
    """Run a sweep as ``photoshell sweep`` does and collect it.

    ``spec`` is a sweep file (TOML with a ``base`` key, docs/guide/sweeps.md), or, with
    ``parameters``, a case (a file, a dict, a :class:`Case`) whose ``parameters`` vary: a
    mapping of case keys (``[*]`` for every entry of an array) to the members' values,
    ``{"light.keyframes[*].psi": [0, 15, 30]}``. ``mode`` is ``"product"`` (every
    combination; a case's default) or ``"zip"`` (the k-th value of each; forced on a sweep
    file). ``overrides`` apply to every member; ``output`` is the sweep's folder (a
    member's folder is a subfolder of it; the sweep of a dict or a :class:`Case` needs one). ``jobs`` > 1 runs
    members in local processes. Complete members are skipped unless ``overwrite``,
    interrupted ones resumed. ``on_result(result)`` follows each member that ran;
    ``quiet=False`` shows progress. Once every member has finished, ``collected.csv``,
    ``.json`` (and ``.png``) are written, as the CLI writes them.
    """
    from .sweep.collect import collect, write_collected
    from .sweep.member import NOT_RUN
    from .sweep.spec import load_sweep, sweep_of_case

    if mode not in (None, "product", "zip"):
        named = str(spec) if isinstance(spec, (str, os.PathLike)) else getattr(spec, "source", DICT_SOURCE)
        raise CaseError(f"must be 'product' or 'zip', got {mode!r}", file=named, key="mode")
    if parameters is None:
        if not isinstance(spec, (str, os.PathLike)):
            raise CaseError("a sweep of a case given as a dict (or a Case) needs its parameters",
                            key="parameters")
        sw = load_sweep(spec, sets=override_texts(overrides), zip_mode=mode == "zip", directory=output)
    elif isinstance(spec, Case):
        sw = sweep_of_case(spec.data, parameters, sets=overrides, mode=mode or "product",
                           directory=output, source=spec.source)
    else:
        sw = sweep_of_case(spec, parameters, sets=overrides, mode=mode or "product", directory=output)
    display = None
    if not quiet:
        from .progress import Progress

        def display(task):
            return Progress()

    def log(text: str) -> None:
        if not quiet:
            import sys

            print(text, file=sys.stderr)

    results = run_members(sw, list(sw.members), jobs=jobs, overwrite=overwrite, log=log, reporter=display,
                          on_result=None if on_result is None else (lambda res, done, total: on_result(res)))
    table = collect(sw)
    if not any(r.status in (INTERRUPTED, NOT_RUN) for r in results):
        write_collected(sw, table)
    return SweepResult(sw, tuple(results), tuple(table))


# ------------------------------------------------------------------ designs
def design(spec: str | os.PathLike, output: str | os.PathLike | None = None, *, overrides: Overrides = (),
           overwrite: bool = False, log: Callable[[str], Any] | None = None,
           should_stop: Callable[[], bool] | None = None) -> dict:
    """Run the design file ``spec`` (docs/guide/design.md) into the folder ``output`` (default:
    its ``design.directory``, else ``results/<design file name>``), as ``photoshell design``
    does; returns the record written to ``design.json`` (status, stop reason, every
    iteration's objective, parts, gradient norm and cost, the bifurcations crossed, the
    best iteration).

    ``overrides`` apply to the base case after the file's ``design.set``. An existing design
    in ``output`` is refused unless ``overwrite``. ``log(line)`` gets a progress line per
    iteration; ``should_stop()`` returning True ends the design there (status interrupted,
    no designed case), as Ctrl-C does."""
    from .design.driver import run_design
    from .design.spec import load_design

    loaded = load_design(spec, override_texts(overrides))
    folder = Path(output) if output is not None else loaded.output_directory()
    return run_design(loaded, folder, overwrite=overwrite, log=log, should_stop=should_stop)
