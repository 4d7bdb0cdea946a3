"""Load a case file: read the TOML, apply ``--set`` overrides, validate, resolve.

The result is a :class:`Case` whose ``data`` is the *resolved* case: a plain
nested dict of builtins (``tomli_w`` can dump it) holding every default,
``mesh.file`` absolute (or ``""``), ``director.file`` and ``light.mask`` absolute (when given) and
``light.max_step`` as a number.

Bad input of any kind raises :class:`~photoshell_cli.errors.CaseError` with a
one-line message ``<file>: <dotted.key>: <what is wrong>, got <value>``.
"""

from __future__ import annotations

import copy
import difflib
import json
import math
import os
import re
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from photoshell_cli.errors import CaseError

from . import schema
from .schema import ABSENT, REQUIRED, Full, Key, toml_inline

OVERRIDE_SOURCE = "--set"
#: The ``source`` of a case given as a dict (:func:`load_case_data`): no file.
DICT_SOURCE = "<dict>"

_Path = tuple  # a key path: names (str) and list indices (int)
_MISSING = object()


class _Invalid(Exception):
    """Internal: a validation failure at ``path``; turned into a CaseError by the caller."""

    def __init__(self, message: str, path: _Path):
        super().__init__(message)
        self.message = message
        self.path = path


# --------------------------------------------------------------- formatting

_BARE = re.compile(r"[A-Za-z0-9_-]+")


def format_key(path: Iterable) -> str:
    """``("light", "keyframes", 2, "psi")`` -> ``"light.keyframes[2].psi"``."""
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            name = part if _BARE.fullmatch(part) else json.dumps(part)
            out += ("." if out else "") + name
    return out


def format_value(v: Any, limit: int = 60) -> str:
    """A short one-line rendering of a (user-supplied) value for messages."""
    s = _fmt(v, 0)
    return s if len(s) <= limit else s[: limit - 3] + "..."


def _fmt(v: Any, depth: int) -> str:
    if isinstance(v, (bool, float)):
        return toml_inline(v)
    if isinstance(v, str):
        return repr(v[:80])
    if isinstance(v, int):
        return str(v) if abs(v) < 10**30 else f"{float(v):g}"
    if v is None:
        return "nothing"
    if depth > 3:
        return "..."
    if isinstance(v, dict):
        items = [f"{format_key([str(k)])} = {_fmt(x, depth + 1)}" for k, x in list(v.items())[:6]]
        return "{" + ", ".join(items + (["..."] if len(v) > 6 else [])) + "}"
    if isinstance(v, (list, tuple)):
        items = [_fmt(x, depth + 1) for x in v[:6]]
        return "[" + ", ".join(items + (["..."] if len(v) > 6 else [])) + "]"
    return str(v).replace("\n", " ")  # dates and times from TOML


# --------------------------------------------------------------- suggestions


def _parent(key: str) -> str:
    return re.sub(r"(\.[^.\[]*|\[\d+\])$", "", key) if ("." in key or "[" in key) else ""


def _leaf(key: str) -> str:
    return re.split(r"[.\]]", key)[-1]


def suggest(bad: str, candidates: Iterable[str]) -> str | None:
    """The valid dotted key ``bad`` most likely meant, or None.

    In order: a key of the same name in another table (when several tables
    have one, all of them: ``'solver.tolerance' or 'stability.tolerance'``), a
    close match among the keys of the same table, a close match among all keys.
    The result is quoted, ready for "did you mean ...?".
    """
    candidates = list(dict.fromkeys(
        c for c in candidates if c != bad and not bad.startswith((c + ".", c + "["))))
    parent, leaf = _parent(bad), _leaf(bad)
    siblings = [c for c in candidates if _parent(c) == parent]
    elsewhere = [c for c in candidates if _parent(c) != parent]
    same_name = [c for c in elsewhere if _leaf(c) == leaf]
    if same_name:
        return " or ".join(repr(c) for c in sorted(same_name))
    by_leaf = {_leaf(c): c for c in siblings}
    close = difflib.get_close_matches(leaf, list(by_leaf), n=1, cutoff=0.6)
    if close:
        return repr(by_leaf[close[0]])
    close = difflib.get_close_matches(bad, elsewhere, n=1, cutoff=0.7)
    return repr(close[0]) if close else None


