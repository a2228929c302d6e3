"""Immutable arrays for the frozen artifacts (FAPStream, HeadModel, ...)."""

from __future__ import annotations

import numpy as np


def is_frozen(a: np.ndarray) -> bool:
    """True when nothing can write to ``a``: it and every array it views are read-only."""
    while True:
        if a.flags.writeable:
            return False
        base = a.base
        if base is None:
            return True
        if not isinstance(base, np.ndarray):
            return False
        a = base


def readonly(a, *, dtype=None) -> np.ndarray:
    """``a`` as a C-contiguous read-only array of ``dtype``.

    Shared without a copy when it already is one and nothing can write to it (e.g. another
    artifact's array, or a reader's freshly built array that it froze); otherwise a read-only
    copy, so that the caller's array can never change an artifact behind its back.
    """
    if (
        isinstance(a, np.ndarray)
        and (dtype is None or a.dtype == np.dtype(dtype))
        and a.flags.c_contiguous
        and is_frozen(a)
    ):
        return a
    out = np.array(a, dtype=dtype, copy=True, order="C")
    out.setflags(write=False)
    return out
