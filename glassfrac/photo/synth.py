"""Photo-realistic synthetic photographs of crack patterns, with their ground truth.

:func:`render_photo` lays a :class:`~glassfrac.pattern.CrackPattern` over a scene seen through
the glass (scikit-image's sample photographs, gradients, blurred scenes) and adds what real
photos of broken windows have: cracks lighter and darker than the scene (both in one photo,
flipping along a crack), widths (the level's range, as drawn: OpenCV's anti-aliased
thickness t draws about 2 t - 0.6 px, so the thickness is chosen by the drawn width) and
contrasts that vary, glints, a whitened crushed zone full of
fine cracks at the impact, small flakes, uneven light and vignetting, a perspective tilt (rings
become ellipses), text, boxes and watermarks stamped on the image, blur, sensor noise and JPEG
compression. :data:`LEVELS` goes from ``"easy"`` to ``"extreme"``. The truth is measured on
the rendered geometry: the impact centre in pixels, the radial count as the crossings of the
radial and branch cracks with a circle just outside the crushed zone (what the analysis counts;
crossings whose drawn strokes touch there are one line in the photo and count once), the
ring radii, and how visible each counted crossing is (its signal over the noise and the clutter
around it, see VIS_WINDOW).

:func:`handmade_star` is a small NumPy star (radials, branches, rings) for tests and examples
that do not need the JAX generator of :mod:`glassfrac.pattern`.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from .._errors import GlassfracError
from ..pattern import Crack, CrackPattern, rectangle
from ._tempered import EDGE_EXCLUSION_M, IMPACT_EXCLUSION_M, SQUARE_M

__all__ = ["LEVELS", "render_photo", "handmade_star", "truth_crossings", "DICING_LEVELS",
           "render_dicing", "truth_dicing_count"]

# Each level: ranges (lo, hi) drawn uniformly, or fixed values.
LEVELS: dict[str, dict[str, Any]] = {
    "easy": dict(
        background=("gradient", "flat"), scene_blur=(8, 12), polarity="single",
        contrast=(0.35, 0.6), width=(1.6, 3.0), noise=(0.002, 0.006), blur=(0.0, 0.4),
        jpeg=(90, 95), crushed=(0.015, 0.03), perspective=0.0, text=0, boxes=0,
        watermark=False, flakes=0, glints=0, vignette=(0.0, 0.1), light=(0.0, 0.1),
        offset=0.08,
    ),
    "medium": dict(
        background=("blurred", "gradient"), scene_blur=(4, 10), polarity="mixed",
        contrast=(0.25, 0.5), width=(1.3, 2.6), noise=(0.005, 0.012), blur=(0.3, 0.7),
        jpeg=(75, 90), crushed=(0.02, 0.045), perspective=0.04, text=1, boxes=0,
        watermark=False, flakes=30, glints=10, vignette=(0.1, 0.25), light=(0.1, 0.3),
        offset=0.12,
    ),
    "hard": dict(
        background=("blurred", "scene"), scene_blur=(0, 4), polarity="flipping",
        contrast=(0.16, 0.4), width=(1.1, 2.3), noise=(0.01, 0.02), blur=(0.5, 0.9),
        jpeg=(60, 80), crushed=(0.03, 0.06), perspective=0.09, text=3, boxes=2,
        watermark=True, flakes=70, glints=25, vignette=(0.2, 0.4), light=(0.2, 0.45),
        offset=0.15,
    ),
    "extreme": dict(
        background=("scene",), scene_blur=(0, 2), polarity="flipping",
        contrast=(0.1, 0.3), width=(0.9, 2.0), noise=(0.015, 0.03), blur=(0.7, 1.1),
        jpeg=(45, 65), crushed=(0.035, 0.07), perspective=0.14, text=5, boxes=3,
        watermark=True, flakes=140, glints=40, vignette=(0.3, 0.5), light=(0.35, 0.6),
        offset=0.18,
    ),
}

_SCENES = (
    "astronaut", "coffee", "chelsea", "rocket", "clock", "camera", "coins", "moon",
    "page", "brick", "grass", "gravel", "hubble_deep_field", "retina", "immunohistochemistry",
    "text", "cell", "colorwheel",
)

_WORDS = ("IMG_4031", "2023-05-14 10:32", "(c) glass lab", "SAMPLE", "test 7B", "Fig. 3",
          "impact #12", "cam 2", "DSC00871.JPG", "scale 1:10", "shot 4/20")


@functools.lru_cache(maxsize=None)
def _scene(name: str) -> np.ndarray:
    import skimage.data

    img = getattr(skimage.data, name)()
    img = np.asarray(img)
    if img.dtype != np.uint8:
        img = (255 * (img.astype(np.float64) / max(1.0, float(img.max())))).astype(np.uint8)
    if img.ndim == 2:
        img = np.stack([img] * 3, axis=-1)
    return np.ascontiguousarray(img[:, :, :3])


@functools.lru_cache(maxsize=None)
def _stroke_width(thick: int) -> float:
    """Width [px] of the line OpenCV draws with ``thickness=thick`` and anti-aliasing: the
    ink across it (it is not ``thick``: 2 draws about 3.4 px, 3 and 4 both about 5.4 px)."""
    import cv2

    a = np.zeros((32, 32), np.uint8)
    cv2.line(a, (4 * 16, 16 * 16), (28 * 16, 16 * 16), 255, int(thick), cv2.LINE_AA, shift=4)
    return float(a[:, 16].sum()) / 255.0


def _uniform(rng, spec):
    if isinstance(spec, tuple):
        return float(rng.uniform(*spec))
    return float(spec)


def _background(rng, kind: str, size, blur_range) -> np.ndarray:
    import cv2

    h, w = size
    if kind in ("flat", "gradient"):
        a, b = rng.uniform(0.05, 0.95, size=2)
        if kind == "flat":
            b = a + rng.uniform(-0.1, 0.1)
        ang = rng.uniform(0, 2 * np.pi)
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        t = ((xx - w / 2) * np.cos(ang) + (yy - h / 2) * np.sin(ang)) / max(h, w) + 0.5
        g = a + (b - a) * t
        tint = rng.uniform(0.85, 1.0, size=3)
        return np.clip(g[..., None] * tint, 0, 1).astype(np.float32)
    img = _scene(_SCENES[rng.integers(len(_SCENES))])
    ih, iw = img.shape[:2]
    # A random crop at the photo's aspect ratio, zoomed to fill it.
    frac = rng.uniform(0.5, 1.0)
    ch = int(min(ih, iw * h / w) * frac)
    cw = int(ch * w / h)
    y0 = rng.integers(0, ih - ch + 1)
    x0 = rng.integers(0, iw - cw + 1)
    crop = img[y0:y0 + ch, x0:x0 + cw]
    if rng.random() < 0.5:
        crop = crop[:, ::-1]
    out = cv2.resize(crop, (w, h), interpolation=cv2.INTER_LINEAR).astype(np.float32) / 255.0
    sb = _uniform(rng, blur_range) * max(h, w) / 1000.0
    if kind == "blurred" and sb < 2:
        sb = 2.0 * max(h, w) / 1000.0
    if sb > 0.3:
        out = cv2.GaussianBlur(out, (0, 0), sb)
    return out


def _homography(rng, size, amount: float) -> np.ndarray:
    import cv2

    h, w = size
    src = np.float32([[0, 0], [w, 0], [w, h], [0, h]])
    if amount <= 0:
        return np.eye(3)
    d = rng.uniform(-amount, amount, size=(4, 2)) * np.float32([w, h])
    # A tilt rather than a random warp: opposite sides shrink together.
    tilt = rng.uniform(-amount, amount, size=2)
    d[:, 0] += np.float32([tilt[0], -tilt[0], -tilt[0], tilt[0]]) * w * 0.5
    d[:, 1] += np.float32([tilt[1], tilt[1], -tilt[1], -tilt[1]]) * h * 0.5
    return cv2.getPerspectiveTransform(src, (src + d).astype(np.float32)).astype(np.float64)


def _project(hm: np.ndarray, pts: np.ndarray) -> np.ndarray:
    p = np.c_[pts, np.ones(len(pts))] @ hm.T
    return p[:, :2] / p[:, 2:3]


def render_photo(
    pattern: CrackPattern,
    *,
    seed: int,
    level: str = "medium",
    size: tuple[int, int] = (768, 1024),
    impact: int = 0,
    overrides: dict[str, Any] | None = None,
    return_layers: bool = False,
) -> tuple[np.ndarray, dict[str, Any]] | tuple[np.ndarray, dict[str, Any], dict[str, np.ndarray]]:
    """A photograph of ``pattern`` and its ground truth.

    ``seed`` fixes every random choice; ``level`` is one of :data:`LEVELS`; ``size`` is
    (rows, cols) [px]; ``impact`` the index of the impact to centre the view on; ``overrides``
    replaces entries of the level's settings. Returns ``(image, truth)``: ``image`` uint8
    (rows, cols, 3) RGB, ``truth`` a dict with ``center_xy`` [px, x right, y down],
    ``impacts_xy`` (every impact of the pattern, that one at index ``impact``),
    ``n_radial`` (crack crossings of the circle of radius ``count_radius_px`` just outside the
    crushed zone), ``n_radial_pattern`` (radial cracks of that impact in the pattern),
    ``n_rings``, ``ring_radii_px``, ``crushed_zone_radius_px``, ``crossing_visibility`` (of
    each crossing of that circle, see VIS_WINDOW) and ``visibility`` (their median),
    ``cracks_px`` (the radial and branch cracks as polylines [photo px], for
    :func:`truth_crossings`), ``px_per_m``, ``level``. With ``return_layers``, also a third item: a
    dict of float32 (rows, cols, 3) RGB images in [0, 1] before sensor noise and JPEG,
    ``clean`` (the photo) and ``scene`` (the same photo without the counted radial and branch
    cracks), whose difference is those cracks' own signal (for ideal-observer studies).
    """
    import cv2

    if level not in LEVELS:
        raise GlassfracError(f"level must be one of {list(LEVELS)}, got {level!r}")
    if len(size) != 2 or min(size) < 64:
        raise GlassfracError(f"size must be (rows, cols) of at least 64 px each, got {size!r}")
    if not 0 <= impact < len(pattern.impacts):
        raise GlassfracError(
            f"impact must index one of the pattern's {len(pattern.impacts)} impacts, got {impact}"
        )
    cfg = dict(LEVELS[level])
    cfg.update(overrides or {})
    rng = np.random.default_rng(seed)
    h, w = int(size[0]), int(size[1])
    short = min(h, w)

    # --- geometry: metres -> pixels, then the camera tilt --------------------------------
    ipt = pattern.impacts[impact]
    own_ids = [i for i, c in enumerate(pattern.cracks) if c.impact == impact and c.kind != "concentric"]
    own = [pattern.cracks[i] for i in own_ids]
    if not own:
        raise GlassfracError("the pattern has no radial cracks at that impact to photograph")
    reach = np.array([np.linalg.norm(c.points - ipt, axis=1).max() for c in own])
    extent = float(np.percentile(reach, 60))
    scale = rng.uniform(0.45, 0.8) * short / max(extent, 1e-6)  # px per m
    off = cfg["offset"]
    c0 = np.array([w / 2 + rng.uniform(-off, off) * w, h / 2 + rng.uniform(-off, off) * h])
    hm = _homography(rng, (h, w), float(cfg["perspective"]))

    def to_px(points):
        p = np.empty_like(points)
        p[:, 0] = c0[0] + scale * (points[:, 0] - ipt[0])
        p[:, 1] = c0[1] - scale * (points[:, 1] - ipt[1])
        return _project(hm, p)

    center = _project(hm, c0[None])[0]
    r_crush = _uniform(rng, cfg["crushed"]) * short

    # --- the scene behind the glass, and the light ---------------------------------------
    bg = _background(rng, str(rng.choice(cfg["background"])), (h, w), cfg["scene_blur"])
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    light = _uniform(rng, cfg["light"])
    if light > 0:
        lx, ly = rng.uniform(0, w), rng.uniform(0, h)
        blob = np.exp(-((xx - lx) ** 2 + (yy - ly) ** 2) / (2 * (rng.uniform(0.2, 0.6) * short) ** 2))
        ang = rng.uniform(0, 2 * np.pi)
        ramp = ((xx - w / 2) * np.cos(ang) + (yy - h / 2) * np.sin(ang)) / max(h, w)
        bg = bg * (1 + light * ramp[..., None]) + light * 0.6 * blob[..., None]

    # --- cracks: light and dark layers ----------------------------------------------------
    bright = np.zeros((h, w), np.uint8)
    dark = np.zeros((h, w), np.uint8)
    # The same layers without the counted (radial and branch) cracks of this impact: the photo
    # made from them is the scene those cracks are seen against (for their visibility).
    bright0 = np.zeros((h, w), np.uint8)
    dark0 = np.zeros((h, w), np.uint8)
    own_set = set(own_ids)
    single = rng.random() < 0.5
    widths: dict[int, float] = {}
    for index, crack in enumerate(pattern.cracks):
        pts = to_px(crack.points)
        width = _uniform(rng, cfg["width"]) * rng.uniform(0.7, 1.3) * short / 768.0
        if crack.kind == "concentric":
            width *= 0.8
        amp = rng.uniform(0.6, 1.0)
        # The OpenCV thickness whose drawn line is closest to the width asked for (thickness
        # t draws about 2 t - 0.6 px, not t); a line thinner than the thinnest drawable one
        # is drawn fainter instead.
        thick = min(range(1, 16), key=lambda t: abs(_stroke_width(t) - width))
        if width < _stroke_width(1):
            amp *= width / _stroke_width(1)
        widths[index] = _stroke_width(thick) * min(1.0, width / _stroke_width(1))
        # Cracks mostly look light against dark scenes and dark against light ones.
        def lit(p):
            x, y = np.clip(np.round(p).astype(int), 0, [w - 1, h - 1])
            return rng.random() > 0.15 + 0.7 * float(bg[y, x].mean())

        if cfg["polarity"] == "single":
            pieces = [(pts, single)]
        elif cfg["polarity"] == "mixed":
            pieces = [(pts, lit(pts[len(pts) // 2]))]
        else:
            pieces, start = [], 0
            while start < len(pts) - 1:
                stop = min(len(pts), start + int(rng.integers(3, 15)))
                pieces.append((pts[start:stop + 1], lit(pts[(start + stop) // 2])))
                start = stop
        for seg, is_bright in pieces:
            if len(seg) < 2:
                continue
            layers = (bright, bright0) if is_bright else (dark, dark0)
            for layer in layers[:1] if index in own_set else layers:
                cv2.polylines(layer, [np.round(seg * 16).astype(np.int32)], False,
                              int(255 * amp), thick, cv2.LINE_AA, shift=4)

    # --- crushed zone: fine cracks and whitening ----------------------------------------
    n_fine = int(60 + 400 * (r_crush / short) * 10)
    for _ in range(n_fine):
        rr = r_crush * math.sqrt(rng.random())
        a = rng.uniform(0, 2 * np.pi)
        p = center + rr * np.array([math.cos(a), math.sin(a)])
        b = rng.uniform(0, 2 * np.pi)
        ln = rng.uniform(0.1, 0.5) * r_crush
        q = p + ln * np.array([math.cos(b), math.sin(b)])
        layers = (bright, bright0) if rng.random() < 0.5 else (dark, dark0)
        value = int(rng.uniform(120, 255))
        for layer in layers:
            cv2.line(layer, tuple(np.round(p * 16).astype(int)), tuple(np.round(q * 16).astype(int)),
                     value, 1, cv2.LINE_AA, shift=4)
    dist = np.hypot(xx - center[0], yy - center[1])
    whiten = np.clip(1.2 - dist / max(r_crush, 1.0), 0, 1) * rng.uniform(0.2, 0.5)

    # --- flakes and glints ----------------------------------------------------------------
    crack_pts = np.concatenate([to_px(c.points) for c in own])
    for _ in range(int(cfg["flakes"])):
        base = crack_pts[rng.integers(len(crack_pts))] if rng.random() < 0.5 else (
            center + rng.normal(0, 2.5 * r_crush, 2))
        n = int(rng.integers(3, 6))
        poly = base + rng.normal(0, rng.uniform(1, 4) * short / 768, (n, 2))
        layers = (bright, bright0) if rng.random() < 0.5 else (dark, dark0)
        value = int(rng.uniform(80, 220))
        for layer in layers:
            cv2.fillConvexPoly(layer, np.round(poly * 16).astype(np.int32), value, cv2.LINE_AA,
                               shift=4)
    glint = np.zeros((h, w), np.float32)
    for _ in range(int(cfg["glints"])):
        x, y = crack_pts[rng.integers(len(crack_pts))]
        cv2.circle(glint, (int(x), int(y)), int(rng.integers(1, 4)), float(rng.uniform(0.5, 1)), -1)
    if cfg["glints"]:
        glint = cv2.GaussianBlur(glint, (0, 0), 1.5)

    contrast = _uniform(rng, cfg["contrast"])
    lum = bg.mean(axis=2, keepdims=True)

    def lay(b, d):
        # Light cracks show best on dark scenes and dark cracks on light ones, as in real
        # photos; the floor keeps both visible everywhere.
        b_layer = b.astype(np.float32)[..., None] / 255.0
        d_layer = d.astype(np.float32)[..., None] / 255.0
        return (bg + contrast * b_layer * (0.4 + 0.6 * (1 - lum))
                - contrast * d_layer * (0.4 + 0.6 * lum))

    # Every step from here to the camera's blur is applied to the photo and to the same photo
    # without the counted cracks (``imgs[1]``).
    imgs = [lay(bright, dark), lay(bright0, dark0)]
    white = rng.uniform(0.75, 0.95)
    imgs = [a * (1 - whiten[..., None]) + whiten[..., None] * white + glint[..., None] for a in imgs]

    # --- what is drawn on the photo -------------------------------------------------------
    light_marks = np.zeros((h, w), np.uint8)
    dark_marks = np.zeros((h, w), np.uint8)
    for _ in range(int(cfg["text"])):
        word = _WORDS[rng.integers(len(_WORDS))]
        fs = rng.uniform(0.5, 1.5) * short / 768
        org = (int(rng.uniform(0, 0.7) * w), int(rng.uniform(0.05, 1.0) * h))
        layer = light_marks if rng.random() < 0.5 else dark_marks
        cv2.putText(layer, word, org, cv2.FONT_HERSHEY_SIMPLEX, fs, 255, max(1, int(2 * fs)),
                    cv2.LINE_AA)
    for _ in range(int(cfg["boxes"])):
        x0, y0 = rng.uniform(0, w), rng.uniform(0, h)
        x1, y1 = x0 + rng.uniform(0.1, 0.4) * w, y0 + rng.uniform(0.1, 0.4) * h
        layer = light_marks if rng.random() < 0.5 else dark_marks
        cv2.rectangle(layer, (int(x0), int(y0)), (int(x1), int(y1)), 255,
                      max(1, int(rng.uniform(1, 3) * short / 768)), cv2.LINE_AA)
    lm = light_marks.astype(np.float32)[..., None] / 255.0
    dm = dark_marks.astype(np.float32)[..., None] / 255.0
    imgs = [(a * (1 - lm) + lm) * (1 - dm) for a in imgs]
    if cfg["watermark"]:
        wm = np.zeros((h, w), np.uint8)
        fs = 3.0 * short / 768
        cv2.putText(wm, "WATERMARK", (int(0.05 * w), int(0.55 * h)), cv2.FONT_HERSHEY_DUPLEX, fs,
                    255, max(2, int(4 * fs)), cv2.LINE_AA)
        rot = cv2.getRotationMatrix2D((w / 2, h / 2), rng.uniform(-35, 35), 1.0)
        wm = cv2.warpAffine(wm, rot, (w, h)).astype(np.float32) / 255.0
        imgs = [a * (1 - 0.25 * wm[..., None]) + 0.25 * wm[..., None] for a in imgs]

    # --- the camera -----------------------------------------------------------------------
    vig = _uniform(rng, cfg["vignette"])
    rn = np.hypot(xx - w / 2, yy - h / 2) / math.hypot(w / 2, h / 2)
    imgs = [a * (1 - vig * rn**2)[..., None] for a in imgs]
    sb = _uniform(rng, cfg["blur"]) * short / 768
    if sb > 0.2:
        imgs = [cv2.GaussianBlur(a, (0, 0), sb) for a in imgs]
    clean, scene = imgs
    noise = _uniform(rng, cfg["noise"])
    img = clean + rng.normal(0, noise, clean.shape).astype(np.float32)
    out = np.clip(img * 255 + 0.5, 0, 255).astype(np.uint8)
    q = int(_uniform(rng, cfg["jpeg"]))
    ok, enc = cv2.imencode(".jpg", cv2.cvtColor(out, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, q])
    out = cv2.cvtColor(cv2.imdecode(enc, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)

    # --- truth ----------------------------------------------------------------------------
    r_count = 1.3 * r_crush + 0.02 * short
    cracks_px = [to_px(c.points) for c in own]
    widths_px = [float(widths[i]) for i in own_ids]
    n_cross = _crossings(cracks_px, widths_px, center, r_count)
    vis = _visibility(clean, scene, noise, cracks_px, center, r_count)
    rings = _ring_truth(pattern, impact, to_px, center, r_crush, (h, w))
    truth = {
        "center_xy": [float(center[0]), float(center[1])],
        "impacts_xy": to_px(np.asarray(pattern.impacts, np.float64)).tolist(),
        "n_radial": int(n_cross),
        "n_radial_pattern": sum(1 for c in own if c.kind == "radial"),
        "count_radius_px": float(r_count),
        "n_rings": len(rings),
        "ring_radii_px": rings,
        "crushed_zone_radius_px": float(r_crush),
        "crossing_visibility": vis,
        "visibility": float(np.median(vis)) if vis else 0.0,
        "cracks_px": [p.tolist() for p in cracks_px],
        "widths_px": widths_px,
        "px_per_m": float(scale),
        "level": level,
        "seed": int(seed),
        "size": [h, w],
    }
    if return_layers:
        return out, truth, {"clean": clean, "scene": scene}
    return out, truth


def _circle_hits(cracks_px, center, radius: float):
    """Where the polylines cross the circle: per crossing (crack index, x, y) [px]."""
    import shapely

    circle = shapely.Point(center).buffer(radius, 512).exterior
    out = []
    for i, pts in enumerate(cracks_px):
        hit = circle.intersection(shapely.LineString(np.asarray(pts)))
        for p in shapely.get_parts(hit) if not hit.is_empty else []:
            if p.geom_type != "Point":  # a crack running along the circle: one crossing
                p = p.centroid
            out.append((i, p.x, p.y))
    return out


# Visibility of a counted crossing: the crack's own signal there (the largest change it makes
# to the gray photo within VIS_WINDOW px, after the camera's blur, before noise) over what it
# must be told from: the sensor noise and the fine structure of everything else around it
# (the standard deviation, over VIS_AROUND px, of the band between Gaussian blurs of 1 and 3 px
# of the photo without the counted cracks: scene texture, flakes, fine cracks, text). About 1
# and below, the crack is as strong as the clutter around it; a person looking for it finds it
# only by following it from where it shows.
VIS_WINDOW = 5
VIS_AROUND = 21


def _visibility(clean, scene, noise, cracks_px, center, radius) -> list[float]:
    """Visibility (see VIS_WINDOW) of each crossing of ``cracks_px`` with the circle, in
    the order of :func:`_circle_hits`."""
    import cv2

    weights = np.float32([0.299, 0.587, 0.114])
    g = np.clip(clean, 0, 1) @ weights
    g0 = np.clip(scene, 0, 1) @ weights
    signal = cv2.dilate(np.abs(g - g0), np.ones((VIS_WINDOW, VIS_WINDOW), np.uint8))
    band = cv2.GaussianBlur(g0, (0, 0), 1.0) - cv2.GaussianBlur(g0, (0, 0), 3.0)
    k = (VIS_AROUND, VIS_AROUND)
    clutter = np.sqrt(np.maximum(cv2.blur(band * band, k) - cv2.blur(band, k) ** 2, 0.0))
    # The gray photo's noise: the luminance of three channels with independent noise.
    floor = float(noise) * float(np.sqrt((weights**2).sum()))
    h, w = g.shape
    out = []
    for _, x, y in _circle_hits(cracks_px, center, radius):
        xi, yi = int(round(x)), int(round(y))
        if not (0 <= xi < w and 0 <= yi < h):
            continue
        out.append(float(signal[yi, xi] / math.hypot(float(clutter[yi, xi]), floor, 1e-4)))
    return out


def _crossings(cracks_px, widths_px, center, radius: float, merge: bool = True) -> int:
    """Visible crossings of the cracks with the circle: crossings whose strokes touch there
    (closer along the circle than half their two widths plus 1 px) are one line in any
    photograph of them, so they count once."""
    angles, half = [], []
    for i, x, y in _circle_hits(cracks_px, center, radius):
        angles.append(math.atan2(y - center[1], x - center[0]))
        half.append(0.5 * widths_px[i])
    if not merge:
        return len(angles)
    return _merge_count(angles, half, radius)


def _merge_count(angles, half_widths, radius: float) -> int:
    """Crossings of a circle of ``radius`` [px] at ``angles`` [rad] by strokes of
    ``half_widths`` [px], those that touch (see :func:`_crossings`) counted once."""
    groups = _merge_groups(angles, half_widths, radius)
    return int(groups.max()) + 1 if len(groups) else 0


def _merge_groups(angles, half_widths, radius: float) -> np.ndarray:
    """For each crossing (see :func:`_merge_count`), the index of the visible line it belongs
    to: crossings whose strokes touch, one after another round the circle, share one."""
    a = np.mod(np.asarray(angles, float), 2 * np.pi)
    if len(a) < 2:
        return np.zeros(len(a), np.intp)
    order = np.argsort(a)
    hw = np.asarray(half_widths, float)[order]
    gap = np.diff(np.r_[a[order], a[order][0] + 2 * np.pi]) * radius  # arc to the next [px]
    touch = gap < hw + np.roll(hw, -1) + 1.0
    out = np.zeros(len(a), np.intp)
    if touch.all():
        return out
    # A line starts after each crossing that does not touch the next: start on such a line.
    first = (int(np.argmin(touch)) + 1) % len(a)
    label = -1
    for k in range(len(a)):
        i = (first + k) % len(a)
        if k == 0 or not touch[(i - 1) % len(a)]:
            label += 1
        out[order[i]] = label
    return out


def truth_crossings(truth: dict[str, Any], radius: float, center=None, *, merge: bool = True) -> int:
    """Visible crossings of the rendered radial and branch cracks (``truth["cracks_px"]``) with
    the circle of ``radius`` [photo px] around ``center`` (default: the true impact centre).
    Crossings whose rendered strokes touch on the circle (closer than half their two widths
    plus 1 px) are one line in the photo and count once (``merge=False``: every crossing).

    With the radius at which an analysis counted, this is the truth to compare its count
    with: ``truth["n_radial"]`` is the same at ``truth["count_radius_px"]``.
    """
    c = truth["center_xy"] if center is None else center
    return _crossings(truth["cracks_px"], truth["widths_px"], c, float(radius), merge)


def _ring_truth(pattern, impact, to_px, center, r_crush, size) -> list[float]:
    """Radii [px] of the rings that show: arcs grouped by radius, at least 35 % of a turn,
    outside the crushed zone, and inside the photo for most of their turn."""
    h, w = size
    arcs = []
    for c in pattern.cracks:
        if c.impact != impact or c.kind != "concentric":
            continue
        p = to_px(c.points)
        d = np.hypot(p[:, 0] - center[0], p[:, 1] - center[1])
        ang = np.unwrap(np.arctan2(p[:, 1] - center[1], p[:, 0] - center[0]))
        arcs.append((float(np.median(d)), abs(float(ang[-1] - ang[0]))))
    if not arcs:
        return []
    arcs.sort()
    groups: list[list[tuple[float, float]]] = [[arcs[0]]]
    for a in arcs[1:]:
        if a[0] > 1.15 * groups[-1][-1][0]:
            groups.append([a])
        else:
            groups[-1].append(a)
    reach = min(center[0], w - center[0], center[1], h - center[1]) * 1.3
    out = []
    for g in groups:
        r = float(np.median([a[0] for a in g]))
        cover = sum(a[1] for a in g) / (2 * np.pi)
        if cover >= 0.35 and 1.3 * r_crush < r < reach:
            out.append(r)
    return out


def handmade_star(
    seed: int,
    *,
    n_radial: int = 10,
    n_rings: int = 2,
    size: float = 1.0,
    step: float = 0.02,
    curviness: float = 0.05,
    branch_prob: float = 0.01,
    ring_radius: float = 0.08,
    ring_growth: float = 1.7,
    ring_completeness: float = 0.8,
) -> CrackPattern:
    """A small NumPy star pattern on a ``size`` x ``size`` pane [m], impact at the centre.

    Radials leave the impact at unevenly spaced angles and wander by ``curviness`` [rad] per
    ``step`` [m]; each step branches with ``branch_prob`` (the crack ends, two start 30 deg
    apart); ring arcs at ``ring_radius * ring_growth**i`` [m] join neighbouring radials with
    probability ``ring_completeness``.
    """
    rng = np.random.default_rng(seed)
    half = size / 2
    cracks: list[Crack] = []
    base = rng.uniform(0, 2 * np.pi)
    angles = base + 2 * np.pi * (np.arange(n_radial) + rng.uniform(-0.3, 0.3, n_radial)) / max(1, n_radial)
    todo = [(np.zeros(2), a, "radial", 0, branch_prob) for a in angles]
    paths = []
    while todo:
        start, a, kind, depth, p = todo.pop()
        pts = [start]
        while True:
            a += rng.normal(0, curviness)
            q = pts[-1] + step * rng.uniform(0.7, 1.3) * np.array([np.cos(a), np.sin(a)])
            if abs(q[0]) > half or abs(q[1]) > half:
                pts.append(np.clip(q, -half, half))
                break
            pts.append(q)
            if len(pts) > 3 and depth < 3 and rng.random() < p:
                for s in (-1, 1):
                    todo.append((q, a + s * math.radians(15), "branch", depth + 1, p * p))
                break
        cracks.append(Crack(kind, 0, depth, np.array(pts)))
        paths.append(np.array(pts))
    for i in range(n_rings):
        r = ring_radius * ring_growth**i
        hits = []
        for pts in paths:
            d = np.linalg.norm(pts, axis=1)
            j = np.nonzero((d[:-1] < r) & (d[1:] >= r))[0]
            if len(j):
                hits.append(math.atan2(pts[j[0], 1], pts[j[0], 0]))
        hits = np.sort(np.mod(hits, 2 * np.pi))
        for k in range(len(hits)):
            if rng.random() > ring_completeness:
                continue
            a0, a1 = hits[k], hits[(k + 1) % len(hits)] + (2 * np.pi if k + 1 == len(hits) else 0)
            t = np.linspace(a0, a1, max(3, int((a1 - a0) * r / (0.7 * step)) + 2))
            rr = r * (1 + rng.normal(0, 0.01, len(t)))
            cracks.append(Crack("concentric", 0, 0, np.c_[rr * np.cos(t), rr * np.sin(t)]))
    return CrackPattern(rectangle(size, size), np.zeros((1, 2)), cracks, seed=seed)


# --- tempered glass: dicing photographs with known fragments --------------------------------

# Each level: ranges (lo, hi) drawn uniformly, or fixed values. ``gaps``: the share of a
# crack's stretches (4-20 px) followed by a gap of 1.5-4 px (dicing cracks photograph as
# broken lines); ``polarity``: ``"dark"`` or ``"light"`` cracks, or ``"either"`` (dark on
# 60% of the photos); ``chips``: flakes missing at crack junctions, per 1000 fragments;
# ``tint``: the spread of each fragment's own brightness (fragments tilt a little and catch
# the light differently); ``spacing_mm``: of the radial cracks; ``aspect``: fragment length
# along them over that spacing. Not in the levels, an override: ``table="textured"`` puts the
# pane on a mottled table (paper, cloth), with its ground edge a dark band, as in the real
# photos; the pane and its cracks are drawn as on the plain table.
DICING_LEVELS: dict[str, dict[str, Any]] = {
    "easy": dict(
        polarity="dark", contrast=(0.35, 0.55), width=(1.2, 2.0), gaps=0.0, chips=0,
        tint=(0.0, 0.015), noise=(0.002, 0.006), blur=(0.0, 0.4), jpeg=(90, 95),
        light=(0.0, 0.1), vignette=(0.0, 0.1), spacing_mm=(3.5, 5.5), aspect=(1.5, 3.0),
    ),
    "medium": dict(
        polarity="either", contrast=(0.22, 0.45), width=(1.0, 1.8), gaps=0.2, chips=40,
        tint=(0.01, 0.03), noise=(0.005, 0.012), blur=(0.3, 0.7), jpeg=(75, 90),
        light=(0.1, 0.3), vignette=(0.1, 0.25), spacing_mm=(3.0, 5.0), aspect=(1.5, 3.0),
    ),
    "hard": dict(
        polarity="either", contrast=(0.14, 0.35), width=(0.8, 1.5), gaps=0.4, chips=100,
        tint=(0.02, 0.05), noise=(0.01, 0.02), blur=(0.5, 0.9), jpeg=(60, 80),
        light=(0.2, 0.45), vignette=(0.2, 0.4), spacing_mm=(3.0, 5.0), aspect=(1.5, 3.0),
    ),
}

# EN 12150-1's counting square and exclusions [mm], as the analysis counts them.
_EN_SQUARE_MM, _EN_IMPACT_MM, _EN_EDGE_MM = (1e3 * v for v in (SQUARE_M, IMPACT_EXCLUSION_M,
                                                               EDGE_EXCLUSION_M))


def _dicing_network(rng, W: float, H: float, imp, spacing: float, aspect: float,
                    crushed: float, edge: float, dr: float = 1.0) -> list[np.ndarray]:
    """Crack polylines [mm, x right, y down] of a tempered pane ``W`` x ``H`` broken at
    ``imp``: a fan of radial cracks that branch to keep about ``spacing`` apart, joined by
    short transverse cracks about ``aspect`` spacings apart along them (the elongated
    fragments of the radial fan), finer near the impact and squarer within ``edge`` of the
    pane's edges, and a crushed zone of radius ``crushed`` cut into small pieces."""
    ix, iy = float(imp[0]), float(imp[1])
    corners = np.array([[0, 0], [W, 0], [W, H], [0, H]], float)
    r_end = float(np.hypot(*(corners - [ix, iy]).T).max()) + 2 * dr
    lines: list[np.ndarray] = []
    ring = np.linspace(0, 2 * np.pi, 60)
    for f in (0.3, 0.65, 1.0):
        lines.append(np.c_[ix + f * crushed * np.cos(ring), iy + f * crushed * np.sin(ring)])
    for _ in range(int(3 * crushed)):
        a, b = rng.uniform(0, 2 * np.pi, 2)
        p = np.array([ix, iy]) + crushed * math.sqrt(rng.random()) * np.array([math.cos(a),
                                                                                 math.sin(a)])
        q = p + rng.uniform(0.2, 0.6) * crushed * np.array([math.cos(b), math.sin(b)])
        lines.append(np.array([p, q]))
    n0 = int(rng.integers(10, 20))
    r = 0.3 * crushed
    theta = np.sort(rng.uniform(0, 2 * np.pi, n0))  # active radials, in angle order
    paths = [[(ix + r * math.cos(t), iy + r * math.sin(t))] for t in theta]
    ids = list(range(n0))  # each active radial's path
    alive = np.ones(n0, bool)
    target = np.full(n0, np.nan)  # the angle a new branch steers to
    last = np.full(n0, -np.inf)  # radius of the last transverse crack from each radial
    turn = math.tan(math.radians(30)) * dr
    while r < r_end and alive.any():
        r += dr
        steer = np.clip(np.nan_to_num(target - theta), -turn / r, turn / r)
        new = theta + rng.normal(0, 0.08 * math.sqrt(dr), len(theta)) / r + steer
        target[np.abs(np.nan_to_num(target - new, nan=1.0)) < 0.2 * dr / r] = np.nan
        # Radials do not cross: where two come closer than an eighth of the spacing, both
        # keep their angle.
        for _ in range(3):
            gap = np.diff(np.r_[new, new[0] + 2 * np.pi])
            bad = gap < 0.12 * spacing / r
            if not bad.any():
                break
            fix = bad | np.roll(bad, 1)
            new[fix] = theta[fix]
        theta = new
        pts = np.c_[ix + r * np.cos(theta), iy + r * np.sin(theta)]
        for k in np.nonzero(alive)[0]:
            paths[ids[k]].append((float(pts[k, 0]), float(pts[k, 1])))
        alive &= (pts[:, 0] > -dr) & (pts[:, 0] < W + dr) & (pts[:, 1] > -dr) & (pts[:, 1] < H + dr)
        near_edge = np.minimum.reduce([pts[:, 0], W - pts[:, 0], pts[:, 1], H - pts[:, 1]])
        s_loc = spacing * (0.55 + 0.45 * min(1.0, max(0.0, r - crushed) / 80.0))
        a_loc = 1 + ((aspect - 1) * np.clip(near_edge / edge, 0, 1)
                     * min(1.0, max(0.0, r - crushed) / 40.0))
        length = a_loc * s_loc  # fragment length along the radials here
        nxt = np.roll(np.arange(len(theta)), -1)
        hit = (alive & alive[nxt] & (r > crushed) & (r - last > 0.35 * length)
               & (rng.random(len(theta)) < dr / (0.65 * length)))
        for k in np.nonzero(hit)[0]:
            # It ends on the two radials' vertices, which noding joins exactly.
            a, b = pts[k], pts[nxt[k]]
            lines.append(np.array([a, 0.5 * (a + b) + rng.normal(0, 0.15 * dr, 2), b]))
        last[hit] = r
        gap = np.diff(np.r_[theta, theta[0] + 2 * np.pi]) * r
        wide = np.nonzero(alive & (gap > s_loc * rng.uniform(1.6, 2.4, len(theta))))[0]
        if len(wide):  # a branch leaves the radial on the wide gap's side, towards its middle
            pos = wide + 1
            start, aim = theta[wide] + 0.2 * s_loc / r, theta[wide] + 0.5 * gap[wide] / r
            theta = np.insert(theta, pos, start)
            target = np.insert(target, pos, aim)
            alive = np.insert(alive, pos, True)
            last = np.insert(last, pos, r)
            for p, k in sorted(zip(pos, wide), reverse=True):
                ids.insert(int(p), len(paths))
                paths.append([(float(pts[k, 0]), float(pts[k, 1]))])
    lines += [np.array(p) for p in paths if len(p) > 1]
    return lines


