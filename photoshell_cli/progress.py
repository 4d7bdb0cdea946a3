"""A run's progress on stderr: a rich progress bar, one of ``run_case``'s reporters.

Used by ``photoshell run`` and ``sweep`` and by :func:`photoshell_cli.api.run` with
``quiet=False``; rich is imported only when a bar is made.
"""

from __future__ import annotations


class Progress:
    """A rich progress bar on stderr: step, time, intensity, Newton iterations."""

    def __init__(self):
        from rich.console import Console
        from rich.progress import BarColumn, Progress as RichProgress, TextColumn, TimeElapsedColumn

        self._bar = RichProgress(
            TextColumn("[bold]{task.description}"), BarColumn(),
            TextColumn("{task.fields[info]}"), TimeElapsedColumn(),
            console=Console(stderr=True), transient=False,
        )
        self._task = None

    def start(self, schedule, resume_time=None):
        self._t0 = schedule.start
        total = max(schedule.end - schedule.start, 1e-300)
        self._bar.start()
        self._task = self._bar.add_task("compiling / step 0", total=total,
                                        completed=(resume_time or schedule.start) - schedule.start,
                                        info="")

    def step(self, entry):
        """``entry``: the step's summary.json entry."""
        self._bar.update(
            self._task, completed=entry["time"] - self._t0, description=f"step {entry['index']}",
            info=f"t={entry['time']:.4g} I={entry['intensity']:.4g} newton={entry['newton_iterations']}"
                 + ("" if entry["stable"] in (None, True) else " unstable"),
        )

    def event(self, text):
        self._bar.console.print(f"[bold]{text}[/bold]")

    def stop(self):
        self._bar.stop()
