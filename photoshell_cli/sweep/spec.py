"""Sweep files: read, validate and expand into members (see docs/guide/sweeps.md).

A sweep file names a base case, overrides applied to every member, and the
parameters that vary::

    base = "flat_normal.toml"             # relative to this file
    mode = "product"                      # or "zip"
    directory = "results/psi_sweep"       # optional; relative to the current directory
    [set]
    "mesh.nodes" = 3000
    [parameters]
    "light.keyframes[*].psi" = [0, 15, 30, 45]

Keys are the case's dotted keys (``--set`` syntax); ``[*]`` stands for every
entry of an array (every keyframe). A parameter's values are an array (one
entry per member) or a table ``{ label = value }``. Each member's overrides are
applied in this order: ``[set]``, the command line's ``--set``, the
parameters (coarser keys first, so ``light.keyframes`` is chosen before
``light.keyframes[*].psi`` is put into every one of its keyframes), then the
member's output folder. Every member's case is loaded and validated here, with
:func:`~photoshell_cli.case.load.load_case`, so a typo fails before anything
runs. Errors are :class:`~photoshell_cli.errors.CaseError` s naming the sweep
file (or the case, or ``--set``), the key and the value.
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import os
import re
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..case import schema
from ..case.schema import toml_inline
from ..case.load import (
    DICT_SOURCE,
    OVERRIDE_SOURCE,
    Case,
    apply_overrides,
    format_key,
    format_value,
    load_case,
    load_case_data,
    override_texts,
    read_toml,
    suggest,
    toml_data,
)
from ..errors import CaseError

WILDCARD = "*"  #: a path element standing for every index of an array
MODES = ("product", "zip")
SWEEP_KEYS = ("base", "mode", "directory", "set", "parameters")
PARAM_SOURCE = "--param"
PARAMETERS_SOURCE = "parameters"  #: names the ``parameters`` of :func:`sweep_of_case` in errors
MAX_FOLDER = 120  #: longer member folder names are shortened (with a digest)

_Path = tuple  # names (str), indices (int) and WILDCARD


# ------------------------------------------------------------------ key paths

_SEGMENT = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[(?:\d+|\*)\])*)")


def parse_key(text: str) -> _Path | None:
    """``"light.keyframes[*].psi"`` -> ``("light", "keyframes", "*", "psi")``; None if malformed."""
    path: list = []
    for part in str(text).split("."):
        m = _SEGMENT.fullmatch(part.strip())
        if not m:
            return None
        path.append(m.group(1))
        path += [WILDCARD if i == "*" else int(i) for i in re.findall(r"\[(\d+|\*)\]", m.group(2))]
    return tuple(path)


def key_text(path: Iterable) -> str:
    """The inverse of :func:`parse_key`."""
    out = ""
    for part in path:
        if part == WILDCARD:
            out += "[*]"
        elif isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + part
    return out


def _pattern(path: _Path) -> str:
    return re.sub(r"\[(\d+|\*)\]", "[]", key_text(path))


@functools.cache
def _leaf_patterns() -> frozenset[str]:
    """Every case key an override may address, indices spelled ``[]`` (from the schema)."""
    out: set[str] = set()

    def add(pattern: str, key: schema.Key) -> None:
        out.add(pattern)
        if key.type in ("xy", "point", "box"):
            out.add(pattern + "[]")

    for key in schema.KEYS:
        add(key.path, key)
        subs = schema.SUBKEYS.get(key.path, ())
        if key.type == "keyframes":
            out.add(key.path + "[]")
            for sub in subs:
                add(f"{key.path}[].{sub.name}", sub)
        else:
            for sub in subs:
                add(f"{key.path}.{sub.name}", sub)
    return frozenset(out)


def _known(path: _Path) -> bool:
    p = _pattern(path)
    return p in _leaf_patterns() or p in schema.SECTIONS


def _covers(outer: _Path, inner: _Path) -> bool:
    """Whether every key ``inner`` addresses lies in (or is) a key ``outer`` addresses."""
    if len(inner) < len(outer):
        return False
    for a, b in zip(outer, inner):
        if a == WILDCARD and (isinstance(b, int) or b == WILDCARD):
            continue
        if a != b:
            return False
    return True


# ---------------------------------------------------------------- TOML values


def _override(path: _Path, value: Any) -> str:
    return f"{format_key(path)}={toml_inline(value)}"


def parse_values(text: str) -> list[Any]:
    """``"0,15,[1, 2],{a = 1},x"`` -> ``[0, 15, [1, 2], {"a": 1}, "x"]``: split at the
    commas outside brackets, braces and quotes; each piece a TOML value, else a bare string."""
    pieces, depth, quote, start = [], 0, "", 0
    for i, ch in enumerate(text):
        if quote:
            if ch == quote and text[i - 1] != "\\":
                quote = ""
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            pieces.append(text[start:i])
            start = i + 1
    pieces.append(text[start:])
    out = []
    for piece in (p.strip() for p in pieces):
        try:
            doc = tomllib.loads(f"v = {piece}")
            out.append(doc["v"] if set(doc) == {"v"} else piece)
        except (tomllib.TOMLDecodeError, RecursionError, ValueError):
            out.append(piece)
    return out


# ----------------------------------------------------------------- the model


@dataclass(frozen=True)
class Parameter:
    """One varied key: its path (may hold ``[*]``), the members' values and their labels."""

    key: str  #: as in the sweep file, normalised: ``light.keyframes[*].psi``
    path: _Path
    values: tuple
    labels: tuple[str, ...]  #: one per value: its short rendering, or the label given
    file: str  #: where it was given: the sweep file or ``--param``
    origin: str  #: its key there, for messages: ``parameters."mesh.nodes"``
    name: str = ""  #: short name in folder names (``psi``)


