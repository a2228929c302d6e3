"""Read the user's photo: any size, JPEG or PNG (or anything else OpenCV decodes).

Returns ``(h, w, 3) uint8`` RGB. Grey images are expanded to three channels, an alpha channel is
dropped (the photo is the texture; transparency has no meaning for it), 16-bit images are scaled
to 8 bits. Every failure is an InputError naming the file: missing, a directory, empty, not an
image, truncated or corrupt.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..fap.errors import InputError

_JPEG_SOI = b"\xff\xd8"
_JPEG_EOI = b"\xff\xd9"
_JPEG_SOS = b"\xff\xda"
_PNG_SIG = b"\x89PNG\r\n\x1a\n"


def _check_complete(data: bytes, path: Path) -> None:
    """Reject truncated JPEG/PNG files that a decoder would half-decode without failing."""
    if data.startswith(_JPEG_SOI):
        last_scan = data.rfind(_JPEG_SOS)
        if last_scan < 0 or data.find(_JPEG_EOI, last_scan) < 0:
            raise InputError(
                "the JPEG file is truncated (no end-of-image marker after its last scan); "
                "copy or download it again",
                path=path,
            )
    elif data.startswith(_PNG_SIG) and b"IEND" not in data[-64:]:
        raise InputError(
            "the PNG file is truncated (no IEND chunk at its end); copy or save it again",
            path=path,
        )


def decode_photo(data: bytes, *, source: str | Path = "<bytes>") -> np.ndarray:
    """(h, w, 3) uint8 RGB from encoded image bytes; ``source`` names it in errors."""
    import cv2

    path = Path(source)
    if len(data) == 0:
        raise InputError("the photo file is empty (0 bytes)", path=path)
    _check_complete(data, path)
    buf = np.frombuffer(data, dtype=np.uint8)
    img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError(
            "cannot decode the photo: not an image OpenCV reads, or corrupt; use a JPEG or PNG",
            path=path,
        )
    if img.ndim == 2:
        img = img[:, :, None]
    if img.dtype == np.uint16:
        img = (img.astype(np.float64) / 257.0 + 0.5).astype(np.uint8)
    elif img.dtype != np.uint8:
        raise InputError(f"unsupported pixel type {img.dtype}; use an 8-bit JPEG or PNG", path=path)
    h, w, c = img.shape
    if h == 0 or w == 0:
        raise InputError("the photo has no pixels (0 width or height)", path=path)
    if c == 1:
        rgb = np.repeat(img, 3, axis=2)
    elif c == 3:
        rgb = img[:, :, ::-1]
    elif c == 4:
        rgb = img[:, :, 2::-1]
    else:
        raise InputError(f"the photo has {c} channels; expected grey, RGB or RGBA", path=path)
    return np.ascontiguousarray(rgb)


def read_photo(path: str | Path) -> np.ndarray:
    """(h, w, 3) uint8 RGB pixels of the photo at ``path``.

    >>> img = read_photo("face.jpg")  # doctest: +SKIP
    >>> img.shape, img.dtype  # doctest: +SKIP
    ((480, 640, 3), dtype('uint8'))
    """
    path = Path(path)
    if not path.exists():
        raise InputError("photo not found; check the path", path=path)
    if not path.is_file():
        raise InputError("the photo path is not a file", path=path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise InputError(f"cannot read the photo: {e.strerror}", path=path) from e
    return decode_photo(data, source=path)


def photo_size(image: np.ndarray) -> tuple[int, int]:
    """(width, height) of an (h, w, 3) image, the order ``FeaturePoints.image_size`` uses."""
    return int(image.shape[1]), int(image.shape[0])
