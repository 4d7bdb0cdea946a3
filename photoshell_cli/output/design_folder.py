"""A design's output folder, written: checked, locked, its design.json, its shape targets, its
iterates' series and the designed case (the layout is :mod:`.layout`'s).

Every file goes through the atomic replacement of :mod:`.files`: design.json is rewritten
after every iteration with ``status`` "running", and is marked "complete", "interrupted" or
"failed" when the design ends; the targets are written once, before the first iteration, and
the designed case and its two arrays once, at the end, each whole or not at all.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import OutputError
from .files import atomic_write_text, replacing, writable_folder
from .layout import (DESIGN, DESIGNED_CASE, DESIGNED_DIRECTOR, DESIGNED_MASK, ITERATES, TARGETS, FolderLock,
                     target_key)
from .summary import write_json_atomic


class DesignFolder:
    """The output folder of one design, opened for writing (module doc)."""

    def __init__(self, directory, *, overwrite: bool):
        self.dir = writable_folder(directory)
        existing = (self.dir / DESIGN).exists() or (self.dir / f"{ITERATES}.xdmf").exists()
        if existing and not overwrite:
            raise OutputError(f"{self.dir}: holds a previous design; pass --overwrite to replace it")
        self.lock = FolderLock(self.dir, "another design or run is writing this folder").acquire()
        for name in (DESIGN, TARGETS, DESIGNED_CASE, DESIGNED_DIRECTOR, DESIGNED_MASK):   # a previous design's
            (self.dir / name).unlink(missing_ok=True)

    def release(self) -> None:
        self.lock.release()

    def series(self, triangles):
        """The iterates' time series (new); this folder's lock covers it."""
        from .xdmf import XdmfTimeSeries

        return XdmfTimeSeries(self.dir, triangles, mode="w", name=ITERATES, lock=False)

    def write_design(self, record: dict) -> None:
        write_json_atomic(self.dir / DESIGN, record)

    def write_targets(self, targets: dict[int, np.ndarray]) -> None:
        """``targets.npz``: the target positions ``x*`` of each shape term (term index ->
        ``(N, 3)``, in the model's units like the iterates' points), so that a reader compares
        an iterate with what the design aimed at without resolving the target again (a run
        folder or a mesh file may have changed since). Nothing is written without a target."""
        if not targets:
            return
        with replacing(self.dir / TARGETS) as tmp:
            np.savez(tmp, **{target_key(i): np.asarray(x, np.float64) for i, x in targets.items()})

    def write_designed_case(self, case: dict, director: np.ndarray | None, mask: np.ndarray | None) -> Path:
        """``designed_case.toml`` (``case``, a resolved case's tables, naming the arrays as
        ``director.file`` and ``light.mask`` relative to itself) and the arrays; returns its path."""
        import tomli_w

        for name, array in ((DESIGNED_DIRECTOR, director), (DESIGNED_MASK, mask)):
            if array is not None:
                with replacing(self.dir / name) as tmp:
                    np.save(tmp, np.asarray(array, float))
        path = self.dir / DESIGNED_CASE
        atomic_write_text(path, "# The best design of a photoshell design (design.json); run it with photoshell run.\n"
                          + tomli_w.dumps(case))
        return path
