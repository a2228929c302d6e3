"""Printing reports as text or, with ``--json``, as machine-readable JSON."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from typing import Any


def add_json_flag(parser: argparse.ArgumentParser) -> None:
    """Give a reporting subcommand its ``--json`` option."""
    parser.add_argument("--json", action="store_true", help="print machine-readable JSON")


def _default(obj: Any) -> Any:
    import numpy as np

    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if hasattr(obj, "__fspath__"):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def to_json(report: Any) -> str:
    return json.dumps(report, indent=2, default=_default)


def emit(report: dict, args: argparse.Namespace, text: Callable[[dict], str]) -> None:
    """Print ``report`` as JSON if ``args.json`` is set, else as ``text(report)``."""
    if getattr(args, "json", False):
        sys.stdout.write(to_json(report) + "\n")
    else:
        sys.stdout.write(text(report).rstrip("\n") + "\n")