@dataclass(frozen=True)
class Member:
    """One member of a sweep: its index, folder, varied values and validated case."""

    index: int
    folder: str  #: e.g. ``002_psi=30``
    directory: str  #: absolute path of its output folder
    values: dict  #: parameter key -> this member's value
    labels: dict  #: parameter key -> this member's label
    overrides: tuple[str, ...]  #: every ``--set`` text given to load_case, in order
    case: Case


@dataclass(frozen=True)
class Sweep:
    source: str  #: the sweep file, or the case file given with --param
    base: str  #: the base case file
    mode: str
    directory: Path  #: the sweep's output folder (absolute)
    parameters: tuple[Parameter, ...]
    members: tuple[Member, ...]

    def __len__(self) -> int:
        return len(self.members)


# --------------------------------------------------------------- validation


def _display(section: str, path: _Path) -> str:
    return format_key((section, key_text(path)))


def _hint(key: str) -> str:
    """'did you mean ...?' for an unknown case key (``[*]`` kept as it was written)."""
    guess = suggest(key.replace("[*]", "[0]"), schema.dotted_keys())
    if not guess:
        return "see docs/guide/cases.md for the case keys"
    if "[*]" in key:
        guess = guess.replace("[0]", "[*]")
    return f"did you mean {guess}?"


def _flatten(table: dict, prefix: _Path, section: str, source: str) -> list[tuple[_Path, Any]]:
    """The (path, value) items of a [set] or [parameters] table. Keys are dotted case keys,
    quoted (``"mesh.nodes" = 1``) or as nested TOML tables (``mesh.nodes = 1``); a table
    is descended into until its key is a case key."""
    out = []
    for name, value in table.items():
        sub = parse_key(name)
        if sub is None:
            raise CaseError(
                f"malformed key {name!r}; expected a case key: names separated by '.', each "
                "optionally followed by [index] or [*], e.g. light.keyframes[*].psi",
                file=source, key=format_key((section, key_text(prefix) + "." + name)
                                            if prefix else (section, name)))
        path = (*prefix, *sub)
        if _pattern(path) not in _leaf_patterns() and isinstance(value, dict):
            out += _flatten(value, path, section, source)
            continue
        if not _known(path):
            raise CaseError(f"unknown case key; {_hint(key_text(path))}", file=source,
                            key=_display(section, path))
        out.append((path, value))
    return out