def _mottle(rng, size) -> np.ndarray:
    """A mottled table top (paper, cloth) [gray levels, about zero mean]: white noise
    smoothed at 1, 2, 4 and 6 px, each as strong, summed to a spread of 0.03-0.08."""
    import cv2

    out = np.zeros(size, np.float32)
    for sigma in (1.0, 2.0, 4.0, 6.0):  # each scale as strong as the others
        g = cv2.GaussianBlur(rng.normal(0, 1, size).astype(np.float32), (0, 0), sigma)
        out += g / float(g.std() + 1e-9)
    return out * (rng.uniform(0.03, 0.08) / float(out.std() + 1e-9))


def _point_at(pts, cum, at: float) -> np.ndarray:
    """The point at arc length ``at`` along the polyline ``pts`` (``cum``: its arc lengths)."""
    return np.array([np.interp(at, cum, pts[:, 0]), np.interp(at, cum, pts[:, 1])])


def _dicing_cells(lines, W: float, H: float):
    """The fragments (shapely Polygons) the crack polylines cut the pane into."""
    import shapely

    pane = shapely.box(0, 0, W, H)
    cracks = shapely.multilinestrings([shapely.linestrings(ln) for ln in lines])
    faces = shapely.get_parts(shapely.polygonize([shapely.unary_union([cracks, pane.boundary])]))
    return faces[shapely.contains_properly(pane, shapely.point_on_surface(faces))]


