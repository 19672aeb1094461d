"""Scene workflow speed: the example window scene with about 200 fragments, end to end.

Contacts, fracture, MuJoCo simulation (120 frames x 20 substeps) and bake (USD, GLB, JSON,
preview) must take under 60 s on the project machine (2 cores, 24 GiB, shared and noisy).
The first run includes JAX compilation; the figures are the cold run and the median of the
warm ones. Results go to benchmarks/results/scene_speed.json.

    .venv/bin/python benchmarks/scene_speed.py [--runs 3]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import tempfile
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

from glassfrac.scene import bake, find_contacts, load_scene, shatter  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "fixtures" / "scenes" / "window_ball.yaml"
OVERRIDES = {1: {"n_radial": 28, "n_rings": 9, "force_falloff": 0.02}}


def once(outdir: Path) -> dict:
    t = {}
    t0 = time.perf_counter()
    scene = load_scene(SCENE)
    contacts = find_contacts(scene)
    t["contacts"] = time.perf_counter() - t0
    result = shatter(scene, seed=0, overrides=OVERRIDES, contacts=contacts)
    t["fracture"] = result.timings["fracture"]
    t["simulate"] = result.timings["simulate"]
    t0 = time.perf_counter()
    bake(result, outdir)
    t["bake"] = time.perf_counter() - t0
    t["total"] = t["contacts"] + t["fracture"] + t["simulate"] + t["bake"]
    t["fragments"] = sum(len(b.body_names) for b in result.broken)
    return t


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.runs):
            r = once(Path(tmp))
            runs.append(r)
            print(f"run {i + 1}: " + ", ".join(f"{k} {v:.2f}" if isinstance(v, float) else
                                               f"{k} {v}" for k, v in r.items()))
    warm = runs[1:] or runs
    med = {k: statistics.median(r[k] for r in warm) for k in runs[0] if k != "fragments"}
    out = {
        "benchmark": "scene_speed", "scene": "fixtures/scenes/window_ball.yaml",
        "overrides": OVERRIDES, "frames": 120, "substeps": 20,
        "fragments": runs[0]["fragments"], "target_s": 60.0,
        "cold_run_s": runs[0], "warm_median_s": med,
        "passes": runs[0]["total"] < 60.0,
        "machine": f"{platform.machine()}, 2 cores, 24 GiB, shared with other jobs (noisy)",
        "original_tool": "thesis: the 3ds Max tool baked MassFX simulations frame by frame; "
                         "no end-to-end time is reported for a scene",
    }
    path = ROOT / "benchmarks" / "results" / "scene_speed.json"
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"{out['fragments']} fragments: cold {runs[0]['total']:.1f} s, warm median "
          f"{med['total']:.1f} s (target < 60 s) -> {path}")


if __name__ == "__main__":
    main()
