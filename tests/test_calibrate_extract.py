"""Extraction of a photo set: progress on stderr, parallel workers, the content/settings cache,
and the Dask path on a local cluster. Photos: fixtures/calibration/photos (rendered by
glassfrac.photo.synth.render_photo from glassfrac.pattern.generate patterns; make_photos.py)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from glassfrac.calibrate import extract, read_manifest

PHOTOS = Path(__file__).resolve().parents[1] / "fixtures" / "calibration" / "photos"
NAMES = ("photo-000.jpg", "photo-003.jpg", "photo-006.jpg")
# What the analysis reports that must agree between runs (timings and file paths differ).
STABLE = ("found", "center_xy", "n_radial", "n_rings", "ring_radii_px", "crossings")


def _manifest(folder: Path, px_per_mm: str = "0.48") -> Path:
    lines = ["photo,material,thickness,speed,px_per_mm"]
    lines += [f"{n},soda-lime,4 mm,10 m/s,{px_per_mm}" for n in NAMES]
    path = folder / "manifest.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def photo_set(tmp_path_factory):
    d = tmp_path_factory.mktemp("photos")
    for n in NAMES:
        shutil.copy(PHOTOS / n, d / n)
    return d, read_manifest(_manifest(d)).rows


@pytest.fixture(scope="module")
def serial(photo_set):
    """The reference: one process, no cache."""
    _, rows = photo_set
    return extract(rows, progress=False)


def _stable(result):
    return {row: {k: m.get(k) for k in STABLE} for row, m in result.measurements.items()}


def test_serial_extraction_measures_every_photo(serial, photo_set):
    _, rows = photo_set
    assert sorted(serial.measurements) == [r.row for r in rows]
    assert serial.skipped == [] and serial.computed == 3 and serial.from_cache == 0
    for r in rows:
        m = serial.measurements[r.row]
        assert m["found"] and m["n_radial"] >= 3, m
        assert len(serial.hashes[r.row]) == 64


def test_progress_bar_on_stderr(photo_set, capsys, tmp_path):
    _, rows = photo_set
    extract(rows[:1], progress=True, cache_dir=tmp_path / "cache")
    err = capsys.readouterr()
    assert "extracting" in err.err and "/1" in err.err
    assert err.out == ""  # stdout stays free for JSON
    extract(rows[:1], progress=False, cache_dir=tmp_path / "cache")
    assert capsys.readouterr().err == ""


def test_cache_skips_unchanged_and_redoes_changed_photos_and_settings(photo_set, serial, tmp_path):
    d, rows = photo_set
    work = tmp_path / "set"
    shutil.copytree(d, work)
    cache = tmp_path / "cache"
    rows = read_manifest(_manifest(work)).rows
    first = extract(rows, cache_dir=cache, progress=False)
    assert (first.computed, first.from_cache) == (3, 0)
    assert len(list(cache.glob("*.json"))) == 3
    assert _stable(first) == _stable(serial)

    again = extract(rows, cache_dir=cache, progress=False)
    assert (again.computed, again.from_cache) == (0, 3)
    assert _stable(again) == _stable(first)

    # The key is the content, not the name: a renamed photo is still a hit.
    (work / NAMES[0]).rename(work / "renamed.jpg")
    (work / "manifest.csv").write_text((work / "manifest.csv").read_text().replace(NAMES[0], "renamed.jpg"))
    rows = read_manifest(work / "manifest.csv").rows
    renamed = extract(rows, cache_dir=cache, progress=False)
    assert (renamed.computed, renamed.from_cache) == (0, 3)

    # A changed photo (one byte of its JPEG comment) is analysed again; the others are not.
    path = work / NAMES[1]
    data = path.read_bytes()
    path.write_bytes(data[:2] + b"\xff\xfe\x00\x06edit" + data[2:])  # a COM segment after SOI
    changed = extract(rows, cache_dir=cache, progress=False)
    assert (changed.computed, changed.from_cache) == (1, 2)
    assert changed.hashes[rows[1].row] != first.hashes[rows[1].row]

    # A changed analysis setting (the manifest's pixel scale) re-analyses every photo.
    (work / "renamed.jpg").rename(work / NAMES[0])
    rows = read_manifest(_manifest(work, px_per_mm="0.5")).rows
    rescaled = extract(rows, cache_dir=cache, progress=False)
    assert (rescaled.computed, rescaled.from_cache) == (3, 0)

    # Torn cache files (a killed run on a shared disk) are recomputed, not trusted.
    for f in cache.glob("*.json"):
        f.write_text("{torn")
    torn = extract(rows, cache_dir=cache, progress=False)
    assert (torn.computed, torn.from_cache) == (3, 0)
    assert _stable(torn) == _stable(rescaled)


def test_parallel_workers_match_serial(photo_set, serial):
    _, rows = photo_set
    # Two photos on two spawned workers: each child imports glassfrac once (seconds).
    par = extract(rows[:2], workers=2, progress=False)
    assert par.computed == 2
    ref = _stable(serial)
    assert _stable(par) == {r.row: ref[r.row] for r in rows[:2]}
    with pytest.raises(ValueError, match="workers"):
        extract(rows, workers=0)


def test_dask_local_cluster_matches_serial(photo_set, serial, tmp_path):
    distributed = pytest.importorskip("distributed")
    _, rows = photo_set
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=":0") as cluster:
        res = extract(rows, scheduler=cluster.scheduler_address, cache_dir=tmp_path / "c",
                      progress=False)
        assert res.computed == 3
        assert _stable(res) == _stable(serial)
        # The cache works the same way behind a cluster.
        again = extract(rows, scheduler=cluster.scheduler_address, cache_dir=tmp_path / "c",
                        progress=False)
        assert (again.computed, again.from_cache) == (0, 3)


def test_a_changed_analysis_does_not_reuse_the_cache(photo_set, tmp_path, monkeypatch):
    # The key holds a fingerprint of the analysis's source, so measurements cached by an
    # earlier analysis (the same version number) are made again.
    import glassfrac.calibrate._extract as ex

    _, rows = photo_set
    cache = tmp_path / "cache"
    assert len(ex.analysis_fingerprint()) == 64
    assert extract(rows[:1], cache_dir=cache, progress=False).computed == 1
    assert extract(rows[:1], cache_dir=cache, progress=False).from_cache == 1
    monkeypatch.setattr(ex, "analysis_fingerprint", lambda: "0" * 64)
    assert extract(rows[:1], cache_dir=cache, progress=False).computed == 1


def test_a_photo_that_runs_out_of_memory_is_skipped_with_its_reason(photo_set, monkeypatch):
    import glassfrac.photo

    _, rows = photo_set

    def analyze(path, **kw):
        raise MemoryError

    monkeypatch.setattr(glassfrac.photo, "analyze", analyze)
    res = extract(rows[:1], progress=False)
    assert len(res.skipped) == 1 and "not enough memory" in res.skipped[0].reason
