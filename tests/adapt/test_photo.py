"""read_photo: real JPEG/PNG files of any size, and clear errors for bad ones."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from mpeg4face.adapt.photo import decode_photo, photo_size, read_photo
from mpeg4face.fap.errors import InputError


def _pattern(h: int, w: int) -> np.ndarray:
    """(h, w, 3) uint8 RGB with distinct channels: R = x, G = y, B = 200."""
    img = np.zeros((h, w, 3), np.uint8)
    img[..., 0] = np.arange(w)[None, :] % 256
    img[..., 1] = np.arange(h)[:, None] % 256
    img[..., 2] = 200
    return img


def _write(path, rgb, *params):
    ok, buf = cv2.imencode(path.suffix, np.ascontiguousarray(rgb[..., ::-1]), list(params))
    assert ok
    path.write_bytes(buf.tobytes())
    return path


@pytest.mark.parametrize(("h", "w"), [(1, 1), (37, 53), (480, 640)])
def test_png_exact_any_size(tmp_path, h, w):
    rgb = _pattern(h, w)
    img = read_photo(_write(tmp_path / "a.png", rgb))
    assert img.dtype == np.uint8 and img.shape == (h, w, 3)
    np.testing.assert_array_equal(img, rgb)  # RGB order, lossless
    assert photo_size(img) == (w, h)


def test_jpeg_close(tmp_path):
    rgb = _pattern(64, 96)
    img = read_photo(_write(tmp_path / "a.jpg", rgb, cv2.IMWRITE_JPEG_QUALITY, 98))
    assert img.shape == (64, 96, 3)
    assert np.abs(img.astype(int) - rgb).mean() < 3.0
    assert abs(int(img[..., 2].mean()) - 200) <= 2  # blue stays in channel 2


def test_grey_rgba_and_16bit(tmp_path):
    grey = np.arange(60, dtype=np.uint8).reshape(6, 10)
    assert cv2.imwrite(str(tmp_path / "g.png"), grey)
    img = read_photo(tmp_path / "g.png")
    assert img.shape == (6, 10, 3) and (img == grey[..., None]).all()
    bgra = np.zeros((4, 5, 4), np.uint8)
    bgra[..., 0], bgra[..., 2], bgra[..., 3] = 10, 250, 7
    assert cv2.imwrite(str(tmp_path / "a.png"), bgra)
    img = read_photo(tmp_path / "a.png")
    assert img.shape == (4, 5, 3) and tuple(img[0, 0]) == (250, 0, 10)
    deep = np.full((3, 3, 3), 65535, np.uint16)
    assert cv2.imwrite(str(tmp_path / "d.png"), deep)
    assert (read_photo(tmp_path / "d.png") == 255).all()


@pytest.mark.data
def test_real_photos(shared_data):
    faces = shared_data / "faces"
    assert read_photo(faces / "aflw2000" / "image00050.jpg").shape == (450, 450, 3)
    lfpw = read_photo(faces / "lfpw" / "lfpw_trainset_image_0001.png")
    assert lfpw.ndim == 3 and lfpw.dtype == np.uint8
    assert read_photo(faces / "dlib" / "2008_001009.jpg").shape == (480, 360, 3)


def test_missing_and_directory(tmp_path):
    with pytest.raises(InputError, match=r"nope.jpg: photo not found"):
        read_photo(tmp_path / "nope.jpg")
    with pytest.raises(InputError, match="the photo path is not a file"):
        read_photo(tmp_path)


def test_empty(tmp_path):
    (tmp_path / "e.jpg").write_bytes(b"")
    with pytest.raises(InputError, match=r"e.jpg: the photo file is empty \(0 bytes\)"):
        read_photo(tmp_path / "e.jpg")


def test_not_an_image(tmp_path):
    (tmp_path / "t.png").write_text("this is text, not a picture")
    with pytest.raises(InputError, match=r"t.png: cannot decode the photo"):
        read_photo(tmp_path / "t.png")


def test_truncated_jpeg(tmp_path):
    path = _write(tmp_path / "a.jpg", _pattern(120, 160), cv2.IMWRITE_JPEG_QUALITY, 90)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match=r"a.jpg: the JPEG file is truncated"):
        read_photo(path)


def test_truncated_png(tmp_path):
    path = _write(tmp_path / "a.png", _pattern(120, 160))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 30])
    with pytest.raises(InputError, match=r"a.png: the PNG file is truncated"):
        read_photo(path)


def test_corrupt_png_body(tmp_path):
    path = _write(tmp_path / "c.png", _pattern(50, 50))
    data = bytearray(path.read_bytes())
    data[40:200] = b"\x00" * 160  # destroy IHDR/IDAT, keep the signature and IEND
    path.write_bytes(bytes(data))
    with pytest.raises(InputError, match="cannot decode the photo"):
        read_photo(path)


def test_decode_bytes_names_source():
    with pytest.raises(InputError, match=r"upload.jpg: the photo file is empty"):
        decode_photo(b"", source="upload.jpg")
