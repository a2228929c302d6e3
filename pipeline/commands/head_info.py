"""``mpeg4face head info``."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``head info`` to the ``head`` subparsers."""
