"""Benchmark: text to .fap, the TTS real-time factor, and eSpeak-vs-Polly viseme agreement.

Run: ``.venv/bin/python bench/bench_speech.py [--repeats 7] [--data ../shared/data]``

Cases (median of the repeats):

- TTS real-time factor (RTF) = synthesis time / audio duration, for a sentence and a paragraph,
  in English and German (eSpeak NG through ctypes; < 1 means faster than real time);
- text to .fap, stage by stage: synthesis, phonemes -> visemes, coarticulation to a 25-fps
  FAP stream, writing the .fap, and the whole ``speak`` (wav + phonemes.json + visemes.json +
  .fap, atomically) -- the ratio column is each stage's share of the whole;
- agreement of the MPEG-4 visemes from eSpeak NG and Amazon Polly on "Mary had a little lamb."
  (shared data: eSpeak 1.51 phoneme events, Polly speech marks; also our live 1.52 synthesis):
  the fraction of the 1-ms instants on which both show the same viseme, strict, over speech
  only, and with MPEG-4 visemes 4 (t d) and 8 (n l) counted as one, since Polly's viseme ``t``
  is t d n l. "raw" compares both tracks on their own clocks (ms against ms); "norm" maps each
  track's speech span (first to last non-silent viseme) onto [0, 1] first, so that a different
  speaking rate or lead-in does not count as disagreement; "seq" ignores timing altogether: the
  longest common subsequence of the two viseme sequences (silence dropped, repeats merged) over
  the longer sequence. On this sentence the spans are nearly equal (eSpeak 0-1212 ms, Polly
  6-1182 ms), so normalising changes little; the sequences agree far better than the timings,
  i.e. most disagreement is where inside the utterance each engine puts its phoneme boundaries.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from _timing import median_seconds

from mpeg4face.fap import tts
from mpeg4face.fap.coarticulation import visemes_to_faps
from mpeg4face.fap.fapfile import write_fap
from mpeg4face.fap.visemes import read_visemes, viseme_agreement, viseme_sequence_agreement
from mpeg4face.pipeline.commands.speech import speak_to_folder

SENTENCE = "Mary had a little lamb, its fleece was white as snow."
PARAGRAPH = (
    "The quick brown fox jumps over the lazy dog. A talking head needs its lips to close on "
    "every p, b and m, and to open wide on the vowels. We synthesise the speech offline, map "
    "each phoneme to one of the fifteen MPEG-4 visemes, and blend them into a stream of facial "
    "animation parameters, twenty-five frames a second, as long as the audio itself."
)
GERMAN = "Zwölf Boxkämpfer jagen Viktor quer über den großen Sylter Deich."


def _median_time(fn, repeats: int) -> float:
    return median_seconds(fn, repeats)


def bench_rtf(repeats: int) -> list[tuple[str, float, float, float]]:
    rows = []
    for name, text, voice in (
        ("sentence, en-us", SENTENCE, "en-us"),
        ("paragraph, en-us", PARAGRAPH, "en-us"),
        ("sentence, de", GERMAN, "de"),
    ):
        speech = tts.synthesize(text, voice=voice)  # warm-up (and the duration)
        t = _median_time(lambda text=text, voice=voice: tts.synthesize(text, voice=voice), repeats)
        rows.append((name, speech.duration_ms / 1000.0, t, t / (speech.duration_ms / 1000.0)))
    return rows


def bench_pipeline(repeats: int) -> tuple[list[tuple[str, float]], float]:
    speech = tts.synthesize(PARAGRAPH)
    track = tts.speech_to_track(speech)
    stream = visemes_to_faps(track, duration_ms=speech.duration_ms)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        stages = [
            ("synthesis (eSpeak NG)", lambda: tts.synthesize(PARAGRAPH)),
            ("phonemes -> visemes", lambda: tts.speech_to_track(speech)),
            (
                "coarticulation -> FAPStream",
                lambda: visemes_to_faps(track, duration_ms=speech.duration_ms),
            ),
            ("write .fap", lambda: write_fap(stream, out / "a.fap")),
            (
                "speak: text -> 4 files",
                lambda: speak_to_folder(PARAGRAPH, out / "s", voice="en-us", rate=175, fps=25.0),
            ),
        ]
        rows = [(name, _median_time(fn, repeats)) for name, fn in stages]
    return rows, speech.duration_ms / 1000.0


def bench_agreement(data: Path) -> list[tuple[str, str, float, float, float, float]]:
    """Rows (pair, set, raw strict, raw speech-only, normalised, sequence) for the strict
    MPEG-4 visemes and for 4 = 8."""
    polly = read_visemes(
        data / "visemes/polly/polly_doc_example1_MaryLamb_Joanna_viseme_word_sentence.jsonl"
    )
    espeak_151 = read_visemes(data / "visemes/espeak/espeak_en-us_mary_ipa.events.json")
    live = tts.speech_to_track(tts.synthesize("Mary had a little lamb."))
    rows = []
    for name, track in (
        ("eSpeak 1.51 events vs Polly", espeak_151),
        ("eSpeak 1.52 live vs Polly", live),
    ):
        for set_name, eq in (("15", ()), ("4=8", [{4, 8}])):
            matches, n_a, n_b = viseme_sequence_agreement(track, polly, equivalent=eq)
            rows.append(
                (
                    name,
                    set_name,
                    viseme_agreement(track, polly, equivalent=eq),
                    viseme_agreement(track, polly, speech_only=True, equivalent=eq),
                    viseme_agreement(track, polly, normalise_time=True, equivalent=eq),
                    matches / max(n_a, n_b),
                )
            )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument(
        "--data", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "data"
    )
    args = parser.parse_args(argv)

    print(f"eSpeak NG {tts.engine_version()}, median of {args.repeats}\n")
    print("TTS real-time factor (synthesis time / audio duration)")
    print(f"  {'case':<22}{'audio s':>9}{'synth ms':>10}{'RTF':>9}")
    for name, audio_s, t, rtf in bench_rtf(args.repeats):
        print(f"  {name:<22}{audio_s:>9.2f}{1000 * t:>10.1f}{rtf:>9.4f}")

    rows, audio_s = bench_pipeline(args.repeats)
    total = rows[-1][1]
    print(f"\nText to .fap ({audio_s:.1f} s paragraph, 25 fps)")
    print(f"  {'stage':<30}{'ms':>9}{'ratio':>8}{'x real time':>13}")
    for name, t in rows:
        print(f"  {name:<30}{1000 * t:>9.2f}{t / total:>8.2f}{audio_s / t:>13.0f}")

    if (args.data / "visemes").is_dir():
        print('\nViseme agreement, "Mary had a little lamb." (fraction of time, 1-ms steps)')
        print(f"  {'pair':<30}{'visemes':>8}{'raw':>8}{'raw sp.':>8}{'norm':>8}{'seq':>8}")
        for name, set_name, raw, speech, norm, seq in bench_agreement(args.data):
            print(f"  {name:<30}{set_name:>8}{raw:>8.3f}{speech:>8.3f}{norm:>8.3f}{seq:>8.3f}")
    else:
        print(
            f"\n(agreement skipped: no shared data at {args.data}; pass --data DIR)",
            file=sys.stderr,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
