"""Reading photographs: decode any common image file the way a camera meant it to be seen.

OpenCV decodes the pixels (8 and 16 bit, gray, RGB, RGBA, as stored); Pillow reads only the
header (the size, checked against MAX_PHOTO_PIXELS before any pixel is decoded, and the EXIF
orientation tag), and decides whether a file whose end marker is missing is truncated (it
refuses truncated data, where OpenCV silently fills the rest with gray). Errors are
:class:`GlassfracError` with the file name, what was expected and what to do.
"""

from __future__ import annotations

import contextlib
import io
import math
import re
import threading
import warnings
from pathlib import Path

import numpy as np

from .._errors import GlassfracError

__all__ = ["load_image", "read_image", "to_gray"]

_JPEG_EOI = b"\xff\xd9"
_PNG_IEND = b"IEND\xaeB`\x82"
# The largest photo read [pixels]. The analysis holds about 30 bytes per pixel at its peak (a
# 108 MP JPEG took 3.1 GB and 11 s on the 2-core test machine), and it works at 1024 px on the
# long side whatever the photo's size, so a bigger file gains nothing but the memory it
# takes. 160 MP passes the largest camera photos (151 MP) and stays under the size at which
# Pillow refuses a file as a decompression bomb (179 MP by default).
MAX_PHOTO_PIXELS = 160_000_000
# warnings.catch_warnings saves and restores the process's warning filters: two threads in it
# at once (`glassfrac analyze --workers N` loads photos in threads) restore each other's, and
# the filter it adds stayed on for good (8 threads reading 300 headers each: every run).
_PILLOW_LOCK = threading.Lock()


def load_image(path: str | Path) -> np.ndarray:
    """The pixels of the image file ``path``, EXIF orientation applied.

    Returns (rows, cols) for gray images, else (rows, cols, 3) RGB or (rows, cols, 4) RGBA, in
    the file's own dtype (uint8 or uint16; float32 for floating-point TIFF/EXR). A file of
    several pages or frames (a multi-page TIFF, an animated GIF) gives its first.
    """
    return read_image(path)[0]


def read_image(path: str | Path) -> tuple[np.ndarray, list[str]]:
    """``(pixels, notes)``: :func:`load_image`'s pixels, and what a reader of the result should
    know about the file (that it holds more pages or frames than the one read)."""
    import cv2

    path = Path(path)
    if not path.exists():
        raise GlassfracError(f"photo {str(path)!r} does not exist; check the path")
    if not path.is_file():
        raise GlassfracError(f"photo {str(path)!r} is not a file (expected an image file)")
    data = path.read_bytes()
    if not data:
        raise GlassfracError(f"photo {str(path)!r} is empty (0 bytes); expected an image file")
    size, orientation, frames = _header(path, data)
    if size is not None:
        _check_size(path, size[0] * size[1], size)
    # Before OpenCV decodes: its libpng prints its own complaint of a truncated PNG to stderr.
    _check_complete(path, data)
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None or image.size == 0:
        raise GlassfracError(
            f"photo {str(path)!r} is not an image OpenCV can read (expected JPEG, PNG, TIFF, "
            f"BMP or WebP; the file starts with {data[:8]!r})"
        )
    if size is None:  # a file Pillow cannot read: its size is known only now
        _check_size(path, image.shape[0] * image.shape[1], (image.shape[1], image.shape[0]))
    if image.ndim == 3:
        if image.shape[2] == 1:
            image = image[:, :, 0]
        elif image.shape[2] == 3:
            image = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
        elif image.shape[2] == 4:
            image = cv2.cvtColor(image, cv2.COLOR_BGRA2RGBA)
    notes = []
    if frames > 1:
        notes.append(
            f"the file holds {frames} pages or frames; only the first was analysed (save the "
            "others as files of their own to analyse them)"
        )
    return np.ascontiguousarray(_orient(image, orientation)), notes


def _check_size(path: Path, pixels: int, size: tuple[int, int] | None = None) -> None:
    """Refuse a photo of more than MAX_PHOTO_PIXELS ``pixels`` (``size``: width, height, where
    known), saying how to make it fit."""
    if pixels > MAX_PHOTO_PIXELS:
        dims = f"{size[0]} x {size[1]} px, " if size else ""
        raise GlassfracError(
            f"photo {str(path)!r} is {dims}{pixels / 1e6:.0f} MP; glassfrac analyses "
            f"photos of up to {MAX_PHOTO_PIXELS / 1e6:.0f} MP (it works at 1024 px on the long "
            f"side, and a bigger photo only takes memory): reduce it first, to at most "
            f"{math.floor(100 * math.sqrt(MAX_PHOTO_PIXELS / pixels))}% of its width and height"
        )


def _check_complete(path: Path, data: bytes) -> None:
    """Refuse truncated JPEG and PNG files; Pillow decides when the end marker is missing."""
    tail = data[-4096:].rstrip(b"\x00\r\n ")
    if data[:2] == b"\xff\xd8":
        if tail.endswith(_JPEG_EOI):
            return
    elif data[:8] == b"\x89PNG\r\n\x1a\n":
        if tail.endswith(_PNG_IEND):
            return
    else:
        return
    from PIL import Image

    try:
        with _pillow_quiet(), Image.open(io.BytesIO(data)) as im:
            im.load()
    except (OSError, SyntaxError, ValueError) as e:
        raise GlassfracError(
            f"photo {str(path)!r} is truncated or damaged ({e}); copy the file again from its "
            f"source"
        ) from None


