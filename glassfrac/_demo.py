"""The demo: the whole pipeline on embedded default inputs, written to a report folder.

Each stage of the data flow adds a section (a function taking the output folder and returning
Markdown) to :data:`SECTIONS`; ``glassfrac demo`` runs them in order and writes ``report.md``.

The output folder is new, empty or an earlier demo's (``make demo`` twice in a row): the
sections write into a temporary folder inside it, and only when all have run are their files
moved over the earlier demo's, so a failed run leaves the folder as it was. Other files in it
are kept; a folder holding anything else is refused, so the demo never writes over user files.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Callable

import click

from ._errors import GlassfracError
from ._paths import check_output_folder, temp_folder

# (material preset, thickness [m], speed [m/s], impactor mass [kg], diameter [m], label)
IMPACTS = [
    ("soda-lime", 4e-3, 5.0, 0.145, 0.074, "baseball at 18 km/h on a 4 mm window"),
    ("soda-lime", 4e-3, 20.0, 0.145, 0.074, "baseball at 72 km/h on a 4 mm window"),
    ("soda-lime", 2e-3, 10.0, 0.0067, 0.012, "marble at 10 m/s on 2 mm glass"),
    ("borosilicate", 3.3e-3, 10.0, 0.028, 0.019, "steel ball on a 3.3 mm borosilicate plate"),
    ("pmma", 3e-3, 50.0, 0.00026, 0.004, "4 mm steel bead at 50 m/s on 3 mm acrylic"),
    ("tempered", 6e-3, 8.0, 0.5, 0.05, "half-kilo steel ball on 6 mm tempered glass"),
]


def predictions_section(outdir: Path) -> str:
    """Predictions of the star-crack law for the embedded impacts, and a plot of the law."""
    import matplotlib

    matplotlib.use("Agg")
    import jax.numpy as jnp
    import matplotlib.pyplot as plt

    from .materials import get_material
    from .physics import StarCrackLaw, count_interval, mean_radial_count, predict

    law = StarCrackLaw()
    rows, records = [], []
    for key, h, v, mass, diam, label in IMPACTS:
        m = get_material(key)
        p = predict(m, h, v, law=law, impactor_mass=mass, impactor_diameter=diam)
        lo, hi = (int(x) for x in p.n_radial_interval)
        rec = {
            "label": label, "material": key, "thickness_m": h, "speed_m_s": v,
            "impactor_mass_kg": mass, "impactor_diameter_m": diam,
            "wave_speed_m_s": float(p.wave_speed), "v_star": float(p.v_star),
            "n_radial_mean": float(p.n_radial_mean), "n_radial_interval": [lo, hi],
            "kinetic_energy_J": float(p.kinetic_energy), "contact_time_s": float(p.contact_time),
        }
        records.append(rec)
        rows.append(
            f"| {label} | {rec['v_star']:.4g} | {rec['n_radial_mean']:.1f} | {lo}-{hi} | "
            f"{rec['kinetic_energy_J']:.3g} J | {rec['contact_time_s'] * 1e6:.0f} us |"
        )
        click.echo(f"{label}: {rec['n_radial_mean']:.1f} radial cracks (90%: {lo}-{hi})", err=True)
    (outdir / "predictions.json").write_text(json.dumps(records, indent=2))

    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    speeds = jnp.geomspace(0.5, 100.0, 120)
    for key, h in [("soda-lime", 2e-3), ("soda-lime", 6e-3), ("pmma", 3e-3)]:
        m = get_material(key)
        mean = mean_radial_count(m, h, speeds, law)
        lo, hi = count_interval(mean, law.dispersion, 0.9)
        line = ax.plot(speeds, mean, label=f"{key}, {h * 1e3:g} mm")[0]
        ax.fill_between(speeds, lo, hi, color=line.get_color(), alpha=0.15, step="mid")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("impact speed [m/s]")
    ax.set_ylabel("radial cracks")
    ax.set_title("Star-crack law n = 1.7 V*^0.5 with 90% count band")
    ax.legend()
    fig.tight_layout()
    fig.savefig(outdir / "radial_law.png")
    plt.close(fig)
    return "\n".join([
        "## Radial-crack predictions",
        "",
        "Vandenberghe, Vermorel & Villermaux, Phys. Rev. Lett. 110, 174302 (2013): "
        "n = k V*^beta, k = 1.7, beta = 1/2; count interval from a negative binomial.",
        "",
        "| impact | V* | mean radials | 90% | kinetic energy | Hertz contact |",
        "|---|---|---|---|---|---|",
        *rows,
        "",
        "![radial law](radial_law.png)",
        "",
        "Data: `predictions.json`.",
    ])


def pattern_section(outdir: Path) -> str:
    """A crack pattern from physics: a baseball at 10 m/s on a 1 m x 1 m x 4 mm window."""
    import jax.random as jr

    from .materials import get_material
    from .params import pattern_params
    from .pattern import generate

    key_params, key_pattern = jr.split(jr.key(0))
    params = pattern_params(get_material("soda-lime"), 4e-3, 10.0, key=key_params)
    pattern = generate(params, key=key_pattern)
    for name in ("pattern.json", "pattern.svg", "pattern.png"):
        pattern.save(outdir / name)
    counts = {k: pattern.count(k) for k in ("radial", "branch", "concentric")}
    click.echo(f"pattern: {counts['radial']} radials, {counts['branch']} branches, "
               f"{counts['concentric']} ring arcs", err=True)
    return "\n".join([
        "## Crack pattern",
        "",
        f"A baseball (145 g, 74 mm) at 10 m/s on a 1 m x 1 m x 4 mm soda-lime window, every "
        f"control from physics (`glassfrac.pattern_params`, seed 0): {counts['radial']} radial "
        f"cracks drawn from the count distribution, {counts['branch']} branches "
        f"(p = {float(params.branch_prob):.2f} per step), {counts['concentric']} ring arcs on "
        f"{int(params.n_rings)} rings from r0 = {float(params.ring_radius) * 100:.1f} cm "
        "(the bending zone at the end of contact).",
        "",
        "![pattern](pattern.png)",
        "",
        "Files: `pattern.json` (the exchange format), `pattern.svg`.",
    ])


def photo_section(outdir: Path) -> str:
    """A generated pattern photographed by the renderer, measured, with its overlay."""
    import cv2
    import jax.random as jr

    from .params import PatternParams
    from .pattern import generate
    from .photo import analyze, write_overlay
    from .photo.synth import render_photo

    from .pattern._generate import Capacity

    # A small capacity compiles in a few seconds instead of the default one's ~40 s.
    cap = Capacity(max_radials=12, max_steps=40, branch_slots=(16, 8), max_rings=2,
                   max_arcs=24, arc_points=12)
    pattern = generate(PatternParams(n_radial=11, n_rings=2), key=jr.PRNGKey(7), capacity=cap)
    img, truth = render_photo(pattern, seed=7, level="medium", size=(600, 800))
    cv2.imwrite(str(outdir / "photo.jpg"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    m = analyze(img, keep_debug=True)
    write_overlay(m, outdir / "photo_overlay.png")
    (outdir / "photo_analysis.json").write_text(json.dumps(m.to_dict(), indent=2))
    click.echo(f"photo: {m.n_radial} radials measured, {truth['n_radial']} true", err=True)
    return "\n".join([
        "## Photo analysis",
        "",
        f"A generated pattern rendered as a medium-difficulty photograph: measured "
        f"{m.n_radial} radial cracks (range {m.n_radial_interval[0]}-{m.n_radial_interval[1]})"
        f" against {truth['n_radial']} true, {m.n_rings} rings found ({truth['n_rings']} true)."
        if m.found else f"Not found: {m.reason}",
        "",
        "![photo](photo.jpg) ![overlay](photo_overlay.png)",
        "",
        "Data: `photo_analysis.json`.",
    ])




def scene_section(outdir: Path) -> str:
    """The example scene (a ball through a framed window): contacts, fracture, MuJoCo, bake."""
    from .scene import bake, load_scene, shatter

    path = Path(__file__).resolve().parents[1] / "fixtures" / "scenes" / "window_ball.yaml"
    if not path.is_file():
        return "## Scene\n\nThe example scene (fixtures/scenes/window_ball.yaml) is not here."
    scene = load_scene(path)
    result = shatter(scene, seed=0, overrides={1: {"n_radial": 10, "n_rings": 3,
                                                   "force_falloff": 0.02}},
                     progress=lambda m: click.echo(f"scene: {m}", err=True))
    out = outdir / "scene"
    bake(result, out)
    c = result.contacts[0]
    n = sum(len(b.body_names) for b in result.broken)
    return "\n".join([
        "## Scene: a ball through a framed window",
        "",
        f"`fixtures/scenes/window_ball.yaml`, {scene.n_frames} frames at {scene.fps:g} fps. "
        f"Contact {c.id} at frame {c.frame}: {c.other} hits {c.target} at "
        f"{c.normal_speed:.3g} m/s (V* {c.v_star:.3g}, {c.n_radial_mean:.1f} radials predicted; "
        f"10 by override here). {n} fragments simulated in MuJoCo and baked.",
        "",
        "![scene preview](scene/preview.png)",
        "",
        "Files: `scene/scene.usda`, `scene/scene.glb` (animated), `scene/shatter.json`.",
    ])




def fracture_section(outdir: Path) -> str:
    """Prediction -> pattern -> fracture of a pane -> GLB, USD and an exploded preview."""
    import jax.random as jr

    from .materials import get_material
    from .mesh import Impact, fracture, pane_mesh
    from .mesh._preview import preview

    material = get_material("soda-lime")
    # a baseball at 10 m/s on a 60 cm x 50 cm x 6 mm pane; radial count from the star-crack
    # law, ring count and step kept small so the demo runs in seconds
    impact = Impact((0.04, -0.03, 0.003), (0.0, 1.0, -10.0), mass=0.145, diameter=0.074)
    fr = fracture(pane_mesh(0.6, 0.5, 0.006), impact, material=material, key=jr.key(7),
                  n_rings=4, ring_completeness=1.0, step=0.04, ring_step=0.03)
    out = outdir / "fracture"
    out.mkdir(exist_ok=True)
    for name in ("pane.glb", "pane.usda"):
        fr.save(out / name, force=True)
    preview(fr, out / "preview.png")
    s = fr.summary()
    click.echo(f"fracture: {s['fragments']} fragments, volume error {s['volume_error']:.1g}",
               err=True)
    (out / "summary.json").write_text(json.dumps(s, indent=2))
    return "\n".join([
        "## Fracture: a pane cut into fragments",
        "",
        f"A baseball at 10 m/s on a 6 mm soda-lime pane: {fr.pattern.count('radial')} radials "
        f"(drawn from the star-crack law), {s['fragments']} fragments (flat path: exact "
        f"extrusion), volume error {s['volume_error']:.1g}, {s['merges']} small cells merged, "
        f"{s['moving_fragments']} fragments with an initial velocity (force falloff "
        f"{float(fr.params[0].force_falloff) * 100:.1f} cm), {s['mass_kg']:.3g} kg of glass.",
        "",
        "![fragments](fracture/preview.png)",
        "",
        "Files: `fracture/pane.glb` (node per fragment, mass and velocity in the extras), "
        "`fracture/pane.usda` (rigid bodies, crack faces as a GeomSubset), "
        "`fracture/summary.json`.",
    ])




def calibration_section(outdir: Path) -> str:
    """The counts-only fixture calibrated (MAP + a short emcee chain), with its corner plot."""
    import warnings

    import jax

    from .calibrate import ChainTooShortWarning, calibrate, write_report

    path = Path(__file__).resolve().parents[1] / "fixtures" / "calibration" / "counts.csv"
    if not path.is_file():
        return "## Calibration\n\nThe counts fixture (fixtures/calibration/counts.csv) is not here."
    # The fit needs float64 log-likelihoods; only here, so the other sections keep float32.
    with warnings.catch_warnings(), jax.enable_x64(True):
        warnings.simplefilter("ignore", ChainTooShortWarning)  # a demo-sized chain
        run = calibrate(path, seed=0, walkers=16, steps=150, cache_dir=None, progress=False)
    out = outdir / "calibration"
    run.calibration.save(out / "calibration.json", overwrite=True)
    write_report(run.calibration, out)
    p = run.calibration.parameters
    click.echo(f"calibration: k {p['k']['map']:.3g}, beta {p['beta']['map']:.3g}", err=True)
    ci = lambda n: f"[{p[n]['ci95'][0]:.3g}, {p[n]['ci95'][1]:.3g}]"  # noqa: E731
    return "\n".join([
        "## Calibration",
        "",
        f"The counts-only fixture (`fixtures/calibration/counts.csv`, {len(run.observations)} hand "
        f"counts drawn from n = 1.7 V*^0.5) fitted: MAP (optimistix BFGS) k = {p['k']['map']:.3g} "
        f"(95% {ci('k')}), beta = {p['beta']['map']:.3g} (95% {ci('beta')}), dispersion "
        f"{p['dispersion']['map']:.3g}; posterior from a short emcee chain (16 walkers x 150 "
        "steps; use `glassfrac calibrate` with the defaults for real work).",
        "",
        "![corner plot](calibration/corner.png) ![counts against V*](calibration/counts_vs_vstar.png)",
        "",
        "Files: `calibration/calibration.json` (use it with `--calibration`), "
        "`calibration/index.md` (the full report).",
    ])


# In the order of the data flow (DESIGN.md): physics, pattern, photo, calibration, mesh, scene.
SECTIONS: list[Callable[[Path], str]] = [
    predictions_section,
    pattern_section,
    photo_section,
    calibration_section,
    fracture_section,
    scene_section,
]


REPORT_TITLE = "# glassfrac demo"
# The folders the sections write into (a file of one of these names would block them).
SUBFOLDERS = ("calibration", "fracture", "scene")
_TMP_PREFIX = ".glassfrac-demo-"


def _is_demo_output(outdir: Path) -> bool:
    try:
        with (outdir / "report.md").open(encoding="utf-8", errors="replace") as f:
            return f.readline().rstrip("\n") == REPORT_TITLE
    except OSError:  # none, or a folder of that name
        return False


def check_demo_folder(outdir: str | Path) -> Path:
    """Refuse, before any work, an output folder the demo could not fill or should not touch.

    It must be given (``""`` would be the current folder), be a folder or creatable as one, be
    writable, and be new, empty or an earlier demo's output (its ``report.md`` starts with the
    demo's title); in an earlier demo's folder, its subfolders must still be folders.
    """
    outdir = check_output_folder(outdir, "demo output folder", "demo-output")
    if outdir.exists():
        # A temporary folder left by a killed run does not make the folder anyone else's.
        entries = [e for e in outdir.iterdir() if not e.name.startswith(_TMP_PREFIX)]
        if entries and not _is_demo_output(outdir):
            raise GlassfracError(
                f"demo output folder {str(outdir)!r} is not empty and is not an earlier demo's "
                "output (no report.md from `glassfrac demo`); give a new or empty folder, so "
                "that no file of yours is overwritten")
        for name in SUBFOLDERS:
            if (outdir / name).exists() and not (outdir / name).is_dir():
                raise GlassfracError(f"{outdir / name} is not a folder, but the demo writes "
                                     "into it; move it away or give another output folder")
    return outdir


def _move_into(tmp: Path, outdir: Path) -> None:
    """Move every file under ``tmp`` to the same place under ``outdir``, report.md last,
    after checking that none would land on a folder (so a clash moves nothing)."""
    files = sorted((p for p in tmp.rglob("*") if p.is_file()),
                   key=lambda p: (p.relative_to(tmp) == Path("report.md"), str(p)))
    for f in files:
        rel = f.relative_to(tmp)
        blockers = [outdir / d for d in rel.parents[:-1] if (outdir / d).exists()
                    and not (outdir / d).is_dir()]
        if (outdir / rel).exists() and not (outdir / rel).is_file():
            blockers.append(outdir / rel)
        if blockers:
            raise GlassfracError(f"{blockers[0]} is in the way of the demo's {rel}; move it "
                                 "away and run the demo again (nothing was replaced)")
    for f in files:
        dest = outdir / f.relative_to(tmp)
        dest.parent.mkdir(parents=True, exist_ok=True)
        os.replace(f, dest)


def run_demo(outdir: str | Path) -> Path:
    """Run every demo section into ``outdir`` (created if needed; new, empty or an earlier
    demo's output folder, whose demo files are replaced) and return the report path."""
    outdir = check_demo_folder(outdir)
    created = not outdir.exists()
    try:
        outdir.mkdir(parents=True, exist_ok=True)
        tmp = temp_folder(outdir, _TMP_PREFIX)
    except OSError as e:
        raise GlassfracError(f"cannot create demo output folder {str(outdir)!r} "
                             f"({e.strerror})") from None
    try:
        parts = [REPORT_TITLE, "", "Everything below was computed from embedded defaults."]
        for section in SECTIONS:
            parts += ["", section(tmp)]
        (tmp / "report.md").write_text("\n".join(parts) + "\n")
        _move_into(tmp, outdir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if created:
            try:
                outdir.rmdir()  # only if still empty: leave no folder a failed run made
            except OSError:
                pass
        raise
    shutil.rmtree(tmp, ignore_errors=True)
    return outdir / "report.md"
