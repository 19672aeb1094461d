"""`glassfrac generate`: outputs, reproducibility, artist flags, several impacts, bad input."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from glassfrac.cli import cli
from glassfrac.pattern import CrackPattern

# Small, fast patterns: physics sets most controls; these keep the capacity small.
FAST = ["--speed", "5m/s", "--rings", "3", "--seed", "3"]


def run(*args):
    result = CliRunner().invoke(cli, ["generate", *args])
    return result.exit_code, result.stdout, result.stderr


def test_json_svg_png_and_reproducibility(tmp_path):
    a, b, c = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "c.json"
    assert run(*FAST, "--radials", "12", "-o", str(a))[0] == 0
    assert run(*FAST, "--radials", "12", "-o", str(b))[0] == 0
    assert a.read_bytes() == b.read_bytes()
    pattern = CrackPattern.load(a)
    assert pattern.count("radial") == 12 and pattern.seed == 3
    args = [x if x != "3" else "4" for x in FAST]
    assert run(*args, "--radials", "12", "-o", str(c))[0] == 0
    assert c.read_bytes() != a.read_bytes()
    for ext in ("svg", "png"):
        out = tmp_path / f"p.{ext}"
        code, _, err = run(*FAST, "--radials", "12", "-o", str(out))
        assert code == 0 and out.stat().st_size > 1000 and "12 radial" in err


def test_artist_flags_reach_the_pattern(tmp_path):
    out = tmp_path / "p.json"
    code, _, _ = run(*FAST, "--radials", "9", "--branch-prob", "0", "--ring-radius", "5cm",
                     "--ring-growth", "1.5", "--branch-angle", "40deg", "--curviness", "2deg",
                     "--terminate", "30cm", "--pane", "80cm,60cm", "--impact", "10cm,-5cm",
                     "-o", str(out))
    assert code == 0
    data = json.loads(out.read_text())
    p = data["params"][0]
    assert p["n_radial"] == 9 and p["branch_prob"] == 0 and p["ring_radius"] == pytest.approx(0.05)
    assert p["terminate"] is True and p["terminate_distance"] == pytest.approx(0.3)
    assert p["curviness"] == pytest.approx(0.0349, rel=1e-2)
    assert data["pane"] == [[-0.4, -0.3], [0.4, -0.3], [0.4, 0.3], [-0.4, 0.3]]
    assert data["impacts"] == [[0.1, -0.05]]
    kinds = {c["kind"] for c in data["cracks"]}
    assert "branch" not in kinds


def test_seed_draws_the_radial_count_from_the_law(tmp_path):
    counts = set()
    for seed in range(4):
        out = tmp_path / f"s{seed}.json"
        assert run("--speed", "5m/s", "--rings", "0", "--seed", str(seed), "-o", str(out))[0] == 0
        counts.add(CrackPattern.load(out).count("radial"))
    assert len(counts) > 1  # variations carry the law's scatter


def test_several_timed_impacts(tmp_path):
    impacts = tmp_path / "impacts.yaml"
    impacts.write_text(
        "impacts:\n"
        "  - {position: '0.2m,0.2m', speed: '4 m/s', time: '10 ms', n_radial: 5}\n"
        "  - {position: '-0.1m,0m', time: '0 s', n_radial: 7}\n"
    )
    out = tmp_path / "p.json"
    code, _, err = run(*FAST, "--impacts", str(impacts), "-o", str(out))
    assert code == 0, err
    pattern = CrackPattern.load(out)
    # sorted by time: the impact at t = 0 comes first
    assert pattern.impacts.tolist() == [[-0.1, 0.0], [0.2, 0.2]]
    assert pattern.count("radial", impact=0) == 7 and pattern.count("radial", impact=1) == 5


@pytest.mark.parametrize(
    "args,message",
    [
        (["--radials", "-3"], "must be >= 0"),
        (["--rings", "-1"], "must be >= 0"),
        (["--branch-prob", "1.5"], "[0, 1]"),
        (["--ring-growth", "0.9"], "must be > 1"),
        (["--branch-decay", "1"], "branch_decay must be >= 1.1"),
        (["--impact", "2m,0m"], "outside the pane"),
        (["--impact", "2m"], "2 comma-separated values"),
        (["--pane", "1m,0m"], "must be > 0"),
        (["--ring-radius", "3"], "has no unit"),
        (["--thickness", "4kg"], "which is a mass"),
        (["--ring-radius", "0m"], "ring_radius must be > 0 m"),
        (["--radials", "1000000000"], "million crack points"),
        (["--rings", "1000000000"], "million crack points"),
        (["--step", "1um"], "give fewer radials or rings, or a longer step"),
        (["--seed", "4294967296"], "0<=x<=4294967295"),
        (["--seed", "-1"], "0<=x<=4294967295"),
    ],
)
def test_bad_input(tmp_path, args, message):
    code, out, err = run(*FAST, *args, "-o", str(tmp_path / "p.json"))
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and message in err and "Traceback" not in err
    assert not (tmp_path / "p.json").exists()


def test_output_is_never_overwritten_without_force(tmp_path):
    out = tmp_path / "p.json"
    out.write_text("precious")
    code, _, err = run(*FAST, "-o", str(out))
    assert code == 2 and "--force" in err and out.read_text() == "precious"
    code, _, err = run(*FAST, "-o", str(tmp_path / "p.pdf"))
    assert code == 2 and ".svg" in err
    assert run(*FAST, "-o", str(out), "--force")[0] == 0 and out.read_text() != "precious"


def test_bad_impacts_file(tmp_path):
    bad = tmp_path / "i.yaml"
    bad.write_text("impacts:\n  - {position: '0m,0m', radials: 4}\n")
    code, _, err = run(*FAST, "--impacts", str(bad), "-o", str(tmp_path / "p.json"))
    assert code == 2 and "unknown key 'radials'" in err
    code, _, err = run(*FAST, "--impacts", str(tmp_path / "none.yaml"), "-o", str(tmp_path / "p.json"))
    assert code == 2 and "does not exist" in err


def test_bad_output_paths_and_inputs_are_never_overwritten(tmp_path):
    (tmp_path / "afile.txt").write_text("x")
    code, _, err = run(*FAST, "-o", str(tmp_path / "afile.txt" / "p.svg"))
    assert code == 2 and "is a file, not a folder" in err
    (tmp_path / "d.svg").mkdir()
    code, _, err = run(*FAST, "-o", str(tmp_path / "d.svg"), "--force")
    assert code == 2 and "is a folder" in err
    imp = tmp_path / "imp.json"
    imp.write_text('[{"position": "0.1m,0.1m"}]')
    before = imp.read_bytes()
    code, _, err = run(*FAST, "--impacts", str(imp), "-o", str(imp), "--force")
    assert code == 2 and "is an input of this command" in err and imp.read_bytes() == before
    code, _, err = run(*FAST, "--impacts", str(imp), "--impact", "0.1m,0.1m",
                       "-o", str(tmp_path / "p.json"))
    assert code == 2 and "either --impact or --impacts" in err


@pytest.mark.parametrize("row, message", [
    ("{position: 5}", "position must be 'x,y', got 5"),
    ("{position: null}", "position must be 'x,y', got None"),
    ("{position: '0.1m,0.1m', n_radial: ten}", "n_radial must be a whole number, got 'ten'"),
    ("{position: '0.1m,0.1m', n_radial: .nan}", "n_radial must be a whole number, got nan"),
    ("{position: '0.1m,0.1m', terminate: yes please}", "terminate must be true or false"),
    ("{position: '0.1m,0.1m', jaggedness: true}", "jaggedness must be a finite number, got True"),
    ("{position: '0.1m,0.1m', ring_growth: 0.5}", "ring_growth must be > 1, got 0.5"),
    ("{position: '0.1m,0.1m', speed: '-3 m/s'}", "impact 1: speed: must be > 0, got -3 m/s"),
])
def test_bad_values_in_an_impacts_file(tmp_path, row, message):
    f = tmp_path / "i.yaml"
    f.write_text(f"- {row}\n")
    code, _, err = run(*FAST, "--impacts", str(f), "-o", str(tmp_path / "p.json"))
    assert code == 2 and message in err and "Traceback" not in err, err


@pytest.mark.parametrize("args", [[], ["scene"]])
def test_a_group_alone_shows_its_help_laid_out(args):
    # (not flattened into the one-line form of an error)
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 2
    assert "\nCommands:\n" in res.stderr and not res.stderr.startswith("glassfrac: error:")
