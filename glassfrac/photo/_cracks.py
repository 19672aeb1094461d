"""The crack map of a photograph: which pixels are cracks, their direction and polarity.

A crack seen through glass is a thin line that is lighter than what is behind it where it
catches the light and darker where it does not, often both in one photo. So the map is a
Sato-style ridge measure of both polarities (the eigenvalues of the Hessian of the
Gaussian-smoothed image at three scales: scikit-image's Hessian, smoothed by OpenCV), with the
step-edge response of the scene behind the glass removed (a step gives as much curvature as a
ridge beside it, but a ridge falls off on both sides and a step on one), on an image
normalised by its local contrast so that cracks in shadow count like cracks in the sky. Pixels
are kept by hysteresis between two thresholds, small blobs dropped, and the result thinned to
a one-pixel skeleton. Big photos are reduced to a working resolution first in a way that keeps
thin cracks at full contrast (a max-pool of the top-hat and black-hat residues).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ._pool import threads

__all__ = ["CrackMap", "crack_map", "select", "weber", "working_gray"]

# Working resolution: the long side is brought into this range. Above it, the analysis gets
# slow and gains nothing that the crack-preserving reduction has not kept. Below it, a photo
# is enlarged (cubic): the analysis's lengths in pixels (filter scales, segment lengths, the
# counting annulus, the voting grid) were set on photos analysed at MAX_SIDE, and a small
# photo analysed at its own size had 1-px cracks that merged where radials crowd near the
# centre, and lost the thin ones. Session 34: MIN_SIDE 640 -> 1024, on benchmarks/
# photo_sizes.py's photos reduced to 300 x 400 and 480 x 640 with cv2.INTER_AREA. Dev seeds
# 964509-964538 and 964541-964600 (90 a level), within max(1, 15 %): medium 0.74 -> 0.79
# and 0.81 -> 0.91, hard 0.28 -> 0.28 and 0.29 -> 0.46, easy rings exact 0.87 -> 0.88 and
# 0.90 -> 0.98. Held out (seeds 7980040-7980079, 40 a level): medium 0.85 -> 0.90 and
# 0.825 -> 0.975, hard 0.175 -> 0.375 and 0.30 -> 0.425, easy exact 0.80 -> 0.75 and 0.80 ->
# 0.95, rings exact easy 0.90 -> 0.95 and 0.90 -> 0.975, medium 0.525 -> 0.60 and 0.55 ->
# 0.875. False stars on the 400 crack-free crops (i = 936-1335) reduced to 400 and 640 px: 8
# and 13 before, 7 and 10 after; on 22 of scikit-image's sample photos at their own size
# (371-1411 px), sharp and blurred by 2 px: 2 of 44 before and after. It replaced the lower
# crack floors of small photos (session 33: floors x (long side / 1024) ** 0.25). Kept on the
# enlarged photos, those did better at 300 x 400 on the dev seeds (medium 0.90 against 0.79),
# but made scikit-image's "chelsea" (whiskers meeting on the muzzle) a star, with 17 of 24
# halves, and 21 of the crops. Small photos take 0.6 s instead of 0.4 (2 cores).
MIN_SIDE = 1024
MAX_SIDE = 1024
# The finest scales [px] of ridge_fine, and the share of the strong ridge pixels one polarity
# must hold for a photo to be treated as one-polarity (on the dev photos, the easy ones,
# drawn with one polarity, were at or beyond 0.88 / 0.12 but for one; medium ones spread).
# The finest scale alone (FINE_MAX 1.0, to part dense radials whose strokes run 3-4 px apart,
# the easy photos' misses by one) was tried and left: on 100 dev photos per level (seeds
# 962480-962579, found centre) easy exact 0.98 -> 0.95, medium exact 0.63 -> 0.70 but within
# max(1, 15 %) 0.99 -> 0.96. So was carving those pairs apart where the finest scale sees a
# valley between them (in a one-polarity map, ridge_fine set to 0 where that scale's response
# of the other polarity, the strip of glass between two cracks, exceeds 0.5-4 times the low
# threshold, or that response subtracted): on 160 easy and 60 medium dev photos (seeds
# 962480-962639 and 962420-962479, true centre) easy exact 0.950 -> 0.950-0.963, medium exact
# 0.683 -> 0.650-0.683. It parted none of the easy photos counted one short; the counts it
# changed moved with the circle they were read on. (What parts them is the photo's own
# contrast along the counting circles: glassfrac.photo._count.SPLIT_PX.)
FINE_MAX = 1.8
SINGLE_POLARITY = 0.9
# The two-sided test of a ridge (see _two_sided) reads an image smoothed at TWO_SIDED_SMOOTH
# times the ridge scale, at these fractions of 2 scales to either side, the larger drop per
# side. Smoothing at the full scale and reading 2 scales out, a thin crack 4 px from a wide
# one lost its response: on that side the smoothed image only falls into the wide crack.
# On the dev photos (given centre) this took the exact count from 0.88 to 0.90 on easy ones,
# 0.60 to 0.63 on medium and 0.07 to 0.17 on hard ones.
TWO_SIDED_AT = (0.5, 1.0)
TWO_SIDED_SMOOTH = 0.5
# Rows per strip (at least) of the per-pixel part of the ridge filter, see _responses.
STRIP_ROWS = 64
# In a photo treated as one-polarity, ridges of the other polarity are kept where none of the
# dominant one (at half the high threshold) lies within MINORITY_APART scales. Dropping them
# all lost every light crack of a mostly dark-cracked photo (5 of 14 on medium_962004); on the
# medium dev photos (given centre) the exact count went from 0.693 to 0.713 (150 photos) and
# within +-1 from 0.867 to 0.900 (the first 60), easy ones unchanged.
MINORITY_APART = 3.0
# In a map of both polarities (crack_map, the side-lobe rule), tried and left: settling a
# response from the other polarity along the normal of its crack only (1 to ceil(2.5 s) px
# each side): dropped as a lobe where that polarity is over 1/0.6 times it, as the strip
# between two cracks where it is at least 0.6 of it on both sides; the disk as now below 0.2
# of the low threshold. Two light cracks 6 px apart (hard dev photo 962421, true centre) were
# both lost to the strip between them under the disk (13 of 23 counted, 19 with this). Within
# max(1, 15 %), found centre: hard dev photos 962840-962959 45 -> 52 of 120, medium 113 -> 114,
# extreme 10 -> 10; true centre (962420-962479, 962720-962839): hard 85 -> 88 of 180, medium
# exact 123 -> 137. But on sets A and B: hard 56 -> 55 of 160, extreme 18 -> 18, medium
# 151 -> 154, and the crushed zone's radius within 30 % on medium photos 87 % / 86 % -> 63 % /
# 59 % (median 0.78 of the truth: the disk cleared the felt of fine cracks that the radials'
# start is read beyond); "rocket" (sharp, whole) became a star (4 of 6 halves, 2 before);
# crack-free crops 5000336-5000535 13 -> 9 false stars of 200. Keeping the disk where the
# texture is at least 0.5 (CrackMap.texture) kept the crushed zone (medium dev 0.93 -> 0.93)
# and the hard gain (45 -> 51), but "rocket" stayed a star (3 of 6 halves, 3.4 spreads) and
# "chelsea" became one (5 of 6, 2.4 spreads). On sets A and B it gave hard 56 -> 62 of 160,
# medium 151 -> 154, but extreme 18 -> 12 (10 -> 6, 8 -> 6), the crushed zone and the false
# stars (9 of 144) as they were. The star checks sit at their margins on such whole scenes,
# and any change to the map moves them. Shares of 0.5-0.8
# (hard 79-94, medium exact 129-139, true centre), no strip rule (medium within 175 -> 169),
# the rule for the count's fine ridge only (hard 80), and the disk with a share of 0.6
# instead of 1 and no directions (medium within 116 -> 108 of 120) did worse.
# The hysteresis thresholds on the ridge strength (Weber contrast) are set from the photo's
# noise, but not below HIGH_FLOOR and LOW_FLOOR: JPEG blocks and the soft edges of the scene
# come near them in clean photos. Where the finest scale holds thin lines far above the noise
# (its 99.9th percentile at least SHARP_NOISE noise sigmas, and at least half the coarser
# scales': thin lines, not a blurred scene), the floor comes down to HIGH_REL of their
# strength (never below HIGH_MIN): white cracks on an overexposed sky have a Weber contrast
# of a few percent, and the fixed floor lost them all (a clear 15-crack dev photo,
# easy_962100, had an empty crack map).
HIGH_FLOOR = 0.04
LOW_FLOOR = 0.015
HIGH_MIN = 0.012
HIGH_REL = 0.5
SHARP_NOISE = 6.0


@dataclasses.dataclass
class CrackMap:
    """Crack pixels at the working resolution (``scale`` working px per photo px).

    ``ridge`` is the ridge strength (in units of local contrast), ``mask`` the kept crack pixels,
    ``skeleton`` their one-pixel centre lines, ``ux, uy`` the unit crack direction (x right, y
    down; sign arbitrary), ``polarity`` +1 for light cracks, -1 for dark ones, 0 elsewhere;
    ``ridge_fine`` the same over the fine scales only (see :func:`crack_map`);
    ``texture`` where the image is busy with fine structure in all directions (crushed glass):
    the smoothed total curvature at the finest scale, in units of the high threshold;
    ``polarity_mode`` the polarities kept: ``"light"`` or ``"dark"`` (one dominates, see
    :func:`crack_map`) or ``"both"``; ``crests`` the ridge's crest pixels (maxima across
    the crack) above the low threshold, also where the mask has none (faint cracks);
    ``responses`` the filter responses the map was thresholded from (see :class:`Responses`).
    """

    gray: np.ndarray
    ridge: np.ndarray
    mask: np.ndarray
    skeleton: np.ndarray
    ux: np.ndarray
    uy: np.ndarray
    polarity: np.ndarray
    texture: np.ndarray
    scale: float
    threshold: tuple[float, float]
    ridge_fine: np.ndarray | None = None
    polarity_mode: str = "both"
    crests: np.ndarray | None = None
    responses: Responses | None = dataclasses.field(default=None, repr=False, compare=False)

    @property
    def shape(self) -> tuple[int, int]:
        return self.gray.shape


def working_gray(gray: np.ndarray, *, max_side: int = MAX_SIDE, min_side: int | None = None):
    """``gray`` (float32, [0, 1]) brought to the working resolution; returns (image, scale).

    The long side is brought between ``min_side`` (default MIN_SIDE, never above
    ``max_side``) and ``max_side``.

    Reduction by area averaging would wash a 2-px crack of a 12 MP photo down to a third of its
    contrast; adding back the max-pooled top-hat and black-hat residues keeps it whole.
    """
    import cv2

    h, w = gray.shape
    long = max(h, w)
    min_side = min(MIN_SIDE if min_side is None else min_side, max_side)
    if long > max_side:
        scale = max_side / long
        size = (max(2, round(w * scale)), max(2, round(h * scale)))
        f = 1.0 / scale
        k = int(math.ceil(f)) | 1
        se = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k + 2, k + 2))
        top = cv2.morphologyEx(gray, cv2.MORPH_TOPHAT, se)
        black = cv2.morphologyEx(gray, cv2.MORPH_BLACKHAT, se)
        box = cv2.getStructuringElement(cv2.MORPH_RECT, (k, k))
        area = lambda a: cv2.resize(a, size, interpolation=cv2.INTER_AREA)  # noqa: E731
        top_max = area(cv2.dilate(top, box))
        black_max = area(cv2.dilate(black, box))
        small = area(gray) + (top_max - area(top)) - (black_max - area(black))
        return np.clip(small, 0.0, 1.0).astype(np.float32), size[0] / w
    if long < min_side:
        scale = min_side / long
        size = (max(2, round(w * scale)), max(2, round(h * scale)))
        return cv2.resize(gray, size, interpolation=cv2.INTER_CUBIC).clip(0, 1), size[0] / w
    return gray, 1.0


def weber(gray: np.ndarray) -> np.ndarray:
    """The gray image over its local light level (plus a small offset, below): the contrast
    image the ridge filters read, in which a crack is as strong in shadow as in the sun.

    Uneven light multiplies everything, cracks included, hence the division by the local mean;
    the offset stops the near-black parts of a photo (a dashboard, the night) from having
    their noise blown up.
    """
    import cv2

    h, w = gray.shape
    k = max(15, int(0.04 * max(h, w))) | 1
    mean = cv2.blur(cv2.blur(gray, (k, k)), (k, k))
    return gray / (mean + 0.15)


def _normalise(gray: np.ndarray) -> tuple[np.ndarray, float]:
    """:func:`weber` of ``gray`` and the noise sigma in it: (image, sigma)."""
    import cv2

    norm = weber(gray)
    fine = norm - cv2.GaussianBlur(norm, (0, 0), 1.0)
    # Noise from the flattest twentieth of the photo: elsewhere cracks and scene dominate the
    # fine residue (a dicing pattern is all cracks).
    local = np.sqrt(np.maximum(cv2.blur(fine * fine, (15, 15)), 0.0))
    noise = float(np.percentile(local[::4, ::4], 5)) / 0.45
    return norm, noise


def crack_map(
    gray: np.ndarray,
    *,
    sigmas: tuple[float, ...] = (1.0, 1.8, 3.0),
    high: float | None = None,
    low: float | None = None,
    min_size: int | None = None,
    scale: float = 1.0,
    polarity: str = "auto",
    floor: float = HIGH_FLOOR,
    responses: Responses | None = None,
) -> CrackMap:
    """Crack map of a working-resolution gray image (float32 in [0, 1]).

    ``sigmas`` are the ridge scales [px]; ``high`` and ``low`` the hysteresis thresholds on the
    ridge strength (Weber contrast: 0.1 is a crack 10 % lighter or darker than the light around
    it; default from the noise of the photo, at least ``floor`` and 0.375 ``floor``, i.e. 0.04
    and 0.015, but for thin lines far above the noise, see HIGH_FLOOR); ``floor`` [Weber
    contrast] is that floor (lowered for faint cracks on a quiet background:
    glassfrac.photo._analyze.FAINT_FLOOR); ``responses`` reuses the filter responses of an
    earlier map of the same image (``CrackMap.responses``); ``min_size`` [px] drops crack blobs
    smaller than this (default 0.6 % of the image diagonal); ``scale`` is recorded (working px
    per photo px); ``polarity`` is ``"auto"`` (one polarity when the photo's strongest ridges
    are nearly all of one kind, else both), ``"both"``, ``"dark"`` or ``"light"`` (with one
    polarity, the strips of glass between dense dark cracks are not mistaken for light cracks
    competing with them).
    ``ridge_fine`` of the result is the ridge over the scales up to FINE_MAX only: where two
    cracks run a few pixels apart, the coarsest scale sees one broad ridge over both, the fine
    ones a crest on each (the radial count reads it).
    """
    import cv2
    from skimage.morphology import skeletonize

    if responses is None or responses.shape != gray.shape or responses.sigmas != tuple(sigmas):
        responses = _responses(gray, tuple(sigmas))
    noise, raw = responses.noise, responses.raw
    auto_high, auto_low = high is None, low is None
    if high is None:
        high = max(floor, 1.5 * noise)
    best = np.zeros(gray.shape, np.float32)
    pol = np.zeros(gray.shape, np.int8)
    ux = np.zeros(gray.shape, np.float32)
    uy = np.zeros(gray.shape, np.float32)
    fine = None
    low_floor = LOW_FLOOR * floor / HIGH_FLOOR
    if auto_high and high <= floor:
        peaks = [float(np.percentile(np.maximum(b, d)[::2, ::2], 99.9)) for _, b, d, *_ in raw]
        if peaks[0] >= SHARP_NOISE * noise and peaks[0] >= 0.5 * max(peaks):
            high = max(1.5 * noise, min(HIGH_MIN, floor), min(floor, HIGH_REL * max(peaks)))
            low_floor = LOW_FLOOR * high / HIGH_FLOOR
    if auto_low:
        low = min(0.5 * high, max(low_floor, 0.6 * noise))
    texture = responses.texture / np.float32(high)
    if polarity == "auto":
        polarity = _dominant_polarity(raw[0][1], raw[0][2], high)
    if polarity not in ("both", "dark", "light"):
        raise ValueError(f"polarity must be 'auto', 'both', 'dark' or 'light', got {polarity!r}")
    def suppressed(r):
        """One scale's light and dark responses, each without the other's side lobes (or,
        with one polarity dominant, its few minority cracks kept away from the dominant
        ones), and the crack direction there."""
        s, bright, dark, cphi, sphi = r
        # A light crack has dark side lobes in the Hessian (and a dark one light lobes), at
        # about half its strength: a response beside a stronger one of the other polarity is
        # such a lobe, not a crack.
        if polarity == "both":
            se = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * math.ceil(2.5 * s) + 1,) * 2)
            bright_max = cv2.dilate(bright, se)
            dark_max = cv2.dilate(dark, se)
            bright = select(bright > dark_max, bright)
            dark = select(dark > bright_max, dark)
        else:
            # One polarity dominates, but a few cracks of the other may be there (light
            # cracks where the scene behind is dark): they are kept away from the dominant
            # ones (MINORITY_APART), so that neither the side lobes of those nor the strips of
            # glass between them compete with them.
            se = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * math.ceil(MINORITY_APART * s) + 1,) * 2)
            if polarity == "dark":
                bright = select(cv2.dilate(dark, se) < 0.5 * high, bright)
            else:
                dark = select(cv2.dilate(bright, se) < 0.5 * high, dark)
        # Along-crack direction: the eigenvector of the smaller-magnitude eigenvalue, at phi
        # (that of l1) for a light crack and phi + 90 deg for a dark one: (sin, cos) of it.
        light = bright >= dark
        return s, bright, dark, select(light, sphi, cphi), select(light, cphi, -sphi)

    with threads(len(raw)) as pool:
        scales = list(pool.map(suppressed, raw))
    for s, bright, dark, sin_a, cos_a in scales:
        strength = np.maximum(bright, dark).astype(np.float32)
        if s <= FINE_MAX:
            fine = strength if fine is None else np.maximum(fine, strength)
        better = strength > best
        best = select(better, strength, best)
        pol = select(better, (bright >= dark).view(np.int8) * np.int8(2) - np.int8(1), pol)
        ux = select(better, sin_a, ux)
        uy = select(better, cos_a, uy)
    ridge = np.maximum(best, 0.0)
    fine = ridge if fine is None else np.maximum(fine, 0.0)
    # The borders of the image are edges of the filters' padding, not cracks.
    m = int(math.ceil(2 * max(sigmas))) + 1
    for a in (ridge, fine):
        a[:m] = a[-m:] = 0
        a[:, :m] = a[:, -m:] = 0
    mask = _hysteresis(ridge, low, high)
    diag = math.hypot(*gray.shape)
    if min_size is None:
        min_size = max(10, int(0.006 * diag))
    mask = _drop_small(mask, min_size)
    # A crack wider than the finest scale gives a ridge on each of its two edges at that
    # scale, with a weaker centre line: closing the gap keeps its skeleton one line.
    se = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
    mask = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_CLOSE, se).astype(bool)
    # Centre lines from the ridge itself (its maxima across the crack, as in Steger's line
    # detector) rather than from the mask's shape: where cracks crowd near the impact their
    # masks merge into one blob, but each keeps its own ridge crest.
    ridge_crest = _crest(ridge, ux, uy)
    # The faint line elements: crests above the low threshold, in the mask or not (a faint
    # crack's crest rarely reaches the high threshold that seeds the mask, but its direction
    # still points at the impact: the centre is located from these).
    faint = ridge_crest & (ridge > low)
    crest = ridge_crest & mask
    crest = cv2.morphologyEx(crest.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    skeleton = skeletonize(crest.astype(bool) & mask)
    pol = select(mask, pol)
    return CrackMap(gray, ridge, mask, skeleton, ux, uy, pol, texture, scale, (high, low), fine,
                    polarity, faint, responses)


@dataclasses.dataclass(frozen=True)
class Responses:
    """The filter responses a crack map is thresholded from (the costly part of
    :func:`crack_map`; kept so that a second map at another threshold floor can reuse them):
    the ``noise`` sigma of the Weber-contrast image, the light and dark ridge responses per
    scale with the direction of the larger Hessian eigenvalue's eigenvector (``raw``: (sigma,
    bright, dark, cos phi, sin phi) tuples; phi from the row axis) and the unscaled
    ``texture``."""

    shape: tuple[int, int]
    sigmas: tuple[float, ...]
    noise: float
    raw: list
    texture: np.ndarray


def _responses(gray: np.ndarray, sigmas: tuple[float, ...]) -> Responses:
    """The ridge responses of both polarities at each scale of ``sigmas`` (see crack_map).
    The filters (SciPy's, OpenCV's, NumPy's) release the GIL, so the work runs in threads:
    first each scale's Hessian, then the per-pixel rest in strips of rows of every scale
    (more pieces than cores keep them all busy; the same numbers as in one piece)."""
    norm, noise = _normalise(gray)
    grid = np.indices(gray.shape, dtype=np.float32)  # (np.mgrid: 25 times as long)
    rows = gray.shape[0]
    step = max(STRIP_ROWS, -(-rows // 4))
    strips = [(r, min(rows, r + step)) for r in range(0, rows, step)]
    work = [(k, r) for k in range(len(sigmas)) for r in strips]
    with threads(len(work)) as pool:
        # A strip waits for its scale's Hessian, which was queued (so started) before it.
        hess = [pool.submit(_scale_hessian, norm, s) for s in sigmas]
        texture = pool.submit(lambda: _texture(hess[0].result(), sigmas[0])) if sigmas else None
        parts = [pool.submit(lambda k, r: _strip_response(hess[k].result(), grid, sigmas[k], r),
                             k, r) for k, r in work]
        parts = [p.result() for p in parts]
        texture = texture and texture.result()
    raw = []
    for k, s in enumerate(sigmas):
        mine = [p for (j, _), p in zip(work, parts) if j == k]
        raw.append((s, *(np.concatenate([p[i] for p in mine]) for i in range(4))))
    return Responses(gray.shape, tuple(sigmas), noise, raw, texture)


def _blur(img: np.ndarray, sigma: float) -> np.ndarray:
    """OpenCV's Gaussian blur of ``img`` by ``sigma`` [px] (kernel size from sigma)."""
    import cv2

    return cv2.GaussianBlur(img, (0, 0), sigma)


def _texture(hess, s: float) -> np.ndarray:
    """The curvature energy at scale ``s`` [px] from its ``hess`` (see _scale_hessian),
    blurred over 3 ``s``: where the image is busy with fine structure in all directions."""
    l1, l2 = hess[3:5]
    return _blur((s * s * (np.abs(l1) + np.abs(l2))).astype(np.float32), 3.0 * s)


def _scale_hessian(norm: np.ndarray, s: float):
    """The Hessian of ``norm`` at scale ``s`` [px], its eigenvalues and the image smoothed for
    the two-sided test: (hrr, hrc, hcc, l1, l2, smooth), l1 >= l2.

    The Hessian is scikit-image's ``hessian_matrix(norm, s, mode="reflect", order="rc",
    use_gaussian_derivatives=False)`` (finite differences of the Gaussian-smoothed image), with
    the smoothing done by OpenCV with the same kernel (SciPy's, truncated at 4 sigma) and the
    same border, in a fifth of SciPy's time and as close to the exact values (against a double
    precision Hessian, a few 1e-6 of its largest value or less at the three scales: on the
    working image of a 2 MP photo 4e-7 to 4e-6, scikit-image's float32 result 1e-6 to 7e-6)."""
    import cv2
    from skimage.feature import hessian_matrix_eigvals

    radius = int(4.0 * s + 0.5)
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    kernel = np.exp(-0.5 * (x / s) ** 2)
    kernel /= kernel.sum()
    # Less the image's mean, which the differences drop: OpenCV sums in float32 (SciPy in
    # double), and about the mean its rounding is 2-3 times smaller than that of SciPy's
    # float32 result.
    norm = np.asarray(norm, np.float32)
    smoothed = cv2.sepFilter2D(norm - np.float32(norm.mean()), -1, kernel, kernel,
                               borderType=cv2.BORDER_REFLECT)
    g_r, g_c = np.gradient(smoothed)
    hrr, hrc, hcc = np.gradient(g_r, axis=0), np.gradient(g_r, axis=1), np.gradient(g_c, axis=1)
    l1, l2 = hessian_matrix_eigvals([hrr, hrc, hcc])
    return hrr, hrc, hcc, l1, l2, _blur(norm, TWO_SIDED_SMOOTH * s)


def _strip_response(hess, grid: np.ndarray, s: float, strip: tuple[int, int]):
    """The light and dark ridge responses at scale ``s`` [px] on the rows ``strip`` (start,
    stop) from that scale's ``hess`` (see _scale_hessian): (bright, dark, cos phi, sin phi),
    phi the direction of l1's eigenvector in (row, col). Where a response's curvature term is
    not positive, so is the response (its value there is some number <= 0, which the crack
    map reads as none)."""
    r0, r1 = strip
    hrr, hrc, hcc, l1, l2 = (a[r0:r1] for a in hess[:5])
    smooth = hess[5]
    s2 = s * s
    cphi, sphi = _half_angle(hrr - hcc, 2.0 * hrc)  # eigenvector of l1 in (row, col)
    # A step edge curves as much as a ridge beside it; what tells them apart is the two
    # sides: a light ridge is lighter than both, a step only than one. Each response is
    # scaled by how evenly its two sides (2 sigma across the line) fall off, which also
    # keeps ridges on a smooth ramp of light (the crushed zone's halo) and ridges crowded
    # by a neighbour (near the impact), where subtracting the gradient would drop them.
    bright_c = -l2 - np.abs(l1)
    dark_c = l1 - np.abs(l2)
    # The curvature terms are never both positive (-l2 > |l1| and l1 > |l2| exclude each
    # other), so each pixel's sides are read once: across a light ridge where its term is
    # positive, across a dark one elsewhere.
    light = bright_c > 0
    d2s = np.float32(2.0 * s)
    # Normal of a light ridge: phi + 90 deg, i.e. (row, col) = (-sin, cos); of a dark one: phi.
    across_c, across_s = d2s * cphi, d2s * sphi
    oy = select(light, -across_s, across_c)
    ox = select(light, across_c, across_s)
    sides = _two_sided(smooth, grid[:, r0:r1], oy, ox, light, r0)
    bright = s2 * bright_c * sides
    dark = s2 * dark_c * sides
    return bright.astype(np.float32), dark.astype(np.float32), cphi, sphi


def _half_angle(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin (float32) of half the angle of (a, b), i.e. of 0.5 * arctan2(b, a) in
    (-90, 90] deg, without the trigonometric functions (which took two fifths of the ridge
    filter's time): with r = |(a, b)|, cos = sqrt((r + a) / 2r) and |sin| = sqrt((r - a) /
    2r), the larger of the two taken from r + |a| and the smaller as |b| / sqrt(2 r (r + |a|))
    so that neither loses digits; (1, 0) where a = b = 0 (zeros of either sign)."""
    a = np.asarray(a, np.float32)
    b = np.asarray(b, np.float32)
    r = np.sqrt(a * a + b * b)  # np.hypot takes eight times as long
    p = r + np.abs(a)
    with np.errstate(invalid="ignore", divide="ignore"):
        big = np.sqrt(p / (2.0 * r))
        small = np.abs(b) / np.sqrt(2.0 * r * p)
    flat = r == 0
    big[flat] = 1.0
    small[flat] = 0.0
    right = a >= 0
    # (both are at least +0, so the sign bit of b is copied by setting it)
    sin = select(right, small, big).view(np.int32)
    sin |= b.view(np.int32) & _SIGN_BIT
    return select(right, big, small), sin.view(np.float32)


def _dominant_polarity(bright: np.ndarray, dark: np.ndarray, high: float) -> str:
    """``"light"`` or ``"dark"`` when one polarity holds at least SINGLE_POLARITY of the
    finest-scale ridge pixels above half the strongest responses, else ``"both"``. In a photo whose cracks are all light
    (or all dark), the strips of glass between close cracks and the filter's side lobes are
    the only responses of the other polarity; letting them compete suppresses thin cracks
    beside thick ones."""
    # A line's side lobes hold as much response as the line itself (the filter integrates
    # to zero across it) but at about half its peak: count what comes near the strongest.
    level = max(high, 0.5 * float(np.percentile(np.maximum(bright, dark)[::2, ::2], 99.5)))
    strong_b = int((bright > level).sum())
    strong_d = int((dark > level).sum())
    total = strong_b + strong_d
    if total == 0:
        return "both"
    share = strong_b / total
    if share >= SINGLE_POLARITY:
        return "light"
    if share <= 1.0 - SINGLE_POLARITY:
        return "dark"
    return "both"


def _crest(ridge: np.ndarray, ux: np.ndarray, uy: np.ndarray) -> np.ndarray:
    """Pixels whose ridge strength is not below either neighbour across the crack (1 px along
    the normal to the crack direction ``ux, uy``)."""
    import cv2

    yy, xx = np.indices(ridge.shape, dtype=np.float32)
    nx, ny = -uy, ux
    a = cv2.remap(ridge, xx + nx, yy + ny, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    b = cv2.remap(ridge, xx - nx, yy - ny, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return (ridge >= a) & (ridge >= b) & (ridge > 0)


def _two_sided(smooth, grid, oy, ox, light, row0: int = 0) -> np.ndarray:
    """How evenly ``smooth`` falls off on both sides of each pixel, at the offsets ``oy, ox``
    [px] across the line (times each of TWO_SIDED_AT, the larger drop per side): min/max of
    the two drops (downwards where ``light``, a bool per pixel: a light ridge; upwards
    elsewhere), 0 where one side does not drop (a step edge), 1 for a symmetric ridge.
    ``grid`` is the (row, col) of the pixels to test: the rows of ``smooth`` from ``row0`` on
    (a strip, see _responses)."""
    import cv2

    yy, xx = grid
    here = smooth[row0:row0 + yy.shape[0]]
    flip = np.left_shift((~light).view(np.int8).astype(np.int32), 31)  # the sign bit, for dark
    da = db = None
    for f in TWO_SIDED_AT:
        fx, fy = (ox, oy) if f == 1 else (f * ox, f * oy)
        a = cv2.remap(smooth, xx + fx, yy + fy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        b = cv2.remap(smooth, xx - fx, yy - fy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        # The drops: here - a for a light ridge, a - here for a dark one (its negative: the
        # sign bit flipped, the same number).
        a, b = np.subtract(here, a, out=a), np.subtract(here, b, out=b)
        a.view(np.int32)[...] ^= flip
        b.view(np.int32)[...] ^= flip
        da = a if da is None else np.maximum(da, a, out=da)
        db = b if db is None else np.maximum(db, b, out=db)
    lo = np.minimum(da, db)
    hi = np.maximum(da, db, out=da)
    np.maximum(hi, np.float32(1e-6), out=hi)
    return np.clip(np.divide(lo, hi, out=lo), 0.0, 1.0, out=lo)


def _hysteresis(image: np.ndarray, low: float, high: float) -> np.ndarray:
    """The pixels above ``low`` connected (4-neighbours) to one above ``high``: scikit-image's
    ``apply_hysteresis_threshold`` (the same mask), with OpenCV's connected components in a
    third of its time."""
    import cv2

    low = min(low, high)
    above_low = image > low
    n, labels = cv2.connectedComponents(above_low.view(np.uint8), connectivity=4)
    seeded = np.zeros(n, bool)
    seeded[labels[image > high]] = True
    seeded[0] = False  # the pixels at or below low
    return seeded[labels]


def _drop_small(mask: np.ndarray, min_size: int) -> np.ndarray:
    """Keep the connected crack blobs whose bounding box reaches ``min_size`` [px]."""
    import cv2

    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    extent = np.maximum(stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT])
    keep = extent >= min_size
    keep[0] = False
    return keep[labels]


_SIGN_BIT = np.int32(-(2 ** 31))
_INT_OF_SIZE = {1: np.int8, 2: np.int16, 4: np.int32, 8: np.int64}


def select(cond: np.ndarray, a: np.ndarray, b: np.ndarray | None = None) -> np.ndarray:
    """``np.where(cond, a, b)`` (``b`` None: zeros) for arrays of one dtype and shape, bit
    for bit, in a quarter of its time: np.where branches on each element, and a mask of crack
    pixels makes the branches unpredictable (3.6 ms against 0.9 ms on a 768 x 1024 float32
    image); this selects with bit masks."""
    a = np.asarray(a)
    kind = _INT_OF_SIZE[a.dtype.itemsize]
    ones = np.negative(cond.view(np.int8).astype(kind))  # all bits set where cond
    out = a.view(kind) & ones
    if b is not None:
        b = np.asarray(b)
        if b.dtype != a.dtype or b.shape != a.shape:
            raise TypeError(f"select: a and b differ ({a.dtype} {a.shape}, {b.dtype} {b.shape})")
        np.invert(ones, out=ones)
        ones &= b.view(kind)
        out |= ones
    return out.view(a.dtype)
