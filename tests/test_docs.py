"""The docs say only what exists: every relative link of README.md and docs/ resolves
(to a file, and to a heading where it names one), every repository path they name in
backticks exists (a test id's function too), and every ``photoshell ...`` command they
show parses: its subcommand and options are the CLI's, with values of the right type
(click's own parsing, as ``--help`` would check them; nothing is run)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
#: The folders and files of the repository a page may name as a path.
TOP = ("photoshell_cli/", "tests/", "benchmarks/", "cases/", "docs/", "studies/", ".ci/")
TOP_FILES = ("README.md", "CHANGELOG.md", "pyproject.toml")
#: Characters that make a token a pattern or a placeholder, not one path.
PLACEHOLDER = re.compile(r"[*{}<>$|]|\bSCENE\b|\bNAME\b|\bCOUPLING\b|\.\.\.")

LINK = re.compile(r"(?<!!)\[[^\]]*\]\(([^)\s]+)\)|!\[[^\]]*\]\(([^)\s]+)\)")
CODE = re.compile(r"`([^`\n]+)`")
FENCE = re.compile(r"^```.*?$(.*?)^```", re.S | re.M)


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"`", "", heading.strip().lower())
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(page: Path) -> set[str]:
    text = FENCE.sub("", page.read_text())
    return {slug(m.group(1)) for m in re.finditer(r"^#{1,6}\s+(.*)$", text, re.M)}


def prose(page: Path) -> str:
    """The page's text outside fenced blocks (a block's code is checked as commands)."""
    return FENCE.sub("", page.read_text())


def links(page: Path):
    for m in LINK.finditer(prose(page)):
        target = m.group(1) or m.group(2)
        if re.match(r"[a-z]+:", target):   # http:, https:, mailto:
            continue
        yield target


def braces(token: str) -> list[str]:
    """``a/{b,c}.py`` as ``a/b.py`` and ``a/c.py`` (one brace group)."""
    m = re.search(r"\{([^{}]*)\}", token)
    if m is None:
        return [token]
    return [token[:m.start()] + part + token[m.end():] for part in m.group(1).split(",")]


def named_paths(page: Path):
    for m in CODE.finditer(prose(page)):
        for token in braces(m.group(1).strip().rstrip(".,;:")):
            if " " in token or PLACEHOLDER.search(token):
                continue
            if token.startswith(TOP) or token in TOP_FILES:
                yield token


#: A synopsis, not a command: ``[optional]`` parts or ``a | b`` alternatives.
SYNOPSIS = re.compile(r"\[-|\s\[[A-Za-z.]|\s\|\s")


def commands(page: Path):
    """``photoshell ...`` commands: inline code spans, and the lines of fenced blocks
    (a backslash continues a line); a synopsis (``[-o OUTDIR]``) is left out, and so is
    a bare ``photoshell run`` naming a command in prose (:func:`subcommands` checks it)."""
    found = []
    for m in CODE.finditer(prose(page)):
        if m.group(1).startswith("photoshell ") and len(m.group(1).split()) > 2:
            found.append(m.group(1))
    for block in FENCE.finditer(page.read_text()):
        text = re.sub(r"\\\n\s*", " ", block.group(1))
        for line in text.splitlines():
            line = line.split(" #")[0].strip()
            if line.startswith("$ "):
                line = line[2:]
            if line.startswith("photoshell ") and len(line.split()) > 2:
                found.append(line)
    return [c for c in found if not SYNOPSIS.search(c)]


def subcommands(page: Path):
    """The subcommand of every ``photoshell NAME ...`` the page shows as code (spans,
    blocks, synopses)."""
    code = [m.group(1) for m in CODE.finditer(prose(page))]
    code += [line.strip() for b in FENCE.finditer(page.read_text()) for line in b.group(1).splitlines()]
    return {c.split()[1] for c in code
            if c.startswith("photoshell ") and len(c.split()) > 1 and not c.split()[1].startswith("-")}


def _cases():
    out = []
    for page in PAGES:
        rel = page.relative_to(ROOT)
        out += [pytest.param(page, t, id=f"{rel}:{t}") for t in links(page)]
    return out


@pytest.mark.parametrize("page, target", _cases())
def test_every_relative_link_resolves(page, target):
    path, _, anchor = target.partition("#")
    dest = (page.parent / path).resolve() if path else page
    assert dest.exists(), f"{page.relative_to(ROOT)} links to {target}: no such file"
    if anchor and dest.suffix == ".md":
        assert anchor in anchors(dest), f"{page.relative_to(ROOT)} links to {target}: no such heading"


def test_every_named_path_exists():
    missing = []
    for page in PAGES:
        for token in named_paths(page):
            path, _, test = token.partition("::")
            target = ROOT / path.rstrip("/")
            if not target.exists():
                missing.append(f"{page.relative_to(ROOT)}: {token}")
            elif test and not re.search(rf"^(def|class) {re.escape(test.split('::')[-1].split('[')[0])}\b",
                                        target.read_text(), re.M):
                missing.append(f"{page.relative_to(ROOT)}: {token} (no such test)")
    assert not missing, "paths named in the docs that do not exist:\n" + "\n".join(missing)


def test_every_subcommand_named_exists():
    from typer.main import get_command

    from photoshell_cli.cli.main import app

    known = set(get_command(app).commands)
    unknown = sorted(f"{p.relative_to(ROOT)}: photoshell {name}" for p in PAGES for name in subcommands(p)
                     if name not in known)
    assert not unknown, "subcommands in the docs that the CLI does not have:\n" + "\n".join(unknown)


def _parse(group, args):
    """Parse ``photoshell ARGS`` as the CLI would (its subcommand's options and their
    types), running nothing; returns the subcommand's arguments."""
    with group.make_context("photoshell", list(args)) as ctx:
        rest = list(getattr(ctx, "protected_args", None) or getattr(ctx, "_protected_args", [])) + ctx.args
        if not rest:
            return []
        name, sub, more = group.resolve_command(ctx, rest)
        sub.make_context(name, list(more), parent=ctx).close()
        return more


def test_every_photoshell_command_parses():
    from typer.main import get_command

    from photoshell_cli.cli.main import app

    group = get_command(app)
    bad = []
    for page in PAGES:
        for line in commands(page):
            where = f"{page.relative_to(ROOT)}: {line}"
            try:
                more = _parse(group, shlex.split(line)[1:])
            except ValueError as exc:   # shlex: an unclosed quote
                bad.append(f"{where} ({exc})")
                continue
            except Exception as exc:  # noqa: BLE001 - the CLI's usage errors (typer's own click)
                if type(exc).__name__ == "Exit" or not hasattr(exc, "format_message"):
                    if type(exc).__name__ != "Exit":
                        raise
                    continue
                bad.append(f"{where} ({exc.format_message()})")
                continue
            case = next((a for a in more if a.startswith("cases/")), None)
            if case and not PLACEHOLDER.search(case) and not (ROOT / case).exists():
                bad.append(f"{where} (no {case})")
    assert not bad, "commands in the docs that do not parse:\n" + "\n".join(bad)
