"""Extraction of a whole photo set: :func:`glassfrac.photo.analyze` over every photo row, with a
progress bar on stderr, parallel workers, a cache, and a Dask path for sets beyond one machine.

The cache holds one JSON file per (photo content, analysis settings): the key is the SHA-256
of the file's bytes together with the centre, the pixel scale, the version of glassfrac and a
fingerprint of the photo analysis's source (:func:`analysis_fingerprint`), so a re-run skips
photos that did not change, and renaming or moving a photo does not invalidate it, while
editing it, its manifest cells or the analysis does.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import functools
import hashlib
import json
import os
import sys
from pathlib import Path
from typing import Any

from .._errors import GlassfracError
from ._manifest import ManifestRow, SkippedRow

__all__ = ["ExtractionResult", "analysis_fingerprint", "check_scheduler", "extract", "file_sha256",
           "cache_key"]


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@functools.lru_cache(maxsize=None)
def analysis_fingerprint() -> str:
    """The SHA-256 of the photo analysis's source files (glassfrac/photo but its renderer): a
    cached measurement is reused only by the analysis that made it, whatever the version
    number says."""
    h = hashlib.sha256()
    for path in sorted((Path(__file__).resolve().parents[1] / "photo").glob("*.py")):
        if path.name != "synth.py":
            h.update(path.name.encode() + b"\0" + path.read_bytes())
    return h.hexdigest()


def check_scheduler(address: str) -> str:
    """Refuse a Dask scheduler address not of the form ``[PROTOCOL://]HOST:PORT`` before any
    work: Dask's own error for one ("missing port number") is a ValueError traceback, raised
    only once the photos are hashed."""
    text = str(address).strip()
    scheme, sep, rest = text.rpartition("://")
    if scheme == "inproc":  # a cluster in this process (LocalCluster(processes=False)): no port
        return text
    host, _, port = rest.rpartition(":")
    if (sep and not scheme.isalnum()) or not host or not (port.isdigit() and 0 < int(port) < 65536):
        raise GlassfracError(f"--scheduler: expected a Dask scheduler address tcp://HOST:PORT "
                             f"such as 'tcp://10.0.0.5:8786', got {address!r}")
    return text


def _settings(row: ManifestRow) -> dict[str, Any]:
    from .. import __version__

    return {
        "center": None if row.center is None else [float(row.center[0]), float(row.center[1])],
        "pixel_scale": row.pixel_scale,
        "glassfrac": __version__,
        "analysis": analysis_fingerprint(),
    }


def cache_key(sha256: str, settings: dict[str, Any]) -> str:
    """The cache key of a photo's content hash and the analysis settings."""
    blob = json.dumps({"sha256": sha256, "settings": settings}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def _analyze(path: str, center, pixel_scale) -> dict[str, Any]:
    """Worker body (module level so process pools and Dask can pickle it); ``pixel_scale`` in
    metres per pixel (the manifest's), handed to the analysis as pixels per metre."""
    from ..photo import analyze

    try:
        m = analyze(path, center=None if center is None else tuple(center),
                    pixel_scale=None if pixel_scale is None else 1.0 / pixel_scale)
    except GlassfracError as e:
        return {"found": False, "reason": str(e), "error": True}
    except MemoryError:
        return {"found": False, "error": True,
                "reason": f"not enough memory to analyse photo {path!r}: use fewer --workers, "
                          "or reduce the photo"}
    return m.to_dict()


@dataclasses.dataclass
class ExtractionResult:
    """Measurements by manifest row, the rows that gave none, and the photos' hashes."""

    measurements: dict[int, dict[str, Any]]
    skipped: list[SkippedRow]
    hashes: dict[int, str]
    from_cache: int
    computed: int


def _progress(total: int, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, desc="extracting", unit="photo", file=sys.stderr,
                disable=not enabled, leave=False)


def extract(rows: list[ManifestRow], *, workers: int = 1, cache_dir: str | Path | None = None,
            scheduler: str | None = None, progress: bool = True) -> ExtractionResult:
    """Analyse the photos of ``rows`` (rows without a photo are ignored).

    Args:
        rows: manifest rows.
        workers: processes for local extraction (1: in this process).
        cache_dir: folder of cached measurements (None: no cache).
        scheduler: a Dask scheduler address ("tcp://host:8786") to extract on that cluster
            instead of locally; needs ``dask[distributed]``.
        progress: show a progress bar on stderr.
    """
    if workers < 1:
        raise GlassfracError(f"--workers must be >= 1, got {workers}")
    if scheduler is not None:
        scheduler = check_scheduler(scheduler)
    todo = [r for r in rows if r.photo is not None]
    cache = Path(cache_dir) if cache_dir is not None else None
    if cache is not None:
        cache.mkdir(parents=True, exist_ok=True)
    measurements: dict[int, dict[str, Any]] = {}
    hashes: dict[int, str] = {}
    pending: list[tuple[ManifestRow, str]] = []
    hits = 0
    for r in todo:
        sha = file_sha256(r.photo)
        hashes[r.row] = sha
        key = cache_key(sha, _settings(r))
        hit = cache / f"{key}.json" if cache is not None else None
        if hit is not None and hit.is_file():
            try:
                measurements[r.row] = json.loads(hit.read_text())
                hits += 1
                continue
            except json.JSONDecodeError:
                pass  # a torn cache file is recomputed
        pending.append((r, key))

    bar = _progress(len(todo), progress)
    bar.update(hits)

    def store(r: ManifestRow, key: str, m: dict[str, Any]):
        measurements[r.row] = m
        if cache is not None and not m.get("error"):
            tmp = cache / f".{key}.{os.getpid()}.tmp"
            tmp.write_text(json.dumps(m))
            tmp.replace(cache / f"{key}.json")  # atomic, so a killed run leaves no torn file
        bar.update(1)

    args = [(str(r.photo), r.center, r.pixel_scale) for r, _ in pending]
    if scheduler is not None and pending:
        try:
            from distributed import Client, as_completed
        except ImportError:
            raise GlassfracError("--scheduler needs Dask: pip install 'dask[distributed]'") from None
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as e:  # ValueError: an address Dask refuses
            raise GlassfracError(f"cannot reach the Dask scheduler at {scheduler!r} ({e}); "
                                 "check the address (tcp://HOST:PORT)") from None
        try:
            futures = {client.submit(_analyze, *a, pure=False): i for i, a in enumerate(args)}
            for fut in as_completed(futures):
                r, key = pending[futures[fut]]
                store(r, key, fut.result())
        finally:
            client.close()
    elif workers > 1 and len(pending) > 1:
        import multiprocessing as mp

        # spawn, not fork: the parent has JAX (threads) loaded, which fork would break.
        with cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
            futures = {pool.submit(_analyze, *a): i for i, a in enumerate(args)}
            for fut in cf.as_completed(futures):
                r, key = pending[futures[fut]]
                store(r, key, fut.result())
    else:
        for (r, key), a in zip(pending, args):
            store(r, key, _analyze(*a))
    bar.close()

    skipped = []
    for r in todo:
        m = measurements[r.row]
        if not m.get("found", False):
            reason = m.get("reason") or "no crack star found"
            skipped.append(SkippedRow(r.row, f"no crack found in {r.photo.name}: {reason}"))
    return ExtractionResult(measurements=measurements, skipped=skipped, hashes=hashes,
                            from_cache=hits, computed=len(pending))
