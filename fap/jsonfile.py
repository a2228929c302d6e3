"""Reading our own JSON data files, with errors naming the file, the line and the fix."""

from __future__ import annotations

import json
from pathlib import Path

from .errors import InputError


def read_json(path: str | Path, *, what: str, fix: str = "") -> object:
    """The parsed JSON document in ``path``.

    ``what`` names the file in messages (``"face animation table"``); ``fix`` is appended to the
    message of a malformed file (``"rebuild it with ..."``).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{what} not found; check the path", path=path) from None
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"cannot read the {what} ({error})", path=path) from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as error:
        tail = f"; {fix}" if fix else ""
        raise InputError(
            f"{what} is not valid JSON ({error.msg}){tail}", path=path, line=error.lineno
        ) from None
