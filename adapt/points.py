"""FeaturePoints: MPEG-4 feature points marked on a photo, in pixels.

Pixel convention: x to the right, y down, (0, 0) at the centre of the top-left pixel.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class FeaturePoints:
    """Feature points on one photo.

    Attributes
    ----------
    points : feature point id (``"9.3"``) -> (2,) float64 pixel position (x right, y down).
    estimated : ids whose position was estimated from other points, not marked.
    source : where the points came from (a path or a format name), for error messages.
    image_size : (width, height) in pixels, if known.
    """

    points: dict[str, np.ndarray]
    estimated: frozenset[str] = field(default_factory=frozenset)
    source: str = ""
    image_size: tuple[int, int] | None = None

    def __post_init__(self) -> None:
        pts = {}
        for key, value in self.points.items():
            arr = np.asarray(value, dtype=np.float64).reshape(2).copy()
            arr.setflags(write=False)
            pts[str(key)] = arr
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "estimated", frozenset(self.estimated))

    def __contains__(self, fp: str) -> bool:
        return fp in self.points

    def __getitem__(self, fp: str) -> np.ndarray:
        return self.points[fp]

    def ids(self) -> list[str]:
        """Feature point ids, sorted by group then index (2.1, 2.2, ..., 11.6)."""
        return sorted(self.points, key=fp_sort_key)

    def array(self, ids: list[str] | tuple[str, ...]) -> np.ndarray:
        """(len(ids), 2) float64 positions of ``ids``, in order."""
        return np.array([self.points[i] for i in ids], dtype=np.float64).reshape(-1, 2)


def fp_sort_key(fp: str) -> tuple[int, int]:
    """Sort key for feature point ids: ``"2.10"`` sorts after ``"2.9"``."""
    group, _, index = fp.partition(".")
    return int(group), int(index or 0)