def _unknown(path: _Path, allowed: Iterable[str]) -> _Invalid:
    """An unknown key at ``path``; ``allowed`` are the names valid in its table."""
    allowed = list(allowed)
    bad = format_key(path)
    if bad in schema.RENAMED:
        return _Invalid(f"renamed to {schema.RENAMED[bad]}; see CHANGELOG.md", path)
    siblings = [format_key((*path[:-1], name)) for name in allowed]
    guess = suggest(bad, siblings + schema.dotted_keys())
    if guess:
        return _Invalid(f"unknown key; did you mean {guess}?", path)
    return _Invalid(f"unknown key; allowed here: {', '.join(allowed) or 'nothing'}", path)


# ----------------------------------------------------------------- converters


def _number(v: Any, path: _Path) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _Invalid(f"expected a number, got {format_value(v)}", path)
    try:
        x = float(v)
    except OverflowError:
        raise _Invalid(f"must be a finite number, got {format_value(v)}", path) from None
    if not math.isfinite(x):
        raise _Invalid(f"must be a finite number, got {format_value(v)}", path)
    return x


def _integer(v: Any, path: _Path) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _Invalid(f"expected an integer, got {format_value(v)}", path)
    if isinstance(v, float):
        if not (math.isfinite(v) and v.is_integer()):
            raise _Invalid(f"expected an integer, got {format_value(v)}", path)
        v = int(v)
    if not -(2**63) <= v < 2**63:
        raise _Invalid(f"must be a 64-bit integer, got {format_value(v)}", path)
    return v


def _string(v: Any, path: _Path) -> str:
    if not isinstance(v, str):
        raise _Invalid(f"expected a string, got {format_value(v)}", path)
    return v


def _boolean(v: Any, path: _Path) -> bool:
    if not isinstance(v, bool):
        raise _Invalid(f"expected true or false, got {format_value(v)}", path)
    return v


def _shadow_mode(v: Any, path: _Path) -> str:
    """``light.shadows``: a mode's name, or a boolean (``true`` is "lagged", the key's
    meaning before it had modes)."""
    if isinstance(v, bool):
        return "lagged" if v else "none"
    if not isinstance(v, str):
        raise _Invalid(f"expected a string or true/false, got {format_value(v)}", path)
    return v


def _numbers(v: Any, path: _Path, sizes: tuple[int, ...], what: str) -> list[float]:
    if not isinstance(v, list) or len(v) not in sizes:
        raise _Invalid(f"expected {what}, got {format_value(v)}", path)
    return [_number(x, (*path, i)) for i, x in enumerate(v)]


def _table(v: Any, path: _Path, what: str = "a table") -> dict:
    if not isinstance(v, dict):
        raise _Invalid(f"expected {what}, got {format_value(v)}", path)
    return v


def _keys(table: dict, path: _Path, keys: tuple[Key, ...], ctx: dict) -> dict:
    """Validate the inline table ``table`` against ``keys``; fill defaults."""
    names = [k.name for k in keys]
    for name in table:
        if name not in names:
            raise _unknown((*path, name), names)
    out: dict = {}
    for key in keys:
        _fill(out, table, key, (*path, key.name), ctx)
    return out


def _fill(out: dict, table: dict, key: Key, path: _Path, ctx: dict) -> None:
    """Convert ``table[key.name]`` (or the default) into ``out[key.name]``."""
    name = key.name
    if key.only_when is not None and out.get(key.only_when[0]) != key.only_when[1]:
        other, needs = key.only_when
        if name in table:
            raise _Invalid(f"applies only when {format_key((*path[:-1], other))} = {format_value(needs)}, "
                           f"got {format_value(table[name])} with {format_value(out.get(other))}", path)
        return
    if name in table:
        raw, given = table[name], True
    elif key.default is REQUIRED:
        hint = f" ({key.missing})" if key.missing else ""
        raise _Invalid(f"required key is missing{hint}", path)
    elif key.default is ABSENT:
        if key.required_when is not None:
            other, needs = key.required_when
            if out.get(other) == needs:
                hint = f" ({key.missing})" if key.missing else ""
                when = format_key((*path[:-1], other))
                raise _Invalid(f"required key is missing when {when} = {format_value(needs)}{hint}",
                               path)
        return
    elif callable(key.default):
        raw, given = key.default(ctx), False
    else:
        raw, given = copy.deepcopy(key.default), False
    value = _convert(key, raw, path, ctx)
    if key.check is not None:
        rule = key.check(value, ctx)
        if rule:
            if isinstance(rule, Full):
                raise _Invalid(str(rule), path)
            suffix = "" if given else " (the default)"
            raise _Invalid(f"{rule}, got {format_value(raw)}{suffix}", path)
    out[name] = value


