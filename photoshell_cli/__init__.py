"""photoshell: light-driven deformation of photoactive thin sheets and shells.

Importing the package is cheap: numba, scipy and meshio are imported only by
the modules that need them, so ``photoshell --help`` starts instantly.

From Python: ``from photoshell_cli import api`` (docs/guide/api.md). The functions stay in
:mod:`photoshell_cli.api`, since ``photoshell_cli.run`` is the module that runs a case.
"""

__version__ = "0.2.0"


def __getattr__(name: str):
    if name == "api":  # ``import photoshell_cli; photoshell_cli.api.run(...)``
        import importlib

        return importlib.import_module(f"{__name__}.api")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
