"""Case files: the TOML description of a run, its schema, ``--set`` overrides.

>>> from photoshell_cli.case import load_case
>>> case = load_case("cases/disc.toml", ["material.thickness=0.002"])  # doctest: +SKIP
>>> case.get("material.thickness")  # doctest: +SKIP
0.002

The submodules are imported on first use, so importing this package is cheap
and ``python -m photoshell_cli.case.schema`` runs without a runpy warning.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .load import Case, apply_overrides, load_case, load_case_data, validate

__all__ = ["Case", "apply_overrides", "load_case", "load_case_data", "validate"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from . import load

        return getattr(load, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
