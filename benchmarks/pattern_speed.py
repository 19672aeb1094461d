"""Pattern generator speed (issue 3 targets), float32 as users run it.

Targets: one pattern of 20 radials and 10 rings on a 1 m pane under 10 ms after compilation;
1000 such patterns batched under 2 s; 100 radials and 50 rings under 50 ms. Also reported:
compilation time, and the time of `generate()` including the exact clipping into a
CrackPattern (shapely). Run: `.venv/bin/python benchmarks/pattern_speed.py`.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import jax  # noqa: E402
import jax.random as jr  # noqa: E402
import numpy as np  # noqa: E402
from _util import median_time, write_results  # noqa: E402

from glassfrac.params import PatternParams  # noqa: E402
from glassfrac.pattern import Capacity, generate  # noqa: E402
from glassfrac.pattern._generate import _generate_raw_jit, _outline_array, _prepare  # noqa: E402


def case(params: PatternParams, batch: int | None = None):
    outline = _outline_array(None)
    cap = Capacity.for_params(params, np.asarray(outline))
    pj = _prepare(params, outline)
    if batch is None:
        fn = jax.jit(lambda k: _generate_raw_jit(pj, k, outline, cap))
        arg = jr.key(0)
    else:
        fn = jax.jit(jax.vmap(lambda k: _generate_raw_jit(pj, k, outline, cap)))
        arg = jr.split(jr.key(0), batch)
    t = time.perf_counter()
    jax.block_until_ready(fn(arg))
    compile_s = time.perf_counter() - t
    med, runs = median_time(lambda: jax.block_until_ready(fn(arg)), repeats=7)
    return {"compile_s": compile_s, "median_s": med, "runs_s": runs, "capacity": repr(cap)}


def main() -> None:
    small = PatternParams(n_radial=20, n_rings=10, ring_radius=0.03, ring_growth=1.35, step=0.02)
    large = PatternParams(n_radial=100, n_rings=50, ring_radius=0.01, ring_growth=1.08,
                          step=0.02, ring_step=0.01)
    figures = {
        "one_20x10": case(small),
        "batch_1000_20x10": case(small, batch=1000),
        "one_100x50": case(large),
    }
    generate(small, key=jr.key(1))
    med, runs = median_time(lambda: generate(small, key=jr.key(2)), repeats=5)
    figures["generate_to_CrackPattern_20x10"] = {"median_s": med, "runs_s": runs}
    generate(large, key=jr.key(1))
    med, runs = median_time(lambda: generate(large, key=jr.key(2)), repeats=3)
    figures["generate_to_CrackPattern_100x50"] = {"median_s": med, "runs_s": runs}
    targets = {"one_20x10": 0.010, "batch_1000_20x10": 2.0, "one_100x50": 0.050}
    figures["targets_s"] = targets
    for name, target in targets.items():
        f = figures[name]
        ok = "ok" if f["median_s"] < target else "MISSED"
        print(f"{name:>22}: median {f['median_s'] * 1e3:8.2f} ms (target {target * 1e3:.0f} ms, {ok}); "
              f"compile {f['compile_s']:.1f} s")
    for name in ("generate_to_CrackPattern_20x10", "generate_to_CrackPattern_100x50"):
        print(f"{name:>22}: median {figures[name]['median_s'] * 1e3:8.2f} ms")
    print("written to", write_results("pattern_speed", figures))


if __name__ == "__main__":
    main()
