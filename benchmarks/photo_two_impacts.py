"""Photos with two impacts (two stones on one pane): what ``glassfrac.photo.analyze`` reports.

Each pattern has two impacts 0.18-0.35 m apart (glassfrac.pattern.generate with two
PatternParams, 6-19 radials each, the second one's cracks stopping at the first one's), and
is rendered by glassfrac.photo.synth centred on the first, at the easy, medium and hard
levels. Reported per level: the share of photos with a star found; the share counted at one
of the two impacts (centre within 10 px); the share whose other impact, where it is in the
photo, is reported in ``other_impacts_xy`` (within 15 px); and, where the first impact is the
one counted, the share within max(1, 15 %) of its crossings (as benchmarks/photo_accuracy.py
counts them). The same patterns with the first impact alone are analysed too, for the count
without a second star. Writes benchmarks/results/photo_two_impacts.json.

    .venv/bin/python benchmarks/photo_two_impacts.py [--patterns 40] [--seed0 7950000]
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time
from pathlib import Path

import jax
import jax.random as jr
import numpy as np

from glassfrac.params import PatternParams
from glassfrac.pattern import generate
from glassfrac.photo import analyze
from glassfrac.photo.synth import render_photo, truth_crossings

# The rule that reports a second impact (SECOND_PROMINENCE in glassfrac/photo/_analyze.py) was
# chosen on seeds 964427-964478 and the one-impact dev photos (session 31). Seeds 7900000-
# 7900039 were run once on a first version of it and then looked into (which second impacts
# it missed, and why), so they are dev seeds now; 7950000 on were first run on the rule as it
# stands.
SEED0 = 7_950_000
LEVELS = ("easy", "medium", "hard")


def two_impacts(seed: int) -> tuple[list[PatternParams], PatternParams]:
    """The two impacts' controls for ``seed``, and the first one's alone."""
    rng = np.random.default_rng(seed)
    d, a = rng.uniform(0.18, 0.35), rng.uniform(0, 2 * np.pi)
    first = PatternParams(n_radial=int(rng.integers(6, 20)), n_rings=int(rng.integers(0, 3)),
                          ring_radius=0.08, impact=(0.0, 0.0))
    second = PatternParams(n_radial=int(rng.integers(6, 20)), n_rings=int(rng.integers(0, 3)),
                           ring_radius=0.08, impact=(float(d * np.cos(a)), float(d * np.sin(a))))
    return [first, second], first


def within(n, truth) -> bool:
    return n is not None and abs(n - truth) <= max(1, 0.15 * truth)


def record(m, truth) -> dict:
    """What one analysis got right: the impact counted (0, 1 or None), the other one
    reported, the count where impact 0 was counted."""
    impacts = np.asarray(truth["impacts_xy"])
    rec = {"found": m.found, "n": m.n_radial, "counted_impact": None,
           "warnings": list(m.warnings), "other_impacts_xy": m.other_impacts_xy}
    if m.found:
        err = np.hypot(*(impacts - np.asarray(m.center_xy)).T)
        if err.min() < 10:
            rec["counted_impact"] = int(err.argmin())
    if rec["counted_impact"] == 0:
        t = truth_crossings(truth, m.count_radius_px)
        rec["truth"] = t
        rec["within"] = within(m.n_radial, t)
    if len(impacts) > 1 and rec["counted_impact"] is not None:
        other = impacts[1 - rec["counted_impact"]]
        h, w = truth["size"]
        rec["other_in_photo"] = bool(0 <= other[0] < w and 0 <= other[1] < h)
        rec["other_reported"] = any(math.dist(o, other) < 15 for o in m.other_impacts_xy)
    return rec


def mean(flags) -> float | None:
    flags = list(flags)
    return float(np.mean(flags)) if flags else None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--patterns", type=int, default=40)
    ap.add_argument("--seed0", type=int, default=SEED0)
    args = ap.parse_args()
    jax.config.update("jax_enable_x64", True)
    two = {lv: [] for lv in LEVELS}
    alone = {lv: [] for lv in LEVELS}
    t0 = time.time()
    for i in range(args.patterns):
        seed = args.seed0 + i
        both, first = two_impacts(seed)
        pair = generate(both, key=jr.PRNGKey(seed))
        single = generate(first, key=jr.PRNGKey(seed))
        for lv in LEVELS:
            img, truth = render_photo(pair, seed=seed, level=lv)
            two[lv].append({"seed": seed, **record(analyze(img), truth)})
            img, truth = render_photo(single, seed=seed, level=lv)
            alone[lv].append({"seed": seed, **record(analyze(img), truth)})
        print(f"{i + 1}/{args.patterns} patterns, {time.time() - t0:.0f} s", flush=True)
    summary = {}
    for lv in LEVELS:
        recs, solo = two[lv], alone[lv]
        counted = [r for r in recs if r["counted_impact"] is not None]
        shown = [r for r in counted if r["other_in_photo"]]
        first = [r for r in recs if r["counted_impact"] == 0]
        s = summary[lv] = {
            "photos": len(recs),
            "found": mean(r["found"] for r in recs),
            "counted_at_an_impact": len(counted) / len(recs),
            "counted_the_first": len(first) / len(recs),
            "other_in_photo": len(shown),
            "other_reported": mean(r["other_reported"] for r in shown),
            "first_within_max_1_15pct": mean(r["within"] for r in first),
            "alone_found": mean(r["found"] for r in solo),
            "alone_within_max_1_15pct": mean(r.get("within", False) for r in solo),
            "alone_second_reported": mean(bool(r["other_impacts_xy"]) for r in solo),
        }
        fmt = lambda v: "-" if v is None else f"{v:.2f}"  # noqa: E731
        print(f"{lv:7s} found {fmt(s['found'])}, counted at an impact "
              f"{fmt(s['counted_at_an_impact'])} (the first {fmt(s['counted_the_first'])}), the "
              f"other reported on {fmt(s['other_reported'])} of {s['other_in_photo']} with it in "
              f"the photo, the first within max(1,15%) on {fmt(s['first_within_max_1_15pct'])} "
              f"of {len(first)}; first alone: found {fmt(s['alone_found'])}, within "
              f"{fmt(s['alone_within_max_1_15pct'])}, a second impact reported on "
              f"{fmt(s['alone_second_reported'])}")
    out = {
        "benchmark": "photo_two_impacts",
        "machine": f"{platform.processor() or platform.machine()}, 2 cores shared, 24 GiB, noisy",
        "seed0": args.seed0, "patterns": args.patterns, "seconds": round(time.time() - t0),
        "summary": summary, "two_impacts": two, "first_alone": alone,
    }
    name = "photo_two_impacts.json" if args.seed0 == SEED0 else f"photo_two_impacts-seed{args.seed0}.json"
    path = Path(__file__).parent / "results" / name
    path.write_text(json.dumps(out, indent=1))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
