"""`glassfrac demo`'s output folder: new, empty or an earlier demo's (`make demo` twice), never
a folder of other files; a failed run changes nothing. The sections are stand-ins here (the
real ones take minutes); what is tested is the folder handling around them."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

import glassfrac._demo as demo
from glassfrac import GlassfracError
from glassfrac.cli import cli


def _top(outdir: Path) -> str:
    (outdir / "top.json").write_text("new top")
    return "## Top"


def _sub(outdir: Path) -> str:
    (outdir / "fracture").mkdir(exist_ok=True)
    (outdir / "fracture" / "pane.glb").write_text("new pane")
    return "## Sub"


def _fails(outdir: Path) -> str:
    (outdir / "top.json").write_text("half")
    raise RuntimeError("a section failed")


@pytest.fixture
def sections(monkeypatch):
    calls = []

    def recorded(f):
        def section(outdir):
            calls.append(f.__name__)
            return f(outdir)
        return section

    def use(*fs):
        monkeypatch.setattr(demo, "SECTIONS", [recorded(f) for f in fs])
        return calls
    return use


def _run(*args):
    r = CliRunner().invoke(cli, ["demo", *map(str, args)])
    assert "Traceback" not in r.output
    return r


def _files(outdir: Path) -> dict[str, str]:
    return {str(p.relative_to(outdir)): p.read_text() for p in sorted(outdir.rglob("*"))
            if p.is_file()}


def test_rerun_into_its_own_folder_keeps_other_files(tmp_path, sections):
    sections(_top, _sub)
    out = tmp_path / "d1"
    r = _run("-o", out)
    assert r.exit_code == 0, r.output
    files = _files(out)
    assert set(files) == {"report.md", "top.json", "fracture/pane.glb"}  # no temporary left
    assert files["report.md"].startswith(demo.REPORT_TITLE + "\n")
    # `make demo` twice: the demo's own files are rewritten (as --help says), others kept
    (out / "report.md").write_text(demo.REPORT_TITLE + "\n\nedited\n")
    (out / "top.json").write_text("old top")
    (out / "notes.txt").write_text("mine")
    r = _run("-o", out)
    assert r.exit_code == 0, r.output
    assert _files(out) == {**files, "notes.txt": "mine"}
    assert "replaced" in _run("--help").output


def test_folder_of_other_files_refused_before_any_section(tmp_path, sections):
    calls = sections(_top, _sub)
    d3 = tmp_path / "d3"
    d3.mkdir()
    (d3 / "fracture").write_text("x")
    r = _run("-o", d3)
    assert r.exit_code == 2 and "not an earlier demo" in r.output
    assert calls == [] and _files(d3) == {"fracture": "x"}
    # an earlier demo's folder whose subfolder became a file
    (d3 / "report.md").write_text(demo.REPORT_TITLE + "\n")
    r = _run("-o", d3)
    assert r.exit_code == 2 and "fracture" in r.output and "not a folder" in r.output
    assert calls == []


def test_bad_output_paths(tmp_path, sections):
    calls = sections(_top)
    (tmp_path / "afile.txt").write_text("x")
    for out, expect in [("", "expected a folder name"),
                        (tmp_path / "afile.txt" / "sub", "is a file"),
                        (tmp_path / "afile.txt", "is a file")]:
        r = _run("-o", out)
        assert r.exit_code == 2, r.output
        assert "error:" in r.output and expect in r.output
    assert calls == []


def test_failed_run_changes_nothing(tmp_path, sections):
    sections(_top, _sub)
    out = tmp_path / "d1"
    assert _run("-o", out).exit_code == 0
    before = _files(out)
    sections(_sub, _fails)
    with pytest.raises(RuntimeError):
        demo.run_demo(out)
    assert _files(out) == before and [p.name for p in out.iterdir() if p.name.startswith(".")] == []
    new = tmp_path / "fresh"
    with pytest.raises(RuntimeError):
        demo.run_demo(new)
    assert not new.exists()


def test_clash_found_before_anything_is_moved(tmp_path, sections):
    sections(_top, _sub)
    out = tmp_path / "d1"
    assert _run("-o", out).exit_code == 0
    (out / "top.json").unlink()
    (out / "top.json").mkdir()  # a folder where the demo writes a file
    (out / "report.md").write_text(demo.REPORT_TITLE + "\nold\n")
    before = _files(out)
    with pytest.raises(GlassfracError, match="top.json"):
        demo.run_demo(out)
    assert _files(out) == before


@pytest.mark.skipif(os.name != "posix", reason="stale folders are found by pid on POSIX only")
def test_a_killed_runs_temporary_folder_is_removed_by_the_next(tmp_path, sections):
    from glassfrac._paths import temp_folder

    sections(_top)
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    dead_pid = int(gone.stdout)  # that process has exited
    out = tmp_path / "demo"
    out.mkdir()
    # What a run killed mid-way leaves: its temporary folder, named for this host and its pid.
    probe = temp_folder(out, demo._TMP_PREFIX)
    host = probe.name[len(demo._TMP_PREFIX):].split("-")[0]
    probe.rmdir()
    if Path("/proc/self/ns/pid").exists():  # Linux: the name holds the pid namespace too
        assert host.endswith(f"_ns{os.stat('/proc/self/ns/pid').st_ino}"), host
    stale = out / f"{demo._TMP_PREFIX}{host}-{dead_pid}-abc"
    running = out / f"{demo._TMP_PREFIX}{host}-{os.getpid()}-def"  # a run still going
    remote = out / f"{demo._TMP_PREFIX}otherhost{host}-{dead_pid}-ghi"  # another host's
    # A container of the same host name with pids of its own (another pid namespace): that
    # pid may be a live run there.
    other_ns = out / f"{demo._TMP_PREFIX}{host.split('_ns')[0]}_ns1-{dead_pid}-jkl"
    for d in (stale, running, remote, other_ns):
        d.mkdir()
        (d / "part.json").write_text("half")
    r = _run("-o", out)
    assert r.exit_code == 0, r.output
    assert not stale.exists()
    assert running.is_dir() and remote.is_dir() and other_ns.is_dir()
    assert (out / "top.json").read_text() == "new top"