def _label(value: Any, i: int) -> str:
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, (int, float)):
        text = toml_inline(value)
        text = text.removesuffix(".0")
    elif isinstance(value, str):
        text = value
    else:
        return f"v{i}"
    text = re.sub(r"[^A-Za-z0-9._+-]+", "_", text).strip("_")[:40]
    return text or f"v{i}"


def _parameter(path: _Path, raw: Any, file: str, origin: str) -> Parameter:
    if isinstance(raw, dict) and raw:
        labels = tuple(_label(str(k), i) for i, k in enumerate(raw))
        values = tuple(raw.values())
    elif isinstance(raw, list) and raw:
        values = tuple(raw)
        labels = tuple(_label(v, i) for i, v in enumerate(raw))
    else:
        raise CaseError("expected a non-empty array of the members' values [v1, v2, ...] or a "
                        f"table {{ label = value, ... }}, got {format_value(raw)}",
                        file=file, key=origin)
    return Parameter(key_text(path), path, values, labels, file, origin)


def _names(params: Sequence[Parameter]) -> list[str]:
    """Short, distinct names for folder names: the last key name, longer only if needed."""
    tokens = []
    for p in params:
        tok: list[str] = []
        for part in p.path:
            if isinstance(part, str) and part != WILDCARD:
                tok.append(part)
            elif isinstance(part, int):
                tok[-1] += str(part)
        tokens.append(tok)
    names = []
    for tok in tokens:
        for n in range(1, len(tok) + 1):
            name = ".".join(tok[-n:])
            if sum(1 for t in tokens if ".".join(t[-n:]) == name) == 1:
                break
        names.append(name)
    return names


def _folder(index: int, width: int, params: Sequence[Parameter], labels: Sequence[str]) -> str:
    name = f"{index:0{width}d}_" + "_".join(f"{p.name}={lab}" for p, lab in zip(params, labels))
    if len(name) > MAX_FOLDER:
        digest = hashlib.sha1(name.encode()).hexdigest()[:8]
        name = name[: MAX_FOLDER - 9] + "~" + digest
    return name


def _expand(path: _Path, raw: dict) -> list[_Path] | tuple[_Path, Any]:
    """The concrete paths ``path`` stands for in the raw case ``raw`` (each ``[*]`` is every
    index of the array there); ``(prefix, node)`` if a ``[*]`` meets something not an array."""
    found: list[tuple[_Path, Any]] = [((), raw)]
    for part in path:
        nxt = []
        for prefix, node in found:
            if part == WILDCARD:
                if not isinstance(node, list):
                    return prefix, node
                nxt += [((*prefix, i), x) for i, x in enumerate(node)]
            elif isinstance(node, dict):
                nxt.append(((*prefix, part), node.get(part)))
            elif isinstance(node, list) and isinstance(part, int) and part < len(node):
                nxt.append(((*prefix, part), node[part]))
            else:
                nxt.append(((*prefix, part), None))
        found = nxt
    return [p for p, _ in found]


class _Overrides:
    """The overrides of one member, applied one at a time to the raw case (so that a
    ``[*]`` sees the arrays as the earlier overrides left them), with each one's origin."""

    def __init__(self, raw: dict):
        self.raw = raw
        self.texts: list[str] = []
        self.origins: list[tuple[_Path, str, str]] = []  # (concrete path, file, key as given)

    def copy(self) -> _Overrides:
        new = _Overrides(self.raw)
        new.texts, new.origins = list(self.texts), list(self.origins)
        return new

    def add(self, path: _Path, value: Any, file: str, given: str) -> None:
        """Set ``path`` (``[*]`` expanded) to ``value``; ``file`` and ``given`` name it in errors."""
        concrete = _expand(path, self.raw)
        if isinstance(concrete, tuple):
            prefix, node = concrete
            raise CaseError(f"[*] needs an array at {format_key(prefix) or 'the case'}, the case "
                            f"has {format_value(node)} there", file=file, key=given)
        self._apply([_override(p, value) for p in concrete], concrete, file, given)

    def add_text(self, text: str, path: _Path | None) -> None:
        """A ``--set`` text as the user typed it (``path``: its key, if it parses)."""
        self._apply([text], [path] if path else [], OVERRIDE_SOURCE, key_text(path or ()))

    def _apply(self, texts: list[str], paths: list[_Path], file: str, given: str) -> None:
        self.raw = apply_overrides(self.raw, texts, file)
        self.texts += texts
        self.origins += [(p, file, given) for p in paths]


