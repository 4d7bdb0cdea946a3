"""photoshell: light-driven deformation of photoactive thin sheets and shells.

Importing the package is cheap: numba, scipy and meshio are imported only by
the modules that need them, so ``photoshell --help`` starts instantly.
"""

__version__ = "0.1.0"