def _convert(key: Key, v: Any, path: _Path, ctx: dict) -> Any:
    t = key.type
    if t == "float":
        return _number(v, path)
    if t == "int":
        return _integer(v, path)
    if t == "str":
        return _string(v, path)
    if t == "bool":
        return _boolean(v, path)
    if t == "shadows":
        return _shadow_mode(v, path)
    if t == "xy":
        return _numbers(v, path, (2,), "[x, y] (2 numbers)")
    if t == "point":
        return _numbers(v, path, (2, 3), "[x, y] or [x, y, z] (2 or 3 numbers)")
    if t == "box":
        return _numbers(v, path, (4,), "[xmin, ymin, xmax, ymax] (4 numbers)")
    if t == "clamp":
        return _clamp(v, path, ctx)
    if t == "motion":
        return _motion(v, path, ctx)
    if t == "displacement":
        return _numbers(v, path, (2, 3), "[dx, dy] or [dx, dy, dz] (2 or 3 numbers)")
    if t == "springs":
        return _keys(_table(v, path, "an inline table"), path, schema.SPRINGS_KEYS, ctx)
    if t == "keyframes":
        return _keyframes(v, path, ctx)
    if t == "crossings":
        return _crossings(v, path, ctx)
    if t == "kinetics":
        return _keys(_table(v, path, "a table { tau, law }"), path, schema.KINETICS_KEYS, ctx)
    raise AssertionError(f"unknown schema type {t!r}")  # pragma: no cover


def _clamp(v: Any, path: _Path, ctx: dict) -> dict | list[dict]:
    """One clamp region (an inline table, resolved as a table: a case of one region reads as it
    always did) or an array of regions (resolved as an array, each addressed ``clamp[i]``)."""
    if isinstance(v, list):
        if not v:
            raise _Invalid("needs at least 1 region (an array of tables such as "
                           "{ box = [-1.0, -0.1, -0.9, 0.1] }), got []", path)
        return [_clamp_region(_table(r, (*path, i), "an inline table"), (*path, i), ctx)
                for i, r in enumerate(v)]
    return _clamp_region(_table(v, path, "an inline table, or an array of inline tables"), path, ctx)


def _clamp_region(table: dict, path: _Path, ctx: dict) -> dict:
    subkeys = {k.name: k for k in schema.CLAMP_KEYS}
    for name in table:
        if name not in subkeys:
            raise _unknown((*path, name), subkeys)
    forms = [f for f in schema.CLAMP_FORMS if f in table]
    if len(forms) != 1:
        given = " and ".join(repr(f) for f in forms) if forms else "none of them"
        raise _Invalid(
            "needs exactly one of 'nearest', 'radius' or 'box' "
            f"(e.g. {{ nearest = 5, point = [0.0, 0.0] }}), got {given}", path)
    form = schema.CLAMP_FORMS[forms[0]]
    for name in table:
        if name not in form:
            raise _Invalid(
                f"not allowed in the {forms[0]!r} clamp form (allowed: {', '.join(form)}), "
                f"got {format_value(table[name])}", (*path, name))
    return _keys(table, path, tuple(subkeys[n] for n in form), ctx)


def _keyframes(v: Any, path: _Path, ctx: dict) -> list[dict]:
    if not isinstance(v, list):
        raise _Invalid(f"expected an array of tables {{ time, intensity, psi, theta }}, "
                       f"got {format_value(v)}", path)
    if not v:
        raise _Invalid("needs at least 1 keyframe, got []", path)
    out: list[dict] = []
    for i, frame in enumerate(v):
        here = (*path, i)
        table = _table(frame, here, "a table { time, intensity, psi, theta }")
        out.append(_later(out, _keys(table, here, schema.KEYFRAME_KEYS, ctx), table, here))
    return out


