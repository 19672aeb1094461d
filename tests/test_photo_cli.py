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
    assert rec["other_impacts_xy"] == []  # one impact
    assert (tmp_path / "ov" / "star_overlay.png").is_file()


def test_the_text_line_gives_the_count(photo):
    path, _ = photo
    rec = json.loads(CliRunner().invoke(cli, ["analyze", str(path), "--json"]).stdout)
    res = CliRunner().invoke(cli, ["analyze", str(path)])
    assert res.exit_code == 0, res.output
    n, rings = rec["n_radial"], rec["n_rings"]
    assert rings == 1  # "1 ring", not "1 rings"
    lo, hi = rec["n_radial_interval"]
    cx, cy = rec["center_xy"]
    assert res.stdout == (f"{path}: {n} radial cracks ({lo}-{hi}), 1 ring, centre ({cx:.0f}, "
                          f"{cy:.0f}) px, crushed zone r = {rec['crushed_zone_radius_px']:.0f} px\n")


def test_the_text_line_of_a_tempered_pane_gives_the_dicing_count(tmp_path):
    from glassfrac.photo.synth import render_dicing

    img, t = render_dicing(seed=11, level="easy", size=(384, 512))
    path = tmp_path / "pane.png"
    cv2.imwrite(str(path), img[:, :, ::-1])
    args = ["analyze", str(path), "--px-per-mm", f"{t['px_per_mm']:.4f}"]
    rec = json.loads(CliRunner().invoke(cli, args + ["--json"]).stdout)
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 0, res.output
    d, f = rec["dicing"], rec["fragments"]
    x, y, side, _ = d["square_xywh_px"]
    assert res.stdout.splitlines()[1] == (
        f"{path}: {f['count']} fragments (median {f['area_mm2']['median']:.3g} mm2); dicing "
        f"count {d['count']:g} (EN 12150-1: {d['whole']} whole and {d['cut']} cut fragments in "
        f"the sparsest 50 x 50 mm square, at ({x:.0f}, {y:.0f}) px, {side:.0f} px wide)")
    assert d["count"] == d["whole"] + d["cut"] / 2 > 0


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
    res = CliRunner().invoke(cli, ["analyze", str(path), "--px-per-mm", "inf"])
    assert res.exit_code == 2 and "a finite number > 0 px/mm, got inf" in res.stderr
    res = CliRunner().invoke(cli, ["analyze", str(path), "--pane", "1,2,3"])
    assert res.exit_code == 2 and "X0,Y0,X1,Y1" in res.stderr and "Traceback" not in res.stderr


def test_a_pane_given_on_the_command_line(tmp_path, photo):
    # Inside the photo it is where the fragments are counted; outside one photo of the call,
    # that one is an error and the others are still analysed (a "fragments" record without a
    # pixel scale: a pane given asks for them).
    from glassfrac.photo.synth import render_dicing

    img, t = render_dicing(seed=11, level="easy", size=(384, 512))
    small = tmp_path / "pane.png"
    cv2.imwrite(str(small), img[:, :, ::-1])
    x, y, w, h = t["pane_xywh_px"]
    pane = f"{x:.1f},{y:.1f},{x + w:.1f},{y + h:.1f}"
    args = ["analyze", str(small), "--px-per-mm", f"{t['px_per_mm']:.4f}", "--pane", pane]
    res = CliRunner().invoke(cli, args + ["--json"])
    assert res.exit_code == 0, res.output
    rec = json.loads(res.stdout)
    assert rec["pane_given"] is True
    assert max(abs(a - b) for a, b in zip(rec["dicing"]["pane_xyxy_px"],
                                          (x, y, x + w, y + h))) < 0.1
    star, _ = photo  # 480 x 360 px: a pane reaching x = 500 fits the 512 px wide one only
    res = CliRunner().invoke(cli, ["analyze", str(star), str(small), "--pane", "10,10,500,370",
                                   "--json"])
    assert res.exit_code == 2
    recs = json.loads(res.stdout)
    assert "not a box inside the 480 x 360 px photo" in recs[0]["error"]
    assert recs[1]["pane_given"] is True and "fragments" in recs[1]
    assert "Traceback" not in res.stderr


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


def test_overlays_of_photos_with_one_name_do_not_overwrite_each_other(tmp_path, photo):
    path, _ = photo
    for d in ("a", "b"):
        (tmp_path / d).mkdir()
        (tmp_path / d / "star.jpg").write_bytes(path.read_bytes())
    ov = tmp_path / "ov"
    res = CliRunner().invoke(cli, ["analyze", str(tmp_path / "a" / "star.jpg"),
                                   str(tmp_path / "b" / "star.jpg"), "--json", "--overlay", str(ov)])
    assert res.exit_code == 0, res.output
    recs = json.loads(res.stdout)
    assert [r["overlay"] for r in recs] == [str(ov / "star_overlay.png"), str(ov / "star-2_overlay.png")]
    assert all((ov / n).is_file() for n in ("star_overlay.png", "star-2_overlay.png"))


def test_an_overlay_that_cannot_be_written_is_an_error_and_the_others_go_on(tmp_path, photo):
    path, truth = photo
    other = tmp_path / "other.jpg"
    other.write_bytes(path.read_bytes())
    ov = tmp_path / "ov"
    (ov / "star_overlay.png").mkdir(parents=True)  # a folder where the picture should go
    res = CliRunner().invoke(cli, ["analyze", str(path), str(other), "--overlay", str(ov)])
    assert res.exit_code == 2
    assert "could not write the overlay" in res.stderr and "Traceback" not in res.stderr
    lines = res.stdout.strip().splitlines()  # both photos were still analysed and reported
    assert len(lines) == 2 and all(f"{truth['n_radial']} radial cracks" in ln for ln in lines)
    assert (ov / "other_overlay.png").is_file()


def test_a_failure_inside_one_analysis_is_reported_and_the_others_go_on(tmp_path, photo,
                                                                       monkeypatch):
    import glassfrac.photo
    from glassfrac.photo import _load

    path, _ = photo
    real = glassfrac.photo.analyze

    def analyze(p, **kw):
        if p.endswith("bug.jpg"):
            raise ZeroDivisionError("division by zero")
        if p.endswith("huge.jpg"):
            raise MemoryError
        return real(p, **kw)

    for name in ("bug.jpg", "huge.jpg"):
        (tmp_path / name).write_bytes(path.read_bytes())
    big = tmp_path / "big.jpg"
    big.write_bytes(path.read_bytes())
    monkeypatch.setattr(glassfrac.photo, "analyze", analyze)
    monkeypatch.setattr(_load, "MAX_PHOTO_PIXELS", 100_000)  # the photo is 480 x 360 px
    res = CliRunner().invoke(cli, ["analyze", str(tmp_path / "bug.jpg"), str(tmp_path / "huge.jpg"),
                                   str(big), "--json", "--workers", "2"])
    assert res.exit_code == 2 and "Traceback" not in res.stderr
    recs = json.loads(res.stdout)
    assert "internal error" in recs[0]["error"] and "ZeroDivisionError" in recs[0]["error"]
    assert "not enough memory" in recs[1]["error"]
    assert "480 x 360 px" in recs[2]["error"] and "up to 0 MP" in recs[2]["error"]
    assert [r["found"] for r in recs] == [False] * 3
