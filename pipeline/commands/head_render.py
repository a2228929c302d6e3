"""``mpeg4face head render``."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``head render`` to the ``head`` subparsers."""
