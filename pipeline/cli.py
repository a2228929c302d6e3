"""The ``mpeg4face`` command.

Exit status: 0 on success, 2 for bad input (an :class:`~mpeg4face.fap.errors.InputError`,
whose message names the file, the line and the fix), 1 for a failed check.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
import warnings

from mpeg4face import __version__
from mpeg4face.fap.errors import InputError
from mpeg4face.pipeline.commands import MODULES


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mpeg4face",
        description="A personalised MPEG-4 talking head from one frontal photo and a script.",
    )
    parser.add_argument("--version", action="version", version=f"mpeg4face {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in MODULES:
        module = importlib.import_module(f"mpeg4face.pipeline.commands.{name}")
        module.register(sub)
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None):  # noqa: ANN001
    sys.stderr.write(f"warning: {message}\n")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    if not getattr(args, "func", None):
        parser.print_help()
        return 0 if args.command is None else 2
    previous = warnings.showwarning
    warnings.showwarning = _show_warning
    try:
        return int(args.func(args) or 0)
    except InputError as error:
        sys.stderr.write(f"error: {error}\n")
        return 2
    finally:
        warnings.showwarning = previous


if __name__ == "__main__":
    sys.exit(main())
