"""``glassfrac analyze``: JSON records, overlays, bad files reported while others still run."""

from __future__ import annotations

import json

import cv2
import pytest
from click.testing import CliRunner

from glassfrac.cli import cli
from glassfrac.photo.synth import handmade_star, render_photo


@pytest.fixture(scope="module")
def photo(tmp_path_factory):
    d = tmp_path_factory.mktemp("photos")
    img, truth = render_photo(handmade_star(2, n_radial=8, n_rings=1), seed=4, level="easy",
                              size=(360, 480))
    path = d / "star.jpg"
    cv2.imwrite(str(path), img[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 95])
    return path, truth


def test_json_and_overlay(tmp_path, photo):
    path, truth = photo
    res = CliRunner().invoke(cli, ["analyze", str(path), "--json", "--overlay", str(tmp_path / "ov")])
    assert res.exit_code == 0, res.output
    rec = json.loads(res.stdout)
    assert rec["file"] == str(path) and rec["found"] is True
    assert abs(rec["n_radial"] - truth["n_radial"]) <= 1
    assert all(len(pair) == 2 for pair in rec["crossings"])
    assert (tmp_path / "ov" / "star_overlay.png").is_file()


def test_bad_files_do_not_stop_the_others(tmp_path, photo):
    path, _ = photo
    (tmp_path / "junk.png").write_text("junk")
    res = CliRunner().invoke(
        cli, ["analyze", str(path), str(tmp_path / "missing.jpg"), str(tmp_path / "junk.png"),
              "--json", "--workers", "2"]
    )
    assert res.exit_code == 2
    recs = json.loads(res.stdout)
    assert [r["found"] for r in recs] == [True, False, False]
    assert "does not exist" in recs[1]["error"] and "not an image" in recs[2]["error"]
    assert "glassfrac: error:" in res.stderr and "Traceback" not in res.stderr


def test_bad_flags(photo):
    path, _ = photo
    res = CliRunner().invoke(cli, ["analyze", str(path), "--center", "12"])
    assert res.exit_code == 2 and "X,Y" in res.stderr
    res = CliRunner().invoke(cli, ["analyze", str(path), "--px-per-mm", "-1"])
    assert res.exit_code == 2


def test_a_photo_without_a_star_is_reported_not_counted(tmp_path):
    # Not an error (the exit is 0): one line says why no count was made, with no warnings.
    import numpy as np

    path = tmp_path / "blank.png"
    cv2.imwrite(str(path), np.full((300, 400), 128, np.uint8))
    res = CliRunner().invoke(cli, ["analyze", str(path)])
    assert res.exit_code == 0, res.output
    assert res.stdout.strip() == (f"{path}: not counted: the photo is uniform (no contrast at "
                                  "all): nothing to measure")
    assert res.stderr == ""