def _later(frames: list[dict], kf: dict, table: dict, here: _Path) -> dict:
    """``kf``, a keyframe whose time must pass the last of ``frames``' (times strictly increase)."""
    if frames and not kf["time"] > frames[-1]["time"]:
        raise _Invalid(
            f"must be > the previous keyframe's time {frames[-1]['time']!r} "
            f"(times strictly increase), got {format_value(table['time'])}", (*here, "time"))
    return kf


def _motion(v: Any, path: _Path, ctx: dict) -> list[dict]:
    what = "{ time, displacement }"
    if not isinstance(v, list):
        raise _Invalid(f"expected an array of tables {what}, got {format_value(v)}", path)
    if not v:
        raise _Invalid(f"needs at least 1 keyframe {what}, got []", path)
    out: list[dict] = []
    for i, frame in enumerate(v):
        here = (*path, i)
        table = _table(frame, here, f"a table {what}")
        out.append(_later(out, _keys(table, here, schema.MOTION_KEYS, ctx), table, here))
    return out


def _crossings(v: Any, path: _Path, ctx: dict) -> list[dict]:
    if not isinstance(v, list):
        raise _Invalid(f"expected an array of tables {{ name, observable, value }}, got {format_value(v)}", path)
    out: list[dict] = []
    for i, entry in enumerate(v):
        here = (*path, i)
        event = _keys(_table(entry, here, "a table { name, observable, value }"), here, schema.CROSSING_KEYS, ctx)
        if any(e["name"] == event["name"] for e in out):
            raise _Invalid(f"must be unique among the events, got {format_value(event['name'])} twice",
                           (*here, "name"))
        out.append(event)
    return out


# ------------------------------------------------------------------ validate


def _resolve(raw: Any, base_dir: Path, cli_paths: list[_Path]) -> dict:
    table = _table(raw, (), "a table of sections")
    for name in table:
        if name not in schema.SECTIONS:
            raise _unknown((name,), schema.SECTIONS)
    # the case as given, for a default or a check of an early key that depends on a later
    # section (model.coupling on [light.kinetics]); removed before the case is returned
    ctx: dict = {schema.GIVEN: table}
    for section in schema.SECTIONS:
        if section not in table and section in schema.OPTIONAL_SECTIONS:
            continue
        given = _table(table.get(section, {}), (section,))
        keys = schema.section_keys(section)
        names = [k.name for k in keys]
        for name in given:
            if name not in names:
                raise _unknown((section, name), names)
        out = ctx[section] = {}
        for key in keys:
            _fill(out, given, key, (section, key.name), ctx)
    del ctx[schema.GIVEN]
    # One rule for every file a case names: relative to the case file's folder, or to
    # the current directory when the key came with --set; made absolute here, so the
    # resolved case (written to the run folder) finds it from anywhere.
    if ctx["mesh"]["file"]:
        _absolute(ctx["mesh"], ("mesh", "file"), base_dir, cli_paths)
        # that the mesh exists is checked when it is read (a MeshError: see mesh/io.py)
    director = ctx.get("director", {})
    if director.get("file"):
        raw = director["file"]
        _absolute(director, ("director", "file"), base_dir, cli_paths)
        if director["pattern"] == "file":
            # Only that the file is there and readable: its rows are checked against the
            # mesh's triangles (and for finite, nonzero, in-plane directors) when the mesh
            # is built (photoshell_cli/director.py), as they need the mesh.
            key = ("director", "file")
            _readable(director["file"], raw, key, _from_cli(key, cli_paths))
    light = ctx["light"]
    if light.get("mask"):
        raw = light["mask"]
        _absolute(light, ("light", "mask"), base_dir, cli_paths)
        # its rows are checked against the mesh's triangles when the mesh is built (shell/mask.py)
        _readable(light["mask"], raw, ("light", "mask"), _from_cli(("light", "mask"), cli_paths))
    return ctx


def _absolute(table: dict, path: _Path, base_dir: Path, cli_paths: list[_Path]) -> None:
    """Make the file name at ``path`` (the key ``path[-1]`` of ``table``) absolute."""
    base = Path.cwd() if _from_cli(path, cli_paths) else base_dir
    table[path[-1]] = os.path.abspath(base / os.path.expanduser(table[path[-1]]))


