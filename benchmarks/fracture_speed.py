"""Fracture speed: end to end (pattern generation + cutting + fragment properties), JAX
compilation excluded (one warm-up run per case), medians of several runs.

Cases of issue 6, with the original tool's figures (thesis ch. V.4, 3ds Max/MAXScript on an
Intel i7-860, 16 GB) beside them:

* 1 m x 1 m x 6 mm pane: 20 radials x 10 rings (~200 fragments; target < 0.3 s; thesis
  "less than 5 seconds"), 50 x 25 (~1500; < 1 s; thesis "up to 1 minute"), 100 x 50 (6000 or
  more; < 3 s; thesis "up to 20 minutes");
* curved windshield of ~20k triangles into ~1500 fragments (< 10 s).

Every case uses complete rings (``ring_completeness=1``) spaced geometrically from a first
radius out to the pane's edge. For 100 x 50 the first ring is at 5 cm with a finer crack step
(1 cm radials, 8 mm rings): starting at 1 cm instead packs the first rings and the 100 radials
into cells far below the minimum fragment size (1.5 mm x 1.5 mm for 6 mm glass), which are
merged away, leaving ~5150 fragments instead of the issue's 6000 or more.

Run: ``.venv/bin/python benchmarks/fracture_speed.py [--runs 3]``; writes
``benchmarks/results/fracture_speed.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

from glassfrac import get_material  # noqa: E402
from glassfrac.mesh import Impact, fracture, pane_mesh, windshield  # noqa: E402

RESULTS = Path(__file__).parent / "results"

# (label, mesh maker, impact, overrides, target [s], thesis figure)
def _rings(n, r0, reach=0.5):
    return dict(ring_radius=r0, ring_growth=(reach / r0) ** (1.0 / max(n - 1, 1)),
                ring_completeness=1.0)


CASES = [
    ("pane 20x10", lambda: pane_mesh(1.0, 1.0, 0.006), Impact((0, 0, 0.003), (0, 0, -10)),
     dict(n_radial=20, n_rings=10, **_rings(10, 0.03)), 0.3, "~200 objects in < 5 s"),
    ("pane 50x25", lambda: pane_mesh(1.0, 1.0, 0.006), Impact((0, 0, 0.003), (0, 0, -10)),
     dict(n_radial=50, n_rings=25, **_rings(25, 0.02)), 1.0, "~1500 objects in up to 1 min"),
    ("pane 100x50", lambda: pane_mesh(1.0, 1.0, 0.006), Impact((0, 0, 0.003), (0, 0, -10)),
     dict(n_radial=100, n_rings=50, step=0.01, ring_step=0.008, **_rings(50, 0.05)), 3.0,
     ">6000 objects in up to 20 min"),
    ("windshield 20k tris, 50x25", windshield, Impact((0, 0, 0.0), (0, 0, -10)),
     dict(n_radial=50, n_rings=25, **_rings(25, 0.02, reach=0.6)), 10.0, "(no curved figure)"),
]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--only", default=None, help="substring of the case labels to run")
    args = ap.parse_args()
    material = get_material("soda-lime")
    rows = []
    for label, make, impact, overrides, target, thesis in CASES:
        if args.only and args.only not in label:
            continue
        mesh = make()
        key = jax.random.key(1)
        fracture(mesh, impact, material=material, key=key, **overrides)  # compile
        times, stages = [], []
        for _ in range(args.runs):
            t0 = time.perf_counter()
            fr = fracture(mesh, impact, material=material, key=key, **overrides)
            times.append(time.perf_counter() - t0)
            stages.append(fr.timings)
        med = statistics.median(times)
        row = {
            "case": label, "triangles_in": int(len(mesh.faces)), "fragments": len(fr),
            "path": fr.path, "volume_error": fr.volume_error, "merges": fr.merges,
            "slivers": fr.slivers, "watertight": all(f.mesh.is_watertight for f in fr),
            "median_s": med, "runs_s": times, "target_s": target, "meets_target": med < target,
            "stages_median_s": {k: statistics.median(s[k] for s in stages) for k in stages[0]},
            "thesis": thesis,
        }
        rows.append(row)
        print(f"{label}: {len(fr)} fragments, median {med:.2f} s (target {target} s; thesis "
              f"{thesis}), volume error {fr.volume_error:.2g}, merges {fr.merges}", flush=True)
    machine = (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, shared "
               f"with other jobs (noisy); load average at end {os.getloadavg()[0]:.1f}")
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "fracture_speed.json").write_text(json.dumps({"machine": machine, "rows": rows}, indent=2))
    lines = [
        "# Fracture speed", "",
        f"Machine: {machine}. Medians of {args.runs} runs after one warm-up (JAX compile "
        "excluded). Original tool (thesis ch. V.4): i7-860, 16 GB, 3ds Max.", "",
        "| case | fragments | median [s] | target [s] | original tool | volume error | merges |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['case']} | {r['fragments']} | {r['median_s']:.2f} | {r['target_s']} | "
                     f"{r['thesis']} | {r['volume_error']:.1e} | {r['merges']} |")
    lines += ["", "Stage medians [s]: " + "; ".join(
        f"{r['case']}: " + ", ".join(f"{k} {v:.2f}" for k, v in r["stages_median_s"].items())
        for r in rows)]
    (RESULTS / "fracture_speed.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