def _bare(exc: CaseError) -> str:
    text = str(exc)
    prefix = (f"{exc.file}: " if exc.file else "") + (f"{exc.key}: " if exc.key else "")
    return text.removeprefix(prefix)


def _member_error(exc: CaseError, ov: _Overrides, folder: str) -> CaseError:
    """A load_case error of a member, named against the sweep file where an override of
    the sweep caused it, and saying which member it was."""
    file, via = exc.file, ""
    if exc.file == OVERRIDE_SOURCE and exc.key:
        where = parse_key(exc.key)
        for path, origin_file, given in reversed(ov.origins):
            if where is not None and where[: len(path)] == path:
                file = origin_file
                via = "" if given == exc.key else f", from {given}"
                break
    return CaseError(f"{_bare(exc)} (sweep member {folder}{via})", file=file, key=exc.key)


# ------------------------------------------------------------------- loading


def _sweep_table(table: dict, source: str) -> None:
    for name in table:
        if name not in SWEEP_KEYS:
            close = suggest(name, SWEEP_KEYS)
            hint = f"did you mean {close}?" if close else f"allowed: {', '.join(SWEEP_KEYS)}"
            raise CaseError(f"unknown key in a sweep file; {hint}", file=source, key=name)
    for name, kind in (("base", str), ("mode", str), ("directory", str), ("set", dict),
                       ("parameters", dict)):
        if name in table and not isinstance(table[name], kind):
            what = "a string" if kind is str else "a table"
            raise CaseError(f"expected {what}, got {format_value(table[name])}", file=source,
                            key=name)


def load_sweep(path: str | os.PathLike, *, sets: Sequence[str] = (), params: Sequence[str] = (),
               zip_mode: bool = False, directory: str | os.PathLike | None = None) -> Sweep:
    """Read a sweep file (or a case file with ``params``), expand and validate every member.

    ``sets`` are ``--set key=value`` texts for every member (``[*]`` allowed);
    ``params`` are ``--param key=v1,v2,...`` texts; ``zip_mode`` forces
    ``mode = "zip"``; ``directory`` replaces the sweep's output folder.
    """
    source = str(path)
    table = read_toml(path)
    cli_params = [_cli_parameter(text) for text in params]
    if "base" in table:
        _sweep_table(table, source)
        base = Path(os.path.abspath(path)).parent / os.path.expanduser(table["base"])
        if not base.is_file():
            raise CaseError(f"no such case file {str(base)!r} (relative to the sweep file's "
                            f"folder), got {format_value(table['base'])}", file=source, key="base")
        base_raw = read_toml(base)
        mode = table.get("mode", "product")
        if mode not in MODES:
            raise CaseError(f"must be one of {', '.join(repr(m) for m in MODES)}, got "
                            f"{format_value(mode)}", file=source, key="mode")
        default_dir = table.get("directory") or os.path.join("results", Path(source).stem)
        set_items = _flatten(table.get("set", {}), (), "set", source)
        param_items = _flatten(table.get("parameters", {}), (), "parameters", source)
        parameters = [_parameter(p, v, source, _display("parameters", p)) for p, v in param_items]
    else:
        if not cli_params:
            raise CaseError("not a sweep file (it has no 'base' key) and no --param given; "
                            "see docs/guide/sweeps.md", file=source)
        base, base_raw, mode, set_items, parameters = Path(source), table, "product", [], []
        default_dir = os.path.join("results", Path(source).stem + "_sweep")
    parameters += [_parameter(p, v, PARAM_SOURCE, key_text(p)) for p, v in cli_params]
    if zip_mode:
        mode = "zip"
    return _members(source, str(base), functools.partial(load_case, base), base_raw, mode=mode,
                   mode_key="mode" if "base" in table else "--zip", parameters=parameters,
                   set_items=set_items, sets=sets,
                   directory=directory if directory is not None else default_dir)


