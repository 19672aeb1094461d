"""Reading photos: dtypes, channels, EXIF orientation, and clear errors for bad files."""

from __future__ import annotations

import io

import cv2
import numpy as np
import pytest
from PIL import Image

from glassfrac._errors import GlassfracError
from glassfrac.photo import load_image, to_gray


@pytest.fixture()
def pic():
    rng = np.random.default_rng(0)
    return (rng.random((40, 60, 3)) * 255).astype(np.uint8)


def test_rgb_gray_rgba_8_and_16_bit(tmp_path, pic):
    cv2.imwrite(str(tmp_path / "rgb.png"), pic[:, :, ::-1])
    rgb = load_image(tmp_path / "rgb.png")
    assert rgb.shape == (40, 60, 3) and rgb.dtype == np.uint8
    np.testing.assert_array_equal(rgb, pic)
    g16 = (pic[:, :, 0].astype(np.uint16) * 257)
    cv2.imwrite(str(tmp_path / "g16.png"), g16)
    a = load_image(tmp_path / "g16.png")
    assert a.dtype == np.uint16 and a.shape == (40, 60)
    np.testing.assert_allclose(to_gray(a), pic[:, :, 0] / 255.0, atol=1e-6)
    rgba = np.dstack([pic, np.full((40, 60), 255, np.uint8)])
    cv2.imwrite(str(tmp_path / "rgba.png"), cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGRA))
    b = load_image(tmp_path / "rgba.png")
    assert b.shape == (40, 60, 4)
    np.testing.assert_allclose(to_gray(b), to_gray(rgb), atol=1e-6)


def test_exif_orientation_is_applied(tmp_path, pic):
    im = Image.fromarray(pic)
    exif = im.getexif()
    exif[0x0112] = 6  # stored sideways: rotate 90 deg clockwise to view
    im.save(tmp_path / "o.jpg", exif=exif, quality=95)
    out = load_image(tmp_path / "o.jpg")
    assert out.shape[:2] == (60, 40)
    plain = load_image_from(pic, tmp_path)
    np.testing.assert_allclose(out.astype(float), np.rot90(plain, -1).astype(float), atol=12)


def load_image_from(pic, tmp_path):
    Image.fromarray(pic).save(tmp_path / "p.jpg", quality=95)
    return load_image(tmp_path / "p.jpg")


def test_bad_files(tmp_path, pic):
    with pytest.raises(GlassfracError, match="does not exist"):
        load_image(tmp_path / "nope.jpg")
    (tmp_path / "text.png").write_text("not an image at all")
    with pytest.raises(GlassfracError, match="not an image"):
        load_image(tmp_path / "text.png")
    (tmp_path / "empty.jpg").write_bytes(b"")
    with pytest.raises(GlassfracError, match="empty"):
        load_image(tmp_path / "empty.jpg")
    buf = io.BytesIO()
    big = np.tile(pic, (8, 8, 1))
    Image.fromarray(big).save(buf, "JPEG", quality=90)
    data = buf.getvalue()
    (tmp_path / "cut.jpg").write_bytes(data[: len(data) // 2])
    with pytest.raises(GlassfracError, match="truncated"):
        load_image(tmp_path / "cut.jpg")
    with pytest.raises(GlassfracError, match="shape"):
        to_gray(np.zeros((4, 4, 2)))
