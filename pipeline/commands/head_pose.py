"""``mpeg4face head pose``."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``head pose`` to the ``head`` subparsers."""