def sweep_of_case(case: str | os.PathLike | Mapping, parameters: Mapping[str, Any], *,
                  sets: Sequence[str] | Mapping[str, Any] = (), mode: str = "product",
                  directory: str | os.PathLike | None = None, source: str = DICT_SOURCE) -> Sweep:
    """A sweep of a case file, or of a case given as a dict (``source`` names it in
    errors), over ``parameters``: a mapping of case keys (``[*]`` allowed) to the
    members' values, a list (or array) or a table ``{label: value}``, as under a sweep
    file's ``[parameters]``. ``sets`` are overrides of every member (texts as ``--set``,
    or a mapping). A dict's sweep has no file to name its folder after: give ``directory``.
    """
    if isinstance(case, Mapping):
        base_raw = toml_data(case, (), source)
        base, load = source, functools.partial(load_case_data, base_raw, source=source)
        if directory is None:
            raise CaseError("a sweep of a case given as a dict needs a folder: give directory",
                            file=source, key="directory")
    else:
        source = str(case)
        base_raw = read_toml(case)
        base, load = source, functools.partial(load_case, case)
        directory = directory if directory is not None else os.path.join("results", Path(source).stem + "_sweep")
    if mode not in MODES:
        raise CaseError(f"must be one of {', '.join(repr(m) for m in MODES)}, got {format_value(mode)}",
                        file=source, key="mode")
    if not isinstance(parameters, Mapping):
        raise CaseError(f"expected a table of case keys and their values, got {format_value(parameters)}",
                        file=source, key="parameters")
    params = []
    for key, values in parameters.items():
        path = parse_key(key)
        if path is None:
            raise CaseError("malformed key; expected names separated by '.', each optionally "
                            "followed by [index] or [*], e.g. light.keyframes[*].psi",
                            file=PARAMETERS_SOURCE, key=str(key))
        if not _known(path):
            raise CaseError(f"unknown case key; {_hint(key_text(path))}", file=PARAMETERS_SOURCE, key=str(key))
        params.append(_parameter(path, toml_data(values, (), PARAMETERS_SOURCE), PARAMETERS_SOURCE, str(key)))
    return _members(source, base, load, base_raw, mode=mode, mode_key="mode", parameters=params,
                   set_items=[], sets=override_texts(sets), directory=directory)


def _members(source: str, base: str, load, base_raw: dict, *, mode: str, mode_key: str,
            parameters: list[Parameter], set_items: list, sets: Sequence[str],
            directory: str | os.PathLike) -> Sweep:
    """The members of a sweep: ``load(texts)`` loads the base case with a member's overrides."""
    if not parameters:
        raise CaseError("no parameters: give at least one under [parameters] (or with --param)",
                        file=source, key="parameters")
    for i, p in enumerate(parameters):
        for q in parameters[:i]:
            if q.path == p.path:
                raise CaseError(f"is given twice (also in {q.file} as {q.origin})", file=p.file,
                                key=p.origin)
    if mode == "zip" and len({len(p.values) for p in parameters}) > 1:
        counts = ", ".join(f"{p.key}: {len(p.values)}" for p in parameters)
        raise CaseError(f"\"zip\" needs the same number of values for every parameter, got "
                        f"{counts}", file=source, key=mode_key)
    names = _names(parameters)
    parameters = [Parameter(p.key, p.path, p.values, p.labels, p.file, p.origin, n)
                  for p, n in zip(parameters, names)]

    # the overrides of every member
    common = _Overrides(base_raw)
    for p, v in set_items:
        common.add(p, v, source, _display("set", p))
    for text in sets:
        _cli_set(common, text, parameters)

    if mode == "zip":
        combos = [(i,) * len(parameters) for i in range(len(parameters[0].values))]
    else:
        combos = list(itertools.product(*[range(len(p.values)) for p in parameters]))
    width = max(3, len(str(len(combos) - 1)))
    out_dir = Path(os.path.abspath(os.path.expanduser(directory)))
    order = sorted(range(len(parameters)), key=lambda k: len(parameters[k].path))
    members = []
    for index, combo in enumerate(combos):
        labels = [p.labels[c] for p, c in zip(parameters, combo)]
        folder = _folder(index, width, parameters, labels)
        ov = common.copy()
        for k in order:
            p = parameters[k]
            try:
                ov.add(p.path, p.values[combo[k]], p.file, p.origin)
            except CaseError as exc:
                raise CaseError(f"{_bare(exc)} (sweep member {folder})", file=exc.file,
                                key=exc.key) from None
        member_dir = out_dir / folder
        ov.add(("output", "directory"), str(member_dir), source, "the member folder")
        try:
            case = load(ov.texts)
        except CaseError as exc:
            raise _member_error(exc, ov, folder) from None
        members.append(Member(
            index=index, folder=folder, directory=str(member_dir),
            values={p.key: p.values[c] for p, c in zip(parameters, combo)},
            labels={p.key: lab for p, lab in zip(parameters, labels)},
            overrides=tuple(ov.texts), case=case))
    return Sweep(source, base, mode, out_dir, tuple(parameters), tuple(members))


