"""Photos with two or three impacts (stones on one pane): what ``glassfrac.photo.analyze`` reports.

Each pattern has a first impact and one or two more, each 0.18-0.35 m from it
(glassfrac.pattern.generate with several PatternParams, 6-19 radials each, a later impact's
cracks stopping at an earlier one's), and is rendered by glassfrac.photo.synth centred on the
first, at the easy, medium and hard levels. Reported per level: the share of photos with a
star found; the share counted at one of the impacts (centre within 10 px); the share of the
other impacts in the photo that are reported in ``other_impacts_xy`` (within 15 px), and the
reported ones that are at no impact; and, where the first impact is the one counted, the
share within max(1, 15 %) of its crossings (as benchmarks/photo_accuracy.py counts them). The
same patterns with the first impact alone are analysed too, for the count without other
stars. Without ``--impacts``, runs with two impacts and then with three, and writes
benchmarks/results/photo_two_impacts.json and photo_three_impacts.json.

    .venv/bin/python benchmarks/photo_two_impacts.py [--impacts 2|3] [--patterns 40] [--seed0 N]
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
# Three impacts (MAX_OTHER_IMPACTS, session 32): the loop that looks for more than one other
# impact was tried on dev seeds 964479-964498 (three impacts, in random time order) and on the
# two-impact dev patterns 964439-964478; 7960000 on were first run on it as it stands.
SEED0 = {2: 7_950_000, 3: 7_960_000}
LEVELS = ("easy", "medium", "hard")


def impacts(seed: int, n: int = 2) -> tuple[list[PatternParams], PatternParams]:
    """The controls of ``n`` (2 or 3) impacts for ``seed`` in time order, and the first one's
    alone. The third is 0.18-0.35 m from the first too, at least 90 degrees round from the
    second."""
    rng = np.random.default_rng(seed)
    d, a = rng.uniform(0.18, 0.35), rng.uniform(0, 2 * np.pi)

    def one(at):
        return PatternParams(n_radial=int(rng.integers(6, 20)), n_rings=int(rng.integers(0, 3)),
                             ring_radius=0.08, impact=at)

    first = one((0.0, 0.0))
    both = [first, one((float(d * np.cos(a)), float(d * np.sin(a))))]
    if n == 3:
        d, a = rng.uniform(0.18, 0.35), a + rng.uniform(0.5 * np.pi, 1.5 * np.pi)
        both.append(one((float(d * np.cos(a)), float(d * np.sin(a)))))
    return both, first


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
        h, w = truth["size"]
        others = [xy for i, xy in enumerate(impacts) if i != rec["counted_impact"]
                  and 0 <= xy[0] < w and 0 <= xy[1] < h]
        rec["others_in_photo"] = len(others)
        rec["others_reported"] = sum(any(math.dist(o, xy) < 15 for o in m.other_impacts_xy)
                                     for xy in others)
    rec["reported_at_no_impact"] = sum(min(math.dist(o, xy) for xy in impacts) >= 15
                                       for o in m.other_impacts_xy)
    return rec


def mean(flags) -> float | None:
    flags = list(flags)
    return float(np.mean(flags)) if flags else None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--impacts", type=int, choices=(2, 3), default=None,
                    help="impacts per pattern (default: a run with 2, then one with 3)")
    ap.add_argument("--patterns", type=int, default=40)
    ap.add_argument("--seed0", type=int, default=None, help="default: SEED0 of --impacts")
    args = ap.parse_args()
    jax.config.update("jax_enable_x64", True)
    for n in (2, 3) if args.impacts is None else (args.impacts,):
        run(n, args.patterns, SEED0[n] if args.seed0 is None else args.seed0)


def run(n_impacts: int, patterns: int, seed0: int):
    several = {lv: [] for lv in LEVELS}
    alone = {lv: [] for lv in LEVELS}
    t0 = time.time()
    for i in range(patterns):
        seed = seed0 + i
        every, first = impacts(seed, n_impacts)
        pattern = generate(every, key=jr.PRNGKey(seed))
        single = generate(first, key=jr.PRNGKey(seed))
        for lv in LEVELS:
            img, truth = render_photo(pattern, seed=seed, level=lv)
            several[lv].append({"seed": seed, **record(analyze(img), truth)})
            img, truth = render_photo(single, seed=seed, level=lv)
            alone[lv].append({"seed": seed, **record(analyze(img), truth)})
        print(f"{n_impacts} impacts: {i + 1}/{patterns} patterns, {time.time() - t0:.0f} s", flush=True)
    summary = {}
    for lv in LEVELS:
        recs, solo = several[lv], alone[lv]
        counted = [r for r in recs if r["counted_impact"] is not None]
        shown = sum(r["others_in_photo"] for r in counted)
        first = [r for r in recs if r["counted_impact"] == 0]
        s = summary[lv] = {
            "photos": len(recs),
            "found": mean(r["found"] for r in recs),
            "counted_at_an_impact": len(counted) / len(recs),
            "counted_the_first": len(first) / len(recs),
            "others_in_photo": shown,
            "others_reported": sum(r["others_reported"] for r in counted) / shown if shown else None,
            "reported_at_no_impact": sum(r["reported_at_no_impact"] for r in recs),
            "first_within_max_1_15pct": mean(r["within"] for r in first),
            "alone_found": mean(r["found"] for r in solo),
            "alone_within_max_1_15pct": mean(r.get("within", False) for r in solo),
            "alone_other_reported": mean(bool(r["other_impacts_xy"]) for r in solo),
        }
        fmt = lambda v: "-" if v is None else f"{v:.2f}"  # noqa: E731
        print(f"{n_impacts} impacts, {lv:7s} found {fmt(s['found'])}, counted at an impact "
              f"{fmt(s['counted_at_an_impact'])} (the first {fmt(s['counted_the_first'])}), "
              f"other impacts reported {fmt(s['others_reported'])} of {shown} in the photo "
              f"({s['reported_at_no_impact']} at no impact), the first within max(1,15%) on "
              f"{fmt(s['first_within_max_1_15pct'])} of {len(first)}; first alone: found "
              f"{fmt(s['alone_found'])}, within {fmt(s['alone_within_max_1_15pct'])}, another "
              f"impact reported on {fmt(s['alone_other_reported'])}")
    name = {2: "photo_two_impacts", 3: "photo_three_impacts"}[n_impacts]
    out = {
        "benchmark": name,
        "machine": f"{platform.processor() or platform.machine()}, 2 cores shared, 24 GiB, noisy",
        "impacts": n_impacts, "seed0": seed0, "patterns": patterns,
        "seconds": round(time.time() - t0),
        "summary": summary, "several_impacts": several, "first_alone": alone,
    }
    if seed0 != SEED0[n_impacts]:
        name += f"-seed{seed0}"
    path = Path(__file__).parent / "results" / f"{name}.json"
    path.write_text(json.dumps(out, indent=1))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
