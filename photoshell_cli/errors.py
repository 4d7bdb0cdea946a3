"""The few typed errors photoshell raises.

Every message names what is wrong (a file, a key, a value) and what is allowed.
Only the CLI turns these into a one-line message and an exit code; library code
raises them and never prints or exits.
"""

from __future__ import annotations


class PhotoshellError(Exception):
    """Base of every error photoshell reports to a user."""

    exit_code = 1


class CaseError(PhotoshellError):
    """A case file (or a ``--set`` override) is malformed or out of range."""

    exit_code = 2

    def __init__(self, message: str, *, file: str | None = None, key: str | None = None):
        self.file = file
        self.key = key
        prefix = f"{file}: " if file else ""
        prefix += f"{key}: " if key else ""
        super().__init__(prefix + message)


class MeshError(PhotoshellError):
    """A mesh cannot be built or read, or fails a validity check."""

    exit_code = 3


class ConvergenceError(PhotoshellError):
    """Newton or the load stepping failed after all retries were spent."""

    exit_code = 4

    def __init__(self, message: str, *, step: int | None = None, time: float | None = None):
        self.step = step
        self.time = time
        super().__init__(message)


class OutputError(PhotoshellError):
    """An output folder or file cannot be written (or must not be)."""

    exit_code = 5


class DiskSpaceError(OutputError):
    """The output folder's disk is (nearly) full: the run did not start, or stopped
    cleanly between steps; it can be continued once there is room."""
