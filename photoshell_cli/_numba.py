"""Numba set-up shared by every kernel module.

Import this module (never ``numba`` directly) from kernel modules. It points
``NUMBA_CACHE_DIR`` at a writable per-user folder *before* numba is imported,
unless the user already set it: with ``cache=True`` and a read-only install
(site-packages owned by root, a shared cluster file system) numba otherwise
fails at import with "no locator available". Numba's cache is safe for many
processes at once (it writes index files atomically), so one folder on a
shared file system serves a whole sweep. The default folder is
``~/.cache/photoshell/numba/<version>-<digest of the kernel sources>`` (see
:func:`kernel_digest`); a folder the user sets is used as it is, so clear it
after upgrading photoshell.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def kernel_digest() -> str:
    """A digest of every source file that numba compiles.

    Numba keys a cached function by its own file's path and modification time
    only, so a change in a kernel it calls (``geometry.py`` under
    ``bending.py``) would leave a stale object in the cache. The default cache
    folder is therefore one per digest of all kernel sources together.
    """
    h = hashlib.sha1()
    for path in sorted(_PACKAGE.glob("kernels/*.py")) + [_PACKAGE / "shell" / "assembly.py"]:
        h.update(path.read_bytes())
    return h.hexdigest()[:12]


def default_cache_dir() -> Path:
    """The folder photoshell points numba's cache at when the user did not."""
    from . import __version__

    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "photoshell" / "numba" / f"{__version__}-{kernel_digest()}"


def configure_cache() -> str:
    """Set ``NUMBA_CACHE_DIR`` unless set; create the folder; return it."""
    path = os.environ.get("NUMBA_CACHE_DIR")
    if not path:
        path = str(default_cache_dir())
        os.environ["NUMBA_CACHE_DIR"] = path
    try:
        Path(path).mkdir(parents=True, exist_ok=True)
    except OSError:
        # An unwritable cache folder only costs compile time; numba then warns.
        pass
    return path


configure_cache()

import numba  # noqa: E402  (must follow configure_cache)


def jit(func):
    """Decorator for every serial kernel: compiled lazily on first call, cached on disk.

    No eager signatures: one specialisation per argument types, so a term a
    case does not use, passed as ``None``, is pruned and never compiled.
    """
    return numba.njit(cache=True, nogil=True, error_model="numpy")(func)