def _square_counts(cells, squares) -> np.ndarray:
    """EN 12150-1 count of each square (shapely boxes): fragments wholly inside count 1,
    fragments the square's edge cuts 1/2."""
    import shapely

    tree = shapely.STRtree(cells)
    si, ci = tree.query(squares, predicate="intersects")
    inter = shapely.intersection(squares[si], cells[ci])
    real = shapely.area(inter) > 1e-9 * shapely.area(cells[ci])  # not a shared edge only
    whole = shapely.covers(squares[si], cells[ci])
    weight = np.where(whole, 1.0, 0.5) * real
    return np.bincount(si, weights=weight, minlength=len(squares))


def truth_dicing_count(truth: dict[str, Any], square_xywh_px) -> float:
    """EN 12150-1 count (whole fragments 1, cut ones 1/2) of the true fragments of a
    :func:`render_dicing` photo in the square ``(x, y, side, side)`` [photo px]."""
    import shapely

    cells = np.array([shapely.Polygon(p) for p in truth["fragments_px"]], dtype=object)
    x, y, w, h = (float(v) for v in square_xywh_px)
    return float(_square_counts(cells, np.array([shapely.box(x, y, x + w, y + h)]))[0])


def render_dicing(
    *,
    seed: int,
    level: str = "medium",
    size: tuple[int, int] = (768, 1024),
    overrides: dict[str, Any] | None = None,
) -> tuple[np.ndarray, dict[str, Any]]:
    """A photograph of a broken tempered pane, square-on, and its ground truth.

    The pane (350-600 mm long, a random size) fills most of the frame, over a table; its
    cracks are a dicing pattern (see :func:`_dicing_network`) drawn as thin lines darker than
    the glass on a light box, or lighter on a dark one, broken into stretches, with chips,
    fragments of slightly different brightness, uneven light, blur, noise and JPEG. ``seed``
    fixes every random choice; ``level`` is one of :data:`DICING_LEVELS`; ``size`` is (rows,
    cols) [px]; ``overrides`` replaces entries of the level (and ``table="textured"`` puts the
    pane on a mottled table, see DICING_LEVELS). Returns ``(image, truth)``: ``image`` uint8
    (rows, cols, 3) RGB; ``truth`` a dict with ``center_xy`` (the impact [px]), ``px_per_mm``,
    ``pane_xywh_px``, ``fragments_px`` (every fragment's outline [px]), ``n_fragments`` and
    ``fragment_area_px2`` (p10, median, p90) of the fragments wholly inside the photo,
    ``dicing_count`` and ``dicing_square_xywh_px`` (EN 12150-1: the 50 mm x 50 mm square with
    the fewest fragments, 100 mm from the impact and 25 mm from the edges, searched on a
    5 mm grid; cut fragments count 1/2), ``cracks`` (``"dark"`` or ``"light"``), ``level``,
    ``seed``, ``size``.
    """
    import cv2
    import shapely
    import shapely.affinity

    if level not in DICING_LEVELS:
        raise GlassfracError(f"level must be one of {list(DICING_LEVELS)}, got {level!r}")
    if len(size) != 2 or min(size) < 64:
        raise GlassfracError(f"size must be (rows, cols) of at least 64 px each, got {size!r}")
    cfg = dict(DICING_LEVELS[level])
    cfg.update(overrides or {})
    if cfg.get("table", "plain") not in ("plain", "textured"):
        raise GlassfracError(f"table must be 'plain' or 'textured', got {cfg['table']!r}")
    rng = np.random.default_rng(seed)
    h, w = int(size[0]), int(size[1])

    # --- the pane and its fragments [mm], then pixels ------------------------------------
    long_mm = rng.uniform(350, 600)
    short_mm = long_mm * rng.uniform(0.6, 0.8)
    W, H = (long_mm, short_mm) if w >= h else (short_mm, long_mm)
    margin = rng.uniform(0.03, 0.1)
    ppm = min(w * (1 - 2 * margin) / W, h * (1 - 2 * margin) / H)  # px per mm
    ox = (w - W * ppm) * rng.uniform(0.3, 0.7)
    oy = (h - H * ppm) * rng.uniform(0.3, 0.7)
    imp = np.array([W * rng.uniform(0.4, 0.6), H * rng.uniform(0.4, 0.6)])
    spacing = _uniform(rng, cfg["spacing_mm"])
    lines = _dicing_network(rng, W, H, imp, spacing, _uniform(rng, cfg["aspect"]),
                            rng.uniform(8, 20), rng.uniform(25, 50))
    cells = _dicing_cells(lines, W, H)
    cells_px = np.array([shapely.affinity.affine_transform(c, [ppm, 0, 0, ppm, ox, oy])
                         for c in cells], dtype=object)

    # --- the glass over a light box or a dark cloth, on a table ---------------------------
    dark_cracks = cfg["polarity"] == "dark" or (cfg["polarity"] == "either"
                                                and rng.random() < 0.6)
    base = rng.uniform(0.7, 0.92) if dark_cracks else rng.uniform(0.08, 0.3)
    table = rng.uniform(0.3, 0.6)
    img = np.full((h, w), table, np.float32)
    if cfg.get("table", "plain") == "textured":
        img = img + _mottle(np.random.default_rng([int(seed), 1]), (h, w))
    pane_px = np.round(np.array([ox, oy, ox + W * ppm, oy + H * ppm]) * 16).astype(np.int32)
    tint = np.zeros((h, w), np.float32)
    spread = _uniform(rng, cfg["tint"])
    values = base + rng.normal(0, spread, len(cells_px))
    for poly, v in zip(cells_px, values):
        cv2.fillPoly(tint, [np.round(np.asarray(poly.exterior.coords) * 16).astype(np.int32)],
                     float(v), cv2.LINE_8, shift=4)
    inside = np.zeros((h, w), np.uint8)
    cv2.rectangle(inside, tuple(pane_px[:2]), tuple(pane_px[2:]), 1, -1, cv2.LINE_8, shift=4)
    img = np.where(inside > 0, tint, img)
    if cfg.get("table", "plain") == "textured":
        # The pane's ground edge photographs as a dark band (all five real photos show it).
        er = np.random.default_rng([int(seed), 2])
        band = np.zeros((h, w), np.uint8)
        cv2.rectangle(band, tuple(pane_px[:2]), tuple(pane_px[2:]), 255,
                      int(er.integers(2, 4)), cv2.LINE_AA, shift=4)
        img = img - er.uniform(0.1, 0.25) * band.astype(np.float32) / 255.0

    # --- cracks: broken thin lines, and chips at their junctions -------------------------
    layer = np.zeros((h, w), np.uint8)
    for ln in lines:
        pts = (ln * ppm + [ox, oy]) * 16
        width = _uniform(rng, cfg["width"]) * rng.uniform(0.8, 1.2)
        thick = min(range(1, 16), key=lambda t: abs(_stroke_width(t) - width))
        amp = rng.uniform(0.6, 1.0) * min(1.0, width / _stroke_width(1))
        # Stretches 4-20 px long, a gap of 1.5-4 px after a share ``gaps`` of them: the crack
        # is still there, broken, as a fragment outline photographs.
        cum = np.r_[0.0, np.cumsum(np.hypot(*np.diff(pts, axis=0).T))] / 16
        at = 0.0
        while at < cum[-1]:
            stop = min(cum[-1], at + rng.uniform(4, 20))
            inner = (cum > at) & (cum < stop)
            piece = np.vstack([_point_at(pts, cum, at), pts[inner], _point_at(pts, cum, stop)])
            cv2.polylines(layer, [np.round(piece).astype(np.int32)], False, int(255 * amp),
                          thick, cv2.LINE_AA, shift=4)
            at = stop + (rng.uniform(1.5, 4) if rng.random() < cfg["gaps"] else 0.0)
    n_chips = int(cfg["chips"] * len(cells_px) / 1000)
    corners = np.concatenate([ln[[0, -1]] for ln in lines]) * ppm + [ox, oy]
    for _ in range(n_chips):
        c = corners[rng.integers(len(corners))]
        poly = c + rng.normal(0, rng.uniform(0.5, 1.5) * spacing * ppm / 4,
                              (int(rng.integers(3, 6)), 2))
        cv2.fillConvexPoly(layer, np.round(poly * 16).astype(np.int32), int(rng.uniform(120, 255)),
                           cv2.LINE_AA, shift=4)
    crack = layer.astype(np.float32) / 255.0 * (inside > 0)
    contrast = _uniform(rng, cfg["contrast"])
    img = img - contrast * crack if dark_cracks else img + contrast * crack

    # --- light and the camera -------------------------------------------------------------
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    light = _uniform(rng, cfg["light"])
    ang = rng.uniform(0, 2 * np.pi)
    img = img * (1 + light * ((xx - w / 2) * np.cos(ang) + (yy - h / 2) * np.sin(ang)) / max(h, w))
    vig = _uniform(rng, cfg["vignette"])
    img = img * (1 - vig * (np.hypot(xx - w / 2, yy - h / 2) / math.hypot(w / 2, h / 2)) ** 2)
    rgb = img[..., None] * rng.uniform(0.9, 1.0, 3).astype(np.float32)
    sb = _uniform(rng, cfg["blur"]) * min(h, w) / 768
    if sb > 0.2:
        rgb = cv2.GaussianBlur(rgb, (0, 0), sb)
    rgb = rgb + rng.normal(0, _uniform(rng, cfg["noise"]), rgb.shape).astype(np.float32)
    out = np.clip(rgb * 255 + 0.5, 0, 255).astype(np.uint8)
    q = int(_uniform(rng, cfg["jpeg"]))
    _, enc = cv2.imencode(".jpg", cv2.cvtColor(out, cv2.COLOR_RGB2BGR),
                          [cv2.IMWRITE_JPEG_QUALITY, q])
    out = cv2.cvtColor(cv2.imdecode(enc, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)

    # --- truth ----------------------------------------------------------------------------
    b = shapely.bounds(cells_px)
    framed = (b[:, 0] > 1) & (b[:, 1] > 1) & (b[:, 2] < w - 1) & (b[:, 3] < h - 1)
    areas = shapely.area(cells_px[framed])
    side = _EN_SQUARE_MM
    xs = np.arange(_EN_EDGE_MM, W - _EN_EDGE_MM - side + 1e-9, side / 10)
    ys = np.arange(_EN_EDGE_MM, H - _EN_EDGE_MM - side + 1e-9, side / 10)
    gx, gy = (a.ravel() for a in np.meshgrid(xs, ys))
    near = np.hypot(np.clip(imp[0], gx, gx + side) - imp[0],
                    np.clip(imp[1], gy, gy + side) - imp[1])
    gx, gy = gx[near >= _EN_IMPACT_MM], gy[near >= _EN_IMPACT_MM]
    dicing, square = None, None
    if len(gx):
        counts = _square_counts(cells, shapely.box(gx, gy, gx + side, gy + side))
        k = int(np.argmin(counts))
        dicing = float(counts[k])
        square = [float(ox + gx[k] * ppm), float(oy + gy[k] * ppm), side * ppm, side * ppm]
    q10, q50, q90 = np.percentile(areas, [10, 50, 90]) if len(areas) else (0.0, 0.0, 0.0)
    truth = {
        "center_xy": [float(ox + imp[0] * ppm), float(oy + imp[1] * ppm)],
        "px_per_mm": float(ppm),
        "pane_xywh_px": [float(ox), float(oy), float(W * ppm), float(H * ppm)],
        "fragments_px": [np.asarray(c.exterior.coords).tolist() for c in cells_px],
        "n_fragments": int(framed.sum()),
        "fragment_area_px2": {"p10": float(q10), "median": float(q50), "p90": float(q90)},
        "dicing_count": dicing,
        "dicing_square_xywh_px": square,
        "cracks": "dark" if dark_cracks else "light",
        "level": level,
        "seed": int(seed),
        "size": [h, w],
    }
    return out, truth
