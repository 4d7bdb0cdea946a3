"""Stop cleanly on SIGINT / SIGTERM: a flag that the long loops (a run's steps, a
sweep's members) read between units of work."""

from __future__ import annotations

import signal
from contextlib import contextmanager


@contextmanager
def stop_flag():
    """SIGINT / SIGTERM set ``flag["stop"]`` (the signal's name); a second SIGINT raises
    KeyboardInterrupt (stop at once). Only in the main thread: elsewhere the handlers
    cannot be set and the flag never sets."""
    flag: dict = {"stop": None}

    def handler(signum, frame):
        if flag["stop"] is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        flag["stop"] = signal.Signals(signum).name

    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            old[sig] = signal.signal(sig, handler)
        except ValueError:  # not the main thread
            pass
    try:
        yield flag
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
