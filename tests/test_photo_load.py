"""Reading photos: dtypes, channels, EXIF orientation, and clear errors for bad files."""

from __future__ import annotations

import io

import cv2
import numpy as np
import pytest
from PIL import Image

from glassfrac._errors import GlassfracError
from glassfrac.photo import analyze, load_image, read_image, to_gray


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


def test_a_photo_over_the_pixel_limit_is_refused_before_it_is_decoded(tmp_path, pic, monkeypatch):
    from glassfrac.photo import _load

    cv2.imwrite(str(tmp_path / "p.png"), pic[:, :, ::-1])  # 60 x 40 px: 2400 pixels
    decoded = []
    real = cv2.imdecode
    monkeypatch.setattr(cv2, "imdecode", lambda *a: decoded.append(1) or real(*a))
    monkeypatch.setattr(_load, "MAX_PHOTO_PIXELS", 1000)
    with pytest.raises(GlassfracError, match=r"60 x 40 px, 0 MP.*up to 0 MP.*at most 64% of its"):
        load_image(tmp_path / "p.png")
    assert decoded == []
    monkeypatch.setattr(_load, "MAX_PHOTO_PIXELS", 2400)
    assert load_image(tmp_path / "p.png").shape == (40, 60, 3) and decoded == [1]


def test_pillows_decompression_bomb_limit_neither_warns_nor_leaks_its_error(tmp_path, pic,
                                                                          monkeypatch):
    # Pillow warns of a file over Image.MAX_IMAGE_PIXELS and refuses one over twice that (by
    # default 89 and 179 MP) before giving its size: glassfrac's own limit decides instead.
    import warnings

    from glassfrac.photo import _load

    cv2.imwrite(str(tmp_path / "p.png"), pic[:, :, ::-1])  # 2400 pixels
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 2000)  # warns, does not refuse
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        assert load_image(tmp_path / "p.png").shape == (40, 60, 3)
    assert not [w for w in seen if issubclass(w.category, Image.DecompressionBombWarning)]
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 500)  # refuses: over 1000
    monkeypatch.setattr(_load, "MAX_PHOTO_PIXELS", 1000)
    with pytest.raises(GlassfracError, match=r"is 0 MP; glassfrac analyses photos of up to"):
        load_image(tmp_path / "p.png")
    monkeypatch.setattr(_load, "MAX_PHOTO_PIXELS", 10_000)  # a user's lower Pillow limit
    with pytest.raises(GlassfracError, match="MAX_IMAGE_PIXELS is 500, set lower than"):
        load_image(tmp_path / "p.png")


def test_loading_in_threads_leaves_the_warning_filters_as_they_were(tmp_path, pic):
    # `glassfrac analyze --workers N` loads photos in threads; Pillow's bomb warning is silenced
    # in a warnings.catch_warnings, which two threads at once left switched on for good.
    import threading
    import warnings

    cv2.imwrite(str(tmp_path / "p.png"), pic[:, :, ::-1])
    before = list(warnings.filters)

    def load_many():
        for _ in range(150):
            load_image(tmp_path / "p.png")

    workers = [threading.Thread(target=load_many) for _ in range(8)]
    for t in workers:
        t.start()
    for t in workers:
        t.join()
    assert list(warnings.filters) == before


def test_a_truncated_png_is_refused_before_libpng_prints_its_own_complaint(tmp_path, pic, capfd):
    cv2.imwrite(str(tmp_path / "p.png"), np.tile(pic, (4, 4, 1)))
    data = (tmp_path / "p.png").read_bytes()
    (tmp_path / "cut.png").write_bytes(data[: len(data) // 2])
    capfd.readouterr()
    with pytest.raises(GlassfracError, match="truncated"):
        load_image(tmp_path / "cut.png")
    assert "libpng" not in capfd.readouterr().err


def test_a_file_of_several_pages_gives_its_first_and_says_so(tmp_path, pic):
    first, second = Image.fromarray(pic[:, :, 0]), Image.fromarray(255 - pic[:, :, 0])
    first.save(tmp_path / "two.tif", save_all=True, append_images=[second])
    image, notes = read_image(tmp_path / "two.tif")
    np.testing.assert_array_equal(image, pic[:, :, 0])
    assert len(notes) == 1 and "2 pages or frames" in notes[0]
    np.testing.assert_array_equal(load_image(tmp_path / "two.tif"), image)
    assert notes[0] in analyze(tmp_path / "two.tif").warnings
    first.save(tmp_path / "one.tif")
    assert read_image(tmp_path / "one.tif")[1] == []
    # A phone's JPEG with a preview frame (MPO) is one photo.
    Image.fromarray(pic).save(tmp_path / "phone.jpg", "MPO", save_all=True,
                              append_images=[Image.fromarray(pic[::2, ::2].copy())])
    with Image.open(tmp_path / "phone.jpg") as im:
        assert im.format == "MPO" and im.n_frames == 2
    assert read_image(tmp_path / "phone.jpg")[1] == []
