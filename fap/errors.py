"""Errors that reach a user. Every one names the file, the line (where there is one) and the fix."""

from __future__ import annotations

from pathlib import Path


class InputError(ValueError):
    """Bad input from a user's file or argument.

    The command line prints ``str(error)`` and exits with status 2, writing nothing.

    Parameters
    ----------
    message : what is wrong and how to fix it.
    path : the offending file, if any.
    line : 1-based line number in ``path``, if any.
    """

    def __init__(self, message: str, *, path: str | Path | None = None, line: int | None = None):
        self.message = message
        self.path = None if path is None else str(path)
        self.line = line
        where = ""
        if self.path is not None:
            where = self.path + (f":{line}" if line is not None else "") + ": "
        super().__init__(where + message)