@contextlib.contextmanager
def _pillow_quiet():
    """A context in which Pillow's warning of a decompression bomb (a file of over 89 MP) is
    not shown: the size is checked here (MAX_PHOTO_PIXELS). One thread at a time (see
    _PILLOW_LOCK); Pillow only reads the header in it, or decodes a file whose end marker is
    missing."""
    from PIL import Image

    with _PILLOW_LOCK, warnings.catch_warnings():
        warnings.simplefilter("ignore", Image.DecompressionBombWarning)
        yield


def _header(path: Path, data: bytes) -> tuple[tuple[int, int] | None, int, int]:
    """The image's (width, height) from its header, None where Pillow cannot read the file,
    its EXIF orientation (1 without one) and its number of pages or frames (1 where unknown)."""
    from PIL import Image, UnidentifiedImageError

    try:
        with _pillow_quiet(), Image.open(io.BytesIO(data)) as im:
            size = (int(im.size[0]), int(im.size[1]))
            try:
                orientation = int(im.getexif().get(0x0112, 1) or 1)
            except (OSError, ValueError, SyntaxError, TypeError):
                orientation = 1
            try:
                # A phone's JPEG is often an MPO whose second frame is its preview or depth
                # map, not a photo the user means.
                frames = 1 if im.format == "MPO" else int(getattr(im, "n_frames", 1) or 1)
            except (OSError, ValueError, SyntaxError, TypeError, EOFError):
                frames = 1
            return size, orientation, frames
    except Image.DecompressionBombError as e:
        # Pillow refuses a file of more than twice its Image.MAX_IMAGE_PIXELS before it
        # gives the size; the message holds the number of pixels.
        found = re.search(r"\((\d+) pixels\)", str(e))
        pixels = int(found.group(1)) if found else None
        if pixels is not None and pixels > MAX_PHOTO_PIXELS:
            _check_size(path, pixels)
        raise GlassfracError(
            f"photo {str(path)!r} is too large for Pillow's limit ({e}; its "
            f"PIL.Image.MAX_IMAGE_PIXELS is {Image.MAX_IMAGE_PIXELS}, set lower than glassfrac's "
            f"{MAX_PHOTO_PIXELS}): reduce the photo, or raise that limit"
        ) from None
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError):
        return None, 1, 1


def _orient(image: np.ndarray, orientation: int) -> np.ndarray:
    """Apply EXIF orientation 1-8 (the transform that makes the stored pixels upright)."""
    if orientation == 2:
        return image[:, ::-1]
    if orientation == 3:
        return image[::-1, ::-1]
    if orientation == 4:
        return image[::-1]
    if orientation == 5:
        return np.swapaxes(image, 0, 1)
    if orientation == 6:
        return np.rot90(image, -1)
    if orientation == 7:
        return np.rot90(image, 1)[::-1, ::-1]
    if orientation == 8:
        return np.rot90(image, 1)
    return image


def to_gray(image: np.ndarray) -> np.ndarray:
    """Luminance in [0, 1] as float32 (rows, cols) from gray, RGB or RGBA of any dtype.

    Fully transparent pixels of an RGBA image take the median of the opaque ones, so a cut-out
    photo does not show its transparent margin as a hard edge.
    """
    import cv2

    a = np.asarray(image)
    if a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] not in (1, 3, 4)):
        raise GlassfracError(
            f"expected an image of shape (rows, cols), (rows, cols, 3) or (rows, cols, 4), "
            f"got shape {a.shape}"
        )
    if a.shape[0] < 1 or a.shape[1] < 1:
        raise GlassfracError(f"expected an image of at least 1 x 1 pixel, got shape {a.shape}")
    if a.dtype == np.bool_:
        a = a.astype(np.float32)
    elif np.issubdtype(a.dtype, np.integer):
        a = a.astype(np.float32) / float(np.iinfo(a.dtype).max if a.dtype != np.int32 else 65535)
    else:
        a = a.astype(np.float32)
        if not np.isfinite(a).all():
            a = np.nan_to_num(a, nan=0.0, posinf=1.0, neginf=0.0)
        hi = float(a.max()) if a.size else 1.0
        if hi > 1.0:
            a = a / hi
    alpha = None
    if a.ndim == 3:
        if a.shape[2] == 4:
            alpha = a[:, :, 3]
            a = a[:, :, :3]
        if a.shape[2] == 3:
            a = cv2.cvtColor(np.ascontiguousarray(a), cv2.COLOR_RGB2GRAY)
        else:
            a = a[:, :, 0]
    a = np.clip(a, 0.0, 1.0)
    if alpha is not None:
        clear = alpha <= 0.0
        if clear.any() and not clear.all():
            a = a.copy()
            a[clear] = np.median(a[~clear])
    return np.ascontiguousarray(a, dtype=np.float32)