def _readable(file: str, raw: str, path: _Path, from_cli: bool) -> None:
    """Raise unless ``file`` (resolved from the value ``raw``) is a file that can be opened."""
    got = f", got {format_value(raw)}"
    if not os.path.exists(file):
        where = ""
        if not os.path.isabs(os.path.expanduser(raw)):
            where = " (relative to the current directory)" if from_cli else \
                " (relative to the case file's folder)"
        raise _Invalid(f"no such file {file!r}{where}{got}", path)
    if os.path.isdir(file):
        raise _Invalid(f"is a folder, not a file: {file!r}{got}", path)
    try:
        with open(file, "rb"):
            pass
    except OSError as exc:
        raise _Invalid(f"cannot read {file!r} ({exc.strerror or exc}){got}", path) from None


def _from_cli(path: _Path, cli_paths: list[_Path]) -> bool:
    return any(path[: len(p)] == p for p in cli_paths)


def _case_error(exc: _Invalid, source: str, cli_paths: list[_Path] = ()) -> CaseError:
    file = OVERRIDE_SOURCE if _from_cli(exc.path, list(cli_paths)) else source
    return CaseError(exc.message, file=file, key=format_key(exc.path) or None)


def validate(raw: dict, *, source: str = "<case>", base_dir: str | os.PathLike | None = None) -> dict:
    """Validate the raw case ``raw`` and return the resolved case.

    ``source`` names the case in error messages; a relative ``mesh.file`` or
    ``director.file`` is resolved against ``base_dir`` (default: the current directory).
    """
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    try:
        return _resolve(raw, base, [])
    except _Invalid as exc:
        raise _case_error(exc, source) from None


# ----------------------------------------------------------------- overrides

_SEGMENT = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)")


def _override_patterns() -> dict[str, Key | None]:
    """Every dotted key an override may address, spelled with ``[]`` for an index."""
    out: dict[str, Key | None] = {s: None for s in schema.SECTIONS}
    for key in schema.KEYS:
        out[key.path] = key
        if key.type in schema.ARRAY_TYPES:
            out[key.path + "[]"] = None
            for sub in schema.SUBKEYS[key.path]:
                out[f"{key.path}[].{sub.name}"] = sub
        elif key.path in schema.SUBKEYS:
            for sub in schema.SUBKEYS[key.path]:
                out[f"{key.path}.{sub.name}"] = sub
        if key.type == "clamp":  # an array of regions, each with its motion keyframes
            out[key.path + "[]"] = None
            for region in (key.path, key.path + "[]"):
                for sub in schema.SUBKEYS[key.path]:
                    out[f"{region}.{sub.name}"] = sub
                out[f"{region}.motion[]"] = None
                for sub in schema.MOTION_KEYS:
                    out[f"{region}.motion[].{sub.name}"] = sub
    for pattern, key in list(out.items()):
        if key is not None and key.type in ("xy", "point", "box", "displacement"):
            out[pattern + "[]"] = None
    return out


_PATTERNS = _override_patterns()


def _parse_key(text: str, source: str) -> _Path:
    path: list = []
    for part in text.split("."):
        m = _SEGMENT.fullmatch(part)
        if not m:
            raise CaseError(
                f"malformed key {text!r}; expected names separated by '.', each optionally "
                "followed by [index], e.g. light.keyframes[1].intensity", file=source)
        path.append(m.group(1))
        path += [int(i) for i in re.findall(r"\d+", m.group(2))]
    return tuple(path)


def _pattern(path: _Path) -> str:
    return format_key(path) and re.sub(r"\[\d+\]", "[]", format_key(path))


def _parse_value(text: str, key: Key | None) -> Any:
    try:
        doc = tomllib.loads(f"v = {text}")
    except (tomllib.TOMLDecodeError, RecursionError, ValueError):
        return text
    if set(doc) != {"v"}:
        return text  # e.g. a newline in the value made a second key
    value = doc["v"]
    if key is not None and key.type == "str" and not isinstance(value, str):
        return text  # --set output.directory=2024-01-01 is a folder, not a date
    return value


