"""Azure Speech viseme events (SAPI 5 viseme ids 0-21).

Azure's ``VisemeReceived`` event carries ``AudioOffset`` (in ticks of 100 ns from the start of
the audio) and ``VisemeId`` (0-21, the SAPI 5 SPVISEMES numbering). Azure writes no file
itself; we accept the obvious dump of those events, in any of these shapes:

* a JSON array of events: ``[{"AudioOffset": 500000, "VisemeId": 21}, ...]``;
* a JSON object with the array under ``"visemes"`` or ``"events"``;
* JSON lines, one event object per line.

Key spellings accepted: ``AudioOffset`` / ``audioOffset`` / ``audio_offset`` and
``VisemeId`` / ``visemeId`` / ``viseme_id``; other keys (``Animation``...) are ignored.
Each viseme lasts until the next event; the last one
:data:`~mpeg4face.fap.visemes.DEFAULT_LAST_MS`. Ids 9 (aw), 10 (oy) and 11 (ay) are diphthongs
and give two MPEG-4 targets (``azure`` set of ``fap/data/phoneme_visemes.json``).
"""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import InputError
from ..phonemes import viseme_set
from . import VisemeReader, VisemeTrack, line_of, map_label, onsets_to_segments, read_text

TICKS_PER_MS = 10_000
_OFFSET_KEYS = ("AudioOffset", "audioOffset", "audio_offset")
_ID_KEYS = ("VisemeId", "visemeId", "viseme_id")


def _get(event: dict, keys: tuple[str, ...]):  # noqa: ANN202
    for key in keys:
        if key in event:
            return event[key]
    return None


def _events(text: str, path: Path) -> list[tuple[object, int | None]]:
    """(event, line) pairs from any of the accepted shapes."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as error:
        if not text.lstrip().startswith("{"):
            raise InputError(
                f"not valid JSON ({error.msg})", path=path, line=error.lineno
            ) from None
        doc = None  # JSON lines
    if isinstance(doc, dict) and ("visemes" in doc or "events" in doc):
        doc = doc.get("visemes", doc.get("events"))
        if not isinstance(doc, list):
            raise InputError('"visemes" must be a list of viseme events', path=path)
    if isinstance(doc, dict):
        doc = [doc]
    if isinstance(doc, list):
        key = next((k for k in _OFFSET_KEYS if k in text), _OFFSET_KEYS[0])
        return [(e, line_of(text, f'"{key}"', i)) for i, e in enumerate(doc)]
    if doc is not None:
        raise InputError(
            'expected a list of viseme events (or an object with "visemes": [...])', path=path
        )
    out = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            out.append((json.loads(line), number))
        except json.JSONDecodeError as error:
            raise InputError(
                f"not a JSON viseme event ({error.msg})", path=path, line=number
            ) from None
    return out


def read_azure(path: str | Path) -> VisemeTrack:
    """Read Azure / SAPI viseme events (see the module docstring)."""
    path = Path(path)
    table = viseme_set("azure")
    onsets = []
    for event, line in _events(read_text(path), path):
        if not isinstance(event, dict):
            raise InputError("a viseme event must be a JSON object", path=path, line=line)
        offset, vid = _get(event, _OFFSET_KEYS), _get(event, _ID_KEYS)
        if offset is None or vid is None:
            raise InputError(
                "a viseme event needs AudioOffset (100-ns ticks) and VisemeId (0-21)",
                path=path,
                line=line,
            )
        if isinstance(offset, bool) or not isinstance(offset, int | float) or offset < 0:
            raise InputError(
                f"AudioOffset {offset!r} must be non-negative ticks", path=path, line=line
            )
        if isinstance(vid, bool) or not isinstance(vid, int):
            raise InputError(f"VisemeId {vid!r} must be an integer 0-21", path=path, line=line)
        targets = map_label(str(vid), table, what="Azure/SAPI viseme id", path=path, line=line)
        onsets.append((int(round(offset / TICKS_PER_MS)), str(vid), targets, line))
    if not onsets:
        raise InputError("no viseme events in the file", path=path)
    segments = onsets_to_segments(onsets, path=path)
    return VisemeTrack(segments=tuple(segments), source=str(path))


def _sniff(head: str) -> bool:
    return any(k in head for k in _ID_KEYS) and any(k in head for k in _OFFSET_KEYS)


READER = VisemeReader(
    name="azure",
    description="Azure Speech / SAPI 5 viseme events (AudioOffset in 100-ns ticks, VisemeId 0-21)",
    suffixes=(".json", ".jsonl"),
    sniff=_sniff,
    read=read_azure,
)
