"""Amazon Polly speech marks (JSON lines).

Each line is one JSON object ``{"time": ms, "type": "viseme"|"word"|"sentence"|"ssml",
"value": ...}``; only ``viseme`` marks are used. ``time`` is the onset in ms from the start of
the audio; a viseme lasts until the next one. Polly gives no end for the last viseme: it lasts
:data:`~mpeg4face.fap.visemes.DEFAULT_LAST_MS` (100 ms). Polly's visemes (en-US table: ``p f T t
k S s r a e E @ i o O u sil``) map to MPEG-4 by the ``polly`` set of
``fap/data/phoneme_visemes.json``.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import InputError
from ..phonemes import viseme_set
from . import VisemeReader, VisemeTrack, map_label, onsets_to_segments, read_text


def read_polly(path: str | Path) -> VisemeTrack:
    """Read Polly speech marks; InputError naming the line for malformed or unordered marks."""
    path = Path(path)
    table = viseme_set("polly")
    onsets = []
    labels = []
    for number, line in enumerate(read_text(path).splitlines(), start=1):
        if not line.strip():
            continue
        try:
            mark = json.loads(line)
        except json.JSONDecodeError as error:
            raise InputError(
                f"not a JSON speech mark ({error.msg}); each line must be one JSON object",
                path=path,
                line=number,
            ) from None
        if not isinstance(mark, dict) or "time" not in mark or "type" not in mark:
            raise InputError('a speech mark needs "time" and "type"', path=path, line=number)
        if mark["type"] != "viseme":
            continue
        time = mark["time"]
        if isinstance(time, bool) or not isinstance(time, int | float) or time < 0:
            raise InputError(f"time {time!r} must be non-negative ms", path=path, line=number)
        value = str(mark.get("value", ""))
        targets = map_label(value, table, what="Polly viseme", path=path, line=number)
        onsets.append((int(round(time)), value, targets, number))
        labels.append((value, int(round(time))))
    if not onsets:
        raise InputError("no viseme speech marks in the file", path=path)
    segments = onsets_to_segments(onsets, path=path)
    phonemes = tuple(
        (lab, t, labels[k + 1][1] if k + 1 < len(labels) else segments[-1][1])
        for k, (lab, t) in enumerate(labels)
    )
    return VisemeTrack(segments=tuple(segments), source=str(path), phonemes=phonemes)


def _sniff(head: str) -> bool:
    first = next((ln for ln in head.splitlines() if ln.strip()), "")
    try:
        mark = json.loads(first)
    except json.JSONDecodeError:
        return False
    return isinstance(mark, dict) and "time" in mark and "type" in mark and "value" in mark


READER = VisemeReader(
    name="polly",
    description="Amazon Polly speech marks (JSON lines; viseme marks)",
    suffixes=(".jsonl", ".marks", ".json", ".txt"),
    sniff=_sniff,
    read=read_polly,
)
