"""The calibration report: figures and tables that show how well the fit explains the photos.

:func:`write_report` writes into a folder: ``corner.png`` (pairwise posterior of the parameters
the data inform), ``counts_vs_vstar.png`` (radial counts against V* with the posterior median
law, its 95% credible band and the 90% posterior-predictive band; photo counts, which count
visible lines rather than radials, also get their measurement model's mean at the MAP),
``branching.png`` (observed crossing profiles against the fitted branching growth),
``overlays/`` (each photo with its extracted centre, crossing circles and rings),
``residuals.csv`` and ``index.md`` linking them.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from .._errors import GlassfracError
from ._file import _file_in_the_way
from ._model import PARAMETER_NAMES, expected_branch_growth

__all__ = ["write_report"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _corner(samples: dict[str, np.ndarray], names: list[str], truths, path: Path):
    plt = _plt()
    n = len(names)
    fig, axes = plt.subplots(n, n, figsize=(1.9 * n + 1, 1.9 * n + 1), dpi=90, squeeze=False)
    for i, yi in enumerate(names):
        for j, xj in enumerate(names):
            ax = axes[i, j]
            if j > i:
                ax.axis("off")
                continue
            if i == j:
                ax.hist(samples[xj], bins=40, color="0.3", histtype="step")
                for q in np.quantile(samples[xj], [0.025, 0.5, 0.975]):
                    ax.axvline(q, color="C0", lw=0.8, ls="--" if q != np.median(samples[xj]) else "-")
                if truths and xj in truths:
                    ax.axvline(truths[xj], color="C3", lw=1)
                ax.set_yticks([])
            else:
                ax.plot(samples[xj], samples[yi], ",", color="0.2", alpha=0.3)
                if truths and xj in truths and yi in truths:
                    ax.plot(truths[xj], truths[yi], "s", color="C3", ms=4)
            if i == n - 1:
                ax.set_xlabel(xj)
            else:
                ax.set_xticklabels([])
            if j == 0 and i > 0:
                ax.set_ylabel(yi)
            elif j > 0:
                ax.set_yticklabels([])
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _counts(cal, observations, path: Path):
    plt = _plt()
    from ..physics import count_quantile

    vs = np.array([o["v_star"] for o in observations if o["n_radial"] is not None])
    n = np.array([o["n_radial"] for o in observations if o["n_radial"] is not None])
    mats = [o["material"] for o in observations if o["n_radial"] is not None]
    fig, ax = plt.subplots(figsize=(6.5, 4.5), dpi=120)
    if vs.size:
        grid = np.geomspace(vs.min() / 1.5, vs.max() * 1.5, 80)
        k, b, r = (cal.samples[x] for x in ("k", "beta", "dispersion"))
        means = k[:, None] * grid[None, :] ** b[:, None]
        lo, med, hi = np.quantile(means, [0.025, 0.5, 0.975], axis=0)
        ax.fill_between(grid, lo, hi, color="C0", alpha=0.35, label="mean k V*^beta, 95% credible")
        law = cal.law()
        plo = np.asarray(count_quantile(0.05, law.k * grid**law.beta, law.dispersion))
        phi = np.asarray(count_quantile(0.95, law.k * grid**law.beta, law.dispersion))
        ax.fill_between(grid, plo, phi, color="C0", alpha=0.12, label="counts, 90% predictive")
        ax.plot(grid, med, color="C0")
        for m in sorted(set(mats)):
            sel = np.array([x == m for x in mats])
            ax.plot(vs[sel], n[sel], "o", ms=4, label=m)
        # Photo counts are visible lines (branching and crowding): their model means at the MAP.
        photo = [o for o in observations if o["n_radial"] is not None and o.get("count_model") == "photo"]
        if photo:
            ax.plot([o["v_star"] for o in photo], [o["n_radial_pred"] for o in photo], "x", ms=4,
                    color="0.2", label="photo counts: expected visible lines (MAP)")
        ax.set_xscale("log")
        ax.set_yscale("log")
    ax.set_xlabel("V* = (E h / Gamma)^(2/3) V / c")
    ax.set_ylabel("radial cracks")
    ax.legend(fontsize=7)
    ax.set_title(f"k = {cal.value('k'):.3g}, beta = {cal.value('beta'):.3g}")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _branching(cal, observations, path: Path) -> bool:
    plt = _plt()
    profiles = [o for o in observations if o.get("crossings") and len(o["crossings"]) >= 2]
    if not profiles:
        return False
    fig, ax = plt.subplots(figsize=(6.5, 4.5), dpi=120)
    smax = 0.0
    for o in profiles:
        prof = sorted(o["crossings"])
        s = np.array([r for r, _ in prof]) / o["step_m"]
        c = np.array([c for _, c in prof], dtype=float)
        if c[0] <= 0:
            continue
        ax.plot(s, c / c[0], "-", color="0.5", alpha=0.4, lw=0.8)
        smax = max(smax, float(s.max()))
    steps = int(math.ceil(smax)) + 1
    idx = np.linspace(0, cal.n_samples - 1, min(200, cal.n_samples)).astype(int)
    curves = np.stack([np.asarray(expected_branch_growth(cal.samples["branch_prob"][i],
                                                         cal.samples["branch_decay"][i], steps))
                       for i in idx])
    lo, med, hi = np.quantile(curves, [0.025, 0.5, 0.975], axis=0)
    grid = np.arange(steps + 1)
    ax.fill_between(grid, lo, hi, color="C1", alpha=0.3, label="fitted growth, 95% credible")
    ax.plot(grid, med, color="C1")
    ax.set_xlabel("radius [generator steps]")
    ax.set_ylabel("crossings / crossings at the first radius")
    ax.set_title(f"branch_prob = {cal.value('branch_prob'):.3g}, decay = {cal.value('branch_decay'):.3g}")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return True


def _overlay(o: dict, path: Path) -> bool:
    plt = _plt()
    m = o.get("measurement")
    if not o.get("photo") or not m or not m.get("center_xy"):
        return False
    import cv2

    img = cv2.imread(o["photo"], cv2.IMREAD_COLOR)
    if img is None:
        return False
    fig, ax = plt.subplots(figsize=(5, 5), dpi=100)
    ax.imshow(img[:, :, ::-1])
    cx, cy = m["center_xy"]
    ax.plot(cx, cy, "+", color="red", ms=12)
    for r, c in m.get("crossings") or []:
        ax.add_patch(plt.Circle((cx, cy), r, fill=False, color="yellow", lw=0.5, alpha=0.6))
    for r in m.get("ring_radii_px") or []:
        ax.add_patch(plt.Circle((cx, cy), r, fill=False, color="cyan", lw=1.0))
    if m.get("crushed_zone_radius_px"):
        ax.add_patch(plt.Circle((cx, cy), m["crushed_zone_radius_px"], fill=False, color="red", lw=0.8, ls="--"))
    ax.set_title(f"{o['label']}: {m.get('n_radial')} radials (pred {o['n_radial_pred']:.1f})", fontsize=8)
    ax.axis("off")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return True


def write_report(cal, outdir: str | Path, *, truths: dict[str, float] | None = None,
                 measurements: dict[int, dict] | None = None) -> Path:
    """Write the report of calibration ``cal`` into ``outdir``; returns the index page.

    Args:
        cal: a :class:`~glassfrac.calibrate.Calibration`.
        outdir: folder (created).
        truths: known parameter values to mark (synthetic sets).
        measurements: photo measurements by manifest row, for the overlays.
    """
    out = Path(outdir)
    blocker = _file_in_the_way(out / "index.md")
    if blocker is not None:
        raise GlassfracError(f"cannot write the report in {str(out)!r}: {str(blocker)!r} is a "
                             "file, not a folder; choose another --report folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise GlassfracError(f"cannot make the report folder {str(out)!r} ({e.strerror or e}); "
                             "choose another --report folder") from None
    obs = cal.record["observations"]
    params = cal.parameters
    informed = [n for n in PARAMETER_NAMES if params[n].get("informed", True)]
    _corner(cal.samples, informed or list(PARAMETER_NAMES[:3]), truths, out / "corner.png")
    _counts(cal, obs, out / "counts_vs_vstar.png")
    has_branch = _branching(cal, obs, out / "branching.png")
    overlays = []
    for o in obs:
        m = (measurements or {}).get(o["row"])
        if m is not None:
            (out / "overlays").mkdir(exist_ok=True)
            p = out / "overlays" / f"row{o['row']:04d}.png"
            if _overlay({**o, "measurement": m}, p):
                overlays.append((o, p.relative_to(out)))
    with (out / "residuals.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["row", "label", "material", "thickness_m", "speed_m_s", "v_star", "n_radial",
                    "n_radial_pred", "pearson_residual", "loglik_radial", "loglik_crossings",
                    "loglik_rings"])
        for o in obs:
            ll = o["log_lik"]
            w.writerow([o["row"], o["label"], o["material"], o["thickness_m"], o["speed_m_s"],
                        f"{o['v_star']:.5g}", o["n_radial"], f"{o['n_radial_pred']:.4g}",
                        "" if o["pearson_residual"] is None else f"{o['pearson_residual']:.3f}",
                        f"{ll['radial']:.4g}", f"{ll['crossings']:.4g}", f"{ll['rings']:.4g}"])

    diag = cal.record["diagnostics"]
    mc = diag["mcmc"]
    lines = [
        "# Calibration report",
        "",
        f"{diag['n_observations']} observations, {len(diag.get('skipped', []))} rows left out. "
        f"Seed {cal.record['provenance'].get('seed')}.",
        "",
        "## Parameters",
        "",
        "| parameter | MAP | median | 68% | 95% | informed | prior |",
        "|---|---|---|---|---|---|---|",
    ]
    for n in PARAMETER_NAMES:
        p = params[n]
        lines.append(f"| {n} | {p['map']:.4g} | {p['median']:.4g} | {p['ci68'][0]:.4g} to "
                     f"{p['ci68'][1]:.4g} | {p['ci95'][0]:.4g} to {p['ci95'][1]:.4g} | "
                     f"{'yes' if p['informed'] else 'no (prior)'} | {p['prior']} |")
    lines += [
        "",
        "## Sampler",
        "",
        f"emcee: {mc['walkers']} walkers x {mc['steps']} steps, burn-in {mc['burn_in']}, thin "
        f"{mc['thin']}; acceptance fraction {mc['acceptance_fraction']:.3f}.",
        "",
        "| parameter | autocorrelation time [steps] | ESS |",
        "|---|---|---|",
    ]
    for n in PARAMETER_NAMES:
        tau = mc["autocorr_time"][n]
        tau_text = "prior draws (iid)" if tau is None else f"{tau:.1f}"
        lines.append(f"| {n} | {tau_text} | {mc['ess'][n]:.0f} |")
    for wmsg in mc.get("warnings", []):
        lines += ["", f"**Warning:** {wmsg}"]
    lines += ["", "## Figures", "", "![corner plot](corner.png)", "",
              "![radial counts against V*](counts_vs_vstar.png)", ""]
    if has_branch:
        lines += ["![branching profile fit](branching.png)", ""]
    else:
        lines += ["No crossing profiles in the data: the branching parameters keep their prior.", ""]
    if overlays:
        lines += ["## Per-photo overlays", ""]
        lines += [f"- [{o['label']}]({p.as_posix()})" for o, p in overlays]
        lines.append("")
    if diag.get("skipped"):
        lines += ["## Rows left out", ""]
        lines += [f"- row {s['row']}: {s['reason']}" for s in diag["skipped"]]
        lines.append("")
    lines += ["## Residuals", "", "Full table: [residuals.csv](residuals.csv). Largest Pearson "
              "residuals of the radial counts:", "",
              "| row | label | V* | observed | predicted | residual |", "|---|---|---|---|---|---|"]
    ranked = sorted((o for o in obs if o["pearson_residual"] is not None),
                    key=lambda o: -abs(o["pearson_residual"]))
    for o in ranked[:15]:
        lines.append(f"| {o['row']} | {o['label']} | {o['v_star']:.4g} | {o['n_radial']} | "
                     f"{o['n_radial_pred']:.1f} | {o['pearson_residual']:+.2f} |")
    index = out / "index.md"
    index.write_text("\n".join(lines) + "\n")
    return index
