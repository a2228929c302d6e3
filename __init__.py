"""mpeg4face: a personalised MPEG-4 talking head from one frontal photo and a script.

Subpackages, from the ground floor up (nothing imports upward):

- :mod:`mpeg4face.fap`      the standard's tables, FAPU, FAPStream, .fap and viseme formats,
  TTS, coarticulation, and the Face Animation Table maths on plain arrays.
- :mod:`mpeg4face.assets`   the generic head, its generators and the HeadModel loader.
- :mod:`mpeg4face.adapt`    adaptation of the generic head to one photo (the paper).
- :mod:`mpeg4face.render`   offscreen OpenGL rendering.
- :mod:`mpeg4face.pipeline` the command line and orchestration.

Conventions (MPEG-4): x is the face's own left, y up, z forward; model units are millimetres;
FAP values are integers in FAPU; AU = 1e-5 rad; times are integer milliseconds (``*_ms``).
"""

__version__ = "0.1.0"