def _parse_override(text: Any, source: str) -> tuple[_Path, Any]:
    text = str(text)
    if "=" not in text:
        raise CaseError(f"expected dotted.key=value, got {format_value(text)}", file=source)
    key_text, value_text = (s.strip() for s in text.split("=", 1))
    path = _parse_key(key_text, source)
    pattern = _pattern(path)
    if pattern not in _PATTERNS and format_key(path) in schema.RENAMED:
        raise CaseError(f"renamed to {schema.RENAMED[format_key(path)]}; see CHANGELOG.md", file=source,
                        key=format_key(path))
    if pattern not in _PATTERNS:
        index = next((p for p in path if isinstance(p, int)), 0)
        candidates = [p.replace("[]", f"[{index}]") for p in _PATTERNS if not p.endswith("[]")]
        guess = suggest(format_key(path), candidates)
        hint = f"did you mean {guess}?" if guess else "see docs/guide/cases.md for the valid keys"
        raise CaseError(f"unknown key; {hint}", file=source, key=format_key(path))
    return path, _parse_value(value_text, _PATTERNS[pattern])


def _set(data: dict, path: _Path, value: Any, source: str) -> None:
    key = format_key(path)
    node: Any = data
    for i, part in enumerate(path):
        last = i == len(path) - 1
        where = format_key(path[:i]) or "the case"
        if isinstance(part, str):
            if not isinstance(node, dict):
                raise CaseError(f"cannot set: {where} is not a table, got {format_value(node)}",
                                file=source, key=key)
            if last:
                node[part] = value
                return
            nxt = path[i + 1]
            node = node.setdefault(part, [] if isinstance(nxt, int) else {})
        else:
            if not isinstance(node, list):
                raise CaseError(f"cannot set: {where} is not an array, got {format_value(node)}",
                                file=source, key=key)
            if part > len(node):
                raise CaseError(
                    f"index {part} out of range: {where} has {len(node)} entries "
                    f"(index {len(node)} appends one)", file=source, key=key)
            if part == len(node):
                node.append(value if last else ([] if isinstance(path[i + 1], int) else {}))
                if last:
                    return
            elif last:
                node[part] = value
                return
            node = node[part]


def override_texts(overrides: Iterable[str] | Mapping[str, Any] | str, source: str = OVERRIDE_SOURCE) -> list[str]:
    """``--set`` texts from overrides given as texts (``"mesh.nodes=300"``), one text, or a
    mapping of dotted keys to values (``{"mesh.nodes": 300}``, a value written as TOML)."""
    if isinstance(overrides, str):
        return [overrides]
    if isinstance(overrides, Mapping):
        texts = []
        for key, value in overrides.items():
            try:
                texts.append(f"{key}={toml_inline(toml_data(value, (), source))}")
            except TypeError:
                raise CaseError(f"cannot be written as a TOML value, got {format_value(value)}",
                                file=source, key=str(key)) from None
        return texts
    return list(overrides)


def _apply(raw: dict, overrides: Iterable[str], source: str) -> tuple[dict, list[_Path]]:
    overrides = override_texts(overrides, source)
    data = copy.deepcopy(raw)
    paths: list[_Path] = []
    for text in overrides:
        path, value = _parse_override(text, source)
        _set(data, path, value, source)
        paths.append(path)
    return data, paths


def apply_overrides(raw: dict, overrides: Iterable[str], source: str = OVERRIDE_SOURCE) -> dict:
    """A copy of the raw case ``raw`` with each ``dotted.key=value`` override applied.

    The value is read as a TOML value, or taken as a bare string if it is not
    valid TOML (and always for a string key unless it is a quoted TOML
    string). ``name[i]`` addresses entry ``i`` of an array; ``i`` equal to the
    length appends. Missing tables are created. ``source`` names the
    overrides in error messages. The result is not validated.
    """
    return _apply(raw, overrides, source)[0]


# ---------------------------------------------------------------------- load