def _cli_parameter(text: str) -> tuple[_Path, list]:
    if "=" not in text:
        raise CaseError(f"expected key=value1,value2,..., got {format_value(text)}",
                        file=PARAM_SOURCE)
    key, values = (s.strip() for s in text.split("=", 1))
    path = parse_key(key)
    if path is None:
        raise CaseError("malformed key; expected names separated by '.', each optionally "
                        "followed by [index] or [*], e.g. light.keyframes[*].psi",
                        file=PARAM_SOURCE, key=key)
    if not _known(path):
        raise CaseError(f"unknown case key; {_hint(key_text(path))}", file=PARAM_SOURCE, key=key)
    return path, parse_values(values)


def _cli_set(common: _Overrides, text: str, parameters: Sequence[Parameter]) -> None:
    """A command-line ``--set``: passed to the case loader as it is (so its messages are
    the loader's), unless it holds ``[*]``; refused if it sets a varied key."""
    key = text.split("=", 1)[0].strip() if "=" in text else ""
    path = parse_key(key) if key else None
    if path is not None:
        for p in parameters:
            if _covers(p.path, path):
                raise CaseError(f"is varied by the sweep ({p.file}: {p.origin}); --set cannot "
                                "also set it",
                                file=OVERRIDE_SOURCE, key=key)
    if path is not None and WILDCARD in path:
        value = parse_values(text.split("=", 1)[1])
        if len(value) != 1:
            raise CaseError(f"expected one value, got {format_value(text.split('=', 1)[1])}",
                            file=OVERRIDE_SOURCE, key=key)
        common.add(path, value[0], OVERRIDE_SOURCE, key)
    else:
        common.add_text(text, path)


# ----------------------------------------------------------------- selection


def parse_shard(text: str) -> tuple[int, int]:
    """``"1/4"`` -> ``(1, 4)``: shard 1 of 4 (members with index % 4 == 1)."""
    m = re.fullmatch(r"\s*(\d+)\s*/\s*(\d+)\s*", str(text))
    if not m or not int(m.group(1)) < int(m.group(2)):
        raise CaseError(f"expected i/n with 0 <= i < n (shard i of n runs the members with "
                        f"index % n == i), got {format_value(text)}", key="--shard")
    return int(m.group(1)), int(m.group(2))


def select(sweep: Sweep, indices: Sequence[int] | None = None,
           shard: tuple[int, int] | None = None) -> list[Member]:
    """The members to run: those with the given indices, or shard ``(i, n)``'s (index % n == i),
    or all of them."""
    n = len(sweep.members)
    if indices:
        for k in indices:
            if not 0 <= k < n:
                raise CaseError(f"out of range: the sweep has {n} members (indices 0 to {n - 1}), "
                                f"got {k}", file=sweep.source, key="--index")
        return [sweep.members[k] for k in dict.fromkeys(indices)]
    if shard is not None:
        i, count = shard
        return [m for m in sweep.members if m.index % count == i]
    return list(sweep.members)
