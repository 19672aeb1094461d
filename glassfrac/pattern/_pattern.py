"""The crack pattern as other tools see it: polylines with kind, impact and branch depth.

:class:`CrackPattern` is the NumPy-side result of the generator (the JAX side works on fixed
capacity arrays, see ``_generate.py``). It converts to shapely geometry, and saves to and loads
from JSON without loss in the layout other tools read::

    {"units": "m", "pane": [[x, y], ...], "impacts": [[x, y], ...],
     "cracks": [{"kind": "radial"|"branch"|"concentric", "impact": 0, "depth": 0,
                 "points": [[x, y], ...]}, ...]}

Coordinates are metres in the pane's local frame (origin at the pane centre, x right, y up).
Floats are written with ``repr`` precision, so a load gives back the same bits.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from .._errors import GlassfracError

__all__ = ["Crack", "CrackPattern", "KINDS", "rectangle"]

KINDS = ("radial", "branch", "concentric")


def rectangle(width: float, height: float) -> np.ndarray:
    """The outline of a ``width`` x ``height`` pane centred on the origin, counter-clockwise."""
    w, h = width / 2.0, height / 2.0
    return np.array([[-w, -h], [w, -h], [w, h], [-w, h]], dtype=float)


@dataclasses.dataclass(frozen=True)
class Crack:
    """One crack: a polyline of ``points`` (n, 2) [m], its kind, impact index, branch depth,
    and for concentric cracks the index of their ring (-1 otherwise)."""

    kind: str
    impact: int
    depth: int
    points: np.ndarray
    ring: int = -1

    def __post_init__(self):
        if self.kind not in KINDS:
            raise GlassfracError(f"crack kind must be one of {KINDS}, got {self.kind!r}")
        pts = np.asarray(self.points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
            raise GlassfracError(
                f"a crack needs at least 2 points of shape (n, 2), got shape {pts.shape}"
            )
        object.__setattr__(self, "points", pts)

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())


@dataclasses.dataclass
class CrackPattern:
    """Cracks on a pane: ``outline`` (P, 2), ``impacts`` (I, 2), ``cracks`` [Crack].

    ``overflow`` is True when the generator ran out of capacity for some crack (more branches
    or points than it was given room for); nothing is then silently dropped: the result says
    so and the capacity can be raised. ``params`` holds each impact's controls as plain dicts.
    """

    outline: np.ndarray
    impacts: np.ndarray
    cracks: list[Crack]
    overflow: bool = False
    params: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    seed: int | None = None

    def __post_init__(self):
        self.outline = np.asarray(self.outline, dtype=float).reshape(-1, 2)
        self.impacts = np.asarray(self.impacts, dtype=float).reshape(-1, 2)

    def __iter__(self) -> Iterator[Crack]:
        return iter(self.cracks)

    def __len__(self) -> int:
        return len(self.cracks)

    def count(self, kind: str | None = None, impact: int | None = None) -> int:
        """Number of cracks of ``kind`` (and from ``impact``), all when None."""
        return sum(
            1
            for c in self.cracks
            if (kind is None or c.kind == kind) and (impact is None or c.impact == impact)
        )

    def select(self, kind: str | None = None, impact: int | None = None) -> list[Crack]:
        return [
            c
            for c in self.cracks
            if (kind is None or c.kind == kind) and (impact is None or c.impact == impact)
        ]

    @property
    def total_length(self) -> float:
        """Total crack length [m]."""
        return sum(c.length for c in self.cracks)

    # --- conversions -------------------------------------------------------------------
    def to_numpy(self) -> dict[str, np.ndarray]:
        """Flat arrays: ``points`` (N, 2), ``offsets`` (C+1,) into it, and per-crack ``kind``
        (index into KINDS), ``impact``, ``depth``; plus ``outline`` and ``impacts``."""
        lengths = [len(c.points) for c in self.cracks]
        offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
        points = (
            np.concatenate([c.points for c in self.cracks]) if self.cracks else np.zeros((0, 2))
        )
        return {
            "points": points,
            "offsets": offsets,
            "kind": np.array([KINDS.index(c.kind) for c in self.cracks], dtype=np.int64),
            "impact": np.array([c.impact for c in self.cracks], dtype=np.int64),
            "depth": np.array([c.depth for c in self.cracks], dtype=np.int64),
            "outline": self.outline.copy(),
            "impacts": self.impacts.copy(),
        }

    def to_shapely(self, kind: str | None = None):
        """The cracks as a shapely ``MultiLineString`` (of one ``kind`` when given)."""
        import shapely

        return shapely.MultiLineString([c.points for c in self.cracks if kind in (None, c.kind)])

    def pane_polygon(self):
        """The pane outline as a shapely ``Polygon``."""
        import shapely

        return shapely.Polygon(self.outline)

    # --- JSON --------------------------------------------------------------------------
    def to_json_dict(self) -> dict[str, Any]:
        return {
            "units": "m",
            "pane": self.outline.tolist(),
            "impacts": self.impacts.tolist(),
            "cracks": [
                {
                    "kind": c.kind,
                    "impact": int(c.impact),
                    "depth": int(c.depth),
                    "points": c.points.tolist(),
                    **({"ring": int(c.ring)} if c.kind == "concentric" else {}),
                }
                for c in self.cracks
            ],
            "overflow": bool(self.overflow),
            "params": self.params,
            "seed": self.seed,
        }

    def to_json(self) -> str:
        return json.dumps(self.to_json_dict())

    def save(self, path: str | Path) -> Path:
        """Write the pattern as JSON, SVG or PNG, chosen by the extension of ``path``."""
        path = Path(path)
        ext = path.suffix.lower()
        if ext == ".json":
            path.write_text(self.to_json())
        elif ext in (".svg", ".png"):
            from ._render import render

            render(self, path)
        else:
            raise GlassfracError(
                f"cannot write a pattern to {str(path)!r}: expected a .json, .svg or .png "
                f"extension, got {ext or 'none'!r}"
            )
        return path

    @classmethod
    def from_json_dict(cls, data: dict[str, Any], *, origin: str = "pattern") -> "CrackPattern":
        if not isinstance(data, dict) or "cracks" not in data or "pane" not in data:
            raise GlassfracError(
                f"{origin}: expected a JSON object with 'pane' and 'cracks' (a glassfrac pattern)"
            )
        units = data.get("units", "m")
        if units != "m":
            raise GlassfracError(f"{origin}: expected units 'm', got {units!r}")
        try:
            cracks = [
                Crack(c["kind"], int(c.get("impact", 0)), int(c.get("depth", 0)), c["points"],
                      int(c.get("ring", -1)))
                for c in data["cracks"]
            ]
        except (KeyError, TypeError) as e:
            raise GlassfracError(f"{origin}: a crack is missing a field or malformed ({e})") from None
        return cls(
            outline=np.asarray(data["pane"], dtype=float),
            impacts=np.asarray(data.get("impacts", [[0.0, 0.0]]), dtype=float),
            cracks=cracks,
            overflow=bool(data.get("overflow", False)),
            params=list(data.get("params", [])),
            seed=data.get("seed"),
        )

    @classmethod
    def load(cls, path: str | Path) -> "CrackPattern":
        """Read a pattern saved as JSON."""
        path = Path(path)
        if not path.is_file():
            raise GlassfracError(f"pattern file {str(path)!r} does not exist")
        try:
            data = json.loads(path.read_text("utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise GlassfracError(f"pattern file {str(path)!r} is not valid JSON: {e}") from None
        return cls.from_json_dict(data, origin=str(path))