@dataclass(frozen=True)
class Case:
    """A resolved case: ``data`` (plain builtins) and the ``source`` file it came from."""

    data: dict
    source: str

    def get(self, key: str, default: Any = _MISSING) -> Any:
        """The value at a dotted key such as ``"material.thickness"`` or
        ``"light.keyframes[0].time"``; ``default`` (or KeyError) if absent."""
        node: Any = self.data
        try:
            for part in _parse_key(key, "<key>"):
                node = node[part]
        except (KeyError, IndexError, TypeError, CaseError):
            if default is _MISSING:
                raise KeyError(key) from None
            return default
        return node

    @property
    def file(self) -> Path | None:
        """The case file, absolute; None for a case given as a dict (a ``source`` in angle
        brackets, such as ``"<dict>"``)."""
        if self.source.startswith("<") and self.source.endswith(">"):
            return None
        return Path(self.source).resolve()

    @property
    def stem(self) -> str:
        return Path(self.source).stem

    def output_directory(self, cwd: str | os.PathLike | None = None) -> Path:
        """``output.directory`` as an absolute path: ``results/<case file stem>`` when
        it is ``""``; relative paths are relative to ``cwd`` (default: the current directory)."""
        base = Path(cwd) if cwd is not None else Path.cwd()
        directory = self.data["output"]["directory"] or os.path.join("results", self.stem)
        return Path(os.path.abspath(base / os.path.expanduser(directory)))


def read_toml(path: str | os.PathLike) -> dict:
    """The raw table of a TOML file; CaseError when unreadable or malformed."""
    source = str(path)
    try:
        with open(path, "rb") as f:
            text = f.read()
    except OSError as exc:
        raise CaseError(f"cannot read case file: {exc.strerror or exc}", file=source) from None
    try:
        return tomllib.loads(text.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise CaseError(f"invalid TOML: not UTF-8 text (byte {exc.start})", file=source) from None
    except tomllib.TOMLDecodeError as exc:
        message = " ".join(str(exc).split())
        raise CaseError(f"invalid TOML: {message}", file=source) from None
    except RecursionError:
        raise CaseError("invalid TOML: nested too deeply", file=source) from None


def load_case(path: str | os.PathLike, overrides: Iterable[str] = ()) -> Case:
    """Read the case file ``path``, apply ``--set`` overrides, validate and resolve.

    Raises CaseError (only) for any bad input. Errors in values given with
    ``--set`` are reported against ``--set``; everything else against ``path``.
    """
    return _load(read_toml(path), overrides, str(path), Path(os.path.abspath(path)).parent)


def load_case_data(raw: Any, overrides: Iterable[str] = (), *, source: str = DICT_SOURCE,
                   base_dir: str | os.PathLike | None = None) -> Case:
    """A case given as a dict of its tables (what ``tomllib`` makes of a case file), with
    ``--set`` overrides, validated and resolved exactly as :func:`load_case` does a file's.

    ``source`` names the case in error messages (``"<dict>: mesh.nodes: ..."``); a name in
    angle brackets is no file (:attr:`Case.file`). A relative ``mesh.file`` or
    ``director.file`` is taken from ``base_dir`` (default: the current directory). Tuples
    and numpy scalars and arrays are read as the TOML arrays and numbers they stand for;
    ``raw`` itself is not changed.
    """
    base = Path(os.path.abspath(base_dir)) if base_dir is not None else Path.cwd()
    return _load(toml_data(raw, (), source), overrides, source, base)


def _load(raw: dict, overrides: Iterable[str], source: str, base_dir: Path) -> Case:
    data, cli_paths = _apply(raw, overrides, OVERRIDE_SOURCE)
    try:
        resolved = _resolve(data, base_dir, cli_paths)
    except _Invalid as exc:
        raise _case_error(exc, source, cli_paths) from None
    return Case(resolved, source)


def toml_data(v: Any, path: _Path, source: str) -> Any:
    """``v`` with tuples as lists and numpy scalars and arrays as Python numbers and lists
    (what a notebook hands in); every other value as it is, for validation to judge."""
    if isinstance(v, Mapping):
        out = {}
        for k, x in v.items():
            if not isinstance(k, str):
                raise CaseError(f"keys of a case are strings, got {format_value(k)}", file=source,
                                key=format_key(path) or None)
            out[k] = toml_data(x, (*path, k), source)
        return out
    if isinstance(v, (list, tuple)):
        return [toml_data(x, (*path, i), source) for i, x in enumerate(v)]
    if type(v).__module__ == "numpy" and hasattr(v, "tolist"):
        return toml_data(v.tolist(), path, source)
    return v
