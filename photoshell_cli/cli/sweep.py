"""``photoshell sweep SWEEP.toml [-o OUTDIR] [--jobs N] [--list] [--index K] [--shard i/n]
[--scheduler ADDRESS] [--set key=value ...] [--param key=v1,v2,...] [--zip] [--collect]``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ._common import QuietOpt, SetOpt, error_boundary

SweepArg = Annotated[Path, typer.Argument(
    help="A sweep file (TOML with a 'base' key, see docs/guide/sweeps.md), or a case file with --param.",
    show_default=False)]


def _members(n: int) -> str:
    return f"{n} member" if n == 1 else f"{n} members"


def _seconds(v) -> str:
    return "" if v is None else f"{v:.1f}"


def _print_table(title: str, rows: list[tuple], headers: tuple[str, ...]) -> None:
    """A title line and a rich table on stdout (at least 120 columns wide when stdout is
    not a terminal). Cells are plain text, never rich markup."""
    from rich.console import Console
    from rich.table import Table
    from rich.text import Text

    console = Console()
    if not console.is_terminal:
        console = Console(width=max(console.width, 120))
    console.print(Text(title), soft_wrap=True)
    table = Table(show_edge=False, pad_edge=False)
    for h in headers:
        table.add_column(Text(h), justify="right" if h in _RIGHT else "left",
                         no_wrap=h == "folder", overflow="fold")
    for row in rows:
        table.add_row(*[Text(str(c)) for c in row])
    console.print(table)


_RIGHT = ("index", "wall time (s)", "first step (s)", "last I", "k1", "k2", "critical I")


@error_boundary
def sweep_command(
    sweep_file: SweepArg,
    output: Annotated[Path | None, typer.Option(
        "--output", "-o", help="The sweep's folder; each member writes into a subfolder "
        "(default: the sweep file's directory key, or results/<sweep file name>).",
        show_default=False)] = None,
    jobs: Annotated[int, typer.Option(
        "--jobs", "-j", help="Members run at once: local worker processes, or the workers "
        "of --scheduler local / slurm / pbs.", min=1)] = 1,
    list_: Annotated[bool, typer.Option("--list", help="Print the members (index, folder, "
                                        "varied values, status) and exit.")] = False,
    index: Annotated[list[int] | None, typer.Option(
        "--index", help="Run only member K (repeatable); e.g. --index $SLURM_ARRAY_TASK_ID.",
        metavar="K", show_default=False)] = None,
    shard: Annotated[str | None, typer.Option(
        "--shard", help="Run shard i of n: the members with index % n == i (i from 0).",
        metavar="i/n", show_default=False)] = None,
    scheduler: Annotated[str | None, typer.Option(
        "--scheduler", help="Run the members as Dask tasks: a scheduler address "
        "(tcp://host:8786) or scheduler file (.json), 'local' (a LocalCluster of --jobs "
        "processes), or slurm / pbs / sge / lsf (dask-jobqueue).", metavar="ADDRESS",
        show_default=False)] = None,
    set_: SetOpt = None,
    param: Annotated[list[str] | None, typer.Option(
        "--param", help="Vary a key: --param 'light.keyframes[*].psi=0,15,30' (repeatable; "
        "several give their product).", metavar="KEY=V1,V2,...", show_default=False)] = None,
    zip_: Annotated[bool, typer.Option("--zip", help="Pair the parameters' values (the k-th "
                                       "of each) instead of taking their product.")] = False,
    collect: Annotated[bool, typer.Option("--collect", help="Run nothing: gather the members' "
                                          "summaries into OUTDIR/collected.csv, .json, .png.")] = False,
    curve: Annotated[Path | None, typer.Option(
        "--curve", "--hopf", help="With --collect: a run folder whose summary holds a hopf_curve or "
        "fold_curve record (stability.follow); draw it over the members' limit cycles in "
        "OUTDIR/collected_oscillation.png.", metavar="RUN", show_default=False)] = None,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Run the selected members "
                                            "again from the start, complete or not.")] = False,
    quiet: QuietOpt = False,
):
    """Run a parameter sweep: a base case expanded into members, each in its own folder.

    Members already complete are skipped and interrupted ones resumed, so the
    same command (or array job) can be submitted again. See docs/guide/sweeps.md."""
    from ..errors import CaseError
    from ..sweep.spec import load_sweep, parse_shard, select

    if index and shard:
        raise CaseError("--index and --shard exclude each other", key="--shard")
    if curve is not None and not collect:
        raise CaseError("draws over collected members: it needs --collect", key="--curve")
    if collect and (index or shard or scheduler or overwrite or jobs != 1):
        raise CaseError("runs nothing: it takes no --index, --shard, --jobs, --scheduler or "
                        "--overwrite", key="--collect")
    shard_of = parse_shard(shard) if shard else None
    sweep = load_sweep(sweep_file, sets=list(set_ or []), params=list(param or []),
                       zip_mode=zip_, directory=output)
    members = select(sweep, index, shard_of)
    if list_:
        _list(sweep, members, shard_of)
        return
    if collect:
        _collect(sweep, curve)
        return
    _run(sweep, members, jobs=jobs, scheduler=scheduler, overwrite=overwrite, quiet=quiet,
         whole=not (index or shard))


def _list(sweep, members, shard_of) -> None:
    from ..output.layout import COMPLETE
    from ..sweep.collect import member_row
    from ..sweep.member import NOT_RUN, prior_state

    keys = [p.key for p in sweep.parameters]
    rows = []
    for m in members:
        row = member_row(m, sweep)
        status = "" if row["status"] == NOT_RUN else row["status"]
        if status == COMPLETE and prior_state(Path(m.directory), m.case) == "other":
            status = "complete (another case)"
        rows.append((m.index, m.folder, *[row[k] for k in keys], status))
    what = f"shard {shard_of[0]} of {shard_of[1]} (index % {shard_of[1]} == {shard_of[0]}): " \
        if shard_of else ""
    title = (f"{sweep.source}: {what}{len(members)} of {len(sweep)} members ({sweep.mode}) "
             f"in {sweep.directory}")
    _print_table(title, rows, ("index", "folder", *keys, "status"))


def _collect(sweep, curve=None) -> None:
    from ..sweep.collect import collect, write_collected

    rows = collect(sweep)
    written = write_collected(sweep, rows, curve)

    def fmt(v):
        return "" if v is None else f"{v:.5g}"

    table = [(r["index"], r["folder"], r["status"], _seconds(r["wall_time"]),
              fmt(r["final_intensity"]), fmt(r["final_mean_principal_curvature_1"]),
              fmt(r["final_mean_principal_curvature_2"]), fmt(r["bifurcation_intensity"]))
             for r in rows]
    _print_table(f"{sweep.source}: {_members(len(rows))}", table, (
        "index", "folder", "status", "wall time (s)", "last I", "k1", "k2", "critical I"))
    typer.echo("collected: " + ", ".join(str(p) for p in written.values()), err=True)


def _run(sweep, members, *, jobs, scheduler, overwrite, quiet, whole) -> None:
    from .. import api
    from ..output.layout import FAILED, INTERRUPTED
    from ..sweep.member import NOT_RUN

    def log(text: str) -> None:
        if not quiet:
            typer.echo(text, err=True)

    def on_result(res, done, total) -> None:
        if res.status == FAILED:
            typer.echo(f"photoshell: member {res.index} {res.folder} failed: {res.reason}", err=True)
        elif res.status == INTERRUPTED and res.reason:
            typer.echo(f"photoshell: member {res.index} {res.folder} interrupted: {res.reason}", err=True)
        elif res.status == NOT_RUN:
            log(f"[{done}/{total}] member {res.index} {res.folder}: not run")
        else:
            log(f"[{done}/{total}] member {res.index} {res.folder}: {res.status}"
                f" ({res.action}, {_seconds(res.wall_time)} s)")

    factory = None
    if not quiet:
        from ..progress import Progress

        def factory(task):
            return Progress()

    ordered = api.run_members(sweep, members, jobs=jobs, scheduler=scheduler, overwrite=overwrite,
                              on_result=on_result, log=log, reporter=factory)
    rows = [(r.index, r.folder, r.status, r.action, _seconds(r.wall_time),
             _seconds(r.time_to_first_step)) for r in ordered]
    _print_table(f"{sweep.source}: {_members(len(ordered))} in {sweep.directory}", rows,
                 ("index", "folder", "status", "action", "wall time (s)", "first step (s)"))
    stopped = [r for r in ordered if r.status in (INTERRUPTED, NOT_RUN)]
    failed = [r for r in ordered if r.status == FAILED]
    if whole and not stopped:
        from ..sweep.collect import collect, write_collected

        written = write_collected(sweep, collect(sweep))
        log("collected: " + ", ".join(str(p) for p in written.values()))
    if failed:
        typer.echo(f"photoshell: error: {len(failed)} of {len(ordered)} members failed "
                   f"(index {', '.join(str(r.index) for r in failed)})", err=True)
    if stopped:
        typer.echo(f"photoshell: sweep stopped: {_members(len(stopped))} interrupted or not run; "
                   "run the same command again to continue", err=True)
        raise typer.Exit(130)
    if failed:
        raise typer.Exit(1)
