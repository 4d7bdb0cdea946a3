"""Atomic, strictly finite JSON files (``summary.json`` and friends).

``write_json_atomic`` converts numpy scalars and arrays, tuples and ``pathlib``
paths to plain Python, refuses NaN and Infinity (JSON has no such numbers;
Python would write the invalid tokens ``NaN``/``Infinity``), and replaces the
file atomically: a reader sees either the old complete file or the new
complete file, never a partial one.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path, PurePath
from typing import Any

import numpy as np

from photoshell_cli.errors import OutputError

from .files import atomic_write_text

__all__ = ["write_json_atomic", "find_nonfinite", "to_jsonable"]

_MAX_LISTED = 5


def _join(path: str, key: Any) -> str:
    if isinstance(key, int) and not isinstance(key, bool):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else str(key)


def _shown(path: str) -> str:
    return path if path else "(the top-level value)"


def to_jsonable(obj: Any, _path: str = "", _where: str = "") -> Any:
    """Return ``obj`` with numpy scalars/arrays, tuples and paths turned into JSON types.

    Raises :class:`OutputError` (naming the key path) for values JSON cannot
    hold, such as complex numbers, arbitrary objects or non-string keys.
    """
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind in "biuf":
            return obj.tolist()
        obj = obj.tolist()
        if not isinstance(obj, list):  # 0-d array of another kind
            return to_jsonable(obj, _path, _where)
    if isinstance(obj, (np.bool_, np.integer, np.floating)):
        return obj.item()
    if isinstance(obj, np.str_):
        return str(obj)
    if isinstance(obj, PurePath):
        return str(obj)
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            if isinstance(k, (np.integer, np.str_)):
                k = k.item()
            if isinstance(k, int) and not isinstance(k, bool):
                k = str(k)
            if not isinstance(k, str):
                raise OutputError(f"{_where}{_shown(_path)}: dictionary key {k!r} is not a string")
            out[k] = to_jsonable(v, _join(_path, k), _where)
        return out
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v, _join(_path, i), _where) for i, v in enumerate(obj)]
    raise OutputError(
        f"{_where}{_shown(_path)}: value of type {type(obj).__name__} cannot be stored in JSON"
    )


def _walk_nonfinite(obj: Any, path: str, found: list[str]) -> None:
    if isinstance(obj, bool) or obj is None or isinstance(obj, str):
        return
    if isinstance(obj, float):
        if not math.isfinite(obj):
            found.append(path)
    elif isinstance(obj, dict):
        for k, v in obj.items():
            _walk_nonfinite(v, _join(path, k), found)
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            _walk_nonfinite(v, _join(path, i), found)


def find_nonfinite(obj: Any) -> list[str]:
    """Key paths of every NaN or +-Inf in ``obj``, e.g. ``["steps[3].energy"]``.

    Dictionary keys are joined with ``.``, list (and array) indices are
    written ``[i]``; the top-level value itself is ``""``.
    """
    found: list[str] = []
    _walk_nonfinite(to_jsonable(obj), "", found)
    return found


def write_json_atomic(path: str | os.PathLike[str], obj: Any) -> None:
    """Write ``obj`` as indented JSON to ``path`` atomically (temp file, fsync, rename).

    Raises :class:`OutputError` naming the file and the key path if ``obj``
    holds a NaN, an Infinity or a value JSON cannot represent; the existing
    file, if any, is then left untouched.
    """
    path = Path(path)
    where = f"{path}: "
    data = to_jsonable(obj, "", where)
    try:
        text = json.dumps(data, indent=2, allow_nan=False)
    except ValueError as exc:
        bad = []
        _walk_nonfinite(data, "", bad)
        if not bad:
            raise OutputError(f"{where}cannot serialise to JSON: {exc}") from exc
        listed = ", ".join(_shown(p) for p in bad[:_MAX_LISTED])
        more = f" and {len(bad) - _MAX_LISTED} more" if len(bad) > _MAX_LISTED else ""
        raise OutputError(
            f"{where}refusing to write NaN or Infinity (JSON has no such numbers) at {listed}{more}"
        ) from None
    if not path.parent.is_dir():
        raise OutputError(f"{where}cannot write: the folder {path.parent} does not exist")
    try:
        atomic_write_text(path, text + "\n")
    except OSError as exc:
        raise OutputError(f"{where}cannot write: {exc}") from exc
