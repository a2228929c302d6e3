"""Oculus / Meta OVRLipSync viseme frames (CSV).

OVRLipSync reports, per audio frame, 15 viseme weights in the order ``sil PP FF TH DD kk CH SS
nn RR aa E ih oh ou`` -- the MPEG-4 visemes 0-14 one to one. The SDK writes no file; we accept
a CSV dump of those frames with a header row::

    time_ms,sil,PP,FF,TH,DD,kk,CH,SS,nn,RR,aa,E,ih,oh,ou
    0,0.9,0.02,0,0,0,0,0,0,0,0,0.08,0,0,0,0
    10,0.1,0.85,0,0,0,0,0,0,0,0,0.05,0,0,0,0

The first column is the frame time: ``time_ms`` (ms) or ``time``/``time_s`` (seconds). The viseme
columns may come in any order (matched by name, case-sensitive as above) and all 15 must be
present. Commas, tabs or semicolons separate fields; lines starting with ``#`` are comments.
Each frame shows the viseme of largest weight (the first on ties); a frame lasts until the next
one, the last one as long as the median frame step.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from ..phonemes import viseme_set
from . import VisemeReader, VisemeTrack, intervals_to_segments, read_text

NAMES = ("sil", "PP", "FF", "TH", "DD", "kk", "CH", "SS", "nn", "RR", "aa", "E", "ih", "oh", "ou")
_TIME_COLUMNS = {"time_ms": 1.0, "time": 1000.0, "time_s": 1000.0}


def _delimiter(header: str) -> str:
    for d in (",", "\t", ";"):
        if d in header:
            return d
    return ","


def read_oculus(path: str | Path) -> VisemeTrack:
    """Read an OVRLipSync frame CSV (see the module docstring)."""
    path = Path(path)
    table = viseme_set("oculus")
    rows = [
        (n, ln)
        for n, ln in enumerate(read_text(path).splitlines(), 1)
        if ln.strip() and not ln.lstrip().startswith("#")
    ]
    if not rows:
        raise InputError("empty file: expected a header row and viseme frames", path=path)
    hline, header = rows[0]
    delim = _delimiter(header)
    cols = [c.strip() for c in header.split(delim)]
    if cols[0] not in _TIME_COLUMNS:
        raise InputError(
            f"the first column must be time_ms, time or time_s, not {cols[0]!r}",
            path=path,
            line=hline,
        )
    missing = [name for name in NAMES if name not in cols[1:]]
    if missing:
        raise InputError(f"missing viseme columns: {' '.join(missing)}", path=path, line=hline)
    scale = _TIME_COLUMNS[cols[0]]
    index = [cols.index(name) for name in NAMES]
    frames = []
    for number, line in rows[1:]:
        fields = [f.strip() for f in line.split(delim)]
        if len(fields) != len(cols):
            raise InputError(
                f"expected {len(cols)} fields, found {len(fields)} (truncated line?)",
                path=path,
                line=number,
            )
        try:
            t = float(fields[0]) * scale
            weights = np.array([float(fields[i]) for i in index])
        except ValueError:
            raise InputError("fields must be numbers", path=path, line=number) from None
        if not np.isfinite(t) or t < 0 or not np.all(np.isfinite(weights)):
            raise InputError("time and weights must be finite, time >= 0", path=path, line=number)
        frames.append((int(round(t)), int(np.argmax(weights)), number))
    if not frames:
        raise InputError("no frames after the header row", path=path)
    times = [f[0] for f in frames]
    step = int(np.median(np.diff(times))) if len(times) > 1 else 10
    intervals = []
    for k, (t, v, number) in enumerate(frames):
        end = frames[k + 1][0] if k + 1 < len(frames) else t + max(step, 1)
        if end < t:
            raise InputError(
                f"time goes backwards: frame at {end} ms follows {t} ms",
                path=path,
                line=frames[k + 1][2],
            )
        name = NAMES[v]
        intervals.append((t, end, name, table[name], number))
    segments = intervals_to_segments(intervals, path=path)
    return VisemeTrack(segments=tuple(segments), source=str(path))


def _sniff(head: str) -> bool:
    first = next((ln for ln in head.splitlines() if ln.strip() and not ln.startswith("#")), "")
    cols = [c.strip() for c in first.split(_delimiter(first))]
    return bool(cols) and cols[0] in _TIME_COLUMNS and all(n in cols for n in ("sil", "PP", "ou"))


READER = VisemeReader(
    name="oculus",
    description="Oculus/Meta OVRLipSync frames: CSV of time + 15 viseme weights (sil..ou)",
    suffixes=(".csv", ".tsv", ".txt"),
    sniff=_sniff,
    read=read_oculus,
)
